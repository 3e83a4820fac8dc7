r"""Baseline controllers the paper compares against, and a fair-tuning helper.

Every baseline is a :class:`~fjr_pin.control.base.TrackingController` (``ctrl(t, x) -> u``,
motor torques [N·m], shape ``(n,)``) for the Spong model,

.. math::
    M(q)\ddot q + C(q,\dot q)\dot q + g(q) + D_l\dot q + K(q-\theta) = w_l, \qquad
    J\ddot\theta + D_m\dot\theta + K(\theta-q) = u + w_m,

with the link tracking error :math:`e = q - q_d(t)`.

=========================  ==============================================================
class                      law (see each docstring)
=========================  ==============================================================
:class:`CompositePID`      rigid computed torque with PID on e, through the motors, plus
                           damping of the spring twist rate (in the spirit of ref. [7],
                           Taghirad & Khosravi 2003; Spong 1987 composite control)
:class:`CompositeHinf`     rigid-model feedforward + linear H∞ state feedback on [e, ė]
                           of the rigid (slow) model + twist-rate damping (in the spirit of
                           ref. [8], Taghirad & Bakhshi 2002)
:class:`MotorPD`           motor-side PD about θ*(t) plus the exact feedforward u*(t)
                           (Tomei 1991 for constant references)
:class:`LinearHinf`        :class:`~fjr_pin.control.hinf.HinfTrackingController` with
                           ``degree=1`` (linear H∞ of the full 4n-state error system)
=========================  ==============================================================

The *composite* controllers follow singular-perturbation (Spong 1987) reasoning: as the
springs stiffen, θ → q and the robot reduces to the rigid "slow" model

.. math::  (M(q) + J)\ddot q + C(q,\dot q)\dot q + g(q) + (D_l + D_m)\dot q = u_s,

(adding the two equations with θ = q; the motor inertia J belongs to the slow model),
while the spring twist θ − q is a fast mode that a "fast" control
:math:`u_f = -K_v(\dot\theta - \dot q)` damps.  They therefore do **not** use the exact
flexible-joint feedforward u*(t) (which needs q_d⁽⁴⁾): their law is a complete
``u = u_s + u_f`` and they override ``__call__`` and ``sampled``.  ``feedback`` still
returns ``u − u*(t)`` so that the common interface (``u = u* + feedback``) holds.

Zero-order hold
---------------
``sampled(t_k, x_k, h)`` evaluates the law at the sample ``(t_k, x_k)``; only the
terms that depend on the reference alone (the rigid feedforward acceleration or torque) are
averaged over the hold interval by the controller's ``hold`` rule, exactly as
:meth:`~fjr_pin.control.base.TrackingController.sampled` does for u*.  The error terms use
``x_k``.

Fair tuning
-----------
:mod:`fjr_pin.control.tuning` tunes every baseline by one protocol (same torque limits,
its own gains optimised for the median ‖e‖₂ over nominal and perturbed plants, ranges
widened until the optimum is interior); :func:`~fjr_pin.control.tuning.tune_gain_scale` is the
older *same effort budget* rule of the 1-DOF study.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import (
    FloatArray,
    as_real,
    as_vector,
    per_joint,
    readonly,
    weight_matrix,
)
from fjr_pin.control.base import (
    Controller,
    ErrorIntegral,
    HoldRule,
    SampledLaw,
    TrackingController,
    hold_nodes,
)
from fjr_pin.control.composite_kernels import gamma_star_memo, pid_rows
from fjr_pin.control.hinf import HinfTrackingController, reference_mean_position
from fjr_pin.exceptions import ArgumentError, ParameterError
from fjr_pin.hinf.riccati import game_riccati

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference

TwistReference = Literal["zero", "desired"]

__all__ = [
    "CompositeHinf",
    "CompositePID",
    "LinearHinf",
    "MotorPD",
    "tomei_margin",
]

#: damping ratio of the twist mode used by ``fast_damping="auto"``
FAST_DAMPING_RATIO = 0.7


# --------------------------------------------------------------------------- helpers
def _gain(value: ArrayLike, name: str, robot: FlexibleJointRobot, unit: str,
          *, positive: bool = False) -> FloatArray:
    """A per-joint gain (scalars broadcast), finite and ≥ 0 (> 0 if ``positive``)."""
    arr = per_joint(value, name, robot.n_joints, joint_names=robot.joint_names,
                    positive=positive, unit=unit)
    arr.setflags(write=False)
    return arr


def _check_twist_reference(value: str) -> TwistReference:
    if value not in ("zero", "desired"):
        raise ParameterError(
            f"`twist_reference` must be 'zero' (damp θ̇ − q̇) or 'desired' "
            f"(damp θ̇ − q̇ − (θ̇* − q̇_d)), got {value!r}"
        )
    return value  # type: ignore[return-value]


def auto_fast_damping(robot: FlexibleJointRobot, q: ArrayLike | None = None,
                      ratio: float = FAST_DAMPING_RATIO) -> FloatArray:
    r"""Twist-rate damping K_v [N·m·s/rad] giving the twist mode the damping ratio ``ratio``.

    With θ − q = z and the links' diagonal inertia m_i = M_ii(q) (default q = 0), the
    twist of joint i obeys :math:`\ddot z \approx -k_i(1/J_i + 1/m_i) z - (K_{v,i}/J_i)\dot z`
    under :math:`u_f = -K_v\dot z`, so :math:`K_{v,i} = 2\,\zeta J_i \sqrt{k_i(1/J_i + 1/m_i)}`.
    """
    qq = np.zeros(robot.n_joints) if q is None else as_vector(q, "q", robot.n_joints)
    m = np.diag(robot.mass_matrix(qq))
    J, k = robot.motor_inertia, robot.stiffness
    return np.asarray(2.0 * ratio * J * np.sqrt(k * (1.0 / J + 1.0 / m)), dtype=float)


def _fast_damping(value: ArrayLike | str, robot: FlexibleJointRobot) -> FloatArray:
    if isinstance(value, str):
        if value != "auto":
            raise ParameterError(
                f"`fast_damping` must be 'auto' or a gain >= 0 [N·m·s/rad], got {value!r}"
            )
        arr = auto_fast_damping(robot)
        arr.setflags(write=False)
        return arr
    return _gain(value, "fast_damping", robot, "N·m·s/rad")


class _Composite(TrackingController):
    """Shared parts of the composite (slow + fast) laws."""

    # the stacked laws keep one state (CompositePID's integral) per loop, by position
    _shares_loops = True
    _positional = True

    def __init__(self, robot: FlexibleJointRobot, reference: Reference, *,
                 fast_damping: ArrayLike | str, twist_reference: TwistReference,
                 hold: HoldRule) -> None:
        super().__init__(robot, reference, hold=hold)
        self.fast_damping = _fast_damping(fast_damping, robot)
        self.twist_reference = _check_twist_reference(twist_reference)
        self._damping = robot.link_damping + robot.motor_damping  # D_l + D_m

    def _fast(self, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """u_f = −K_v (θ̇ − q̇ − r), r = 0 or θ̇* − q̇_d."""
        n = self.n_joints
        twist_rate = x[3 * n:] - x[n:2 * n]
        if self.twist_reference == "desired":
            twist_rate = twist_rate - (x_star[3 * n:] - x_star[n:2 * n])
        return -self.fast_damping * twist_rate

    def _law(self, t: float, x: FloatArray, x_star: FloatArray,
             period: float | None) -> FloatArray:
        raise NotImplementedError

    def _held(self, kind: str, t: float, period: float | None,
              value: Callable[[FloatArray], FloatArray]) -> FloatArray:
        """Hold-rule average ``Σ_i w_i value(t_i)`` over ``[t, t + period)``, memoised.

        ``value`` maps node times (m,) to rows (m, n) (q̈_d, or the rigid feedforward: a
        function of the design robot and the reference only); the memo is the one shared
        by every controller of this robot and reference (``kind`` names the quantity), so
        the B loops of a batch, and the candidates of a gain search, share one evaluation.
        """
        hit = self._ff.averages.get(self._average_key(kind, t, period))
        if hit is not None:  # the law's hot path: one lookup
            return hit
        return np.asarray(self._held_many(kind, [t], [period], value)[0], dtype=float)

    def _average_key(self, kind: str, t: float, period: float | None
                     ) -> tuple[str, str, float, float | None]:
        return (kind, self.hold, float(t), None if period is None else float(period))

    def _held_many(self, kind: str, times: Sequence[float], periods: Sequence[float | None],
                   value: Callable[[FloatArray], FloatArray]) -> FloatArray:
        """Return :meth:`_held` at many (t, period) at once.

        ``value`` is called once, on every node time not yet in the memo; a whole sample
        grid (more than 64 times) is memoised as one read-only array.
        """
        grid = None if len(times) <= 64 or None in periods else (
            kind, self.hold, np.asarray(times, dtype=float).tobytes(),
            np.asarray(periods, dtype=float).tobytes())
        if grid is not None and grid in self._ff.held_grids:
            return self._ff.held_grids[grid]
        memo = self._ff.averages
        if len(memo) > 400_000:
            memo.clear()
        keys = [self._average_key(kind, t, p) for t, p in zip(times, periods, strict=True)]
        todo = list(dict.fromkeys(k for k in keys if k not in memo))
        if todo:
            nodes = [hold_nodes(self.hold, k[2], k[3]) for k in todo]
            rows = np.asarray(value(np.concatenate([ts for ts, _ in nodes])), dtype=float)
            rows = rows.reshape(-1, self.n_joints)
            at = 0
            for k, (ts, wts) in zip(todo, nodes, strict=True):
                memo[k] = wts @ rows[at : at + ts.size]
                at += ts.size
        out = np.array([memo[k] for k in keys]).reshape(len(keys), self.n_joints)
        if grid is not None:
            out.setflags(write=False)
            if len(self._ff.held_grids) > 64:
                self._ff.held_grids.clear()
            self._ff.held_grids[grid] = out
        return out

    def _group_key(self) -> Hashable | None:
        """Same class, shared feedforward memo (design robot, reference), hold, twist rule."""
        return (type(self), id(self._ff), self.hold, self.twist_reference)

    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """``u(t, x) − u*(t)``: the composite law expressed as u* + α (no side effects)."""
        return self._law(t, x, x_star, None) - self.desired(t)[1]

    def __call__(self, t: float, x: ArrayLike) -> FloatArray:
        xx = as_vector(x, "x", 4 * self.n_joints)
        return self._control(float(t), xx, None)

    def sampled(self, t: float, x: ArrayLike, period: float) -> FloatArray:
        if not (period > 0 and math.isfinite(period)):
            raise ParameterError(f"`period` must be a positive time [s], got {period}")
        xx = as_vector(x, "x", 4 * self.n_joints)
        return self._control(float(t), xx, float(period))

    def _control(self, t: float, x: FloatArray, period: float | None) -> FloatArray:
        x_star, _ = self.desired(t)
        return self._law(t, x, x_star, period)

    def prepare(self, times: NDArray[np.float64], period: float | None) -> None:
        """Precompute x*, u* at the sample times only (the law needs no hold-node x*)."""
        super().prepare(times, None)


# --------------------------------------------------------------------------- CompositePID
class CompositePID(ErrorIntegral, _Composite):
    r"""Composite PID: rigid computed torque with PID on the link error, plus twist damping.

    In the spirit of ref. [7] of the paper (Taghirad & Khosravi, ICRA 2003, composite
    control of FJRs by singular perturbation, after Spong 1987).  The law is

    .. math::
        u &= u_s + u_f, \\
        u_s &= \big(M(q) + J\big)\big(\ddot q_d - K_d\dot e - K_p e - K_i\textstyle\int_0^t e\,
               ds\big) + C(q,\dot q)\dot q + g(q) + (D_l + D_m)\dot q, \\
        u_f &= -K_v\big(\dot\theta - \dot q - r\big),

    with e = q − q_d(t) [rad], r = 0 (``twist_reference="zero"``, Spong's fast control on
    the twist rate only) or r = θ̇*(t) − q̇_d(t) (``"desired"``: damp the twist rate about
    the one the reference needs, which the zero version fights during fast motions).

    u_s is computed torque for the slow (rigid, θ = q) model, whose inertia is M(q) + J: the
    motors must accelerate their own rotors too (with M(q) alone the slow loop would lose
    J q̈_d of feedforward and 1/(1 + J/M) of its gains).  C(q, q̇)q̇ + g(q) is evaluated as
    one RNEA at zero acceleration.

    Integral state
    --------------
    ∫e is internal (:class:`~fjr_pin.control.base.ErrorIntegral`): at every call at a time
    t later than the last update it advances by the left-rectangle rule, I ← I +
    e_last·(t − t_last), then stores (t, e(t)); calls at the same or an earlier time do not
    change it.  Under :meth:`sampled` it advances by exactly h·e_k per sample, the
    discrete-time PID.  :meth:`reset` (also called by :meth:`prepare`) clears it.

    Parameters
    ----------
    robot, reference
        Design model and joint reference.
    proportional_gain : float or (n,)
        K_p [s⁻²] (a gain on e, multiplied by the inertia M(q) + J).
    derivative_gain : float or (n,)
        K_d [s⁻¹].
    integral_gain : float or (n,)
        K_i [s⁻³]; 0 gives composite PD.
    fast_damping : float, (n,) or "auto"
        K_v [N·m·s/rad]; ``"auto"``: :func:`auto_fast_damping` (twist mode damping ratio 0.7).
    twist_reference : {"zero", "desired"}
        See above.
    hold : {"average", "midpoint", "start"}
        How ``sampled`` averages the feedforward acceleration q̈_d over a hold interval.

    Default tuning
    --------------
    The slow error dynamics ë + K_d ė + K_p e + K_i∫e = 0 get a triple pole at −ω_s with
    ω_s = 3 rad/s: K_d = 3ω_s = 9, K_p = 3ω_s² = 27, K_i = ω_s³ = 27; K_v = "auto"
    (≈ 19.8 N·m·s/rad on the paper's arm).  The twist mode of the paper's arm is only
    √(k(1/J + 1/m)) = √200 ≈ 14 rad/s, so the time scales are barely separated and the
    composite loop is stable only for a slow bandwidth well below it: linearised at the
    hanging equilibrium, the closed loop's slowest-decaying eigenvalue has real part
    ≈ −1.6 s⁻¹ at (ω_s, K_v) = (3, 20), is unstable for ω_s = 5 at every K_v in 5…120, and
    ω_s = 3 with K_v ≈ 20 is the best of that grid.  Larger robots/stiffer springs allow a
    proportionally larger ω_s (tune the gains with :mod:`fjr_pin.control.tuning`).
    """

    name = "composite PID"

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        proportional_gain: ArrayLike = 27.0,
        derivative_gain: ArrayLike = 9.0,
        integral_gain: ArrayLike = 27.0,
        fast_damping: ArrayLike | str = "auto",
        twist_reference: TwistReference = "zero",
        hold: HoldRule = "average",
    ) -> None:
        super().__init__(robot, reference, fast_damping=fast_damping,
                         twist_reference=twist_reference, hold=hold)
        self.proportional_gain = _gain(proportional_gain, "proportional_gain", robot, "1/s²")
        self.derivative_gain = _gain(derivative_gain, "derivative_gain", robot, "1/s")
        self.integral_gain = _gain(integral_gain, "integral_gain", robot, "1/s³")
        if not np.any(self.integral_gain):
            self.name = "composite PD"
        self.reset()

    # ---------------------------------------------------------------- law
    def _law(self, t: float, x: FloatArray, x_star: FloatArray,
             period: float | None, integral: FloatArray | None = None) -> FloatArray:
        n = self.n_joints
        q, v = x[:n], x[n:2 * n]
        e, edot = q - x_star[:n], v - x_star[n:2 * n]
        acc_d = self._held("acc_d", t, period, lambda ts: self.reference.derivatives(ts)[2])
        ii = self._xi if integral is None else integral
        a = acc_d - self.derivative_gain * edot - self.proportional_gain * e \
            - self.integral_gain * ii
        inertia = self.robot.mass_matrix(q) + np.diag(self.robot.motor_inertia)
        u_s = inertia @ a + self.robot.nonlinear_effects(q, v) + self._damping * v
        return u_s + self._fast(x, x_star)

    def _control(self, t: float, x: FloatArray, period: float | None) -> FloatArray:
        x_star, _ = self.desired(t)
        self._advance(t, x[: self.n_joints] - x_star[: self.n_joints])
        return self._law(t, x, x_star, period)

    def sampled_law(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
        """The law on stacked states with one integral per loop (see ``_group_law()``)."""
        return self._group_law(None, times, periods)

    def _group_law(self, ctrls: Sequence[Controller] | None, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
        r"""The law on stacked states with one integral ξ_b per loop (a :data:`PositionalLaw`).

        Row b of ``law(k, X, pos)`` is :meth:`sampled` of a fresh controller driving loop
        ``pos[b]`` alone: for k > 0, ξ_b ← ξ_b + (t_k − t_{k−1}) e_{b,k−1}; then

        .. math:: U_b = (M(q_b) + J)(\ddot q_{d,k} − K_d\dot e_b − K_p e_b − K_i ξ_b)
                  + C(q_b, \dot q_b)\dot q_b + g(q_b) + (D_l + D_m)\dot q_b + u_{f,b},

        with q̈_d held by the hold rule and M, C q̇ + g of every row from
        :class:`~fjr_pin.robot.stacked.StackedRigid` (closed form for one joint).  A call that
        raises changes no state.  With ``ctrls`` (controllers of one ``_group_key()``,
        one per position) position p has the gains of ``ctrls[p]``; without, every loop has
        this controller's gains and its own :attr:`integral` follows loop 0.
        """
        from fjr_pin.robot.stacked import StackedRigid

        self.prepare(times, float(periods[0]) if periods.size else None)
        n = self.n_joints
        ts, ps = times.tolist(), periods.tolist()
        acc = self._held_many("acc_d", ts, ps, lambda t: self.reference.derivatives(t)[2])
        xs = np.array([self.desired(t)[0] for t in ts]).reshape(len(ts), 4 * n)
        r = (xs[:, 3 * n:] - xs[:, n:2 * n] if self.twist_reference == "desired"
             else np.zeros((len(ts), n)))
        rigid = StackedRigid(self.robot.model)
        one = None if rigid.terms is None else rigid.terms[0] + self.robot.motor_inertia
        J, damping = self.robot.motor_inertia, self._damping
        gains = np.array([self.proportional_gain, self.derivative_gain, self.integral_gain,
                          self.fast_damping] if ctrls is None else
                         [[c.proportional_gain, c.derivative_gain, c.integral_gain,
                           c.fast_damping] for c in cast(Sequence[CompositePID], ctrls)])
        st: dict[str, FloatArray] = {"xi": np.zeros((0, n)), "e": np.zeros((0, n))}
        # one joint: the rows in one compiled call (composite_kernels.pid_rows)
        kernel = pid_rows() if one is not None and n == 1 else None
        G1 = np.ascontiguousarray(gains.reshape(-1, 4))  # (positions or 1, 4) for n = 1
        terms1 = np.array(rigid.terms[1:] if rigid.terms is not None else (), dtype=float)

        def law(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
                ) -> NDArray[np.float64]:
            p = np.arange(X.shape[0]) if pos is None else pos
            size = int(p.max(initial=-1)) + 1
            if k == 0:  # a new run
                st["xi"], st["e"] = np.zeros((size, n)), np.zeros((size, n))
            elif size > st["xi"].shape[0]:  # a loop not seen before starts with ξ = 0
                extra = np.zeros((size - st["xi"].shape[0], n))
                st["xi"], st["e"] = np.vstack([st["xi"], extra]), np.vstack([st["e"], extra])
            if kernel is not None and one is not None:
                Uk = cast(NDArray[np.float64], kernel(
                    X, xs[k], float(acc[k, 0]), float(r[k, 0]), p, G1, ctrls is not None,
                    st["xi"][:, 0], st["e"][:, 0], ts[k] - ts[k - 1] if k else 0.0, k > 0,
                    float(one[0]), terms1, float(damping[0]), np.empty((X.shape[0], 1))))
                if ctrls is None and (pos is None or pos[0] == 0):
                    self._xi, self._t_last = st["xi"][0].copy(), ts[k]
                    self._e_last = X[0, :n] - xs[k, :n]
                return Uk
            Q, V = X[:, :n], X[:, n:2 * n]
            E, Ed = Q - xs[k, :n], V - xs[k, n:2 * n]
            xi = st["xi"][p] + (ts[k] - ts[k - 1]) * st["e"][p] if k else st["xi"][p]
            g = gains if ctrls is None else gains[p].transpose(1, 0, 2)  # (4, [B,] n)
            Kp, Kd, Ki, Kv = g[0], g[1], g[2], g[3]
            a = acc[k] - Kd * Ed - Kp * E - Ki * xi
            if one is not None:  # one joint: M(q) + J is the constant M₀ + J
                U: NDArray[np.float64] = one * a
            else:
                M = rigid.mass_matrix(Q)
                M[:, np.arange(n), np.arange(n)] += J
                U = np.einsum("bij,bj->bi", M, a)
            U += rigid.nonlinear_effects(Q, V)
            U += damping * V
            U -= Kv * (X[:, 3 * n:] - V - r[k])
            # commit ξ and e_k (the call succeeded)
            st["xi"][p], st["e"][p] = xi, E
            if ctrls is None and (pos is None or pos[0] == 0):
                self._xi, self._t_last, self._e_last = xi[0].copy(), ts[k], E[0].copy()
            return U

        return law

    def describe(self) -> dict[str, Any]:
        """Parameters for reports: name, K_p, K_d, K_i, fast damping, twist reference, hold rule."""
        return {
            **super().describe(),  # name, hold rule
            "proportional_gain": self.proportional_gain.tolist(),
            "derivative_gain": self.derivative_gain.tolist(),
            "integral_gain": self.integral_gain.tolist(),
            "fast_damping": self.fast_damping.tolist(),
            "twist_reference": self.twist_reference,
        }

    def __repr__(self) -> str:
        return (
            f"CompositePID(Kp={self.proportional_gain.tolist()}, "
            f"Kd={self.derivative_gain.tolist()}, Ki={self.integral_gain.tolist()}, "
            f"Kv={np.round(self.fast_damping, 4).tolist()})"
        )


# --------------------------------------------------------------------------- CompositeHinf
class CompositeHinf(_Composite):
    r"""Composite H∞: rigid feedforward, linear H∞ feedback of the slow model, twist damping.

    In the spirit of ref. [8] of the paper (Taghirad & Bakhshi, IROS 2002).  The law is

    .. math::
        u = \tau_r(t) - F\begin{bmatrix} e \\ \dot e\end{bmatrix}
            - K_v\big(\dot\theta - \dot q - r\big),\qquad
        \tau_r = \big(M(q_d) + J\big)\ddot q_d + C(q_d,\dot q_d)\dot q_d + g(q_d)
                 + (D_l + D_m)\dot q_d,

    τ_r [N·m] being the inverse dynamics of the reference on the slow (rigid, θ = q) model,
    i.e. the link torque mapped to the motors through the rigid model, and r as in
    :class:`CompositePID`.  F = R⁻¹B_uᵀP comes from the game Riccati equation
    (:func:`fjr_pin.riccati.game_riccati`) of the slow error model linearised at the
    static equilibrium at the reference's mean position q̄ (the fixed operating point of
    :class:`~fjr_pin.control.hinf.HinfTrackingController`):

    .. math::
        \frac{d}{dt}\begin{bmatrix} e \\ \dot e\end{bmatrix} =
        \begin{bmatrix} 0 & I \\ -\bar M^{-1}G & -\bar M^{-1}D\end{bmatrix}
        \begin{bmatrix} e \\ \dot e\end{bmatrix} +
        \begin{bmatrix} 0 \\ \bar M^{-1}\end{bmatrix}(\tau + w),\qquad
        z = \begin{bmatrix} Q^{1/2}[e;\ \dot e] \\ R^{1/2}\tau\end{bmatrix},

    with M̄ = M(q̄) + J, G = ∂g/∂q(q̄), D = D_l + D_m; the disturbance w enters like the
    torque (B_w = B_u).

    Parameters
    ----------
    robot, reference
        Design model and joint reference.
    gamma : float or "auto"
        Attenuation level γ > γ* of the slow model; ``"auto"`` = ``gamma_factor``·γ*.
    state_weight : (2n,) or (2n, 2n)
        Q on [e; ė] (a vector is a diagonal).
    input_weight : float, (n,) or (n, n)
        R on τ.
    fast_damping : float, (n,) or "auto"
        K_v [N·m·s/rad], as in :class:`CompositePID`.
    twist_reference : {"zero", "desired"}
        As in :class:`CompositePID`.
    gamma_factor : float
        Multiple of γ* for ``gamma="auto"`` (default 2).
    operating_point : (n,) array, optional
        q̄ [rad]; default: the mean position of the reference.
    horizon : float, optional
        Window [s] for the mean of non-periodic references.
    hold : {"average", "midpoint", "start"}
        How ``sampled`` averages τ_r over a hold interval.

    Default tuning
    --------------
    Q = diag(324, 10) per joint [e in rad, ė in rad/s], R = 1, γ = 2γ*: for the paper's
    arm (M̄ = 2 kg·m²) the slow poles sit near ω = (324/M̄²)^{1/4} ≈ 3 rad/s, the slow
    bandwidth of the default :class:`CompositePID`, for the same reason (twist mode at
    ≈ 14 rad/s; the linearised composite loop's slowest eigenvalue has real part ≈ −4.6 s⁻¹
    with K_v ≈ 20, and turns unstable for Q_e = 2500, Q_ė = 100 at K_v = 10).  Because the
    disturbance enters like the torque (B_w = B_u), γ* = √λ_max(R) (= 1 for R = 1) and
    γ = 2γ* amounts to LQR with the input weight scaled by 1 − γ⁻²R.
    """

    name = "composite H∞"

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        gamma: float | str = "auto",
        state_weight: ArrayLike | None = None,
        input_weight: ArrayLike | None = None,
        fast_damping: ArrayLike | str = "auto",
        twist_reference: TwistReference = "zero",
        gamma_factor: float = 2.0,
        operating_point: ArrayLike | None = None,
        horizon: float | None = None,
        hold: HoldRule = "average",
    ) -> None:
        super().__init__(robot, reference, fast_damping=fast_damping,
                         twist_reference=twist_reference, hold=hold)
        n = robot.n_joints
        if not (isinstance(gamma_factor, (int, float)) and gamma_factor > 1.0
                and math.isfinite(gamma_factor)):
            raise ParameterError(f"`gamma_factor` must be a finite number > 1, got {gamma_factor}")
        Q = readonly(weight_matrix(
            np.r_[np.full(n, 324.0), np.full(n, 10.0)] if state_weight is None
            else state_weight, "state_weight", 2 * n,
        ))
        R = readonly(weight_matrix(1.0 if input_weight is None else input_weight,
                                   "input_weight", n, definite=True))
        if operating_point is None:
            qbar = reference_mean_position(self.reference, horizon)
        else:
            qbar = as_vector(operating_point, "operating_point", n)
        self.operating_point = qbar
        Mbar = robot.mass_matrix(qbar) + np.diag(robot.motor_inertia)
        G = robot.rnea_derivatives(qbar, np.zeros(n), np.zeros(n))[0]
        Mi = np.linalg.inv(Mbar)
        D = np.diag(self._damping)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ G, -Mi @ D]])
        B = np.vstack([np.zeros((n, n)), Mi])
        self.A, self.B = A, B
        self.state_weight, self.input_weight = Q, R
        if isinstance(gamma, str):
            if gamma != "auto":
                raise ParameterError(f"`gamma` must be a number > γ* or 'auto', got {gamma!r}")
            self.gamma_star = gamma_star_memo(A, B, Q, R)
            g = gamma_factor * self.gamma_star if self.gamma_star > 0 else math.inf
        else:
            g = as_real(gamma, "gamma", allow_inf=True)
            if not g > 0 or math.isnan(g):
                raise ParameterError(f"`gamma` must be > 0 (or 'auto'), got {gamma}")
            self.gamma_star = float("nan")
        self.gamma = g
        self.riccati = game_riccati(A, B, B, Q, R, g,
                                    state_names=tuple([f"e{i}" for i in range(n)]
                                                      + [f"edot{i}" for i in range(n)]))
        gain = np.linalg.solve(R, B.T @ self.riccati.P)
        gain.setflags(write=False)
        self.gain = gain

    def rigid_feedforward(self, t: ArrayLike) -> FloatArray:
        """τ_r(t) = (M(q_d) + J) q̈_d + C(q_d, q̇_d) q̇_d + g(q_d) + (D_l + D_m) q̇_d [N·m].

        Shape (n,) for a scalar t, (N, n) for N times.
        """
        tt = np.asarray(t, dtype=float)
        d = self.reference.derivatives(tt.reshape(-1))
        out = np.array([self.robot.rnea(qd, vd, ad) for qd, vd, ad in zip(*d[:3], strict=True)])
        out += self.robot.motor_inertia * d[2] + self._damping * d[1]
        return out[0] if tt.ndim == 0 else out

    def _law(self, t: float, x: FloatArray, x_star: FloatArray,
             period: float | None) -> FloatArray:
        n = self.n_joints
        err = x[:2 * n] - x_star[:2 * n]
        ff = self._held("rigid", t, period, self.rigid_feedforward)
        return ff - self.gain @ err + self._fast(x, x_star)

    def sampled_law(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
        """The law on stacked states (see ``_group_law()``)."""
        return self._group_law(None, times, periods)

    def _group_law(self, ctrls: Sequence[Controller] | None, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
        """The law on stacked states: one matrix product per sample for the whole batch.

        ``U = u_ff,k − (X_{q,q̇} − x*_{q,q̇}(t_k)) Gᵀ − (Ẋ_θ − Ẋ_q − r_k) K_v`` with the
        held rigid feedforward u_ff,k of every interval precomputed (the law has no
        state, so B loops share it); row by row it equals :meth:`sampled`.  With ``ctrls``
        (controllers of one ``_group_key()``, one per position; a :data:`PositionalLaw`)
        position p has the gain G and K_v of ``ctrls[p]``.
        """
        self.prepare(times, float(periods[0]) if periods.size else None)
        n = self.n_joints
        ts, ps = times.tolist(), periods.tolist()
        ff = self._held_many("rigid", ts, ps, self.rigid_feedforward)
        xs = np.array([self.desired(t)[0] for t in ts]).reshape(len(ts), 4 * n)
        r = (xs[:, 3 * n:] - xs[:, n:2 * n] if self.twist_reference == "desired"
             else np.zeros((len(ts), n)))
        GT, Kv = np.ascontiguousarray(self.gain.T), self.fast_damping
        if ctrls is not None:
            hs_ = cast(Sequence[CompositeHinf], ctrls)
            GTs, Kvs = np.array([c.gain.T for c in hs_]), np.array([c.fast_damping for c in hs_])

        def law(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
                ) -> NDArray[np.float64]:
            E = X[:, :2 * n] - xs[k, :2 * n]
            if ctrls is None:
                U = np.asarray(ff[k] - E @ GT, dtype=float)
                U -= Kv * (X[:, 3 * n:] - X[:, n:2 * n] - r[k])
                return U
            p = np.arange(X.shape[0]) if pos is None else pos
            U = np.asarray(ff[k] - np.einsum("bi,bij->bj", E, GTs[p]), dtype=float)
            U -= Kvs[p] * (X[:, 3 * n:] - X[:, n:2 * n] - r[k])
            return U

        return law

    def describe(self) -> dict[str, Any]:
        """Parameters for reports.

        Name, γ, γ*, Q and R (their diagonals), gain, fast damping, twist reference,
        operating point and hold rule.
        """
        return {
            **super().describe(),  # name, hold rule
            "gamma": self.gamma,
            "gamma_star": self.gamma_star,
            "state_weight": np.diag(self.state_weight).tolist(),
            "input_weight": np.diag(self.input_weight).tolist(),
            "gain": self.gain.tolist(),
            "fast_damping": self.fast_damping.tolist(),
            "twist_reference": self.twist_reference,
            "operating_point": self.operating_point.tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"CompositeHinf(gamma={self.gamma:.4g}, F={np.round(self.gain, 4).tolist()}, "
            f"Kv={np.round(self.fast_damping, 4).tolist()})"
        )


# --------------------------------------------------------------------------- MotorPD
def gravity_gradient_bound(robot: FlexibleJointRobot, *, samples: int = 256,
                           seed: int = 0) -> float:
    """Estimate α = sup_q ‖∂g/∂q‖₂ [N·m/rad] from ``samples`` seeded configurations in [−π, π]ⁿ.

    A sampled estimate (a lower bound of the supremum); pass your own bound where it
    matters.
    """
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    z = np.zeros(n)
    best = 0.0
    for q in rng.uniform(-math.pi, math.pi, size=(samples, n)):
        G = robot.rnea_derivatives(q, z, z)[0]
        best = max(best, float(np.linalg.norm(0.5 * (G + G.T), 2)))
    return best


def tomei_margin(robot: FlexibleJointRobot, proportional_gain: ArrayLike,
                 gravity_bound: float | None = None) -> float:
    r"""Tomei's (1991) sufficient condition for the motor PD regulator, as a margin.

    The regulator :math:`u = K_p(\theta_d - \theta) - K_d\dot\theta + g(q_d)`,
    :math:`\theta_d = q_d + K^{-1}g(q_d)`, with K_d > 0 makes the equilibrium
    :math:`(q_d, \theta_d)` globally asymptotically stable if

    .. math::  \lambda_{\min}\begin{bmatrix} K & -K \\ -K & K + K_p\end{bmatrix} > \alpha,
               \qquad \alpha \ge \sup_q \Big\|\frac{\partial g}{\partial q}\Big\|,

    i.e. the spring and the motor PD together are stiffer than gravity is destabilising.
    Returns λ_min − α [N·m/rad] (> 0: the condition holds).  ``gravity_bound`` is α; default
    :func:`gravity_gradient_bound`.  For the paper's arm (k = 100, α = mgL = 9.8) it needs
    K_p > kα/(k − α) + α ≈ 20.7 N·m/rad.
    """
    n = robot.n_joints
    kp = per_joint(proportional_gain, "proportional_gain", n, joint_names=robot.joint_names,
                   positive=False, unit="N·m/rad")
    K = np.diag(robot.stiffness)
    H = np.block([[K, -K], [-K, K + np.diag(kp)]])
    alpha = gravity_gradient_bound(robot) if gravity_bound is None else float(gravity_bound)
    return float(np.min(np.linalg.eigvalsh(H)) - alpha)


class MotorPD(TrackingController):
    r"""Motor-side PD about the desired motor trajectory, plus the exact feedforward.

    .. math::  u = u^*(t) + K_p\big(\theta^*(t) - \theta\big) + K_d\big(\dot\theta^*(t)
               - \dot\theta\big),

    with x* = [q_d, q̇_d, θ*, θ̇*], u* the exact inverse dynamics.  For a
    constant reference q_d, θ* = q_d + K⁻¹g(q_d), θ̇* = 0 and u* = g(q_d), so this is exactly
    Tomei's (IEEE TAC 1991) PD with gravity compensation
    :math:`u = K_p(\theta_d - \theta) - K_d\dot\theta + g(q_d)`, the classic FJR regulator.
    It uses only motor measurements.  The regulator is globally asymptotically stable if
    K_d > 0 and λ_min([[K, −K], [−K, K + K_p]]) > α ≥ sup‖∂g/∂q‖ (see
    :func:`tomei_margin`; for the paper's arm, K_p > 20.7 N·m/rad).  For tracking there is
    no such guarantee; it is a baseline.

    Parameters
    ----------
    robot, reference
        Design model and joint reference.
    proportional_gain : float or (n,)
        K_p [N·m/rad], ≥ 0.
    derivative_gain : float or (n,)
        K_d [N·m·s/rad], ≥ 0.
    hold : {"average", "midpoint", "start"}
        Feedforward over a zero-order-hold interval (base class).

    Default tuning
    --------------
    K_p = 100 N·m/rad (five times Tomei's bound on the paper's arm), K_d = 20 N·m·s/rad
    (motor mode (J, k + K_p) damped at ζ ≈ 0.7: 2·0.7·√(1·200) ≈ 19.8).
    """

    name = "motor PD"
    _shares_loops = True
    _stacked_feedback = True

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        proportional_gain: ArrayLike = 100.0,
        derivative_gain: ArrayLike = 20.0,
        hold: HoldRule = "average",
    ) -> None:
        super().__init__(robot, reference, hold=hold)
        self.proportional_gain = _gain(proportional_gain, "proportional_gain", robot, "N·m/rad")
        self.derivative_gain = _gain(derivative_gain, "derivative_gain", robot, "N·m·s/rad")

    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """K_p(θ* − θ) + K_d(θ̇* − θ̇); ``x`` may be stacked states (B, 4n)."""
        n = self.n_joints
        return self.proportional_gain * (x_star[2 * n:3 * n] - x[..., 2 * n:3 * n]) \
            + self.derivative_gain * (x_star[3 * n:] - x[..., 3 * n:])

    def describe(self) -> dict[str, Any]:
        """Parameters for reports: name, K_p, K_d and the hold rule."""
        return {
            **super().describe(),  # name, hold rule
            "proportional_gain": self.proportional_gain.tolist(),
            "derivative_gain": self.derivative_gain.tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"MotorPD(Kp={self.proportional_gain.tolist()}, "
            f"Kd={self.derivative_gain.tolist()})"
        )


# --------------------------------------------------------------------------- LinearHinf
class LinearHinf(HinfTrackingController):
    """Linear H∞ tracking: :class:`~fjr_pin.control.hinf.HinfTrackingController` with degree 1.

    u = u*(t) − R⁻¹B_uᵀP(x − x*(t)), P the game Riccati solution of the full 4n-state
    error system linearised at the fixed operating point (or the scheduled points).  Every
    keyword of :class:`~fjr_pin.control.hinf.HinfTrackingController` except ``degree`` is
    accepted; the default tuning is that class's (z = [x; u], γ = 2γ*).
    """

    #: Keywords of the base class this class sets itself (not accepted from callers).
    fixed_keywords = ("degree",)

    def __init__(self, robot: FlexibleJointRobot, reference: Reference, **kwargs: Any) -> None:
        if "degree" in kwargs:
            raise ArgumentError(
                "LinearHinf() has degree 1 by definition; use HinfTrackingController(degree=...) "
                "for other degrees"
            )
        super().__init__(robot, reference, degree=1, **kwargs)
