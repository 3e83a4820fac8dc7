"""Exact inverse-dynamics feedforward x*(t), u*(t) of a flexible-joint robot.

For a link reference q_d(t) ∈ C⁴ the flexible-joint model is flat in q:

    τ    = RNEA(q_d, q̇_d, q̈_d) + D_l q̇_d          (link torque the springs must deliver)
    θ*   = q_d + K⁻¹ τ
    θ̇*  = q̇_d + K⁻¹ τ̇
    θ̈*  = q̈_d + K⁻¹ τ̈
    u*   = J θ̈* + D_m θ̇* + K (θ* − q_d)  = J θ̈* + D_m θ̇* + τ
    x*   = [q_d, q̇_d, θ*, θ̇*]

so that ẋ* = f(x*) + G_u u* exactly.

Time derivatives of τ
---------------------
Write z = (q, v, a) = (q_d, q̇_d, q̈_d), its velocity ξ = ż = (q̇_d, q̈_d, q⃛_d) and
ξ̇ = (q̈_d, q⃛_d, q_d⁽⁴⁾), and T(z) = RNEA(q, v, a).  Then

    τ̇ = DT(z)[ξ] + D_l q̈_d
    τ̈ = D²T(z)[ξ, ξ] + DT(z)[ξ̇] + D_l q⃛_d

DT(z)[η] = ∂τ/∂q η_q + ∂τ/∂v η_v + M(q) η_a comes analytically from
``pin.computeRNEADerivatives``.  Pinocchio has no second derivatives in Python;
the curvature term is split by the structure of RNEA, T = M(q)a + c(q, v) + g(q)
with c quadratic in v (so T_aa = T_va = 0):

    D²T[ξ, ξ] = A + B
    A = d/dε DT(q + εξ_q, v, a)[ξ]            = T_qq[ξ_q, ξ_q] + T_qv[ξ_q, ξ_v] + T_qa[ξ_q, ξ_a]
    B = d/dε DT(q, v + εξ_v, a + εξ_a)[ξ]     = T_vq[ξ_v, ξ_q] + T_aq[ξ_a, ξ_q] + T_vv[ξ_v, ξ_v]

B is the derivative of a quadratic polynomial in ε, so one central difference with
ε = ±1 is exact (rounding only).  A is a derivative in q only: central differences
of the *analytic* DT with q-steps h, h/2, h/4 along ξ_q/‖ξ_q‖∞ (h = 0.025 rad) and two
Richardson extrapolations, truncation error O(h⁶).  Cost: 8 extra RNEA-derivative
calls per time.  Nothing is differenced in time, so it is as accurate at the ends of
a :class:`~fjr_pin.reference.PointToPoint` motion (where q_d⁽⁵⁾ jumps) as anywhere.
Measured: τ̈ agrees with the closed form of the 1-DOF robot to ≈ 1e-13 relative and
with an 8th-order time difference of the analytic τ̇ on the UR5 to ≈ 1e-12 (the
accuracy of that check itself); see ``tests/test_reference.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError, SolverError
from fjr_pin.robot.reference import Reference, as_reference

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["FeedforwardTable", "InverseDynamics", "TorqueDerivatives"]

_STEP = 0.025


@dataclass(frozen=True)
class TorqueDerivatives:
    """τ, τ̇, τ̈ of the link torque along the reference at one time.

    Each (n,), in [N·m], [N·m/s], [N·m/s²].
    """

    tau: FloatArray
    tau_dot: FloatArray
    tau_ddot: FloatArray


class InverseDynamics:
    """Feedforward of a flexible-joint robot along a link reference (see module docstring).

    Parameters
    ----------
    robot : FlexibleJointRobot
        The model whose inverse dynamics are used (the *design* model, not the plant).
    step : float
        Base step h of the Richardson-extrapolated curvature term (default 0.025 rad, along a
        unit-∞-norm direction in (q, v, a)).

    Examples
    --------
    >>> x_star, u_star = InverseDynamics(robot)(Sinusoid(1.0, 5.0), 0.0)   # doctest: +SKIP
    """

    def __init__(self, robot: FlexibleJointRobot, *, step: float = _STEP) -> None:
        self.robot = robot
        self.step = float(step)
        self._model = pin.Model(robot.model)
        self._data = self._model.createData()
        self._lower = np.tril_indices(robot.n_joints, -1)

    def _dT(self, q: FloatArray, v: FloatArray, a: FloatArray, eta: FloatArray) -> FloatArray:
        """DT(z)[η] with η = (η_q, η_v, η_a) stacked, (3n,)."""
        n = q.shape[0]
        dq, dv, da = pin.computeRNEADerivatives(self._model, self._data, q, v, a)
        M = np.array(da, copy=True)
        M[self._lower] = M.T[self._lower]  # Pinocchio fills the upper triangle
        return np.asarray(dq @ eta[:n] + dv @ eta[n : 2 * n] + M @ eta[2 * n :])

    def _curvature(self, z: FloatArray, xi: FloatArray) -> FloatArray:
        """D²T(z)[ξ, ξ] = A + B (see the module docstring), (n,)."""
        n = z.shape[0] // 3
        q, v, a = z[:n], z[n : 2 * n], z[2 * n :]
        # B: along (v, a) DT(q, v + εξ_v, a + εξ_a)[ξ] is a quadratic polynomial in ε, so one
        # central difference with ε = ±1 is exact up to rounding.
        vp, vm = v + xi[n : 2 * n], v - xi[n : 2 * n]
        ap, am = a + xi[2 * n :], a - xi[2 * n :]
        B = 0.5 * (self._dT(q, vp, ap, xi) - self._dT(q, vm, am, xi))
        # A: along q, DT(q + εξ_q, v, a)[ξ] is smooth but not polynomial: central differences
        # with q-steps h, h/2, h/4 and two Richardson extrapolations (error O(h⁶)).
        scale = float(np.max(np.abs(xi[:n])))
        if scale == 0.0:
            return np.asarray(B)
        dq = xi[:n] / scale
        h = self.step

        def D(hk: float) -> FloatArray:
            return (self._dT(q + hk * dq, v, a, xi) - self._dT(q - hk * dq, v, a, xi)) / (2 * hk)

        D0, D1, D2 = D(h), D(h / 2), D(h / 4)
        R0, R1 = (4 * D1 - D0) / 3, (4 * D2 - D1) / 3
        A = scale * (16 * R1 - R0) / 15
        return np.asarray(A + B)

    def torque_derivatives(self, ref: Reference, t: float) -> TorqueDerivatives:
        """τ, τ̇, τ̈ at time t [s] (τ = RNEA(q_d, q̇_d, q̈_d) + D_l q̇_d)."""
        n = self.robot.n_joints
        r = as_reference(ref, n).derivatives(float(t))
        return self._torque(r)

    def _torque(self, r: FloatArray) -> TorqueDerivatives:
        q, v, a, j, s = r
        Dl = self.robot.link_damping
        tau = np.array(pin.rnea(self._model, self._data, q, v, a), copy=True) + Dl * v
        z = np.concatenate([q, v, a])
        xi = np.concatenate([v, a, j])
        xid = np.concatenate([a, j, s])
        tau_dot = self._dT(q, v, a, xi) + Dl * a
        tau_ddot = self._curvature(z, xi) + self._dT(q, v, a, xid) + Dl * j
        return TorqueDerivatives(tau=tau, tau_dot=tau_dot, tau_ddot=tau_ddot)

    def _state(self, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        rb = self.robot
        K, J, Dm = rb.stiffness, rb.motor_inertia, rb.motor_damping
        td = self._torque(r)
        q, v, a = r[0], r[1], r[2]
        th = q + td.tau / K
        thd = v + td.tau_dot / K
        thdd = a + td.tau_ddot / K
        u = J * thdd + Dm * thd + td.tau
        return np.concatenate([q, v, th, thd]), u

    def __call__(self, ref: Reference, t: float) -> tuple[FloatArray, FloatArray]:
        """(x*(t), u*(t)): shapes (4n,) and (n,) at a scalar time t [s]."""
        n = self.robot.n_joints
        r = as_reference(ref, n).derivatives(float(t))
        return self._state(r)

    def feedforward(self, ref: Reference, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(x*, u*) at N times: shapes (N, 4n) and (N, n) (or (4n,), (n,) for a scalar t)."""
        n = self.robot.n_joints
        tt = np.asarray(t, dtype=float)
        if tt.ndim == 0:
            return self(ref, float(tt))
        R = as_reference(ref, n).derivatives(tt)
        X = np.empty((tt.shape[0], 4 * n))
        U = np.empty((tt.shape[0], n))
        for i in range(tt.shape[0]):
            X[i], U[i] = self._state(R[:, i, :])
        return X, U

    def __repr__(self) -> str:
        return f"InverseDynamics({self.robot!r})"


class FeedforwardTable:
    r"""Piecewise-Chebyshev interpolant of :math:`x^*(t), u^*(t)` over a time window.

    The exact feedforward costs several RNEA-derivative calls per time; a 1 kHz run with
    the hold rule needs it at two or three times per millisecond.  For references with a
    known structure (:meth:`Reference.structure`: analytic between breakpoints, possibly
    periodic) the window is split at the breakpoints into pieces of at most ``piece``
    seconds, x* and u* are evaluated exactly at ``nodes`` Chebyshev points per piece, and
    any time in the window is interpolated (spectrally accurate: with the defaults, 0.05 s
    pieces and 12 nodes, the interpolation error of a 10 rad/s motion is ≈ 1e-13 relative).
    Periodic references need one period only.  The table checks itself at ``checks``
    seeded random times against the exact values and raises ``ArithmeticError`` if the
    relative error exceeds ``rtol`` (the caller then evaluates exactly).
    """

    def __init__(
        self,
        inverse: InverseDynamics,
        ref: Reference,
        t0: float,
        t1: float,
        *,
        piece: float = 0.05,
        nodes: int = 12,
        rtol: float = 1e-9,
        checks: int = 8,
    ) -> None:
        from numpy.polynomial import chebyshev as cheb

        structure = ref.structure()
        if structure is None:
            raise ParameterError("the reference has no known structure; evaluate exactly")
        period, bps = structure
        self.period = period
        lo, hi = (0.0, period) if period else (float(t0), float(t1))
        if hi <= lo:
            hi = lo + piece
        cuts = sorted({lo, hi, *(b for b in bps if lo < b < hi)})
        edges: list[float] = []
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            m = max(1, int(np.ceil((b - a) / piece)))
            edges.extend(np.linspace(a, b, m + 1)[:-1].tolist())
        edges.append(cuts[-1])
        self.edges = np.asarray(edges)
        n_pieces = self.edges.size - 1
        z = np.cos(np.pi * (np.arange(nodes) + 0.5) / nodes)  # nodes on [-1, 1]
        left, right = self.edges[:-1], self.edges[1:]
        ts = (0.5 * (left + right))[:, None] + (0.5 * (right - left))[:, None] * z[None, :]
        xs, us = inverse.feedforward(ref, ts.ravel())
        vals = np.concatenate([xs, us], axis=1).reshape(n_pieces, nodes, -1)
        to_coef = np.linalg.inv(cheb.chebvander(z, nodes - 1))  # values -> Chebyshev coeffs
        self._coef = np.einsum("kj,pjd->pkd", to_coef, vals)
        self._nodes = nodes
        self._nx = xs.shape[1]
        # self-check against exact values
        rng = np.random.default_rng(0)
        tc = rng.uniform(lo, hi, checks)
        xe, ue = inverse.feedforward(ref, tc)
        xi, ui = self(tc)
        scale = max(1.0, float(np.max(np.abs(vals))))
        err = max(float(np.max(np.abs(xi - xe))), float(np.max(np.abs(ui - ue)))) / scale
        self.check_error = err
        if not err <= rtol:
            raise SolverError(
                f"feedforward interpolation error {err:.2e} exceeds {rtol:.1e}; evaluate exactly"
            )

    def __call__(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """x* (N, 4n) and u* (N, n) at the times ``t`` (N,)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if self.period:
            tt = np.mod(tt, self.period)
        p = np.clip(np.searchsorted(self.edges, tt, side="right") - 1, 0, self.edges.size - 2)
        a, b = self.edges[p], self.edges[p + 1]
        s = np.clip((2.0 * tt - a - b) / (b - a), -1.0, 1.0)
        # Chebyshev polynomials T_k(s) by the recurrence, (N, nodes)
        T = np.empty((tt.size, self._nodes))
        T[:, 0] = 1.0
        if self._nodes > 1:
            T[:, 1] = s
        for k in range(2, self._nodes):
            T[:, k] = 2.0 * s * T[:, k - 1] - T[:, k - 2]
        out = np.einsum("nk,nkd->nd", T, self._coef[p])
        return out[:, : self._nx], out[:, self._nx :]
