r"""Nonlinear H∞ tracking: inverse-dynamics feedforward plus an HJI stabiliser.

The control law is

.. math::  u = u^*(t) + \alpha\big(x - x^*(t)\big),

where :math:`x^*, u^*` are the exact inverse dynamics of the reference on the design
model and α is the state feedback of a Taylor-series HJI design
(:func:`fjr_pin.solve_hji`) for the error system
:math:`\delta\dot x = f(x^*+\delta x, u^*+\delta u) - f(x^*, u^*)`.  The error system is
time varying along :math:`x^*(t)`; three schedules are offered, and ``"auto"`` chooses.

``schedule="auto"`` (default)
    ``"pose"`` with the automatic penalty, ``"fixed"`` with the paper's or explicit
    weights, a given ``operating_point`` or a given ``design`` (so the paper's studies
    keep the paper's single design).  A constant reference has one pose, so "pose" is
    then the fixed design.

``schedule="fixed"`` (the paper)
    One design, for the error system expanded at a fixed operating point: the static
    equilibrium at the *mean position of the reference* (``q̄`` = time average of q_d over
    one period or the horizon, ``θ̄ = q̄ + K⁻¹g(q̄)``, zero velocities, ``ū = g(q̄)``).
    For ``q_d = sin 5t`` on the 1-DOF arm this is the hanging origin, where the paper
    designs.  It is the configuration the arm is closest to on average, and being an
    equilibrium its expansion does not depend on the phase of the motion.

``schedule="reference"`` (new)
    ``n_points`` designs at reference states ``(x*(t_i), u*(t_i))`` spread evenly over one
    period (periodic references) or the horizon, each the expansion of the error system at
    a non-equilibrium point.  At run time the two designs bracketing the reference phase
    are blended linearly, so the stabiliser follows the operating point.  All designs use
    one γ (``gamma="auto"``: ``gamma_factor`` × the largest γ* along the reference).

``schedule="pose"``
    Designs at the static equilibria of up to ``n_points`` poses of the reference
    (:func:`reference_poses`: the mean position first, then repeatedly the reference pose
    farthest from those chosen, so the poses cover the path the arm sweeps, whatever its
    timing), blended at run time by the two poses nearest to q_d(t) with weight
    d₁/(d₁ + d₂) on the second (d the Euclidean distances).  Unlike ``"reference"`` it
    does not depend on the phase of the motion: a two-frequency sine whose common period
    is a minute long is covered by the poses it passes through, not by 8 instants a
    minute apart; and every design is at an equilibrium, like the fixed one.

The degree rule (``degree="auto"``, default)
    Degree 3, unless its feedback takes the auto penalty's design error out of the
    actuators' range: ρ keeps the *linear* feedback within the headroom Δτ on the
    design-error ellipsoid, and :func:`nonlinear_demand` evaluates the *full* feedback
    there (the 2n signed axes and 16 seeded directions, link alone or whole joint
    displaced, at every design point).  If it exceeds Δτ anywhere, the cubic terms are
    not a correction at the errors the design is meant for, and the design is solved at
    degree 1 instead.  (On the held-out benchmark's tune half the degree-3 terms doubled
    to quintupled the demand on some arms, and those loops diverged.)

``gamma="auto"`` means ``gamma_factor · γ*`` with ``gamma_factor = 2`` by default: far
enough from γ* that the Riccati solution is well conditioned, close enough that the
design still attenuates (γ → ∞ would be the nonlinear LQR).

The designs are solved by :mod:`fjr_pin.control.hinf_design`, which caches them by their
inputs (model hash, operating point, degree, γ, penalty), so building the same controller
twice, or a campaign of them, designs once.

Integral action
---------------
The augmented error state is y = [δx; ξ] ∈ ℝ⁵ⁿ, ξ = ∫(q − q_d)dt, and the law is
u = u* + α(y).  At a constant reference any stable equilibrium of the closed loop has
ξ̇ = δq = 0, so a constant model error leaves no steady link error.  ξ is the
controller's state: it advances by the left-rectangle rule at each call at a later time
(exactly h·(·) per sample under a zero-order hold, as the composite PID does) and is
cleared by :meth:`reset` (also called by :meth:`prepare`, at the start of every
simulation).

*Anti-windup (back-calculation).*  With a finite torque limit, the commanded
u is clipped to sat(u) and the integrator is driven back by the excess:

.. math::  \dot\xi = \delta q - \frac{1}{T_t} F_\xi^{-1}\big(u - \operatorname{sat}(u)\big),

where F_ξ = ∂α/∂ξ(0) (n×n, the linear gain on ξ).  Then the integral part of the input,
F_ξξ, obeys d(F_ξξ)/dt = F_ξδq − (u − sat u)/T_t: while saturated it is pulled back to
the limit with time constant T_t instead of growing, so ξ stays bounded (by
|F_ξ⁻¹|·(|u_lin| + T_t|F_ξ δq|) for the linear part).  Back-calculation rather than
conditional integration because it handles the coupled (non-diagonal) F_ξ of a
multi-joint design: clamping one component does not stop another from winding up
through the coupling.

*The polynomial's range in ξ.*  Back-calculation drives ξ until the integral part
cancels the excess of the whole input, including the state feedback's: a design that
saturates on its δx part (a large error) sends F_ξξ to minus that excess, far beyond
the torques the design was solved for.  There the degree-3 feedback is no longer
linear in ξ: the slope of its cubic terms in ξ makes the back-calculation's update
overshoot, each sample more, and ξ overflows (on a 7-joint arm with harmonic drives,
NaN torques after 0.93 s).  So the polynomial only sees ξ within the range where its
integral torque is one the actuators can give,

.. math::  u = u^* + \alpha(\delta x, \xi_c) + F_\xi(\xi - \xi_c),\qquad
           \xi_c = F_\xi^{-1}\operatorname{clip}(F_\xi\xi,\ -\bar\tau,\ \bar\tau),

and is continued linearly beyond (ξ_c = ξ while |(F_ξξ)_j| ≤ τ̄_j; within that range
the cubic terms in ξ are 2 % of τ̄ at most on that arm).  The input's slope in ξ is
then F_ξ beyond the range, the back-calculation contracts by 1 − h/T_t per sample
whatever the size of ξ, and ξ settles where δq = F_ξ⁻¹(u − sat u)/T_t.  The excess
that feeds the back-calculation is bounded by 2τ̄ (a larger one only moves ξ
further along the linear continuation) and a NaN excess counts as 0, so ξ is finite
whenever the states are.  With ``schedule="reference"`` F_ξ is that of the first
design.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._memory import check_memory
from fjr_pin._validation import (
    TORQUE_LIMIT_RANGE,
    FloatArray,
    as_bool,
    as_degree,
    as_real,
    as_vector,
    per_joint,
    positive_number,
)
from fjr_pin.control.auto_penalty import (
    DESIGN_ERROR,
    INTEGRAL_RATIO,
    TRACKING_TOLERANCE,
    AutoPenalty,
    auto_penalty,
    effort_limits,
)
from fjr_pin.control.base import Controller, ErrorIntegral, HoldRule, SampledLaw, clipped_law
from fjr_pin.control.hinf_design import (
    design_cache_clear,
    solve_tracking_designs,
    stored_design_bytes,
)
from fjr_pin.control.hinf_group import hinf_group_law
from fjr_pin.control.sampled import check_designs
from fjr_pin.control.schedules import (
    check_points,
    design_points,
    nonlinear_demand,
    pose_blend,
    reference_horizon,
    reference_mean_position,
    reference_poses,
)
from fjr_pin.control.uncertainty import FeedforwardError, channel_error
from fjr_pin.exceptions import ParameterError
from fjr_pin.hinf.hji import HinfDesign, estimate_memory
from fjr_pin.robot.reference import Reference

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

Schedule = Literal["auto", "fixed", "pose", "reference"]
Penalty = Literal["auto", "paper"]

#: default back-calculation time constant T_t [s] of the integral action's anti-windup
ANTIWINDUP_TIME = 0.02

__all__ = [
    "HinfTrackingController",
    "design_cache_clear",
    "integral_in_range",
    "reference_horizon",
    "reference_mean_position",
    "nonlinear_demand",
    "reference_poses",
]















def integral_in_range(xi: FloatArray, gain: FloatArray, inverse: FloatArray,
                      limit: FloatArray) -> FloatArray:
    r"""ξ_c: ξ with its integral torque v = F_ξξ clipped to ±τ̄ (*Integral action*).

    .. math::  \xi_c = F_\xi^{-1}\operatorname{clip}(F_\xi\xi,\ -\bar\tau,\ \bar\tau)

    ``gain`` is F_ξ (n, n), ``inverse`` its inverse, ``limit`` τ̄ (n,) [N·m]; ξ itself while
    |v_j| ≤ τ̄_j for every joint.
    """
    v = gain @ xi
    if np.all(np.abs(v) <= limit):
        return xi
    clipped: FloatArray = inverse @ np.clip(v, -limit, limit)
    return clipped


def _stacked_law(ctrl: HinfTrackingController, times: NDArray[np.float64],
                 periods: NDArray[np.float64]) -> SampledLaw:
    """The sampled law of a one-design ``ctrl``, any number of rows in one pass.

    ``U = u*_hold[k] + α(X − x*(t_k))`` by :meth:`HinfDesign.feedback_rows` (no per-call
    validation or blending); a single row is ``u*_hold[k] + α(x − x*(t_k))`` by
    :meth:`HinfDesign.feedback` (what the controller's own law computes, without its calls
    through the blending: one design).  x* and the feedforward are the controller's
    :meth:`~fjr_pin.control.base.TrackingController.sample_arrays` after
    :meth:`~fjr_pin.control.base.TrackingController.prepare`.  Like every law of the
    controller it takes (and ignores) the loops' positions of a batch.
    """
    design = ctrl.designs[0]
    tt = np.asarray(times, dtype=float)
    ctrl.prepare(tt, float(periods[0]) if periods.size else None)
    xs, ff = ctrl.sample_arrays(tt, periods)
    rows, one = design.feedback_rows, design.feedback

    def stacked(k: int, X: NDArray[np.float64], pos: Any = None) -> NDArray[np.float64]:
        if X.shape[0] == 1:
            u: NDArray[np.float64] = ff[k] + one(X[0] - xs[k])
            return u
        out: NDArray[np.float64] = ff[k] + rows(X - xs[k])
        return out

    return stacked






def _scheduled_law(ctrl: HinfTrackingController, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
    """The sampled law of a scheduled ``ctrl`` (several designs blended along the reference).

    ``U = u*_hold[k] + (1 − λ_k) α_i(X − x*_k) + λ_k α_j(X − x*_k)`` (unclipped): what the
    controller's :meth:`~HinfTrackingController.feedback` blends, with the blend of sample
    k taken from the reference pose in x*(t_k) (the memo's q_d(t_k): every sample's blend
    computed once, no evaluation of the reference per sample) and the designs' feedback
    called on the stacked rows at once.
    """
    tt = np.asarray(times, dtype=float)
    ctrl.prepare(tt, float(periods[0]) if periods.size else None)
    xs, ff = ctrl.sample_arrays(tt, periods)
    designs, n = ctrl.designs, ctrl.n_joints
    if ctrl.schedule == "pose":  # every sample's blend at once, in bounded chunks
        parts = [pose_blend(ctrl._poses, xs[s : s + 4096, :n])
                 for s in range(0, xs.shape[0], 4096)]
        first, second, weight = (np.concatenate([p[c] for p in parts]).tolist()
                                 for c in range(3))
        blends = list(zip(first, second, weight, strict=True))
    else:
        blends = [ctrl._blend(t) for t in tt.tolist()]

    def scheduled(k: int, X: NDArray[np.float64], pos: Any = None) -> NDArray[np.float64]:
        i, j, lam = blends[k]
        E = X[0] - xs[k] if X.shape[0] == 1 else X - xs[k]
        a = designs[i].feedback(E)
        if lam != 0.0 and i != j:
            a = (1.0 - lam) * a + lam * designs[j].feedback(E)
        U: NDArray[np.float64] = ff[k] + a
        return U

    return scheduled


def _adopted(design: HinfDesign, robot: FlexibleJointRobot, *, gamma: float | str,
             degree: int, schedule: str, integral_action: bool,
             operating_point: tuple[Any, Any] | None, explicit: tuple[Any, Any, Any]
             ) -> tuple[int, bool, tuple[FloatArray, FloatArray]]:
    """Check a given ``design`` against ``robot`` and the other arguments.

    Returns the degree, the integral action and the operating point the design was solved
    at.  The design must be a robot design of ``robot`` (its record and its plant
    polynomials, :func:`fjr_pin.hinf.designio.check_design`); the arguments that would
    choose another design are refused.
    """
    from fjr_pin.exceptions import DesignMismatchError
    from fjr_pin.hinf.designio import check_design

    if not isinstance(design, HinfDesign):
        raise ParameterError(f"`design` must be an HinfDesign (e.g. from `load_design`), got "
                             f"{type(design).__name__}")
    check_design(design, robot)
    n = robot.n_joints
    integral = design.n_states == 5 * n
    bad = [name for name, v in zip(("state_weight", "output", "input_weight"), explicit,
                                   strict=True) if v is not None]
    if schedule != "fixed":
        bad.append("schedule")
    if not isinstance(gamma, str) and not math.isclose(float(gamma), design.gamma,
                                                       rel_tol=1e-12):
        bad.append(f"gamma (the design's is {design.gamma:.8g})")
    if degree not in (3, design.degree):
        bad.append(f"degree (the design's is {design.degree})")
    if integral_action and not integral:
        bad.append("integral_action (the design has no integrator states)")
    x0 = np.asarray(design.metadata["x0"], dtype=float)
    u0 = np.asarray(design.metadata["u0"], dtype=float)
    if operating_point is not None and not (
            np.allclose(np.asarray(operating_point[0], dtype=float).ravel(), x0, rtol=0,
                        atol=1e-12)
            and np.allclose(np.asarray(operating_point[1], dtype=float).ravel(), u0, rtol=0,
                            atol=1e-12)):
        bad.append("operating_point (the design's is x0 = "
                   f"{np.array2string(x0, precision=6)})")
    if bad:
        raise DesignMismatchError(
            "`design` fixes the penalty, γ, degree, integral action and operating point, "
            "but these arguments ask for another design: " + "; ".join(bad)
            + "; leave them out to run the design as it is, or drop `design` to solve anew")
    return design.degree, integral, (x0, u0)


class HinfTrackingController(ErrorIntegral):
    r"""Nonlinear H∞ tracking controller :math:`u = u^*(t) + \alpha(x - x^*(t)\,[, \xi])`.

    Parameters
    ----------
    robot : FlexibleJointRobot
        Design model.
    reference : Reference
        Joint reference q_d(t).
    gamma : float or "auto"
        Attenuation level γ (> γ* at every design point) or ``"auto"`` =
        ``gamma_factor · γ*`` (γ* of the linearisation with the chosen penalty; the largest
        over the design points).
    degree : int or "auto"
        Degree of the feedback polynomial α (1 = linear H∞, 3 = the paper's design);
        ``"auto"`` (default): 3, or 1 by the degree rule of the module docstring.
    penalty : {"auto", "paper"}
        ``"auto"`` (default): the robot-aware diagonal Q, R of
        :mod:`fjr_pin.control.auto_penalty` (Bryson's rule on the tolerated error, the
        inertia, the springs and the actuator headroom, R scaled so that ``design_error``
        does not saturate).  ``"paper"``: z = [x; u] (Q = I, R = I), the paper's penalty.
        Any of ``state_weight`` / ``output`` / ``input_weight`` given explicitly replaces
        the penalty altogether (the unset ones default to I, as in
        :class:`fjr_pin.HinfProblem`).
    state_weight, output, input_weight
        Explicit penalty, as in :class:`fjr_pin.HinfProblem` (with ``integral_action`` the
        state has 5n entries, [δx; ξ]).
    integral_action : bool
        ``True`` or ``False`` only (other values are refused).  Augment the error
        system with ξ = ∫(q − q_d)dt (n states, ξ̇ = δq,
        :meth:`fjr_pin.PolynomialSystem.with_integrators`) and solve the HJI on the
        augmented system.  Anti-windup by back-calculation (see *Integral action*).
    torque_limit : float or (n,), optional
        Actuator limits τ̄ [N·m]; default the URDF ``<limit effort>`` (inf where absent).
        Used by the auto penalty, by the anti-windup, and to clip the output.
    tracking_tolerance : float or (n,)
        e [rad] of the auto penalty (default
        :data:`~fjr_pin.control.auto_penalty.TRACKING_TOLERANCE`).
    rate_tolerance : float or (n,), optional
        v [rad/s] of the auto penalty (default ω·e).
    design_error : float or (n,) or None
        Initial link error e₀ [rad] the auto penalty keeps within the torque headroom: every
        δq with Σⱼ(δqⱼ/e₀,ⱼ)² ≤ 1 (default :data:`~fjr_pin.control.auto_penalty.DESIGN_ERROR`;
        None: no such condition).
    integral_ratio : float
        ω/ω_I of the auto penalty's integral weight (default
        :data:`~fjr_pin.control.auto_penalty.INTEGRAL_RATIO` = 8).
    antiwindup_time : float
        Back-calculation time constant T_t [s] (> 0).
    schedule : {"auto", "fixed", "pose", "reference"}
        See the module docstring.
    uncertainty : float, "auto" or None
        ε, the relative parameter error the design must tolerate (0.1 = ±10 % on every
        mass, inertia, centre of mass, spring and rotor inertia).  The feedforward error it
        causes along the reference (:mod:`fjr_pin.control.uncertainty`) sets the size of
        each torque disturbance channel, G_w ← G_w diag(W) with W the peaks of the bound
        w̄(t) [N·m]; γ is then the gain from that normalised disturbance to the penalty,
        in which a link error at its tolerance counts 1, and :attr:`specification` reports
        whether γ ≤ 1 (the tolerance is met for a disturbance at its bound).  ``"auto"``
        (default): :data:`~fjr_pin.control.uncertainty.UNCERTAINTY` = 0.1 with
        ``penalty="auto"`` and ``gamma="auto"``; unit torque channels (None) with the
        paper's or explicit penalties or a numeric γ (whose units it would change), so
        those designs are unchanged.
    operating_point : (x0 (4n,), u0 (n,)), optional
        Overrides the fixed schedule's point.
    n_points : int
        Number of designs along the reference (``"reference"``), or most poses (``"pose"``).
    horizon : float, optional
        Time window [s] for non-periodic references.
    gamma_factor : float
        Multiple of γ* used by ``gamma="auto"``.
    hold : {"average", "midpoint", "start"}
        Feedforward over a zero-order-hold interval.
    progress : bool, optional
        Show a progress bar while designing (default: on a terminal).
    control_period : float or None
        Period h [s] of the zero-order hold the controller will run at (default 1 ms;
        ``None``: continuous control).  The linear closed loop is checked at h
        (:mod:`fjr_pin.control.sampled`): unstable → ``SamplingError``, small margin →
        ``SamplingWarning``; the results are in ``sampled_checks``.  The auto penalty
        is shaped to stay stable at h with a 6 dB gain margin and caps its bandwidth at
        π/(10h).
    design : HinfDesign, optional
        A solved design to run as it is, with no solve (e.g. ``load_design(path, robot)``
        of a file from ``fjr-pin design`` or :func:`~fjr_pin.hinf.designio.save_design`).
        It must be a design of ``robot``: its robot record and its plant polynomials are
        checked (:func:`~fjr_pin.hinf.designio.check_design`).  Its γ, degree, penalty,
        integral action and operating point are used; arguments that ask for others
        (explicit weights, another γ or degree, ``schedule="reference"``, another
        ``operating_point``) are refused with a
        :class:`~fjr_pin.exceptions.DesignMismatchError`.

    See the module docstring for the integral action and its anti-windup.
    """

    _stacked_feedback = True

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        gamma: float | str = "auto",
        degree: int | Literal["auto"] = "auto",
        penalty: Penalty = "auto",
        state_weight: Any = None,
        output: Any = None,
        input_weight: Any = None,
        integral_action: bool = False,
        torque_limit: ArrayLike | None = None,
        tracking_tolerance: ArrayLike = TRACKING_TOLERANCE,
        rate_tolerance: ArrayLike | None = None,
        design_error: ArrayLike | None = DESIGN_ERROR,
        integral_ratio: float = INTEGRAL_RATIO,
        antiwindup_time: float = ANTIWINDUP_TIME,
        schedule: Schedule = "auto",
        uncertainty: float | Literal["auto"] | None = "auto",
        operating_point: tuple[Any, Any] | None = None,
        n_points: int = 8,
        horizon: float | None = None,
        gamma_factor: float = 2.0,
        hold: HoldRule = "average",
        progress: bool | None = None,
        control_period: float | None = 1e-3,
        design: HinfDesign | None = None,
    ) -> None:
        super().__init__(robot, reference, hold=hold)
        if schedule not in ("auto", "fixed", "pose", "reference"):
            raise ParameterError(f"`schedule` must be 'auto', 'fixed', 'pose' or 'reference', "
                                 f"got {schedule!r}")
        if penalty not in ("auto", "paper"):
            raise ParameterError(
                f"`penalty` must be 'auto' (robot-aware Q, R) or 'paper' (z = [x; u]), "
                f"got {penalty!r}"
            )
        degree_auto = isinstance(degree, str)
        if degree_auto and degree != "auto":
            raise ParameterError(f"`degree` must be an integer >= 1 (1 = linear H∞) or 'auto', "
                                 f"got {degree!r}")
        degree = 3 if degree_auto else as_degree(degree)
        if not (as_real(gamma_factor, "gamma_factor") > 1.0):
            raise ParameterError(f"`gamma_factor` must be > 1, got {gamma_factor}")
        positive_number(antiwindup_time, "antiwindup_time", " [s]")
        positive_number(integral_ratio, "integral_ratio", " (ω/ω_I)")
        if control_period is not None:
            positive_number(control_period, "control_period",
                            " [s] or None (continuous control)")
        n = robot.n_joints
        integral_action = as_bool(integral_action, "integral_action")
        explicit = state_weight is not None or output is not None or input_weight is not None
        if schedule == "auto":  # the rule of the module docstring
            schedule = "pose" if (design is None and penalty == "auto" and not explicit
                                  and operating_point is None) else "fixed"
        if design is not None:
            degree, integral_action, operating_point = _adopted(
                design, robot, gamma=gamma, degree=degree, schedule=schedule,
                integral_action=integral_action, operating_point=operating_point,
                explicit=(state_weight, output, input_weight))
        self.degree = int(degree)
        self.schedule: Schedule = schedule
        self.integral_action = integral_action
        self._shares_loops = self._positional = not self.integral_action  # ξ evolves
        check_memory(estimate_memory((5 if self.integral_action else 4) * n, self.degree, n,
                                     2 * n), None,
                     f"a degree-{self.degree} design of a {n}-joint robot")
        self.antiwindup_time = float(antiwindup_time)
        self.torque_limit: FloatArray = effort_limits(robot) if torque_limit is None else \
            per_joint(torque_limit, "torque_limit", n, joint_names=robot.joint_names,
                      unit="N·m", allow_inf=True, bounds=TORQUE_LIMIT_RANGE)
        self.penalty: str = "explicit" if explicit else penalty
        if design is not None:
            self.penalty = str(design.metadata.get("penalty", {}).get("name", "explicit"))
        self.name = ("linear H∞" if degree == 1 else f"nonlinear H∞ (d={degree})") + (
            ", scheduled" if schedule in ("reference", "pose") else ""
        ) + (", integral" if self.integral_action else "")
        if schedule == "reference":
            check_points(n_points)
            check_memory(
                int(n_points) * stored_design_bytes(4 * n, self.degree, n, 2 * n), None,
                f"{int(n_points)} scheduled degree-{self.degree} designs of a {n}-joint robot",
                fix="lower `n_points` or `degree`")
        points, self.times, self.period, self.periodic, self._poses = design_points(
            robot, self.reference, schedule, operating_point, n_points, horizon, self.desired)
        if schedule == "pose":
            check_memory(
                len(points) * stored_design_bytes(4 * n, self.degree, n, 2 * n), None,
                f"{len(points)} scheduled degree-{self.degree} designs of a {n}-joint robot",
                fix="lower `n_points` or `degree`")
        self.operating_points = [(np.asarray(x), np.asarray(u)) for x, u in points]
        self.auto: AutoPenalty | None = None
        self.control_period = control_period
        self.specification: dict[str, Any] | None = None
        #: the degree rule's measure (:func:`nonlinear_demand`; NaN when not applied)
        self.nonlinear_demand = float("nan")
        # "auto" sizes the channels only with gamma="auto" (an explicit γ keeps its units)
        self.feedforward_error: FeedforwardError | None = channel_error(
            robot, self.reference, self._window(horizon),
            None if design is not None or (uncertainty == "auto" and not isinstance(
                gamma, str)) else uncertainty, self.penalty)
        scale = None if self.feedforward_error is None else self.feedforward_error.peak
        if design is not None:
            self.gamma_star = float("nan")
            self.designs = [design]
        else:
            penalty_weights: tuple[Any, Any, Any] = (state_weight, output, input_weight)
            e0: FloatArray | None = None
            if self.penalty == "auto":
                peak = self.feedforward_peak(horizon)
                base = auto_penalty(
                    robot, self.operating_points[0][0][:n], peak,
                    torque_limit=self.torque_limit, tracking_tolerance=tracking_tolerance,
                    rate_tolerance=rate_tolerance, sample_period=control_period,
                    integral_action=self.integral_action, integral_ratio=integral_ratio,
                )
                e0 = None if design_error is None else per_joint(
                    design_error, "design_error", n, joint_names=robot.joint_names, unit="rad")
            else:
                base = None
            out = solve_tracking_designs(
                robot, self.operating_points, degree=self.degree, degree_rule=degree_auto,
                integral_action=self.integral_action, penalty=self.penalty,
                weights=penalty_weights, base=base, design_error=e0, gamma=gamma,
                factor=gamma_factor, period=control_period, scale=scale,
                label=f"designing {self.name}", show=progress, what=f"the {self.name} design")
            self.designs, self.gamma_star, self.degree = out.designs, out.gamma_star, out.degree
            self.nonlinear_demand, self.auto = out.nonlinear_demand, out.penalty
            if self.degree == 1 and degree_auto:  # the degree rule (module docstring)
                self.name = "linear H∞" + self.name[self.name.index(")") + 1:]
        self.gamma = self.designs[0].gamma
        if self.feedforward_error is not None:
            self.specification = self.feedforward_error.specification(self.gamma,
                                                                      self.gamma_star)
        self.sampled_checks = check_designs(self.designs, control_period,
                                            what=f"the {self.name} design")
        self._aw_gain = self._antiwindup_gain()
        self.reset()

    # ------------------------------------------------------------------ design
    def _window(self, horizon: float | None) -> NDArray[np.float64]:
        """513 times spanning one period, the horizon, or 10 s: the reference's window."""
        try:
            length, _ = reference_horizon(self.reference, horizon)
        except ParameterError:
            length = 10.0
        return np.linspace(0.0, length, 513)

    def feedforward_peak(self, horizon: float | None = None) -> FloatArray:
        """P = max_t |u*(t)| [N·m] per joint over one period, the horizon, or 10 s."""
        _, us = self._inverse.feedforward(self.reference, self._window(horizon))
        return np.asarray(np.max(np.abs(us), axis=0), dtype=float)

    def _antiwindup_gain(self) -> FloatArray | None:
        """L = −F_ξ⁻¹/T_t of the back-calculation (None without integral action or limits).

        Also sets the integral-torque maps of :meth:`_integral_in_range`: F_ξ = ∂α/∂ξ(0)
        (n×n) and its inverse (None without integral action or without finite limits).
        """
        self._xi_gain: FloatArray | None = None
        self._xi_gain_inv: FloatArray | None = None
        if not self.integral_action or not np.any(np.isfinite(self.torque_limit)):
            return None
        n = self.n_joints
        F = np.asarray(self.designs[0].u_poly.homogeneous(1).T, dtype=float)  # (n, 5n)
        Fxi = F[:, 4 * n:]
        try:
            inv = np.asarray(np.linalg.inv(Fxi), dtype=float)
        except np.linalg.LinAlgError:  # pragma: no cover - a design without integral gain
            inv = np.asarray(np.linalg.pinv(Fxi), dtype=float)
        self._xi_gain, self._xi_gain_inv = Fxi, inv
        return np.asarray(-inv / self.antiwindup_time, dtype=float)

    def _integral_in_range(self) -> FloatArray:
        """ξ_c, ξ within the polynomial's range (:func:`integral_in_range`)."""
        if self._xi_gain is None or self._xi_gain_inv is None:
            return self._xi
        return integral_in_range(self._xi, self._xi_gain, self._xi_gain_inv, self.torque_limit)

    # -------------------------------------------------------- integral state
    #: ξ's stored error is that of the latest call, also at a repeated or earlier time
    _refresh_error = True

    def reset(self) -> None:
        """Clear the integral state ξ (and forget the last update and saturation excess)."""
        super().reset()
        self._excess_last = np.zeros(self.n_joints)

    def _integral_rate(self) -> FloatArray:
        """dξ/dt = δq_last + L·excess_last: the back-calculation anti-windup of ξ."""
        if self._aw_gain is None:
            return self._e_last
        return self._e_last + self._aw_gain @ self._excess_last

    def _advance_state(self, t: float, x: FloatArray) -> None:
        n = self.n_joints
        self._advance(t, x[:n] - self.desired(t)[0][:n])

    def sampled_law(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
        """The batched law with the integral and the torque limit of :meth:`sampled`.

        With integral action :meth:`sampled` runs row by row (ξ advances, so each loop of
        a batch gets its own copy); with a torque limit the batched law is clipped to it.
        """
        if self.integral_action:
            return Controller.sampled_law(self, times, periods)
        law = (_scheduled_law if len(self.designs) > 1 else _stacked_law)(self, times, periods)
        return clipped_law(law, self.torque_limit)

    def _group_key(self) -> tuple[Any, ...] | None:
        """One design robot and reference (feedforward memo), hold rule and torque limit."""
        return None if self.integral_action else (
            HinfTrackingController, id(self._ff), self.hold, self.torque_limit.tobytes())

    def _group_law(self, ctrls: Any, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
        """The loops of several controllers of one key (:mod:`fjr_pin.control.hinf_group`)."""
        return hinf_group_law(ctrls, times, periods)

    def _saturate(self, u: FloatArray) -> FloatArray:
        """Clip to ±torque_limit and remember the excess u − sat(u) for the anti-windup."""
        sat = np.clip(u, -self.torque_limit, self.torque_limit)
        if self.integral_action:
            # the back-calculation's excess, bounded by 2τ̄ (the whole range of the integral
            # torque): a larger one only reaches the clamp of ξ sooner
            span = 2.0 * self.torque_limit
            self._excess_last = np.clip(np.nan_to_num(u - sat, nan=0.0), -span, span)
        return sat

    def __call__(self, t: float, x: ArrayLike) -> FloatArray:
        """Torque ``u`` (n,) at ``t`` [s], clipped to ±``torque_limit`` (ξ advanced first)."""
        xx = as_vector(x, "x", 4 * self.n_joints)
        if self.integral_action:
            self._advance_state(float(t), xx)
        return self._saturate(super().__call__(t, xx))

    def sampled(self, t: float, x: ArrayLike, period: float) -> FloatArray:
        """Saturated input held on ``[t, t + period)`` (clipped as in :meth:`__call__`)."""
        xx = x if type(x) is np.ndarray else as_vector(x, "x", 4 * self.n_joints)
        if self.integral_action:
            self._advance_state(float(t), xx)
        return self._saturate(super().sampled(t, xx, period))

    # ----------------------------------------------------------------- control
    def _blend(self, t: float, q_d: FloatArray | None = None) -> tuple[int, int, float]:
        """The two designs bracketing ``t`` and the second's weight (``q_d``: q_d(t) if known)."""
        m = len(self.designs)
        if m == 1:
            return 0, 0, 0.0
        if self.schedule == "pose":
            q = self.reference(t) if q_d is None else q_d
            a, b, lam = pose_blend(self._poses, np.reshape(q, (1, -1)))
            return int(a[0]), int(b[0]), float(lam[0])
        if self.periodic:
            s = (t % self.period) / self.period * m
            i = int(math.floor(s)) % m
            return i, (i + 1) % m, s - math.floor(s)
        tt = min(max(t, float(self.times[0])), float(self.times[-1]))
        s = (tt - self.times[0]) / (self.times[-1] - self.times[0]) * (m - 1)
        i = min(int(math.floor(s)), m - 2)
        return i, i + 1, s - i

    def design_state(self, x: ArrayLike, x_star: FloatArray) -> FloatArray:
        """The design's state: δx = x − x*, or [δx; ξ] with integral action ((4n,)/(N, 4n) in)."""
        e: FloatArray = np.asarray(x, dtype=float) - x_star
        if not self.integral_action:
            return e
        xi = self._integral_in_range()
        if e.ndim == 1:
            return np.concatenate([e, xi])
        return np.hstack([e, np.broadcast_to(xi, (e.shape[0], self.n_joints))])

    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """α(x − x*(t) [, ξ_c]) + F_ξ(ξ − ξ_c), blended between the bracketing designs.

        ξ_c is ξ within the polynomial's range (:meth:`_integral_in_range`); beyond it the
        feedback is continued linearly in ξ.  No side effects.
        """
        e = self.design_state(x, x_star)
        i, j, lam = self._blend(t)
        a = self.designs[i].feedback(e)
        if lam != 0.0 and i != j:
            a = (1.0 - lam) * a + lam * self.designs[j].feedback(e)
        if self.integral_action and self._xi_gain is not None:
            beyond = self._xi - e[..., 4 * self.n_joints:]
            if np.any(beyond):
                a = a + beyond @ self._xi_gain.T
        return a

    def worst_disturbance(self, t: float, x: FloatArray) -> FloatArray:
        """w*(x − x*(t) [, ξ]) of the (blended) design, shape (2n,)."""
        x_star, _ = self.desired(t)
        e = self.design_state(x, x_star)
        i, j, lam = self._blend(t)
        w = self.designs[i].worst_disturbance(e)
        if lam == 0.0 or i == j:
            return w
        return (1.0 - lam) * w + lam * self.designs[j].worst_disturbance(e)

    def value(self, t: float, x: FloatArray) -> float:
        """V(x − x*(t) [, ξ]) of the (blended) design."""
        x_star, _ = self.desired(t)
        e = self.design_state(x, x_star)
        i, j, lam = self._blend(t)
        v = float(self.designs[i].value(e))
        if lam == 0.0 or i == j:
            return v
        return (1.0 - lam) * v + lam * float(self.designs[j].value(e))

    def describe(self) -> dict[str, Any]:
        """Parameters for reports (and the automatic penalty's, if any)."""
        out: dict[str, Any] = {
            "name": self.name,
            "degree": self.degree,
            "gamma": self.gamma,
            "gamma_star": self.gamma_star,
            "schedule": self.schedule,
            "n_designs": len(self.designs),
            "hold": self.hold,
            "penalty": self.penalty,
            "integral_action": self.integral_action,
            "torque_limit": self.torque_limit.tolist(),
        }
        if self.auto is not None:
            out["auto_penalty"] = self.auto.describe()
        if self.specification is not None:
            out["specification"] = dict(self.specification)
        if not math.isnan(self.nonlinear_demand):
            out["nonlinear_demand"] = self.nonlinear_demand
        return out

    def __repr__(self) -> str:
        return (
            f"HinfTrackingController(degree={self.degree}, gamma={self.gamma:.4g}, "
            f"penalty={self.penalty!r}, integral_action={self.integral_action}, "
            f"schedule={self.schedule!r}, designs={len(self.designs)})"
        )
