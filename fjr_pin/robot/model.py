"""Flexible-joint robots (Spong model) on top of a Pinocchio rigid-body model.

State x = [q, q̇, θ, θ̇] ∈ ℝ^{4n} in blocks of n (q: link positions, θ: motor
positions on the link side of the gearbox), input u ∈ ℝⁿ (motor torques) and
disturbance w = [w_l; w_m] ∈ ℝ^{2n}:

    M(q) q̈ + C(q, q̇) q̇ + g(q) + D_l q̇ + K (q − θ) = w_l
    J θ̈ + D_m θ̇ + K (θ − q) = u + w_m

K, J, D_l, D_m are diagonal with one entry per joint.  The link side is Pinocchio's
(``aba`` / ``rnea`` and their analytic derivatives); its ``armature`` is kept at
zero because the rotor inertia is J.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Unpack

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fjr_pin._validation import (
    FloatArray,
    as_states,
    as_vector,
    broadcast_rows,
    did_you_mean,
    readonly,
)
from fjr_pin.exceptions import URDFNotFoundError
from fjr_pin.robot.chains import planar_chain_urdf
from fjr_pin.robot.loading import (
    ERD_ARMS,
    build_model,
    check_fixed_base,
    erd_urdf_path,
    read_text,
    select_joints,
    urdf_parameters,
)
from fjr_pin.robot.parameters import PARAMETER_KEYS, ParameterOptions, RobotParameters
from fjr_pin.robot.perturbation import PERTURBABLE, check_factors, random_factors, scale_model
from fjr_pin.robot.rigid import RigidLinks, symmetrize_upper

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.hinf.systems import PolynomialSystem

__all__ = ["FlexibleJointRobot", "Linearization", "PARAMETER_KEYS", "PERTURBABLE"]



# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Linearization:
    """Jacobians of the flexible-joint dynamics at (x0, u0, w = 0).

    δẋ ≈ A δx + B_u δu + B_w w.  Unpacks as ``A, B_u, B_w = robot.linearize(x, u)``.

    Attributes
    ----------
    A : (4n, 4n) ndarray
        ∂f/∂x.
    B_u : (4n, n) ndarray
        ∂f/∂u = G_u = [0; 0; 0; J⁻¹].
    B_w : (4n, 2n) ndarray
        ∂f/∂w = G_w(x0) = [0; M(q0)⁻¹; 0; J⁻¹] (block diagonal in w = [w_l; w_m]).
    x0 : (4n,) ndarray
    u0 : (n,) ndarray
    """

    A: FloatArray
    B_u: FloatArray
    B_w: FloatArray
    x0: FloatArray
    u0: FloatArray

    def __iter__(self) -> Iterator[FloatArray]:
        return iter((self.A, self.B_u, self.B_w))


# --------------------------------------------------------------------------- robot


def _short(a: FloatArray) -> str:
    """One number if all entries are equal, else the array to 3 digits."""
    if np.all(a == a[0]):
        return f"{a[0]:g}"
    return np.array2string(a, precision=3, separator=", ")


class _Parameter:
    """Read-only attribute forwarding to the robot's :class:`RobotParameters` field."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self._field = name

    def __get__(self, robot: FlexibleJointRobot | None, owner: type) -> FloatArray:
        if robot is None:  # pragma: no cover - class access, e.g. by documentation tools
            raise AttributeError(self._field)
        value: FloatArray = getattr(robot._params, self._field)
        return value


class FlexibleJointRobot(RigidLinks):
    """An n-joint flexible-joint robot (Spong model) built on a Pinocchio model.

    Use the constructors :meth:`from_urdf`, :meth:`from_example_robot_data`,
    :meth:`planar_chain` or :meth:`from_model`.

    Parameters
    ----------
    model : pinocchio.Model
        Fixed-base rigid-link model with n 1-DOF revolute/prismatic joints (nq = nv = n).
        It is copied.
    stiffness : float or (n,) array
        K [N·m/rad] (N/m for prismatic joints), > 0.
    motor_inertia : float or (n,) array
        J [kg·m²] reflected to the link side of the gearbox, > 0.
    **options
        ``motor_damping``, ``link_damping`` (D_m, D_l [N·m·s/rad], ≥ 0, default 0) and
        ``gravity`` ((3,) [m/s²] in the base frame, default (0, 0, −9.81)); every constructor
        takes these keywords (:class:`~fjr_pin.robot.parameters.ParameterOptions`), and they
        are validated once by :class:`~fjr_pin.robot.parameters.RobotParameters`.
    name : str, optional
        Defaults to the model name.
    """

    stiffness = _Parameter("K, (n,) [N·m/rad], read-only.")
    motor_inertia = _Parameter("J, (n,) [kg·m²], read-only.")
    motor_damping = _Parameter("D_m, (n,) [N·m·s/rad], read-only.")
    link_damping = _Parameter("D_l, (n,) [N·m·s/rad], read-only.")
    gravity = _Parameter("Gravity acceleration (3,) [m/s²] in the base frame, read-only.")

    def __init__(
        self,
        model: pin.Model,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        name: str | None = None,
        urdf_path: str | None = None,
        urdf_text: str | None = None,
        perturbation: Mapping[str, ArrayLike] | None = None,
        **options: Unpack[ParameterOptions],
    ) -> None:
        super().__init__(model, name=name)
        self._params = RobotParameters.resolve(
            self._joint_names, stiffness, motor_inertia, **options
        )
        self._model.gravity = pin.Motion(np.array(self._params.gravity), np.zeros(3))
        self._urdf_path = urdf_path
        self._urdf_text = urdf_text
        self._perturbation: dict[str, FloatArray] | None = (
            None if perturbation is None else {k: readonly(v) for k, v in perturbation.items()}
        )
        self._check_mass_matrix()

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        joints: Sequence[str] | None = None,
        name: str | None = None,
        **options: Unpack[ParameterOptions],
    ) -> FlexibleJointRobot:
        """Build from an existing Pinocchio model (copied); ``joints=`` locks the others.

        Units and shapes as in the class docstring.
        """
        check_fixed_base(model)
        return cls(select_joints(model, joints), stiffness, motor_inertia, name=name, **options)

    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike[str],
        stiffness: ArrayLike | None = None,
        motor_inertia: ArrayLike | None = None,
        *,
        motor_damping: ArrayLike | None = None,
        link_damping: ArrayLike | None = None,
        gravity: ArrayLike | None = None,
        joints: Sequence[str] | None = None,
        parameters_file: str | os.PathLike[str] | None = None,
        name: str | None = None,
    ) -> FlexibleJointRobot:
        """Load a URDF serial arm and add springs and motors.

        Parameters
        ----------
        path : path
            The URDF file.
        stiffness, motor_inertia, motor_damping, link_damping, gravity : optional
            As in the class docstring; ``None`` takes the value of the TOML file.
        joints : list of str, optional
            Actuated joints; all other joints are locked at their neutral position.
        parameters_file : path, optional
            TOML with any of the keys :data:`~fjr_pin.robot.parameters.PARAMETER_KEYS`.
            Default: the file with the URDF's stem and suffix ``.toml`` beside it, if present.
        name : str, optional
            Defaults to the URDF's robot name.

        Arguments that are not ``None`` override the TOML.  ``continuous`` joints
        become bounded ``revolute`` joints (nq = nv); ``floating``/``planar`` joints
        raise :class:`~fjr_pin.exceptions.UnsupportedJointError`.
        """
        p = Path(path)
        given = dict(stiffness=stiffness, motor_inertia=motor_inertia, joints=joints,
                     motor_damping=motor_damping, link_damping=link_damping, gravity=gravity)
        merged = urdf_parameters(p, parameters_file, given)
        text = read_text(p, "URDF")
        return cls._from_urdf_text(text, f"URDF '{p.name}'", merged.pop("joints"),
                                   urdf_path=str(p), name=name, **merged)

    @classmethod
    def _from_urdf_text(
        cls,
        text: str,
        where: str,
        joints: Sequence[str] | None,
        *,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        urdf_path: str | None = None,
        name: str | None = None,
        **options: Unpack[ParameterOptions],
    ) -> FlexibleJointRobot:
        model = build_model(text, where, joints)
        return cls(
            model, stiffness, motor_inertia, name=name or model.name, urdf_path=urdf_path,
            urdf_text=text, **options,
        )

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        joints: Sequence[str] | None = None,
        **options: Unpack[ParameterOptions],
    ) -> FlexibleJointRobot:
        """Load a fixed-base arm of example-robot-data (``"ur5"``, ``"panda"``, ``"xarm7"``, ...).

        Grippers are locked by default (the Panda keeps its 7 arm joints).  See
        :func:`fjr_pin.available_robots` for the names.  Units as in the class docstring.
        """
        if name not in ERD_ARMS:
            names = list(ERD_ARMS)
            raise URDFNotFoundError(
                f"'{name}' is not a supported example-robot-data arm.{did_you_mean(name, names)} "
                f"Valid names: {', '.join(names)}."
            )
        path = erd_urdf_path(name)
        sel = joints if joints is not None else ERD_ARMS[name][1]
        return cls._from_urdf_text(
            path.read_text(encoding="utf-8"),
            f"example-robot-data URDF '{path.name}'",
            None if sel is None else list(sel),
            stiffness=stiffness,
            motor_inertia=motor_inertia,
            urdf_path=str(path),
            name=name,
            **options,
        )

    @classmethod
    def planar_chain(
        cls,
        n_links: int,
        *,
        stiffness: ArrayLike = 100.0,
        motor_inertia: ArrayLike = 0.1,
        link_length: float | Sequence[float] = 1.0,
        link_mass: float | Sequence[float] = 1.0,
        link_inertia: float | Sequence[float] | None = None,
        com_fraction: float = 1.0,
        **options: Unpack[ParameterOptions],
    ) -> FlexibleJointRobot:
        """A planar N-link chain in a vertical plane (see :mod:`fjr_pin.robot.chains`).

        q = 0 hangs straight down; gravity defaults to (0, 0, −9.8) m/s².  link_length [m],
        link_mass [kg], link_inertia [kg·m²] about the centre of mass; the other parameters
        as in the class docstring.
        """
        text = planar_chain_urdf(
            n_links,
            link_length=link_length,
            link_mass=link_mass,
            link_inertia=link_inertia,
            com_fraction=com_fraction,
        )
        options.setdefault("gravity", (0.0, 0.0, -9.8))
        return cls._from_urdf_text(
            text, f"planar {n_links}-link chain", None,
            stiffness=stiffness, motor_inertia=motor_inertia, **options,
        )

    # ------------------------------------------------------------------ attributes

    @property
    def nx(self) -> int:
        """4n, the state dimension."""
        return 4 * self._n

    @property
    def parameters(self) -> RobotParameters:
        """K, J, D_m, D_l and gravity as one frozen :class:`RobotParameters`."""
        return self._params

    @property
    def urdf_path(self) -> str | None:
        """The URDF file the robot was loaded from (``None`` for generated chains / models)."""
        return self._urdf_path

    @property
    def urdf_text(self) -> str | None:
        """The URDF text the robot was built from, if any (for visualisation)."""
        return self._urdf_text

    @property
    def perturbation(self) -> dict[str, FloatArray] | None:
        """(n,) scale factors per parameter from :meth:`perturbed`/:meth:`scaled`, else None."""
        return None if self._perturbation is None else dict(self._perturbation)

    def __repr__(self) -> str:
        """``FlexibleJointRobot('name', n=…, K=… N·m/rad, J=… kg·m²[, perturbed])``."""
        fmt = _short
        pert = ", perturbed" if self._perturbation is not None else ""
        return (
            f"FlexibleJointRobot({self._name!r}, n={self._n}, K={fmt(self.stiffness)} N·m/rad, "
            f"J={fmt(self.motor_inertia)} kg·m²{pert})"
        )

    # ------------------------------------------------------------------ FJR dynamics

    def dynamics(self, x: ArrayLike, u: ArrayLike, w: ArrayLike | None = None) -> FloatArray:
        """ẋ = f(x) + G_u u + G_w(x) w.

        Parameters
        ----------
        x : (4n,) or (N, 4n) array
            States [q, q̇, θ, θ̇].
        u : (n,) or (N, n) array
            Motor torques [N·m].
        w : (2n,) or (N, 2n) array, optional
            Torque disturbances [w_l; w_m] [N·m]; default 0.

        Returns
        -------
        (4n,) or (N, 4n) ndarray
            [q̇, q̈, θ̇, θ̈] with q̈ = ABA(q, q̇, K(θ − q) − D_l q̇ + w_l) and
            θ̈ = J⁻¹(u + w_m − D_m θ̇ − K(θ − q)).
        """
        n = self._n
        X, single = as_states(x, "x", 4 * n)
        N = X.shape[0]
        U = broadcast_rows(u, "u", n, N)
        W = broadcast_rows(w, "w", 2 * n, N)
        q, v, th, thd = X[:, :n], X[:, n : 2 * n], X[:, 2 * n : 3 * n], X[:, 3 * n :]
        K, J = self.stiffness, self.motor_inertia
        spring = K * (th - q)
        tau = spring - self.link_damping * v + W[:, :n]
        out = np.empty_like(X)
        out[:, :n] = v
        out[:, 2 * n : 3 * n] = thd
        out[:, 3 * n :] = (U + W[:, n:] - self.motor_damping * thd - spring) / J
        model, data = self._model, self._data
        for i in range(N):
            out[i, n : 2 * n] = pin.aba(model, data, q[i], v[i], tau[i])
        result: FloatArray = out[0] if single else out
        return result

    def input_matrix(self) -> FloatArray:
        """G_u = [0; 0; 0; J⁻¹], (4n, n)."""
        n = self._n
        G = np.zeros((4 * n, n))
        G[3 * n :, :] = np.diag(1.0 / self.motor_inertia)
        return G

    def disturbance_matrix(self, x: ArrayLike) -> FloatArray:
        """G_w(x) = [0 0; M(q)⁻¹ 0; 0 0; 0 J⁻¹], (4n, 2n) for w = [w_l; w_m]."""
        n = self._n
        xx = as_vector(x, "x", 4 * n)
        G = np.zeros((4 * n, 2 * n))
        G[n : 2 * n, :n] = self.minverse(xx[:n])
        G[3 * n :, n:] = np.diag(1.0 / self.motor_inertia)
        return G

    def linearize(self, x: ArrayLike, u: ArrayLike) -> Linearization:
        """Jacobians A = ∂f/∂x, B_u, B_w at (x, u, w = 0), via ``pin.computeABADerivatives``.

        With τ = K(θ − q) − D_l q̇ and q̈ = ABA(q, q̇, τ):
        ∂q̈/∂q = ∂ABA/∂q − M⁻¹K, ∂q̈/∂q̇ = ∂ABA/∂v − M⁻¹D_l, ∂q̈/∂θ = M⁻¹K;
        ∂θ̈/∂q = J⁻¹K, ∂θ̈/∂θ = −J⁻¹K, ∂θ̈/∂θ̇ = −J⁻¹D_m.
        ``u`` enters only through the motor side, so A does not depend on it.
        """
        n = self._n
        xx = as_vector(x, "x", 4 * n)
        uu = as_vector(u, "u", n)
        q, v, th = xx[:n], xx[n : 2 * n], xx[2 * n : 3 * n]
        K, J = self.stiffness, self.motor_inertia
        tau = K * (th - q) - self.link_damping * v
        dq, dv, dtau = pin.computeABADerivatives(self._model, self._data, q, v, tau)
        dq, dv = np.array(dq, copy=True), np.array(dv, copy=True)
        Mi = symmetrize_upper(dtau)
        A = np.zeros((4 * n, 4 * n))
        i0, i1, i2, i3 = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n)
        A[i0, i1] = np.eye(n)
        A[i1, i0] = dq - Mi * K[None, :]
        A[i1, i1] = dv - Mi * self.link_damping[None, :]
        A[i1, i2] = Mi * K[None, :]
        A[i2, i3] = np.eye(n)
        A[i3, i0] = np.diag(K / J)
        A[i3, i2] = -np.diag(K / J)
        A[i3, i3] = -np.diag(self.motor_damping / J)
        Bw = np.zeros((4 * n, 2 * n))
        Bw[i1, :n] = Mi
        Bw[i3, n:] = np.diag(1.0 / J)
        return Linearization(
            A=readonly(A),
            B_u=readonly(self.input_matrix()),
            B_w=readonly(Bw),
            x0=readonly(xx),
            u0=readonly(uu),
        )

    def energy(self, x: ArrayLike) -> float:
        """Total energy [J]: ½q̇ᵀM(q)q̇ + ½θ̇ᵀJθ̇ + V_g(q) + ½(q − θ)ᵀK(q − θ).

        Conserved by the unforced (u = w = 0), undamped (D_l = D_m = 0) dynamics.
        """
        n = self._n
        xx = as_vector(x, "x", 4 * n)
        q, v, th, thd = xx[:n], xx[n : 2 * n], xx[2 * n : 3 * n], xx[3 * n :]
        T_link = pin.computeKineticEnergy(self._model, self._data, q, v)
        V_g = pin.computePotentialEnergy(self._model, self._data, q)
        d = q - th
        return float(
            T_link
            + 0.5 * np.sum(self.motor_inertia * thd**2)
            + V_g
            + 0.5 * np.sum(self.stiffness * d**2)
        )

    def equilibrium(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Static equilibrium holding the links at q.

        Returns
        -------
        x_eq : (4n,) ndarray
            [q, 0, θ, 0] with θ = q + K⁻¹ g(q).
        u_eq : (n,) ndarray
            u = K(θ − q) = g(q) [N·m].
        """
        qq = self._q(q)
        g = self.gravity_torque(qq)
        th = qq + g / self.stiffness
        z = np.zeros(self._n)
        return np.concatenate([qq, z, th, z]), g.copy()

    def taylor(self, x0: ArrayLike, u0: ArrayLike, degree: int) -> PolynomialSystem:
        """Taylor expansion of the deviation dynamics about (x0, u0); see :mod:`fjr_pin.taylor`."""
        from fjr_pin.robot.taylor import robot_taylor

        return robot_taylor(self, x0, u0, degree)

    # ------------------------------------------------------------------ variants

    def with_parameters(self, **changes: ArrayLike | None) -> FlexibleJointRobot:
        """A copy with the given fields of :attr:`parameters` replaced (``None``: keep).

        Keywords: ``stiffness``, ``motor_inertia``, ``motor_damping``, ``link_damping``,
        ``gravity``; units as in the class docstring.
        """
        params = self._params.replace(self._joint_names, **changes)
        return self._copy(self._model, params, self._perturbation)

    def _copy(
        self,
        model: pin.Model,
        params: RobotParameters,
        perturbation: Mapping[str, ArrayLike] | None,
    ) -> FlexibleJointRobot:
        return FlexibleJointRobot(
            model,
            params.stiffness,
            params.motor_inertia,
            motor_damping=params.motor_damping,
            link_damping=params.link_damping,
            gravity=params.gravity,
            name=self._name,
            urdf_path=self._urdf_path,
            urdf_text=self._urdf_text,
            perturbation=perturbation,
        )

    def scaled(self, factors: Mapping[str, ArrayLike]) -> FlexibleJointRobot:
        """A copy with parameters multiplied by given factors (deterministic corner cases).

        ``factors`` maps keys of :data:`PERTURBABLE` to a scalar or an (n,) array of factors
        > 0, one per joint / link (see :func:`~fjr_pin.robot.perturbation.scale_model` for what
        each key scales).  The combined factors (1 for the untouched ones) are in
        ``robot.perturbation``.
        """
        f = check_factors(factors, self._joint_names)
        model = scale_model(self._model, f)
        base = self._perturbation or {}
        combined = {k: f[k] * np.asarray(base.get(k, 1.0)) for k in PERTURBABLE}
        params = self._params.replace(
            self._joint_names,
            stiffness=self.stiffness * f["stiffness"],
            motor_inertia=self.motor_inertia * f["motor_inertia"],
        )
        return self._copy(model, params, combined)

    def perturbed(
        self,
        relative: float = 0.1,
        seed: int | np.random.Generator | None = None,
        *,
        parameters: Sequence[str] = ("mass", "inertia", "com", "stiffness", "motor_inertia"),
    ) -> FlexibleJointRobot:
        """A "true plant" with random parameter errors.

        Each parameter in ``parameters`` (see :meth:`scaled`) of each joint/link is
        multiplied by an independent factor drawn uniformly from
        [1 − relative, 1 + relative] with ``numpy.random.default_rng(seed)``.
        ``relative = 0`` gives a plant with the same dynamics.  The factors are in
        ``plant.perturbation``.
        """
        return self.scaled(random_factors(relative, seed, parameters, self._n))

    def model_hash(self) -> str:
        """A stable sha256 (hex) of everything that determines the dynamics.

        Hashes the joint names and types, joint placements, link inertias (after
        joint selection and perturbation), K, J, D_m, D_l and gravity, so a saved
        design can check it is loaded against the same robot.  Cosmetic URDF
        changes (visuals, comments) do not change it.
        """
        h = hashlib.sha256()
        h.update(b"fjr_pin.FlexibleJointRobot/1\n")
        self._hash_structure(h)
        self._params.hash_into(h)
        return h.hexdigest()
