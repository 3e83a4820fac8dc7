r"""A Pinocchio model as flat arrays for the compiled articulated-body algorithm.

:func:`fjr_pin.sim.engine.rhs.aba` is Featherstone's articulated-body algorithm
(ABA), q̈ = ABA(q, q̇, τ), the forward dynamics

.. math:: M(q)\,\ddot q + C(q, \dot q)\dot q + g(q) = \tau

that ``pinocchio.aba`` computes, compiled by numba so that a compiled integrator calls it
with no Python in between (``pinocchio.aba`` costs a Python→C++ call, ≈ 2.3 µs, more than
its arithmetic for a 7-joint arm).  This module reads the model: :func:`articulated` gives
the joints' parents, kinds, placements and axes, the bodies' inertias, the armature (added
to each joint's articulated inertia, as Pinocchio does; the model's ``damping`` and
``friction`` fields are not used by ``pinocchio.aba`` and not here) and gravity.

Algorithm (world frame, as Pinocchio 3 does).  Every spatial quantity is expressed in world
axes at the world origin; motion vectors are ``[v; ω]`` (linear first, Pinocchio's order)
and forces ``[f; n]``.  For the bodies i in order (parents first), with the pose
``(R_i, p_i) = (R_λ, p_λ)·X_T,i·X_J(q_i)`` (λ the parent, ``X_T`` the joint placement,
``X_J`` a rotation by q about the unit axis a (revolute) or a translation q·a
(prismatic), a given in the joint frame):

.. math::
    S_i = [p_i\times R_i a;\ R_i a]\ \text{(revolute)},\quad [R_i a;\ 0]\ \text{(prismatic)},
    \qquad v_i = v_\lambda + S_i\dot q_i,\quad c_i = v_i\times S_i\dot q_i,

    I^A_i = I_i,\qquad p^A_i = v_i\times^* I_i v_i ,

with I_i the body's spatial inertia at the origin (mass m, centre of mass c, rotational
inertia I_c about c: ``[[m1, −m[c]×], [m[c]×, I_c − m[c]×[c]×]]``).  Backwards:

.. math::
    U_i = I^A_i S_i,\quad D_i = S_i^\top U_i + \text{armature}_i,\quad
    u_i = \tau_i - S_i^\top p^A_i,

    I^A_\lambda \mathrel{+}= I^A_i - U_i U_i^\top/D_i,\qquad
    p^A_\lambda \mathrel{+}= p^A_i + (I^A_i - U_iU_i^\top/D_i)c_i + U_i u_i/D_i ,

and forwards from ``a_0 = [−g; 0]`` (g the model's gravity):
``a_i = a_λ + c_i``, ``q̈_i = (u_i − U_iᵀa_i)/D_i``, ``a_i ← a_i + S_i q̈_i``.  Work: about
400 multiply-adds per joint.

Supported models (:func:`unsupported_reason` says why another is not): every joint has one
coordinate and one velocity (``nq = nv = 1``: Pinocchio's ``RX``/``RY``/``RZ``,
``RevoluteUnaligned``, ``PX``/``PY``/``PZ``, ``PrismaticUnaligned``), in any tree (serial
chains, branches), the coordinates in joint order.  Continuous joints (``RUBX``…, two
coordinates cos/sin), spherical, planar, free-flyer, helical, universal and mimic joints
are not: the simulator then keeps ``pinocchio.aba``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray

IntArray = NDArray[np.int64]

__all__ = ["ALONG_X", "ALONG_Y", "ALONG_Z", "PLACED_IDENTITY", "PRISMATIC", "REVOLUTE",
           "WORK_COLUMNS", "Articulated", "articulated", "unsupported_reason"]

#: joint kinds of :class:`Articulated`: bit 0 the type, bits 1–2 the axis (0 unaligned,
#: 1–3 along x, y, z of the joint frame), bit 3 set when the placement's rotation is 1
REVOLUTE, PRISMATIC = 0, 1
ALONG_X, ALONG_Y, ALONG_Z = 2, 4, 6
PLACED_IDENTITY = 8
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
#: columns of the per-body work array: R (9), p (3), S (6), v (6), c (6), pA (6), U (6),
#: D and u (2), a (6)
WORK_COLUMNS = 50


@dataclass(frozen=True)
class Articulated:
    """A Pinocchio model as flat arrays for the compiled ABA (n bodies, one per joint).

    Attributes
    ----------
    parent : (n,) int64
        Index of the parent body, −1 for the world.
    kind : (n,) int64
        :data:`REVOLUTE` or :data:`PRISMATIC`, plus :data:`ALONG_X` … :data:`ALONG_Z` for an
        axis along a joint-frame axis and :data:`PLACED_IDENTITY` for a placement without
        rotation (shortcuts of the kernel; the arrays below are complete either way).
    placement : (n, 12)
        Joint placement in the parent's joint frame: rotation (row-major, 9) then
        translation [m] (3).
    axis : (n, 3)
        Unit joint axis in the joint frame.
    inertia : (n, 13)
        Mass [kg], centre of mass in the joint frame [m] (3), rotational inertia about the
        centre of mass [kg·m²] (row-major 3×3).
    armature : (n,)
        Added to each D_i [kg·m²] (Pinocchio's ``model.armature``).
    gravity : (3,)
        Linear gravity [m/s²] in world axes.
    """

    parent: IntArray
    kind: IntArray
    placement: FloatArray
    axis: FloatArray
    inertia: FloatArray
    armature: FloatArray
    gravity: FloatArray

    @property
    def n(self) -> int:
        """Number of joints (= nq = nv)."""
        return int(self.parent.size)

    def arrays(self) -> tuple[Any, ...]:
        """The model's arrays in the order :func:`fjr_pin.sim.engine.rhs.aba` takes them."""
        return (self.parent, self.kind, self.placement, self.axis, self.inertia,
                self.armature, self.gravity)


def unsupported_reason(model: pin.Model) -> str:
    """Why :func:`articulated` cannot read ``model`` ("" if it can); see the module docstring."""
    for i in range(1, model.njoints):
        j = model.joints[i]
        name = j.shortname()
        if j.nq != 1 or j.nv != 1:
            return f"joint {model.names[i]!r} is {name} with nq = {j.nq}, nv = {j.nv}"
        if j.idx_q != i - 1 or j.idx_v != i - 1:
            return f"joint {model.names[i]!r} has its coordinate at {j.idx_q}, not {i - 1}"
        if _joint_kind(name) is None:
            return f"joint {model.names[i]!r} is {name}, not a revolute or prismatic joint"
    return ""


def _joint_kind(name: str) -> tuple[int, str] | None:
    """(kind, axis letter or "U" for unaligned) of a Pinocchio joint short name, or None."""
    table = {"JointModelRevoluteUnaligned": (REVOLUTE, "U"),
             "JointModelPrismaticUnaligned": (PRISMATIC, "U")}
    for letter in "XYZ":
        table[f"JointModelR{letter}"] = (REVOLUTE, letter)
        table[f"JointModelP{letter}"] = (PRISMATIC, letter)
    return table.get(name)


def articulated(model: pin.Model) -> Articulated | None:
    """The arrays of ``model`` for the compiled ABA, or None if it is unsupported."""
    if unsupported_reason(model):
        return None
    n = model.njoints - 1
    parent = np.array([model.parents[i] - 1 for i in range(1, n + 1)], dtype=np.int64)
    kind = np.empty(n, dtype=np.int64)
    placement = np.empty((n, 12))
    axis = np.empty((n, 3))
    inertia = np.empty((n, 13))
    for b in range(n):
        j = model.joints[b + 1]
        k = _joint_kind(j.shortname())
        assert k is not None  # checked by unsupported_reason
        kind[b] = k[0]
        if k[1] == "U":
            axis[b] = np.asarray(j.extract().axis, dtype=float)
        else:
            axis[b] = _AXES[k[1]]
            kind[b] += {"X": ALONG_X, "Y": ALONG_Y, "Z": ALONG_Z}[k[1]]
        axis[b] /= np.linalg.norm(axis[b])
        M = model.jointPlacements[b + 1]
        if np.array_equal(np.asarray(M.rotation), np.eye(3)):
            kind[b] += PLACED_IDENTITY
        placement[b, :9] = np.asarray(M.rotation).reshape(9)
        placement[b, 9:] = np.asarray(M.translation)
        Y = model.inertias[b + 1]
        inertia[b, 0] = Y.mass
        inertia[b, 1:4] = np.asarray(Y.lever)
        inertia[b, 4:] = np.asarray(Y.inertia).reshape(9)
    return Articulated(parent, kind, placement, axis, inertia,
                       np.array(model.armature, dtype=float).reshape(n).copy(),
                       np.array(model.gravity.linear, dtype=float).copy())
