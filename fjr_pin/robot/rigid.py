"""The rigid-link side of a flexible-joint robot: Pinocchio's M(q), C(q, q̇)q̇, g(q) and RNEA.

:class:`RigidLinks` owns the Pinocchio model (copied, armature zeroed, joint types checked)
and its scratch ``Data``; :class:`~fjr_pin.robot.model.FlexibleJointRobot` adds the springs
and motors.  Pinocchio fills only the upper triangle of M and M⁻¹; the results here are
symmetric.  Units: q [rad] (m for prismatic joints), torques [N·m], M [kg·m²].
"""

from __future__ import annotations

import hashlib
import warnings
from functools import lru_cache

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from fjr_pin._memory import check_model_size
from fjr_pin._validation import FloatArray, as_vector
from fjr_pin.exceptions import ModelError
from fjr_pin.robot.jets import JointGeometry, chain_geometry
from fjr_pin.robot.loading import check_joint_types

__all__ = ["RigidLinks", "symmetrize_upper"]


@lru_cache(maxsize=64)
def _lower(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Indices of the strict lower triangle of an (n, n) matrix (computed once per n)."""
    return np.tril_indices(n, -1)


def symmetrize_upper(M: ArrayLike) -> FloatArray:
    """Copy of M with the strict lower triangle replaced by the upper one."""
    out = np.array(M, dtype=float, copy=True)
    if out.shape[0] > 1:
        il = _lower(out.shape[0])
        out[il] = out.T[il]
    return out


class RigidLinks:
    """A fixed-base chain of n 1-DOF joints (nq = nv = n) on a private Pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model
        Copied; a non-zero ``armature`` is set to 0 with a warning (the rotor inertia J of
        the flexible joint would otherwise be counted twice).
    name : str, optional
        Defaults to the model name.
    """

    def __init__(self, model: pin.Model, *, name: str | None = None) -> None:
        if not isinstance(model, pin.Model):
            raise ModelError(f"`model` must be a pinocchio.Model, got {type(model).__name__}.")
        model = pin.Model(model)
        check_joint_types(model)
        n = int(model.nv)
        if n < 1:
            raise ModelError("the model has no movable joint; a flexible-joint robot needs n >= 1.")
        if model.nq != n:  # pragma: no cover - excluded by the joint-type check
            raise ModelError(f"the model has nq = {model.nq} != nv = {n}.")
        arm = np.asarray(model.armature, dtype=float)
        if np.any(arm != 0.0):
            warnings.warn(
                f"the Pinocchio model of '{name or model.name}' has a non-zero armature "
                f"{arm.tolist()}; it was set to 0 because the rotor inertia is `motor_inertia` "
                f"(J), which would otherwise be counted twice.",
                UserWarning,
                stacklevel=4,
            )
            model.armature = np.zeros(n)
        check_model_size(n, name or model.name or "robot")
        self._model = model
        self._data = model.createData()
        self._n = n
        self._joint_names: tuple[str, ...] = tuple(list(model.names)[1:])
        self._name: str = name or model.name or "robot"

    def _jet_joints(self) -> list[JointGeometry]:
        """The joint geometry Taylor-mode differentiation uses (built once)."""
        geom: list[JointGeometry] | None = getattr(self, "_jet_geometry", None)
        if geom is None:
            geom = chain_geometry(self._model)
            self._jet_geometry = geom
        return geom

    def _check_mass_matrix(self) -> None:
        """Refuse a chain whose M(q) is singular at q = 0 (a link without mass or inertia)."""
        q = pin.neutral(self._model)
        M = self.mass_matrix(q)
        scale = max(float(np.max(np.abs(np.diag(M)))), 1e-300)
        eig = np.linalg.eigvalsh(M)
        if not np.all(np.isfinite(eig)) or eig[0] <= 1e-12 * scale or scale <= 1e-300:
            where = ""
            if np.all(np.isfinite(M)):
                _, vec = np.linalg.eigh(M)  # the joint that moves along the null direction
                j = int(np.argmax(np.abs(vec[:, 0])))
                links = [f.name for f in self._model.frames
                         if f.parentJoint == j + 1 and f.type == pin.FrameType.BODY]
                where = (f": joint '{self._joint_names[j]}' moves nothing with mass or "
                         f"inertia about its axis" + (f" (its link '{links[0]}' and the links "
                                                      f"it carries)" if links else ""))
            raise ModelError(
                f"the mass matrix M(q) of '{self._name}' is singular at q = 0 (eigenvalues "
                f"{np.array2string(eig, precision=3)}){where}; every moving link needs a "
                f"positive mass or rotational inertia about its joint axis: give that link an "
                f"<inertial> with a positive <mass>."
            )

    @property
    def n_joints(self) -> int:
        """n, the number of flexible joints."""
        return self._n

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
    def name(self) -> str:
        """The robot's name (URDF robot name, example-robot-data name or the given one)."""
        return self._name

    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        return as_vector(q, name, self._n)

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """M(q), (n, n) symmetric positive definite [kg·m²], via CRBA."""
        qq = self._q(q)
        return symmetrize_upper(pin.crba(self._model, self._data, qq))

    def minverse(self, q: ArrayLike) -> FloatArray:
        """M(q)⁻¹, (n, n), via ``pin.computeMinverse`` (upper triangle, symmetrised)."""
        qq = self._q(q)
        return symmetrize_upper(pin.computeMinverse(self._model, self._data, qq))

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
        return np.array(dq, copy=True), np.array(dv, copy=True), symmetrize_upper(da)

    def _hash_structure(self, h: hashlib._Hash) -> None:
        """Feed joint names, types, placements, link inertias and joint axes into ``h``."""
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
