r"""Robot-aware penalties for the H∞ tracking controller (``penalty="auto"``).

The paper's penalty z = [x; u] weighs a radian of link error like a newton-metre of torque,
whatever the robot.  On a real arm that gives a feedback far too weak against gravity and
model errors (‖e‖₂ 0.39 on the 2-DOF arm with ±10 % plants, where a motor PD reaches 0.10).
``penalty="auto"`` instead derives a diagonal penalty from the robot's physical scales by
Bryson's rule (each output normalised by the largest value one tolerates), with the
tolerances tied to the inertia, the springs and the actuator limits.

The rule, per joint i (all quantities at the design's operating point q̄)
---------------------------------------------------------------------------
* Actuator limit τ̄ᵢ [N·m]: ``torque_limit=`` if given, else the URDF ``<limit effort>``
  (:func:`effort_limits`), else none.
* Feedforward peak Pᵢ = max_t |u*ᵢ(t)| [N·m] over the reference window.
* Torque headroom available to the feedback [N·m]:

  .. math::  \Delta\tau_i = \bar\tau_i - P_i \quad(\text{limit known; must be} > 0),
             \qquad \Delta\tau_i = \max(P_i,\ \bar g_i) \quad(\text{no limit}),

  with ḡᵢ = maxₛ |gᵢ(qₛ)| the gravity scale over seeded configurations (the torque that
  holds the arm in its worst pose; mᵢ·1 rad/s² if the robot feels no gravity).
* Inertia mᵢ = M_ii(q̄) + Jᵢ [kg·m²] (link plus rotor, the slow model's inertia).
* Tolerated link error eᵢ [rad] (``tracking_tolerance``, default
  :data:`TRACKING_TOLERANCE`).
* Bandwidth [rad/s]: the full headroom accelerates the inertia through the tolerated error,

  .. math::  \omega_i = \sqrt{\Delta\tau_i / (m_i e_i)},

  capped at ``bandwidth_cap`` (default: :data:`TWIST_FRACTION` = 1 × the twist frequency
  ω_t,i = √(kᵢ(1/Jᵢ + 1/mᵢ)), and π/(10h) for a hold period h) so the design does not try
  to out-run the springs or the sampling.  (Measured on the tracking suite, 1 s, nominal +
  2 ±10 % plants, degree 1: a cap at ½ω_t, the earlier default, gave the 1-DOF arm a median
  ‖e‖₂ of 0.0161 / 0.0202 / 0.0231 on the slow / fast / point-to-point references against
  0.0145 / 0.0200 / 0.0212 at ω_t, and was 0.8–4 % worse on every other suite robot and
  reference except the UR5 move (0.4 % better).  The full cap lowers the least closed-loop damping
  ratio of the 2-DOF design from 0.12 to 0.088; with integral action at the earlier
  ω/ω_I = 4 it fell to 0.033 and the steady error on a constant reference was still
  1.2e-3 rad after 6 s, hence :data:`INTEGRAL_RATIO` = 8: ζ = 0.049, 1.8e-4 rad after 4 s.)
* Tolerated rates vᵢ = ωᵢ eᵢ [rad/s]; tolerated motor error e_θ,i = eᵢ + Δτᵢ/kᵢ (the spring
  twist that carries the whole headroom is allowed on top of the link tolerance) and motor
  rate v_θ,i = ωᵢ e_θ,i.  With integral action, ξᵢ = ∫(qᵢ − q_d,i)dt is tolerated up to
  eᵢ/ω_I,i with ω_I,i = ωᵢ / ``integral_ratio``.

Then, with ρ ≥ 1 the input scale chosen below,

.. math::

   Q = \operatorname{diag}\Big(\frac{1}{e^2}, \frac{1}{v^2}, \frac{1}{e_\theta^2},
        \frac{1}{v_\theta^2}\ \Big[, \frac{\omega_I^2}{e^2}\Big]\Big), \qquad
   R = \rho\,\operatorname{diag}\Big(\frac{1}{\Delta\tau^2}\Big).

Actuator limits shape the penalty (``design_error``)
----------------------------------------------------
With the linear gain K(ρ) = R⁻¹B_uᵀP of the design (γ = factor·γ*(ρ) as chosen by the
controller), the feedback demanded by a stated initial error (``design_error`` e₀ [rad]:
any link error δq in the ellipsoid Σⱼ(δq_j/e₀,ⱼ)² ≤ 1, worst direction; the link alone or
the whole joint displaced) is, by Cauchy–Schwarz,

.. math::  d_i(\rho) = \max\Big(\big\|(K_{i,q_j}e_{0,j})_j\big\|_2,\
           \big\|((K_{i,q_j} + K_{i,\theta_j})e_{0,j})_j\big\|_2\Big)

(:func:`torque_demand`).  ρ is the smallest value in
[1, 10¹²] (bisection on log ρ) with dᵢ(ρ) ≤ Δτᵢ for every i, so that the nominal
reference plus that error stays within the limits; and, for a hold period h, the smallest
one that also keeps the zero-order-hold discretisation of the linear closed loop
(A − B_uK) stable with a 6 dB gain margin: spectral radius < 1 − 10⁻⁶ for the gains K and
2K (:data:`GAIN_MARGIN`).  Without the margin a flexible UR5 at k = 5·10⁴ N·m/rad (wrist
spring modes near 1800 rad/s, beyond what a 1 kHz hold can damp) got a design that was
nominally stable (radius 0.998) but chattered between the torque limits.
``design_error=None`` skips the torque condition (the design may then saturate on large
errors; ``simulate`` clips).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import TORQUE_LIMIT_RANGE, FloatArray, per_joint
from fjr_pin.control.sampled import discretize_zoh
from fjr_pin.exceptions import GammaError, ParameterError, SolverError, StabilizabilityError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = [
    "AutoPenalty",
    "DESIGN_ERROR",
    "INTEGRAL_RATIO",
    "TRACKING_TOLERANCE",
    "auto_penalty",
    "effort_limits",
    "gravity_scale",
    "shape_input_weight",
    "torque_demand",
]

#: default tolerated link tracking error e [rad]
TRACKING_TOLERANCE = 0.01
#: default initial link error e₀ [rad] that must not saturate the actuators
DESIGN_ERROR = 0.05
#: default ω_cap/ω_twist: the bandwidth cap as a fraction of the twist frequency
#: (measured choice, see the module docstring; it was ½ before 2026-12-16)
TWIST_FRACTION = 1.0
#: default ω/ω_I, the integral action's bandwidth below the loop's (8 since the cap at the
#: full twist frequency: 4 left the twist modes at ζ = 0.033)
INTEGRAL_RATIO = 8.0
#: largest spectral radius accepted for the zero-order-hold linear closed loop
ZOH_RADIUS = 1.0 - 1e-6
#: gains g·K that must all keep the zero-order-hold loop stable (a 6 dB gain margin)
GAIN_MARGIN = (1.0, 2.0)
#: URDF efforts at or above this [N·m] are placeholders (model.py writes 1e6 for
#: continuous joints without a <limit>), not actuator limits
_NO_LIMIT = 1e6


def effort_limits(robot: FlexibleJointRobot) -> FloatArray:
    """Per-joint actuator limits [N·m] from the URDF ``<limit effort>``; ``inf`` where absent.

    Pinocchio reads the effort into ``model.effortLimit``; an entry ≤ 0 (not given) or
    ≥ 1e6 (the placeholder written for continuous joints without a limit) means none.
    """
    lim = np.asarray(robot.model.effortLimit, dtype=float).reshape(-1)[: robot.n_joints].copy()
    lim[(lim <= 0) | (lim >= _NO_LIMIT) | ~np.isfinite(lim)] = np.inf
    return lim


def gravity_scale(robot: FlexibleJointRobot, *, samples: int = 64, seed: int = 0) -> FloatArray:
    """ḡᵢ = max over ``samples`` seeded configurations in [−π, π]ⁿ (and q = 0) of |gᵢ(q)| [N·m]."""
    rng = np.random.default_rng(seed)
    qs = np.vstack([np.zeros(robot.n_joints),
                    rng.uniform(-math.pi, math.pi, size=(samples, robot.n_joints))])
    return np.max(np.abs([robot.gravity_torque(q) for q in qs]), axis=0)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class AutoPenalty:
    """The ``penalty="auto"`` weights and the scales they come from (module docstring).

    The attributes are per joint, of shape (n,), unless stated.

    Attributes
    ----------
    state_weight : (4n,) or (5n,)  diagonal of Q
    input_weight : diagonal of R (ρ included)
    torque_limit : τ̄ [N·m] (inf: none)
    feedforward_peak : P [N·m]
    headroom : Δτ [N·m]
    inertia : m [kg·m²]
    bandwidth : ω [rad/s]
    tracking_tolerance, rate_tolerance, motor_tolerance, motor_rate_tolerance : e, v, e_θ, v_θ
    integral_tolerance : e/ω_I [rad·s] (empty without integral action)
    input_scale : ρ (float)
    """

    state_weight: FloatArray
    input_weight: FloatArray
    torque_limit: FloatArray
    feedforward_peak: FloatArray
    headroom: FloatArray
    inertia: FloatArray
    bandwidth: FloatArray
    tracking_tolerance: FloatArray
    rate_tolerance: FloatArray
    motor_tolerance: FloatArray
    motor_rate_tolerance: FloatArray
    integral_tolerance: FloatArray
    input_scale: float = 1.0

    def with_input_scale(self, rho: float) -> AutoPenalty:
        """The same penalty with R = ρ·diag(1/Δτ²)."""
        return AutoPenalty(**{**self.__dict__, "input_scale": float(rho),
                              "input_weight": rho / self.headroom**2})

    def describe(self) -> dict[str, list[float] | float]:
        """Every field as a plain value (arrays as lists), for reports."""
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in self.__dict__.items()}


def auto_penalty(
    robot: FlexibleJointRobot,
    q_bar: ArrayLike,
    feedforward_peak: ArrayLike,
    *,
    torque_limit: ArrayLike | None = None,
    tracking_tolerance: ArrayLike = TRACKING_TOLERANCE,
    rate_tolerance: ArrayLike | None = None,
    bandwidth_cap: ArrayLike | None = None,
    sample_period: float | None = None,
    integral_action: bool = False,
    integral_ratio: float = INTEGRAL_RATIO,
) -> AutoPenalty:
    """The unshaped (ρ = 1) ``penalty="auto"`` weights of the module docstring.

    Parameters
    ----------
    robot : FlexibleJointRobot
    q_bar : (n,)  operating point [rad]
    feedforward_peak : (n,)  P = max_t |u*(t)| [N·m]
    torque_limit : float or (n,), optional  τ̄ [N·m] (inf allowed); default the URDF efforts
    tracking_tolerance : float or (n,)  e [rad]
    rate_tolerance : float or (n,), optional  v [rad/s]; default ω·e
    bandwidth_cap : float or (n,), optional  upper bound of ω [rad/s]; default half the
        twist frequency (and π/(10h) with a hold period)
    sample_period : float, optional  h [s]
    integral_action : bool  add the weight of ξ = ∫(q − q_d)dt
    integral_ratio : float  ω/ω_I (> 0)

    Raises
    ------
    ParameterError
        A tolerance ≤ 0, or a limit not above the feedforward peak (the reference alone
        needs more torque than the actuator has).
    """
    n = robot.n_joints
    names = robot.joint_names
    qb = np.asarray(q_bar, dtype=float).reshape(n)
    peak = per_joint(feedforward_peak, "feedforward_peak", n, joint_names=names,
                     positive=False, unit="N·m")
    lim = effort_limits(robot) if torque_limit is None else per_joint(
        torque_limit, "torque_limit", n, joint_names=names, unit="N·m", allow_inf=True,
        bounds=TORQUE_LIMIT_RANGE)
    e = per_joint(tracking_tolerance, "tracking_tolerance", n, joint_names=names, unit="rad")
    m = np.diag(robot.mass_matrix(qb)) + robot.motor_inertia
    finite = np.isfinite(lim)
    if np.any(finite & (lim <= peak)):
        i = int(np.flatnonzero(finite & (lim <= peak))[0])
        raise ParameterError(
            f"`torque_limit` of joint '{names[i]}' is {lim[i]:.4g} N·m but the reference "
            f"alone needs {peak[i]:.4g} N·m of feedforward; raise the limit or slow the "
            f"reference"
        )
    fallback = np.maximum(peak, gravity_scale(robot))
    fallback = np.where(fallback > 0, fallback, m * 1.0)
    dtau = np.where(finite, lim - peak, fallback)
    k, J = robot.stiffness, robot.motor_inertia
    if bandwidth_cap is None:
        cap = TWIST_FRACTION * np.sqrt(k * (1.0 / J + 1.0 / m))
        if sample_period is not None:
            cap = np.minimum(cap, math.pi / (10.0 * float(sample_period)))
    else:
        cap = per_joint(bandwidth_cap, "bandwidth_cap", n, joint_names=names, unit="rad/s")
    omega = np.minimum(np.sqrt(dtau / (m * e)), cap)
    v = omega * e if rate_tolerance is None else per_joint(
        rate_tolerance, "rate_tolerance", n, joint_names=names, unit="rad/s")
    e_th = e + dtau / k
    v_th = v * e_th / e
    blocks = [1 / e**2, 1 / v**2, 1 / e_th**2, 1 / v_th**2]
    xi_tol = np.zeros(0)
    if integral_action:
        if not (integral_ratio > 0 and math.isfinite(integral_ratio)):
            raise ParameterError(f"`integral_ratio` must be a finite number > 0, got "
                                 f"{integral_ratio}")
        xi_tol = e * integral_ratio / omega
        blocks.append(1 / xi_tol**2)
    return AutoPenalty(
        state_weight=np.concatenate(blocks), input_weight=1.0 / dtau**2, torque_limit=lim,
        feedforward_peak=peak, headroom=dtau, inertia=m, bandwidth=omega,
        tracking_tolerance=e, rate_tolerance=v, motor_tolerance=e_th,
        motor_rate_tolerance=v_th, integral_tolerance=xi_tol,
    )


def torque_demand(K: FloatArray, design_error: FloatArray) -> FloatArray:
    r"""Worst feedback torque [N·m] per joint over the design-error ellipsoid.

    The link errors are δq = diag(e₀)s with |s|₂ ≤ 1 (every joint up to e₀,ⱼ alone, or a
    combination of the same Euclidean size).  Two kinds of initial error are covered, each
    in the worst direction: the link alone displaced (δθ = 0: a twisted start) and the
    whole joint displaced (δθ = δq: the arm at rest elsewhere).  The largest demand of a
    linear map over a ball is its row norm (Cauchy–Schwarz),

    .. math::  d_i = \max\Big(\big\|(K_{i,q_j}e_{0,j})_j\big\|_2,\
               \big\|((K_{i,q_j} + K_{i,\theta_j})e_{0,j})_j\big\|_2\Big).

    (The box |δq_j| ≤ e₀,ⱼ, worst signs — the 1-norm of the same rows — was the rule before
    2026-12-16.  It is up to √n times larger, and on the 6- and 7-joint suite arms it kept
    every gain low: median ‖e‖₂ on the Panda, slow reference, 0.0235 with the box vs 0.0210
    with the ball; for one joint the two agree.)
    """
    n = design_error.shape[0]
    link = np.linalg.norm(K[:, :n] * design_error, axis=1)
    rigid = np.linalg.norm((K[:, :n] + K[:, 2 * n:3 * n]) * design_error, axis=1)
    return np.asarray(np.maximum(link, rigid), dtype=float)


def _zoh_radius(A: FloatArray, B: FloatArray, K: FloatArray, h: float) -> float:
    """Spectral radius of the ZOH loop x_{k+1} = (A_d − B_d K) x_k."""
    Ad, Bd = discretize_zoh(A, B, h)
    return float(np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))))


def shape_input_weight(
    gains: Callable[[float], list[FloatArray]],
    systems: list[tuple[FloatArray, FloatArray]],
    headroom: FloatArray,
    design_error: FloatArray | None,
    *,
    sample_period: float | None = None,
    max_scale: float = 1e12,
) -> float:
    """The smallest ρ in [1, ``max_scale``] meeting the torque and hold conditions.

    ``gains(ρ)`` returns the linear gains K (n, nx) of the design with R = ρR₀ at each design
    point, ``systems`` the matching (A, B_u); the first n columns of K act on the link
    errors.  Conditions (module docstring), at every design point: the
    :func:`torque_demand` dᵢ ≤ Δτᵢ for every joint i (if ``design_error`` is given) and
    the ZOH spectral radius with period h < :data:`ZOH_RADIUS` for every gain g·K, g in
    :data:`GAIN_MARGIN` (if ``sample_period`` is given).  ρ is raised by decades to the
    first admissible value, then bisected on log ρ to a factor 1.05 (raising ρ lowers the
    gains, the usual LQR/H∞ behaviour).  If no ρ ≤ ``max_scale`` is admissible, returns
    ``max_scale``.
    """

    def ok(rho: float) -> bool:
        try:
            Ks = gains(rho)
        except (GammaError, SolverError, StabilizabilityError):
            return False
        for (A, B), K in zip(systems, Ks, strict=True):
            if design_error is not None and np.any(torque_demand(K, design_error) > headroom):
                return False
            if sample_period is not None and any(
                    _zoh_radius(A, B, g * K, sample_period) >= ZOH_RADIUS for g in GAIN_MARGIN):
                return False
        return True

    if ok(1.0):
        return 1.0
    lo = 0.0
    hi = math.log(10.0)
    while not ok(math.exp(hi)):  # march up by decades to the first admissible ρ
        lo = hi
        hi += math.log(10.0)
        if hi > math.log(max_scale):
            return max_scale
    while hi - lo > math.log(1.05):
        mid = 0.5 * (lo + hi)
        if ok(math.exp(mid)):
            hi = mid
        else:
            lo = mid
    return math.exp(hi)
