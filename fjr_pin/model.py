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

import difflib
import hashlib
import math
import os
import tomllib
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ._validation import FloatArray, as_states, as_vector, per_joint
from .exceptions import (
    ConfigError,
    DimensionError,
    ModelError,
    ParameterError,
    UnsupportedJointError,
    URDFNotFoundError,
)

if TYPE_CHECKING:  # pragma: no cover
    from .systems import PolynomialSystem

__all__ = ["FlexibleJointRobot", "Linearization", "PARAMETER_KEYS", "PERTURBABLE"]

#: Keys accepted in the TOML parameter file beside a URDF.
PARAMETER_KEYS = (
    "stiffness",
    "motor_inertia",
    "motor_damping",
    "link_damping",
    "gravity",
    "joints",
)

#: Parameters that :meth:`FlexibleJointRobot.scaled` / :meth:`~FlexibleJointRobot.perturbed` scale.
PERTURBABLE = ("mass", "inertia", "com", "length", "stiffness", "motor_inertia")

_DEFAULT_GRAVITY = (0.0, 0.0, -9.81)

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
_UNBOUNDED = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_CONTINUOUS_LIMIT = "1e6"  # rad; a "continuous" joint becomes a revolute joint with these bounds


def _readonly(a: ArrayLike) -> FloatArray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def _symmetrize_upper(M: ArrayLike) -> FloatArray:
    """Copy of M with the strict lower triangle replaced by the upper one (Pinocchio fills only
    the upper triangle of M and M⁻¹)."""
    out = np.array(M, dtype=float, copy=True)
    il = np.tril_indices(out.shape[0], -1)
    out[il] = out.T[il]
    return out


def _did_you_mean(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" Did you mean '{close[0]}'?" if close else ""


# --------------------------------------------------------------------------- files


def _read_parameters_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a TOML parameter file (keys :data:`PARAMETER_KEYS`)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"parameter file '{p.name}' is not valid TOML: {exc}") from exc
    for key in data:
        if key not in PARAMETER_KEYS:
            raise ConfigError(
                f"unknown key '{key}' in parameter file '{p.name}'."
                f"{_did_you_mean(key, PARAMETER_KEYS)}"
                f" Valid keys: {', '.join(PARAMETER_KEYS)}."
            )
    for key in ("stiffness", "motor_inertia", "motor_damping", "link_damping", "gravity"):
        if key in data:
            v = data[key]
            items = v if isinstance(v, list) else [v]
            if not all(isinstance(i, int | float) and not isinstance(i, bool) for i in items):
                raise ConfigError(
                    f"`{key}` in '{p.name}' must be a number or a list of numbers, got {v!r}."
                )
    if "joints" in data and not (
        isinstance(data["joints"], list) and all(isinstance(j, str) for j in data["joints"])
    ):
        raise ConfigError(
            f"`joints` in '{p.name}' must be a list of joint names, got {data['joints']!r}."
        )
    return data


def _prepare_urdf_text(text: str, where: str) -> tuple[str, list[str]]:
    """Check joint types and turn ``continuous`` joints into bounded ``revolute`` ones.

    Pinocchio models a continuous joint as an unbounded revolute joint with nq = 2
    (cos, sin) and nv = 1; the flexible-joint state needs nq = nv = n, so the joint
    becomes a plain revolute joint with the same axis and placement.

    Returns the rewritten URDF text and the names of the converted joints.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{where} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{where} is not a URDF: the root element is <{root.tag}>, not <robot>.")
    for tag in ("link", "joint"):
        seen: set[str] = set()
        for el in root.findall(tag):  # direct children (<transmission> nests <joint>)
            el_name = el.get("name", "")
            if el_name in seen:
                raise ModelError(
                    f"{where} has two <{tag}> elements named '{el_name}'; URDF names must be "
                    f"unique: rename one of them."
                )
            seen.add(el_name)
    converted: list[str] = []
    for joint in root.findall("joint"):  # not the <joint> references inside <transmission>
        jtype = joint.get("type", "")
        name = joint.get("name", "?")
        axis = joint.find("axis")
        if jtype in ("revolute", "continuous", "prismatic") and axis is not None:
            try:
                vec = [float(v) for v in axis.get("xyz", "1 0 0").split()]
            except ValueError:
                vec = []
            if len(vec) != 3 or not all(math.isfinite(v) for v in vec) or not any(vec):
                raise ModelError(
                    f"joint '{name}' in {where} has the axis xyz='{axis.get('xyz')}'; a "
                    f"{jtype} joint needs a non-zero axis of three finite numbers (e.g. "
                    f"xyz='0 0 1')."
                )
        if jtype not in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
            raise UnsupportedJointError(
                f"joint '{name}' in {where} is of type '{jtype}'; only revolute, continuous, "
                f"prismatic and fixed joints are supported (a spring and a motor act on one "
                f"degree of freedom). Make it 'fixed' or split it into 1-DOF joints.",
                joint=name,
                joint_type=jtype,
            )
        if jtype in ("floating", "planar"):
            raise UnsupportedJointError(
                f"joint '{name}' in {where} is of type '{jtype}'; a flexible-joint robot needs "
                f"a fixed-base serial chain of revolute/prismatic joints. Make it 'fixed' or "
                f"remove it.",
                joint=name,
                joint_type=jtype,
            )
        if jtype == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
                limit.set("effort", "1e6")
                limit.set("velocity", "1e6")
            limit.set("lower", "-" + _CONTINUOUS_LIMIT)
            limit.set("upper", _CONTINUOUS_LIMIT)
            converted.append(name)
    if not converted:
        return text, converted
    return ET.tostring(root, encoding="unicode"), converted


def _check_joint_types(model: pin.Model) -> None:
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        name = model.names[j]
        if short in _REVOLUTE or short in _PRISMATIC:
            continue
        if short in _UNBOUNDED:
            raise UnsupportedJointError(
                f"joint '{name}' is an unbounded revolute joint ({short}, nq = 2, nv = 1); "
                f"load the robot with `FlexibleJointRobot.from_urdf`, which turns continuous "
                f"joints into revolute ones, or rebuild the model with bounded revolute joints.",
                joint=name,
                joint_type=short,
            )
        raise UnsupportedJointError(
            f"joint '{name}' is of type {short}; only 1-DOF revolute and prismatic joints "
            f"can carry a spring and a motor. Lock it (`joints=` selects the actuated "
            f"joints) or remove it.",
            joint=name,
            joint_type=short,
        )


def _select_joints(model: pin.Model, joints: Sequence[str] | None) -> pin.Model:
    """Keep the joints named in ``joints`` and lock all others at the neutral configuration."""
    if joints is None:
        return model
    if isinstance(joints, str):
        joints = [joints]
    valid = list(model.names)[1:]
    for name in joints:
        if name not in valid:
            raise ModelError(
                f"unknown joint '{name}' in `joints`.{_did_you_mean(name, valid)} "
                f"Valid joint names: {', '.join(valid)}."
            )
    if len(set(joints)) != len(joints):
        raise ModelError(f"`joints` lists a joint twice: {list(joints)}.")
    lock = [model.getJointId(name) for name in valid if name not in joints]
    if not lock:
        return model
    return pin.buildReducedModel(model, lock, pin.neutral(model))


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


class FlexibleJointRobot:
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
    motor_damping, link_damping : float or (n,) array
        D_m, D_l [N·m·s/rad], ≥ 0.
    gravity : (3,) array
        Gravity acceleration in the base frame [m/s²], default (0, 0, −9.81).
    name : str, optional
        Defaults to the model name.
    """

    def __init__(
        self,
        model: pin.Model,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike | None = None,
        name: str | None = None,
        urdf_path: str | None = None,
        urdf_text: str | None = None,
        perturbation: Mapping[str, ArrayLike] | None = None,
    ) -> None:
        if not isinstance(model, pin.Model):
            raise ModelError(f"`model` must be a pinocchio.Model, got {type(model).__name__}.")
        model = pin.Model(model)
        _check_joint_types(model)
        n = model.nv
        if n < 1:
            raise ModelError("the model has no movable joint; a flexible-joint robot needs n >= 1.")
        if model.nq != n:  # pragma: no cover - excluded by the joint-type check
            raise ModelError(f"the model has nq = {model.nq} != nv = {n}.")
        names = list(model.names)[1:]
        arm = np.asarray(model.armature, dtype=float)
        if np.any(arm != 0.0):
            warnings.warn(
                f"the Pinocchio model of '{name or model.name}' has a non-zero armature "
                f"{arm.tolist()}; it was set to 0 because the rotor inertia is `motor_inertia` "
                f"(J), which would otherwise be counted twice.",
                UserWarning,
                stacklevel=3,
            )
            model.armature = np.zeros(n)
        g = as_vector(_DEFAULT_GRAVITY if gravity is None else gravity, "gravity", 3)
        model.gravity = pin.Motion(g, np.zeros(3))
        self._model = model
        self._data = model.createData()
        self._n = n
        self._joint_names = tuple(names)
        self._stiffness = _readonly(
            per_joint(stiffness, "stiffness", n, joint_names=names, unit="N·m/rad")
        )
        self._motor_inertia = _readonly(
            per_joint(motor_inertia, "motor_inertia", n, joint_names=names, unit="kg·m²")
        )
        self._motor_damping = _readonly(
            per_joint(
                motor_damping, "motor_damping", n, joint_names=names, positive=False,
                unit="N·m·s/rad",
            )
        )
        self._link_damping = _readonly(
            per_joint(
                link_damping, "link_damping", n, joint_names=names, positive=False,
                unit="N·m·s/rad",
            )
        )
        self._gravity = _readonly(g)
        self._name = name or model.name or "robot"
        self._urdf_path = urdf_path
        self._urdf_text = urdf_text
        self._perturbation: dict[str, FloatArray] | None = (
            None if perturbation is None else {k: _readonly(v) for k, v in perturbation.items()}
        )
        self._check_mass_matrix()

    def _check_mass_matrix(self) -> None:
        q = pin.neutral(self._model)
        M = self.mass_matrix(q)
        scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
        eig = np.linalg.eigvalsh(M)
        if not np.all(np.isfinite(eig)) or eig[0] <= 1e-12 * scale or scale <= 1e-300:
            raise ModelError(
                f"the mass matrix M(q) of '{self._name}' is singular at q = 0 (eigenvalues "
                f"{np.array2string(eig, precision=3)}); every moving link needs a positive mass "
                f"or rotational inertia about its joint axis."
            )

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike | None = None,
        joints: Sequence[str] | None = None,
        name: str | None = None,
    ) -> FlexibleJointRobot:
        """Build from an existing Pinocchio model (copied); ``joints=`` locks the others.

        Units and shapes as in the class docstring.
        """
        if not isinstance(model, pin.Model):
            raise ModelError(f"`model` must be a pinocchio.Model, got {type(model).__name__}.")
        if model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
            raise UnsupportedJointError(
                f"joint '{model.names[1]}' is a free-flyer root; a flexible-joint robot needs "
                f"a fixed base. Build the model without a root joint.",
                joint=model.names[1],
                joint_type="JointModelFreeFlyer",
            )
        reduced = _select_joints(model, joints)
        return cls(
            reduced,
            stiffness,
            motor_inertia,
            motor_damping=motor_damping,
            link_damping=link_damping,
            gravity=gravity,
            name=name,
        )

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
    ) -> FlexibleJointRobot:
        """Load a URDF serial arm and add springs and motors.

        Parameters
        ----------
        path : path
            The URDF file.
        stiffness : float or (n,) array, optional
            K [N·m/rad], > 0.
        motor_inertia : float or (n,) array, optional
            J [kg·m²], link side of the gearbox, > 0.
        motor_damping, link_damping : float or (n,) array, optional
            D_m, D_l [N·m·s/rad], ≥ 0 (default 0).
        gravity : (3,) array, optional
            [m/s²] in the base frame (default (0, 0, −9.81)).
        joints : list of str, optional
            Actuated joints; all other joints are locked at their neutral position.
        parameters_file : path, optional
            TOML with any of the keys :data:`PARAMETER_KEYS`.  Default: the file with
            the URDF's stem and suffix ``.toml`` beside it, if present.

        Arguments that are not ``None`` override the TOML.  ``continuous`` joints
        become bounded ``revolute`` joints (nq = nv); ``floating``/``planar`` joints
        raise :class:`UnsupportedJointError`.
        """
        p = Path(path)
        if not p.is_file():
            raise URDFNotFoundError(
                f"URDF file '{os.fspath(path)}' does not exist; check the path, or use "
                f"`fjr_pin.robots.available_robots()` for the shipped and example-robot-data arms."
            )
        toml = Path(parameters_file) if parameters_file is not None else p.with_suffix(".toml")
        if parameters_file is not None and not toml.is_file():
            raise URDFNotFoundError(
                f"parameter file '{os.fspath(parameters_file)}' does not exist."
            )
        params = _read_parameters_file(toml) if toml.is_file() else {}
        given = {
            "stiffness": stiffness,
            "motor_inertia": motor_inertia,
            "motor_damping": motor_damping,
            "link_damping": link_damping,
            "gravity": gravity,
            "joints": joints,
        }
        merged: dict[str, Any] = {
            k: (v if v is not None else params.get(k)) for k, v in given.items()
        }
        for key in ("stiffness", "motor_inertia"):
            if merged[key] is None:
                raise ParameterError(
                    f"`{key}` is required for '{p.name}': pass `{key}=` or write a file "
                    f"'{toml.name}' beside the URDF with the key `{key}`."
                )
        text = p.read_text(encoding="utf-8")
        return cls._from_urdf_text(
            text,
            where=f"URDF '{p.name}'",
            stiffness=merged["stiffness"],
            motor_inertia=merged["motor_inertia"],
            motor_damping=0.0 if merged["motor_damping"] is None else merged["motor_damping"],
            link_damping=0.0 if merged["link_damping"] is None else merged["link_damping"],
            gravity=merged["gravity"],
            joints=merged["joints"],
            urdf_path=str(p),
        )

    @classmethod
    def _from_urdf_text(
        cls,
        text: str,
        *,
        where: str,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike | None = None,
        joints: Sequence[str] | None = None,
        urdf_path: str | None = None,
        name: str | None = None,
    ) -> FlexibleJointRobot:
        prepared, _ = _prepare_urdf_text(text, where)
        try:
            model = pin.buildModelFromXML(prepared)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"Pinocchio cannot build a model from {where}: {exc}") from exc
        reduced = _select_joints(model, joints)
        return cls(
            reduced,
            stiffness,
            motor_inertia,
            motor_damping=motor_damping,
            link_damping=link_damping,
            gravity=gravity,
            name=name or model.name,
            urdf_path=urdf_path,
            urdf_text=text,
        )

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike | None = None,
        joints: Sequence[str] | None = None,
    ) -> FlexibleJointRobot:
        """Load a fixed-base arm of example-robot-data (``"ur5"``, ``"panda"``, ``"xarm7"``, ...).

        Grippers are locked by default (the Panda keeps its 7 arm joints).  See
        :func:`fjr_pin.robots.available_robots` for the names.  Units as in :meth:`from_urdf`.
        """
        from .robots import _ERD_ARMS, _erd_urdf_path

        if name not in _ERD_ARMS:
            names = list(_ERD_ARMS)
            raise URDFNotFoundError(
                f"'{name}' is not a supported example-robot-data arm.{_did_you_mean(name, names)} "
                f"Valid names: {', '.join(names)}."
            )
        path = _erd_urdf_path(name)
        sel = joints if joints is not None else _ERD_ARMS[name][1]
        return cls._from_urdf_text(
            path.read_text(encoding="utf-8"),
            where=f"example-robot-data URDF '{path.name}'",
            stiffness=stiffness,
            motor_inertia=motor_inertia,
            motor_damping=motor_damping,
            link_damping=link_damping,
            gravity=gravity,
            joints=None if sel is None else list(sel),
            urdf_path=str(path),
            name=name,
        )

    @classmethod
    def planar_chain(
        cls,
        n_links: int,
        *,
        stiffness: ArrayLike = 100.0,
        motor_inertia: ArrayLike = 0.1,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike = (0.0, 0.0, -9.8),
        link_length: float | Sequence[float] = 1.0,
        link_mass: float | Sequence[float] = 1.0,
        link_inertia: float | Sequence[float] | None = None,
        com_fraction: float = 1.0,
    ) -> FlexibleJointRobot:
        """A planar N-link chain in a vertical plane (see :func:`fjr_pin.chains.planar_chain_urdf`).

        q = 0 hangs straight down.  stiffness [N·m/rad], motor_inertia [kg·m²],
        dampings [N·m·s/rad], gravity [m/s²], link_length [m], link_mass [kg],
        link_inertia [kg·m²] about the centre of mass.
        """
        from .chains import planar_chain_urdf

        text = planar_chain_urdf(
            n_links,
            link_length=link_length,
            link_mass=link_mass,
            link_inertia=link_inertia,
            com_fraction=com_fraction,
        )
        return cls._from_urdf_text(
            text,
            where=f"planar {n_links}-link chain",
            stiffness=stiffness,
            motor_inertia=motor_inertia,
            motor_damping=motor_damping,
            link_damping=link_damping,
            gravity=gravity,
        )

    # ------------------------------------------------------------------ attributes

    @property
    def n_joints(self) -> int:
        """n, the number of flexible joints."""
        return self._n

    @property
    def nx(self) -> int:
        """4n, the state dimension."""
        return 4 * self._n

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the actuated joints, in state order."""
        return self._joint_names

    @property
    def model(self) -> pin.Model:
        """The rigid-link Pinocchio model (armature 0, gravity set). Do not modify it."""
        return self._model

    @property
    def data(self) -> pin.Data:
        """The Pinocchio data this robot computes with (scratch space)."""
        return self._data

    @property
    def stiffness(self) -> FloatArray:
        """K, (n,) [N·m/rad], read-only."""
        return self._stiffness

    @property
    def motor_inertia(self) -> FloatArray:
        """J, (n,) [kg·m²], read-only."""
        return self._motor_inertia

    @property
    def motor_damping(self) -> FloatArray:
        """D_m, (n,) [N·m·s/rad], read-only."""
        return self._motor_damping

    @property
    def link_damping(self) -> FloatArray:
        """D_l, (n,) [N·m·s/rad], read-only."""
        return self._link_damping

    @property
    def gravity(self) -> FloatArray:
        """Gravity acceleration (3,) [m/s²] in the base frame, read-only."""
        return self._gravity

    @property
    def name(self) -> str:
        return self._name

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
        def fmt(a: FloatArray) -> str:
            if np.all(a == a[0]):
                return f"{a[0]:g}"
            return np.array2string(a, precision=3, separator=", ")

        pert = ", perturbed" if self._perturbation is not None else ""
        return (
            f"FlexibleJointRobot({self._name!r}, n={self._n}, K={fmt(self._stiffness)} N·m/rad, "
            f"J={fmt(self._motor_inertia)} kg·m²{pert})"
        )

    # ------------------------------------------------------------------ rigid-link terms

    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        return as_vector(q, name, self._n)

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """M(q), (n, n) symmetric positive definite [kg·m²], via CRBA."""
        qq = self._q(q)
        return _symmetrize_upper(pin.crba(self._model, self._data, qq))

    def minverse(self, q: ArrayLike) -> FloatArray:
        """M(q)⁻¹, (n, n), via ``pin.computeMinverse`` (upper triangle, symmetrised)."""
        qq = self._q(q)
        return _symmetrize_upper(pin.computeMinverse(self._model, self._data, qq))

    def gravity_torque(self, q: ArrayLike) -> FloatArray:
        """g(q) = ∂V_g/∂q, (n,) [N·m]."""
        qq = self._q(q)
        return np.array(pin.computeGeneralizedGravity(self._model, self._data, qq), copy=True)

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """C(q, q̇) q̇ + g(q), (n,) [N·m] (RNEA with q̈ = 0)."""
        qq, vv = self._q(q), self._q(v, "v")
        return np.array(pin.rnea(self._model, self._data, qq, vv, np.zeros(self._n)), copy=True)

    def rnea(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """M(q) a + C(q, v) v + g(q), (n,) [N·m] (rigid links, no damping, no springs)."""
        qq, vv, aa = self._q(q), self._q(v, "v"), self._q(a, "a")
        return np.array(pin.rnea(self._model, self._data, qq, vv, aa), copy=True)

    def rnea_derivatives(
        self, q: ArrayLike, v: ArrayLike, a: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(∂τ/∂q, ∂τ/∂v, M(q)) of τ = RNEA(q, v, a), each (n, n), copied from Pinocchio."""
        qq, vv, aa = self._q(q), self._q(v, "v"), self._q(a, "a")
        dq, dv, da = pin.computeRNEADerivatives(self._model, self._data, qq, vv, aa)
        return np.array(dq, copy=True), np.array(dv, copy=True), _symmetrize_upper(da)

    # ------------------------------------------------------------------ FJR dynamics

    def _rows(self, value: ArrayLike | None, name: str, width: int, N: int) -> FloatArray:
        """Broadcast an input to (N, width); zeros for ``None``."""
        if value is None:
            return np.zeros((N, width))
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1:
            vec = as_vector(arr, name, width)
            return np.broadcast_to(vec, (N, width))
        rows, _ = as_states(arr, name, width)
        if rows.shape[0] != N:
            raise DimensionError(
                f"`{name}` has {rows.shape[0]} rows but the states have {N}; pass shape "
                f"({width},) or ({N}, {width})."
            )
        return rows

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
        U = self._rows(u, "u", n, N)
        W = self._rows(w, "w", 2 * n, N)
        q, v, th, thd = X[:, :n], X[:, n : 2 * n], X[:, 2 * n : 3 * n], X[:, 3 * n :]
        K, J = self._stiffness, self._motor_inertia
        spring = K * (th - q)
        tau = spring - self._link_damping * v + W[:, :n]
        out = np.empty_like(X)
        out[:, :n] = v
        out[:, 2 * n : 3 * n] = thd
        out[:, 3 * n :] = (U + W[:, n:] - self._motor_damping * thd - spring) / J
        model, data = self._model, self._data
        for i in range(N):
            out[i, n : 2 * n] = pin.aba(model, data, q[i], v[i], tau[i])
        return out[0] if single else out

    def input_matrix(self) -> FloatArray:
        """G_u = [0; 0; 0; J⁻¹], (4n, n)."""
        n = self._n
        G = np.zeros((4 * n, n))
        G[3 * n :, :] = np.diag(1.0 / self._motor_inertia)
        return G

    def disturbance_matrix(self, x: ArrayLike) -> FloatArray:
        """G_w(x) = [0 0; M(q)⁻¹ 0; 0 0; 0 J⁻¹], (4n, 2n) for w = [w_l; w_m]."""
        n = self._n
        xx = as_vector(x, "x", 4 * n)
        G = np.zeros((4 * n, 2 * n))
        G[n : 2 * n, :n] = self.minverse(xx[:n])
        G[3 * n :, n:] = np.diag(1.0 / self._motor_inertia)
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
        K, J = self._stiffness, self._motor_inertia
        tau = K * (th - q) - self._link_damping * v
        dq, dv, dtau = pin.computeABADerivatives(self._model, self._data, q, v, tau)
        dq, dv = np.array(dq, copy=True), np.array(dv, copy=True)
        Mi = _symmetrize_upper(dtau)
        A = np.zeros((4 * n, 4 * n))
        i0, i1, i2, i3 = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n)
        A[i0, i1] = np.eye(n)
        A[i1, i0] = dq - Mi * K[None, :]
        A[i1, i1] = dv - Mi * self._link_damping[None, :]
        A[i1, i2] = Mi * K[None, :]
        A[i2, i3] = np.eye(n)
        A[i3, i0] = np.diag(K / J)
        A[i3, i2] = -np.diag(K / J)
        A[i3, i3] = -np.diag(self._motor_damping / J)
        Bw = np.zeros((4 * n, 2 * n))
        Bw[i1, :n] = Mi
        Bw[i3, n:] = np.diag(1.0 / J)
        return Linearization(
            A=_readonly(A),
            B_u=_readonly(self.input_matrix()),
            B_w=_readonly(Bw),
            x0=_readonly(xx),
            u0=_readonly(uu),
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
            + 0.5 * np.sum(self._motor_inertia * thd**2)
            + V_g
            + 0.5 * np.sum(self._stiffness * d**2)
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
        th = qq + g / self._stiffness
        z = np.zeros(self._n)
        return np.concatenate([qq, z, th, z]), g.copy()

    def taylor(self, x0: ArrayLike, u0: ArrayLike, degree: int) -> PolynomialSystem:
        """Taylor expansion of the deviation dynamics about (x0, u0); see :mod:`fjr_pin.taylor`."""
        from .taylor import robot_taylor

        return robot_taylor(self, x0, u0, degree)

    # ------------------------------------------------------------------ variants

    def with_parameters(
        self,
        *,
        stiffness: ArrayLike | None = None,
        motor_inertia: ArrayLike | None = None,
        motor_damping: ArrayLike | None = None,
        link_damping: ArrayLike | None = None,
        gravity: ArrayLike | None = None,
    ) -> FlexibleJointRobot:
        """A copy with the given spring/motor parameters replaced (``None``: keep)."""
        return self._copy(
            self._model,
            stiffness=self._stiffness if stiffness is None else stiffness,
            motor_inertia=self._motor_inertia if motor_inertia is None else motor_inertia,
            motor_damping=self._motor_damping if motor_damping is None else motor_damping,
            link_damping=self._link_damping if link_damping is None else link_damping,
            gravity=self._gravity if gravity is None else gravity,
            perturbation=self._perturbation,
        )

    def _copy(
        self,
        model: pin.Model,
        *,
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        motor_damping: ArrayLike,
        link_damping: ArrayLike,
        gravity: ArrayLike,
        perturbation: Mapping[str, ArrayLike] | None,
    ) -> FlexibleJointRobot:
        return FlexibleJointRobot(
            model,
            stiffness,
            motor_inertia,
            motor_damping=motor_damping,
            link_damping=link_damping,
            gravity=gravity,
            name=self._name,
            urdf_path=self._urdf_path,
            urdf_text=self._urdf_text,
            perturbation=perturbation,
        )

    def scaled(self, factors: Mapping[str, ArrayLike]) -> FlexibleJointRobot:
        """A copy with parameters multiplied by given factors (deterministic corner cases).

        Parameters
        ----------
        factors : mapping
            Keys from :data:`PERTURBABLE`, each a scalar or an (n,) array of factors > 0,
            one per joint / link (the link moved by joint i):

            - ``"mass"``: link mass m_i;
            - ``"inertia"``: rotational inertia about the link's centre of mass;
            - ``"com"``: position of the link's centre of mass in its joint frame;
            - ``"length"``: link length, i.e. the placement of the joints carried by link i
              *and* its centre of mass (so for a point mass at the link end the whole
              geometry scales, as the paper's ±10 % on L);
            - ``"stiffness"``: K_i; ``"motor_inertia"``: J_i.

        The drawn factors (1 for the untouched ones) are in ``robot.perturbation``.
        """
        n = self._n
        for key in factors:
            if key not in PERTURBABLE:
                raise ParameterError(
                    f"unknown parameter '{key}' in `factors`.{_did_you_mean(key, PERTURBABLE)} "
                    f"Valid: {', '.join(PERTURBABLE)}."
                )
        f = {
            key: per_joint(
                factors.get(key, 1.0), f"factors['{key}']", n, joint_names=self._joint_names
            )
            for key in PERTURBABLE
        }
        model = pin.Model(self._model)
        inertias = [model.inertias[j] for j in range(model.njoints)]
        placements = [model.jointPlacements[j] for j in range(model.njoints)]
        for j in range(1, model.njoints):
            i = j - 1
            Y = inertias[j]
            lever = np.array(Y.lever) * f["com"][i] * f["length"][i]
            inertia = np.array(Y.inertia) * f["inertia"][i]
            model.inertias[j] = pin.Inertia(float(Y.mass) * f["mass"][i], lever, inertia)
            parent = model.parents[j]
            if parent > 0:
                P = placements[j]
                model.jointPlacements[j] = pin.SE3(
                    np.array(P.rotation), np.array(P.translation) * f["length"][parent - 1]
                )
        base = self._perturbation or {}
        combined = {k: f[k] * np.asarray(base.get(k, 1.0)) for k in PERTURBABLE}
        return self._copy(
            model,
            stiffness=self._stiffness * f["stiffness"],
            motor_inertia=self._motor_inertia * f["motor_inertia"],
            motor_damping=self._motor_damping,
            link_damping=self._link_damping,
            gravity=self._gravity,
            perturbation=combined,
        )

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
        rel = float(relative)
        if not np.isfinite(rel) or rel < 0 or rel >= 1:
            raise ParameterError(
                f"`relative` must be in [0, 1) (a fraction, 0.1 = ±10 %), but is {relative}."
            )
        params = [parameters] if isinstance(parameters, str) else list(parameters)
        for key in params:
            if key not in PERTURBABLE:
                raise ParameterError(
                    f"unknown parameter '{key}' in `parameters`.{_did_you_mean(key, PERTURBABLE)} "
                    f"Valid: {', '.join(PERTURBABLE)}."
                )
        rng = np.random.default_rng(seed)
        factors = {key: rng.uniform(1.0 - rel, 1.0 + rel, size=self._n) for key in params}
        return self.scaled(factors)

    def model_hash(self) -> str:
        """A stable sha256 (hex) of everything that determines the dynamics.

        Hashes the joint names and types, joint placements, link inertias (after
        joint selection and perturbation), K, J, D_m, D_l and gravity, so a saved
        design can check it is loaded against the same robot.  Cosmetic URDF
        changes (visuals, comments) do not change it.
        """
        h = hashlib.sha256()
        h.update(b"fjr_pin.FlexibleJointRobot/1\n")
        m = self._model
        for j in range(1, m.njoints):
            h.update(f"{m.names[j]}|{m.joints[j].shortname()}|{m.parents[j]}\n".encode())
            P, Y = m.jointPlacements[j], m.inertias[j]
            nums = np.concatenate(
                [
                    np.asarray(P.homogeneous, dtype=float).ravel(),
                    [float(Y.mass)],
                    np.asarray(Y.lever, dtype=float),
                    np.asarray(Y.inertia, dtype=float).ravel(),
                ]
            )
            h.update(" ".join(f"{v:.17g}" for v in nums).encode() + b"\n")
        # joint axes: the joint Jacobians at q = 0
        jac = pin.computeJointJacobians(m, self._data, pin.neutral(m))
        h.update(" ".join(f"{v:.17g}" for v in np.asarray(jac).ravel()).encode() + b"\n")
        for arr in (
            self._stiffness,
            self._motor_inertia,
            self._motor_damping,
            self._link_damping,
            self._gravity,
        ):
            h.update(" ".join(f"{v:.17g}" for v in arr).encode() + b"\n")
        return h.hexdigest()
