r"""Output feedback: a state observer in front of any state-feedback tracking controller.

:class:`ObserverBased` turns a :class:`~fjr_pin.control.base.TrackingController` (the
nonlinear H∞ design of any degree, or a baseline) into a controller over the sampled
measurements :math:`y_k = \mathcal Q(C x_k + v_k)` of a :class:`~fjr_pin.sim.sensors.Sensors`.
At every sample t_k it

1. predicts the estimate from t_{k−1} with the design model and the held input u_{k−1}
   (classical fourth-order Runge–Kutta on the Spong model, enough sub-steps that
   ρ(A)·step ≤ 0.5),
2. corrects it with the measurement, :math:`\hat x_k = \hat x_k^- + K_k(y_k - C\hat x_k^-)`,
3. applies the state feedback to the estimate, :math:`u_k = \text{ctrl.sampled}(t_k, \hat x_k, h)`
   (certainty equivalence).

Observers
---------
:class:`ExtendedKalmanFilter`
    Discrete EKF on the Spong model.  The Jacobian is Pinocchio's analytic
    :meth:`~fjr_pin.robot.model.FlexibleJointRobot.linearize` at the current estimate,
    discretised over the control period: F = e^{Ah} (:func:`expm_small`) and
    :math:`Q_d = \int_0^h e^{As} Q_c e^{A^Ts} ds \approx \tfrac h2 (F Q_c F^T + Q_c)`
    (trapezoid rule) with :math:`Q_c = G_w S_c G_w^T`; :math:`P^- = F P F^T + Q_d`,
    :math:`K = P^-C^T(CP^-C^T + R)^{-1}`, Joseph-form update.
:class:`HinfFilter`
    Constant-gain H∞ filter (Nagpal & Khargonekar 1991) of the linearisation at the design
    point, the dual of the H∞ controller: P solves the *dual game Riccati equation*

    .. math::  A P + P A^T + P(\gamma^{-2} I - C^T R_c^{-1} C) P + G_w S_c G_w^T = 0,

    which is :func:`fjr_pin.hinf.riccati.game_riccati` applied to (Aᵀ, Cᵀ, I, G_w S_c G_wᵀ,
    R_c, γ), with R_c = R·h and each channel's variance raised to at least q_a h³ so the
    filter bandwidth stays below 1/h (:func:`_bandwidth_capped`).  For every disturbance
    w (torques, through G_w) and noise v it guarantees
    ‖x − x̂‖₂ < γ‖(S_c^{-½}w, R_c^{-½}v)‖₂ for the continuous-time linearisation.
    At γ = ∞ it is the steady Kalman–Bucy filter.  Sampled implementation: the gain
    :math:`K = P C^T (C P C^T + R)^{-1}` (the a-priori/a-posteriori form; it tends to
    h·P Cᵀ R_c⁻¹ for small h and never over-corrects), and the discrete error dynamics
    e^{Ah}(I − KC) of the linearisation are checked to be stable at the control period.

Noise model of both filters
    Measurement noise R: :meth:`Sensors.noise_covariance` (σ² plus Δ²/12 of the encoder
    lattice; floor (1e-8 rad)²).  Process noise: a sample-held torque disturbance
    w = [w_l; w_m] of standard deviation σ_w per joint, i.e. the continuous intensity
    S_c = σ_w² h through G_w(x) — the disturbance channels of the H∞ design.
    ``process_std="auto"``: a ±10 % model error makes torque errors of about 10 % of the
    torques involved, and the largest is the spring torque K(θ − q) ≈ u*, which enters
    both sides: a bias b_j = 0.1·max_t |u*_j(t)| along the reference (at least 1e-3 N·m).
    A bias is not white noise: the observer turns a torque error into a position error
    through the spring, within 1/ω_j = √(J_j/k_j), and over that time a bias b acts as
    white noise of intensity b²/ω_j.  A disturbance held over the period h with std σ has
    intensity σ²h, so σ_l = σ_m = b_j·max(1, (ω_j h)^{−½})
    (:meth:`ObserverBased.process_variance`).  Taken as white noise of std b per sample,
    the model error is underweighted by 1/(ω_j h) (30× on the 2-DOF arm at 1 kHz): with θ
    alone the EKF then trusts the wrong model, and on ±10 % plants the loop lost several
    times in ‖e‖₂ or diverged (``benchmarks/output_feedback.py --motor-only``).
    (A smaller motor-side σ_m makes a θ-only filter converge ten times faster on the
    nominal model, but on a ±10 % plant it trusts a wrong spring and loses 45 % of the
    tracking accuracy with q and θ measured: measured, and rejected.)
    With noise intensities R_c = R·h.

Choice of ``observer="auto"``
    With a position measurement on both sides of every spring (``"q"`` and ``"theta"``)
    the state is nearly measured and the constant-gain :class:`HinfFilter` is used (cheap,
    and its guarantee holds for the linearisation).  With one side only (``"theta"`` or
    ``"q"``, with or without rates) the other side's position is reconstructed through
    the spring and the state-dependent inertia and gravity, and the
    :class:`ExtendedKalmanFilter`, re-linearised at every sample, is used.  The rule
    follows the measurements in ``benchmarks/output_feedback.py`` (README, Output feedback).

Initial estimate
    x̂₀⁻ = ``initial_estimate`` or the desired state x*(t₀), with covariance P₀ = diag of
    ``initial_std`` (default 0.1 rad, 1 rad/s); the first correction is the Bayesian
    estimate with that prior for every observer.

What certainty equivalence does and does not give: see the README section "Output
feedback".  The H∞ design of the controller assumed the full state; with x̂ in its place
the closed loop keeps no proven attenuation level.  It keeps the linearisation's
stability when the separation principle applies (linear plant and model, no saturation):
the closed-loop eigenvalues are those of A + B_uF and of the filter.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import (
    TORQUE_LIMIT_RANGE,
    FloatArray,
    as_real_array,
    as_vector,
    per_joint,
    positive_number,
)
from fjr_pin.control.base import TrackingController, shared_feedforward
from fjr_pin.control.hinf import reference_horizon, reference_mean_position
from fjr_pin.exceptions import DimensionError, ParameterError, SolverError
from fjr_pin.hinf.riccati import game_riccati, gamma_star

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.sim.sensors import Sensors

ObserverName = Literal["auto", "ekf", "hinf"]

__all__ = [
    "EstimationProblem",
    "ExtendedKalmanFilter",
    "HinfFilter",
    "Observer",
    "ObserverBased",
    "auto_observer",
]

#: floor of the measurement-noise variance [rad²] (noise-free sensors)
NOISE_FLOOR = 1e-16
#: RK4 sub-steps are chosen so that ρ(A)·(h / substeps) ≤ this
_RK4_REACH = 0.5


def expm_small(M: FloatArray) -> FloatArray:
    r"""e^M by scaling and squaring with a degree-8 Taylor polynomial.

    The relative error is ≲ 1e-10 once ‖M/2^s‖₁ ≤ ½.  The observers exponentiate small
    matrices (‖A h‖ ≲ 1) at every sample; this avoids ``scipy.linalg.expm``'s Padé set-up,
    which costs milliseconds per call on a busy machine (its BLAS calls stall), for a few
    µs of numpy products.
    """
    norm = float(np.max(np.sum(np.abs(M), axis=0))) if M.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    X = M / (2.0**s)
    n = M.shape[0]
    E = np.eye(n) + X / 8.0
    for k in range(7, 0, -1):
        E = np.eye(n) + (X @ E) / k
    for _ in range(s):
        E = E @ E
    return E


# ----------------------------------------------------------------------------- problem
@dataclass(frozen=True)
class EstimationProblem:
    r"""Everything an observer needs: design model, measurement and noise model, period.

    Attributes
    ----------
    robot : FlexibleJointRobot
        Design model (the controller's).
    C : (m, 4n) ndarray
        Output matrix of the sensors.
    R : (m, m) ndarray
        Measurement-noise covariance per sample (≥ :data:`NOISE_FLOOR`).
    period : float
        Control period h [s].
    x_op, u_op : (4n,), (n,) ndarrays
        Design point (equilibrium at the reference's mean position).
    process_var : (2n,) ndarray
        σ_w² of the sample-held torque disturbance [w_l; w_m] [(N·m)²].
    P0 : (4n, 4n) ndarray
        Prior covariance of the initial estimate.
    torque_limit : (n,) ndarray or None
        Saturation the predictor applies to u (the plant's).
    substeps : int
        RK4 sub-steps per period.
    """

    robot: FlexibleJointRobot
    C: FloatArray
    R: FloatArray
    period: float
    x_op: FloatArray
    u_op: FloatArray
    process_var: FloatArray
    P0: FloatArray
    torque_limit: FloatArray | None
    substeps: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "_data", self.robot.model.createData())

    def rates(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """ẋ (4n,) of the design model at state ``x`` (4n,) and motor torque ``u`` (n,).

        Same equations as ``robot.dynamics``, unchecked, one ``pinocchio.aba`` on a
        private Data.
        """
        r = self.robot
        n = r.n_joints
        q, v, thd = x[:n], x[n : 2 * n], x[3 * n :]
        spring = r.stiffness * (x[2 * n : 3 * n] - q)
        acc = pin.aba(r.model, self._data, q, v, spring - r.link_damping * v)  # type: ignore[attr-defined]
        return np.concatenate([v, acc, thd, (u - spring - r.motor_damping * thd) / r.motor_inertia])

    def propagate(self, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
        """x(t + dt) of the design model from x(t) with u held: RK4, ``substeps`` steps."""
        f = self.rates
        m = self.substeps if dt == self.period else max(
            1, math.ceil(self.substeps * dt / self.period))
        s = dt / m
        y = x
        for _ in range(m):
            k1 = f(y, u)
            k2 = f(y + 0.5 * s * k1, u)
            k3 = f(y + 0.5 * s * k2, u)
            k4 = f(y + s * k3, u)
            y = y + (s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return y

    def process_intensity(self, B_w: FloatArray) -> FloatArray:
        """G_w S_c G_wᵀ, S_c = diag(σ_w²)·h the continuous intensity of the held disturbance."""
        return (B_w * (self.process_var * self.period)[None, :]) @ B_w.T

    def first_gain(self) -> FloatArray:
        """Gain of the first correction with the prior P₀: P₀Cᵀ(CP₀Cᵀ + R)⁻¹."""
        S = self.C @ self.P0 @ self.C.T + self.R
        return np.asarray(np.linalg.solve(S, self.C @ self.P0).T, dtype=np.float64)


# ----------------------------------------------------------------------------- observers
class Observer(abc.ABC):
    """A state observer for the sampled output-feedback loop.

    :meth:`design` once per problem, then :meth:`reset`, and per sample
    :meth:`predict` (from the previous sample) and :meth:`correct` (with y_k).
    """

    name: str = "observer"

    def __init__(self) -> None:
        self._problem: EstimationProblem | None = None
        self._x = np.zeros(0)

    @property
    def problem(self) -> EstimationProblem:
        """The problem the observer was designed for."""
        if self._problem is None:
            raise ParameterError(f"{type(self).__name__} is not designed yet; call design(problem)")
        return self._problem

    def design(self, problem: EstimationProblem) -> None:
        """Compute the gains for ``problem`` (subclasses extend)."""
        self._problem = problem

    def reset(self, x_prior: FloatArray) -> None:
        """Start a run from the prior x̂₀⁻ (covariance ``problem.P0``)."""
        self._x = np.array(x_prior, dtype=float)
        self._first = True

    @property
    def estimate(self) -> FloatArray:
        """The current estimate x̂ (4n,) (a copy)."""
        return self._x.copy()

    def predict(self, u: FloatArray, dt: float) -> None:
        """Time update over ``dt`` [s] with the held input u (nonlinear design model)."""
        p = self.problem
        uu = u if p.torque_limit is None else np.clip(u, -p.torque_limit, p.torque_limit)
        self._predict_covariance(self._x, uu, dt)
        self._x = p.propagate(self._x, uu, dt)

    def forecast(self, u: FloatArray, dt: float) -> FloatArray:
        """The estimate ``dt`` [s] ahead with u held, without updating the filter."""
        p = self.problem
        uu = u if p.torque_limit is None else np.clip(u, -p.torque_limit, p.torque_limit)
        return p.propagate(self._x.copy(), uu, dt)

    def _predict_covariance(self, x: FloatArray, u: FloatArray, dt: float) -> None:  # noqa: B027
        """Hook for filters that carry a covariance (called before the state moves)."""

    def correct(self, y: FloatArray) -> FloatArray:
        """Measurement update with y_k; returns x̂_k."""
        p = self.problem
        innovation = y - p.C @ self._x
        if self._first:
            gain = self._first_correction()
            self._first = False
        else:
            gain = self._gain()
        self._x = self._x + gain @ innovation
        return self._x

    def _first_correction(self) -> FloatArray:
        return self.problem.first_gain()

    @abc.abstractmethod
    def _gain(self) -> FloatArray:
        """Correction gain K_k (4n, m)."""

    def describe(self) -> dict[str, Any]:
        """Parameters for reports."""
        return {"name": self.name}


class ExtendedKalmanFilter(Observer):
    r"""Discrete extended Kalman filter on the Spong model (see the module docstring).

    The covariance starts at ``problem.P0`` and follows
    :math:`P^- = F P F^T + Q_d` with F = e^{Ah} of the analytic linearisation at the
    current estimate, and the Joseph-form update
    :math:`P = (I - KC)P^-(I - KC)^T + KRK^T`.
    """

    name = "EKF"

    def reset(self, x_prior: FloatArray) -> None:
        """Start a run from the prior x̂₀⁻, with the covariance P reset to ``problem.P0``."""
        super().reset(x_prior)
        self.P = np.array(self.problem.P0, dtype=float)

    def _predict_covariance(self, x: FloatArray, u: FloatArray, dt: float) -> None:
        p = self.problem
        lin = p.robot.linearize(x, u)
        F = expm_small(np.asarray(lin.A) * dt)
        # Q_d = ∫₀^dt e^{As} Q_c e^{Aᵀs} ds by the trapezoid rule (second order in dt)
        Qc = p.process_intensity(np.asarray(lin.B_w))
        Qd = 0.5 * dt * (F @ Qc @ F.T + Qc)
        P = F @ self.P @ F.T + 0.5 * (Qd + Qd.T)
        self.P = 0.5 * (P + P.T)

    def _update(self) -> FloatArray:
        p = self.problem
        C, R = p.C, p.R
        S = C @ self.P @ C.T + R
        K = np.linalg.solve(S, C @ self.P).T
        IKC = np.eye(self.P.shape[0]) - K @ C
        P = IKC @ self.P @ IKC.T + K @ R @ K.T
        self.P = 0.5 * (P + P.T)
        return K

    def _first_correction(self) -> FloatArray:
        return self._update()

    def _gain(self) -> FloatArray:
        return self._update()


class HinfFilter(Observer):
    r"""Constant-gain H∞ filter from the dual game Riccati equation (module docstring).

    Parameters
    ----------
    gamma : float or "auto"
        Attenuation level γ of the estimation error (> γ* of the filter); ``"auto"``:
        ``gamma_factor``·γ*.  ``inf``: the steady Kalman–Bucy filter.
    gamma_factor : float
        Multiple of γ* used by ``"auto"`` (> 1).
    """

    name = "H∞ filter"

    def __init__(self, *, gamma: float | str = "auto", gamma_factor: float = 2.0) -> None:
        super().__init__()
        if isinstance(gamma, str) and gamma != "auto":
            raise ParameterError(f"`gamma` must be a number > γ* or 'auto', got {gamma!r}")
        if not isinstance(gamma, str) and not (float(gamma) > 0):
            raise ParameterError(f"`gamma` must be > 0 (or inf, or 'auto'), got {gamma!r}")
        if not (gamma_factor > 1.0 and math.isfinite(gamma_factor)):
            raise ParameterError(f"`gamma_factor` must be a finite number > 1, got {gamma_factor}")
        self._gamma_req = gamma
        self.gamma_factor = float(gamma_factor)
        self.gamma = math.nan
        self.gamma_star = math.nan
        self.K: FloatArray = np.zeros((0, 0))
        self.P: FloatArray = np.zeros((0, 0))

    def design(self, problem: EstimationProblem) -> None:
        """Solve the dual game Riccati equation at the design point; check the sampled loop."""
        super().design(problem)
        lin = problem.robot.linearize(problem.x_op, problem.u_op)
        A, C = np.asarray(lin.A), problem.C
        nx = A.shape[0]
        Bw = np.asarray(lin.B_w)
        Q = problem.process_intensity(Bw)
        Rc = _bandwidth_capped(problem, Q) * problem.period
        # P = D P̃ D turns the equation into the same game for (D⁻¹AD, CD, D, D⁻¹QD⁻¹):
        # D = the expected error scales keeps the Hamiltonian's entries within a few
        # decades (unscaled, G_w S G_wᵀ / R_c spans 1e10 and the solver's imaginary-axis
        # test fails)
        D = _error_scales(problem, Bw)
        Di = 1.0 / D
        At = Di[:, None] * A * D[None, :]
        Ct = C * D[None, :]
        Qt = Di[:, None] * Q * Di[None, :]
        estimated = np.diag(D)
        if self._gamma_req == "auto":
            gs = gamma_star(At.T, Ct.T, estimated, Qt, Rc)
            self.gamma_star = gs
            g = self.gamma_factor * gs
        else:
            g = float(self._gamma_req)
        sol = game_riccati(At.T, Ct.T, estimated, Qt, Rc, g)
        self.gamma = g
        P = D[:, None] * sol.P * D[None, :]
        self.P = P
        self.R_design = Rc / problem.period
        K = np.linalg.solve(C @ P @ C.T + self.R_design, C @ P).T
        F = expm_small(A * problem.period)
        rho = float(np.max(np.abs(np.linalg.eigvals(F @ (np.eye(nx) - K @ C)))))
        if not rho < 1.0:
            raise SolverError(
                f"the sampled H∞ filter is unstable at control_period = {problem.period:g} s "
                f"(spectral radius {rho:.6g} of e^(Ah)(I − KC)); shorten the period or use "
                "observer='ekf'"
            )
        self.spectral_radius = rho
        self.K = np.asarray(K, dtype=np.float64)

    def _gain(self) -> FloatArray:
        return self.K

    def describe(self) -> dict[str, Any]:
        """Name, γ, γ* (NaN unless ``gamma="auto"``) and the sampled loop's spectral radius."""
        return {"name": self.name, "gamma": self.gamma, "gamma_star": self.gamma_star,
                "spectral_radius": getattr(self, "spectral_radius", math.nan)}


def _bandwidth_capped(problem: EstimationProblem, Q: FloatArray) -> FloatArray:
    r"""R with each channel's variance raised to keep the filter within the sampling rate.

    Each variance σ² is raised so that the continuous filter's bandwidth
    ω = (q_a / (σ² h))^{1/4} of that channel stays ≤ 1/h (σ² ≥ q_a h³): a sampled filter
    cannot use more, and with nearly noise-free encoders the continuous design would
    otherwise put poles far beyond the sampling rate (e^{Ah}(I − KC) unstable).  q_a is
    the acceleration-noise intensity of the measured coordinate (its rate's entry of
    G_w S_c G_wᵀ; for a measured rate, its own entry).
    """
    C, h = problem.C, problem.period
    n = C.shape[1] // 4
    rate_of = np.arange(C.shape[1])
    rate_of[:n] += n
    rate_of[2 * n : 3 * n] += n
    idx = np.argmax(np.abs(C), axis=1)
    qa = np.diag(Q)[rate_of[idx]]
    R = problem.R.copy()
    d = np.arange(R.shape[0])
    R[d, d] = np.maximum(R[d, d], qa * h**3)
    return R


def _error_scales(problem: EstimationProblem, B_w: FloatArray) -> FloatArray:
    r"""Rough estimation-error scales per state (4n,), for conditioning only.

    σ_p (the smallest position noise std) for positions and σ_p·ω for rates,
    ω = (q_a / (σ_p² h))^{1/4} the bandwidth of a Kalman filter of a double integrator with
    acceleration noise intensity q_a (the diagonal of G_w S_c G_wᵀ) and position noise
    intensity σ_p² h.
    """
    nx = B_w.shape[0]
    n = nx // 4
    qa = np.diag(problem.process_intensity(B_w))
    sig = float(math.sqrt(float(np.min(np.diag(_bandwidth_capped(problem, np.diag(qa)))))))
    r = sig * sig * problem.period
    om = np.maximum((np.maximum(qa, 1e-300) / r) ** 0.25, 1.0)
    D = np.full(nx, sig)
    D[n : 2 * n] *= om[n : 2 * n]
    D[3 * n :] *= om[3 * n :]
    return D


def auto_observer(sensors: Sensors) -> Observer:
    """The ``observer="auto"`` rule (module docstring).

    :class:`HinfFilter` when both ``"q"`` and ``"theta"`` are measured,
    :class:`ExtendedKalmanFilter` otherwise.
    """
    if "q" in sensors.measure and "theta" in sensors.measure:
        return HinfFilter()
    return ExtendedKalmanFilter()


def _make_observer(observer: Observer | str, sensors: Sensors) -> Observer:
    if isinstance(observer, Observer):
        return observer
    if observer == "auto":
        return auto_observer(sensors)
    if observer == "ekf":
        return ExtendedKalmanFilter()
    if observer == "hinf":
        return HinfFilter()
    raise ParameterError(
        f"`observer` must be 'auto', 'ekf', 'hinf' or an Observer instance, got {observer!r}"
    )


# ----------------------------------------------------------------------------- wrapper
class ObserverBased(TrackingController):
    r"""A state-feedback tracking controller run on an observer's estimate.

    ``ObserverBased(ctrl, sensors)`` is itself a tracking controller whose
    :meth:`sampled` takes the measurement y_k (not the state): :func:`fjr_pin.simulate`
    with ``sensors=`` feeds it.  See the module docstring for the loop and the observers.

    Parameters
    ----------
    controller : TrackingController
        Any state-feedback tracking controller (H∞ of any degree, the baselines).
    sensors : Sensors
        What is measured (it must be the ``sensors=`` of the simulation).
    observer : "auto", "ekf", "hinf" or Observer
        The observer; ``"auto"``: :func:`auto_observer`.
    process_std : "auto", float, (n,) or (2n,) array
        σ_w [N·m] of the sample-held torque disturbance [w_l; w_m] the observer assumes:
        one value for both sides of every joint, one per joint, or [σ_l; σ_m].
    initial_std : (position, rate) tuple
        Prior standard deviations of the initial estimate [rad], [rad/s].
    initial_estimate : (4n,) array, optional
        Prior x̂₀⁻; default x*(t₀).
    torque_limit : float or (n,) array, optional
        The plant's saturation [N·m]; the predictor applies it to u (pass the same value
        as to ``simulate``).
    control_period : float
        Period [s] the observer is designed for at construction (default 1 ms); a run at
        another period redesigns it in :meth:`prepare`.

    Raises
    ------
    ObservabilityError
        If the sensors leave the linearisation at the design point unobservable.
    """

    #: the simulator hands this controller y_k instead of x_k
    takes_measurements = True

    def __init__(
        self,
        controller: TrackingController,
        sensors: Sensors,
        observer: Observer | ObserverName = "auto",
        *,
        process_std: ArrayLike | str = "auto",
        initial_std: tuple[float, float] = (0.1, 1.0),
        initial_estimate: ArrayLike | None = None,
        torque_limit: ArrayLike | None = None,
        control_period: float = 1e-3,
    ) -> None:
        if not isinstance(controller, TrackingController) or getattr(
            controller, "takes_measurements", False
        ):
            raise ParameterError(
                f"`controller` must be a state-feedback TrackingController (an H∞ design or a "
                f"baseline), got {type(controller).__name__}"
            )
        if not all(hasattr(sensors, a) for a in ("measure", "output_matrix", "noise_covariance")):
            raise ParameterError(
                f"`sensors` must be an fp.Sensors, got {type(sensors).__name__}; e.g. "
                "fp.Sensors(measure=('q', 'theta'), noise_std=1e-4)"
            )
        # a tracking controller of the inner one's robot, reference and hold rule: it
        # shares the inner one's feedforward memo, so x*, u* and the held feedforward are
        # the inner controller's own, with nothing forwarded
        super().__init__(controller.robot, controller.reference, hold=controller.hold)
        self.reference = controller.reference
        self._ff = shared_feedforward(self.robot, self.reference)
        self.inner = controller
        self.sensors = sensors
        n = self.n_joints
        self.observer = _make_observer(observer, sensors)
        self.name = f"{controller.name} + {self.observer.name} ({','.join(sensors.measure)})"
        self.x_op, self.u_op = self.robot.equilibrium(reference_mean_position(self.reference))
        sensors.check_observable(self.robot, self.x_op, self.u_op)
        self._auto_process = isinstance(process_std, str)
        self._process_var = self._process_variance(process_std)
        s_pos, s_rate = self._initial_std(initial_std)
        self._P0 = np.diag(np.repeat([s_pos, s_rate, s_pos, s_rate], n) ** 2)
        self._x0 = None if initial_estimate is None else as_vector(
            initial_estimate, "initial_estimate", 4 * n)
        self._limit = None if torque_limit is None else per_joint(
            torque_limit, "torque_limit", n, unit="N·m", allow_inf=True,
            bounds=TORQUE_LIMIT_RANGE)
        self._period: float | None = None
        self._t_prev: float | None = None
        self._u_prev = np.zeros(n)
        self._estimate = np.full(4 * n, np.nan)
        self._design(positive_number(control_period, "control_period", " [s]"))

    # ---------------------------------------------------------------- set-up
    def _process_variance(self, value: ArrayLike | str) -> FloatArray:
        n = self.n_joints
        if isinstance(value, str):
            if value != "auto":
                raise ParameterError(
                    f"`process_std` must be 'auto' or a torque std >= 0 [N·m], got {value!r}")
            length, _ = reference_horizon(self.reference, 10.0)
            ts = np.linspace(0.0, length, 65)
            u_max = np.max(np.abs([self.inner.desired(float(t))[1] for t in ts]), axis=0)
            sig = np.maximum(0.1 * u_max, 1e-3)
            var: FloatArray = np.concatenate([sig, sig]) ** 2
            return var
        arr = as_real_array(value, "process_std")
        if arr.ndim == 1 and arr.shape == (2 * n,):
            sig = per_joint(arr[:n], "process_std", n, unit="N·m", positive=False)
            sig_m = per_joint(arr[n:], "process_std", n, unit="N·m", positive=False)
            return np.concatenate([sig, sig_m]) ** 2
        sig = per_joint(value, "process_std", n, unit="N·m", positive=False)
        return np.concatenate([sig, sig]) ** 2

    def process_variance(self, period: float) -> FloatArray:
        r"""σ_w² [(N·m)²] of the held disturbance [w_l; w_m] the observer assumes at ``period``.

        An explicit ``process_std`` is used as it is.  ``"auto"`` models the model error
        as what it is, a torque *bias* b_j = 0.1·max_t |u*_j(t)| that drifts along the
        reference, not white noise: over the time 1/ω_j = √(J_j/k_j) in which the spring
        of joint j turns a torque error into a position error, a bias b acts like white
        noise of intensity b²/ω_j, and a disturbance held over the period h with std σ has
        intensity σ²h.  So σ_j = b_j·max(1, (ω_j h)^{−½}) on both sides of joint j.
        """
        if not self._auto_process:
            return self._process_var
        omega = np.sqrt(self.robot.stiffness / self.robot.motor_inertia)
        factor = np.maximum(1.0, 1.0 / np.sqrt(omega * period))
        var: FloatArray = self._process_var * np.concatenate([factor, factor]) ** 2
        return var

    @staticmethod
    def _initial_std(value: tuple[float, float]) -> tuple[float, float]:
        try:
            a, b = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ParameterError(
                f"`initial_std` must be (position [rad], rate [rad/s]), got {value!r}") from None
        if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
            raise ParameterError(f"`initial_std` entries must be finite and > 0, got {value!r}")
        return a, b

    def _design(self, period: float) -> None:
        if not (period > 0 and math.isfinite(period)):
            raise ParameterError(f"`control_period` must be a positive time [s], got {period}")
        if self._period == period:
            return
        n = self.n_joints
        lin = self.robot.linearize(self.x_op, self.u_op)
        rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(lin.A)))))
        R = self.sensors.noise_covariance(n)
        R = R + np.eye(R.shape[0]) * NOISE_FLOOR
        problem = EstimationProblem(
            robot=self.robot, C=self.sensors.output_matrix(n), R=R, period=period,
            x_op=self.x_op, u_op=self.u_op, process_var=self.process_variance(period),
            P0=self._P0,
            torque_limit=self._limit, substeps=max(1, math.ceil(rho * period / _RK4_REACH)),
        )
        self.observer.design(problem)
        self._period = period

    def prepare(self, times: NDArray[np.float64], period: float | None) -> None:
        """Prepare the controller, (re)design the observer for ``period`` and start a run."""
        if period is None:
            raise ParameterError(
                "ObserverBased runs at the control rate: simulate it with a control_period "
                "(e.g. 1e-3), not in continuous mode"
            )
        self.inner.prepare(times, period)
        self._design(float(period))
        self._t_prev = None

    # ---------------------------------------------------------------- the inner law
    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """The wrapped controller's feedback at a state (or an estimate)."""
        return self.inner.feedback(t, x, x_star)

    def worst_disturbance(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The wrapped design's worst disturbance at the true state (the adversary sees x)."""
        return self.inner.worst_disturbance(t, x)

    # ---------------------------------------------------------------- control
    @property
    def estimate(self) -> FloatArray:
        """x̂_k used for the last input (4n,) (NaN before the first sample)."""
        return self._estimate

    def estimate_at(self, t: float) -> FloatArray:
        """x̂ at a time ``t`` after the last sample: the last estimate predicted to t.

        The observer's time update from the last sample t_k with the held input u_k (what
        it would predict before the next measurement); the last estimate itself at
        t = t_k, and NaN before the first sample.
        """
        if self._t_prev is None or t < self._t_prev:
            return np.full(4 * self.n_joints, np.nan)
        if t == self._t_prev:
            return self._estimate.copy()
        return self.observer.forecast(self._u_prev, t - self._t_prev)

    def __call__(self, t: float, x: ArrayLike) -> FloatArray:
        """Not available: always raises ParameterError (use :meth:`sampled` with y_k)."""
        raise ParameterError(
            "ObserverBased is a sampled controller over measurements: call "
            "sampled(t, y, period) or simulate it with sensors= and a control_period"
        )

    def sampled(self, t: float, x: ArrayLike, period: float) -> FloatArray:
        """u_k from the measurement ``x`` = y_k: predict, correct, apply the controller to x̂_k."""
        y = np.asarray(x, dtype=float)
        m = self.sensors.n_outputs(self.n_joints)
        if y.shape != (m,):
            raise DimensionError(
                f"ObserverBased expects the measurement y of shape ({m},) "
                f"({', '.join(self.sensors.measure)} × {self.n_joints} joints), got "
                f"{y.shape}; simulate with sensors={self.sensors!r}"
            )
        self._design(float(period))
        obs = self.observer
        if self._t_prev is None or t <= self._t_prev:
            x_prior = self.inner.desired(t)[0] if self._x0 is None else self._x0
            obs.reset(np.array(x_prior, dtype=float))
        else:
            obs.predict(self._u_prev, t - self._t_prev)
        xhat = obs.correct(y)
        u = np.asarray(self.inner.sampled(t, xhat, period), dtype=float)
        self._t_prev = t
        self._u_prev = u
        self._estimate = xhat.copy()
        return u

    def describe(self) -> dict[str, Any]:
        """Name and the descriptions of the inner controller, the observer and the sensors."""
        return {
            "name": self.name,
            "controller": self.inner.describe(),
            "observer": self.observer.describe(),
            "sensors": self.sensors.describe(),
        }

    def __repr__(self) -> str:
        return f"ObserverBased({self.inner!r}, {self.sensors!r}, observer={self.observer.name!r})"
