r"""Rigid-link dynamics on stacked states: M(q), C(q, q̇)q̇ + g(q) and q̈ for B states at once.

For a chain with one joint (``nq = nv = 1``: a revolute or a prismatic joint about a fixed
axis) the rigid dynamics has a closed form.  The inertia about (or along) the axis does not
depend on q, there is no Coriolis term (M is constant), and the gravity torque is that of
the centre of mass turning about the axis, an affine function of (cos q, sin q):

.. math::
    M(q) = M_0,\qquad C(q,\dot q)\dot q = 0,\qquad
    g(q) = a + b\cos q + c\sin q,\qquad
    \ddot q = \mathrm{ABA}(q, \dot q, \tau) = M_0^{-1}\big(\tau - g(q)\big),

with :math:`a = \tfrac12(g(0) + g(\pi))`, :math:`b = \tfrac12(g(0) - g(\pi))` and
:math:`c = g(\pi/2) - a` (for a prismatic joint g is constant and b = c = 0).
:func:`one_joint_terms` takes M₀ from CRBA and g from RNEA at the three angles, then
checks the closed form against ``pinocchio.aba`` at 64 seeded random (q, q̇, τ) and returns
``None`` (use Pinocchio) if any q̈ differs by more than 1e-10·(1 + |q̈|): the batched
simulator then evaluates B loops' q̈ with a few array operations instead of B
``pinocchio.aba`` calls.  Other chains use Pinocchio row by row.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from fjr_pin._validation import FloatArray
from fjr_pin.robot.rigid import symmetrize_upper

__all__ = ["OneJointTerms", "StackedRigid", "one_joint_terms"]

#: (M₀, a, b, c) of the closed form of the module docstring
OneJointTerms = tuple[float, float, float, float]

_CHECK_TOL = 1e-10


def one_joint_terms(model: pin.Model) -> OneJointTerms | None:
    """``(M₀, a, b, c)`` of the one-joint closed form, or ``None`` if it does not apply.

    ``None`` for a model with more than one coordinate, and for one whose ``pinocchio.aba``
    disagrees with the closed form at the seeded check points (see the module docstring).
    """
    if model.nq != 1 or model.nv != 1:
        return None
    data = model.createData()
    z = np.zeros(1)
    M0 = float(pin.crba(model, data, z)[0, 0])

    def g(q: float) -> float:
        return float(pin.rnea(model, data, np.array([q]), z, z)[0])

    g0, g90, g180 = g(0.0), g(0.5 * math.pi), g(math.pi)
    a = 0.5 * (g0 + g180)
    terms = (M0, a, 0.5 * (g0 - g180), g90 - a)
    if not (M0 > 0 and all(math.isfinite(v) for v in terms)):
        return None
    rng = np.random.default_rng(0)
    for q, v, tau in rng.uniform(-1.0, 1.0, (64, 3)) * np.array([20.0, 50.0, 1e3]):
        ref = float(pin.aba(model, data, np.array([q]), np.array([v]), np.array([tau]))[0])
        mine = (tau - terms[1] - terms[2] * math.cos(q) - terms[3] * math.sin(q)) / M0
        if not abs(mine - ref) <= _CHECK_TOL * (1.0 + abs(ref)):
            return None
    return terms


class StackedRigid:
    """M(q) and C(q, q̇)q̇ + g(q) of one rigid model at B stacked states (see module docstring).

    Parameters
    ----------
    model : pinocchio.Model
        The rigid-link model (armature 0).  It gets a private ``Data``.
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.n = int(model.nv)
        self.terms = one_joint_terms(model)

    def mass_matrix(self, Q: FloatArray) -> FloatArray:
        """M(q) of every row of ``Q`` (B, n), shape (B, n, n) [kg·m²]."""
        if self.terms is not None:
            return np.full((Q.shape[0], 1, 1), self.terms[0])
        out = np.empty((Q.shape[0], self.n, self.n))
        model, data = self.model, self.data
        for r, q in enumerate(Q):
            out[r] = symmetrize_upper(pin.crba(model, data, q))
        return out

    def nonlinear_effects(self, Q: FloatArray, V: FloatArray) -> FloatArray:
        """C(q, q̇)q̇ + g(q) of every row of ``Q``, ``V`` (B, n), shape (B, n) [N·m]."""
        if self.terms is not None:
            _, a, b, c = self.terms
            q = Q[:, 0]
            return (a + b * np.cos(q) + c * np.sin(q))[:, None]
        out = np.empty((Q.shape[0], self.n))
        model, data, zero = self.model, self.data, np.zeros(self.n)
        for r, (q, v) in enumerate(zip(Q, V, strict=True)):
            out[r] = pin.rnea(model, data, q, v, zero)
        return out
