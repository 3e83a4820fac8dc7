r"""Nonlinear H∞ tracking: inverse-dynamics feedforward plus an HJI stabiliser.

The control law (DESIGN.md) is

.. math::  u = u^*(t) + \alpha\big(x - x^*(t)\big),

where :math:`x^*, u^*` are the exact inverse dynamics of the reference on the design
model and α is the state feedback of a Taylor-series HJI design
(:func:`fjr_pin.solve_hji`) for the error system
:math:`\delta\dot x = f(x^*+\delta x, u^*+\delta u) - f(x^*, u^*)`.  The error system is
time varying along :math:`x^*(t)`; two schedules are offered.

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

``gamma="auto"`` means ``gamma_factor · γ*`` with ``gamma_factor = 2`` by default: far
enough from γ* that the Riccati solution is well conditioned, close enough that the
design still attenuates (γ → ∞ would be the nonlinear LQR).

Designs are cached by their inputs (model hash, operating point, degree, γ, weights), so
building the same controller twice, or a campaign of them, designs once.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from fjr_pin._memory import check_memory
from fjr_pin._progress import progress as _progress
from fjr_pin._validation import as_degree, as_real
from fjr_pin.control.base import HoldRule, TrackingController
from fjr_pin.control.sampled import check_designs
from fjr_pin.exceptions import ParameterError
from fjr_pin.hinf.hji import HinfDesign, HinfProblem, estimate_memory, solve_hji
from fjr_pin.robot.reference import PointToPoint, Reference, Sinusoid

#: Most operating points of ``schedule="reference"`` (each is one full HJI design).
MAX_SCHEDULE_POINTS = 1000


def stored_design_bytes(nx: int, degree: int, m: int, p: int) -> int:
    """Bytes one design of ``degree`` keeps (V and ∇V, u*, w*, the system f, G_u, G_w),
    from closed-form sums of monomial counts, doubled for the evaluation tables.

    With ``S(k) = Σ_{j≤k} C(nx+j−1, j) = C(nx+k, k)``: V is ``S(d+1)`` numbers, ∇V
    ``nx·S(d)``, u* and w* ``(m+p)·S(d)``, f ``nx·S(d)``, G_u and G_w ``nx·(m+p)·S(d−1)``.
    """
    def S(k: int) -> int:
        return math.comb(nx + k, k) if k >= 0 else 0

    d = int(degree)
    numbers = S(d + 1) + (2 * nx + m + p) * S(d) + nx * (m + p) * S(d - 1)
    return 2 * 8 * numbers

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

FloatArray = NDArray[np.float64]
Schedule = Literal["fixed", "reference"]

__all__ = [
    "HinfTrackingController",
    "design_cache_clear",
    "reference_horizon",
    "reference_mean_position",
]

_DESIGNS: dict[str, tuple[HinfDesign, float]] = {}


def design_cache_clear() -> None:
    """Forget every cached design."""
    _DESIGNS.clear()


def reference_horizon(reference: Reference, horizon: float | None = None) -> tuple[float, bool]:
    """``(length, periodic)`` of the time window the schedule covers.

    A :class:`Sinusoid` with one frequency is periodic with period 2π/ω; a
    :class:`PointToPoint` covers ``t_start + duration``; otherwise ``horizon`` is required.
    """
    if isinstance(reference, Sinusoid):
        om = np.unique(np.asarray(reference.omega, dtype=float))
        om = om[om != 0]
        if om.size == 1:
            return 2.0 * math.pi / float(om[0]), True
        if om.size == 0:
            return 1.0, True
    if horizon is not None:
        if not (horizon > 0 and math.isfinite(horizon)):
            raise ParameterError(f"`horizon` must be a positive time [s], got {horizon}")
        return float(horizon), False
    if isinstance(reference, PointToPoint):
        return float(reference.t_start + reference.duration), False
    raise ParameterError(
        "the schedule needs the time window of this reference: pass `horizon=` [s] "
        "(for example the simulation's t_final)"
    )


def reference_mean_position(reference: Reference, horizon: float | None = None) -> FloatArray:
    """Time average of q_d over one period or the horizon (10 s if neither is known): the
    operating point of the fixed schedules."""
    if horizon is not None or isinstance(reference, (Sinusoid, PointToPoint)):
        length, _ = reference_horizon(reference, horizon)
    else:
        length = 10.0
    ts = np.linspace(0.0, length, 257)[:-1]
    return np.asarray(reference.derivatives(ts)[0].mean(axis=0), dtype=float)


def _key(robot: FlexibleJointRobot, x0: FloatArray, u0: FloatArray, degree: int,
         weights: dict[str, Any]) -> str:
    payload = json.dumps(
        {
            "robot": robot.model_hash(),
            "x0": np.round(x0, 12).tolist(),
            "u0": np.round(u0, 12).tolist(),
            "degree": degree,
            "weights": weights,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


class HinfTrackingController(TrackingController):
    r"""Nonlinear H∞ tracking controller :math:`u = u^*(t) + \alpha(x - x^*(t))`.

    Parameters
    ----------
    robot : FlexibleJointRobot
        Design model.
    reference : Reference
        Joint reference q_d(t).
    gamma : float or "auto"
        Attenuation level γ (> γ* at every design point) or ``"auto"`` =
        ``gamma_factor · γ*``.
    degree : int
        Degree of the feedback polynomial α (1 = linear H∞, 3 = the paper's design).
    state_weight, output, input_weight
        Penalty, as in :class:`fjr_pin.HinfProblem` (default z = [x; u]).
    schedule : {"fixed", "reference"}
        See the module docstring.
    operating_point : (x0 (4n,), u0 (n,)), optional
        Overrides the fixed schedule's point.
    n_points : int
        Number of designs along the reference (``schedule="reference"``).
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
        ``SamplingWarning``; the results are in ``sampled_checks``.
    """

    def __init__(
        self,
        robot: FlexibleJointRobot,
        reference: Reference,
        *,
        gamma: float | str = "auto",
        degree: int = 3,
        state_weight: Any = None,
        output: Any = None,
        input_weight: Any = None,
        schedule: Schedule = "fixed",
        operating_point: tuple[Any, Any] | None = None,
        n_points: int = 8,
        horizon: float | None = None,
        gamma_factor: float = 2.0,
        hold: HoldRule = "average",
        progress: bool | None = None,
        control_period: float | None = 1e-3,
    ) -> None:
        super().__init__(robot, reference, hold=hold)
        if schedule not in ("fixed", "reference"):
            raise ParameterError(f"`schedule` must be 'fixed' or 'reference', got {schedule!r}")
        as_degree(degree)
        if not (gamma_factor > 1.0):
            raise ParameterError(f"`gamma_factor` must be > 1, got {gamma_factor}")
        self.degree = int(degree)
        self.schedule: Schedule = schedule
        self.name = ("linear H∞" if degree == 1 else f"nonlinear H∞ (d={degree})") + (
            ", scheduled" if schedule == "reference" else ""
        )
        self._weights = {
            "state_weight": None if state_weight is None else np.asarray(state_weight).tolist(),
            "output": None if output is None else [str(e) for e in output],
            "input_weight": None if input_weight is None else np.asarray(input_weight).tolist(),
        }
        self._penalty = (state_weight, output, input_weight)
        n = robot.n_joints
        if schedule == "fixed":
            if operating_point is None:
                x0, u0 = robot.equilibrium(reference_mean_position(self.reference, horizon))
            else:
                x0 = np.asarray(operating_point[0], dtype=float).reshape(4 * n)
                u0 = np.asarray(operating_point[1], dtype=float).reshape(n)
            self.times = np.zeros(1)
            self.period = math.inf
            self.periodic = False
            points = [(x0, u0)]
        else:
            if (isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer))
                    or not 2 <= n_points <= MAX_SCHEDULE_POINTS):
                raise ParameterError(
                    f"`n_points` must be an integer in [2, {MAX_SCHEDULE_POINTS}] (each point "
                    f"is one HJI design), got {n_points!r}; 8 to 32 points are typical.")
            check_memory(
                int(n_points) * stored_design_bytes(4 * n, self.degree, n, 2 * n), None,
                f"{int(n_points)} scheduled degree-{self.degree} designs of a {n}-joint robot",
                fix="lower `n_points` or `degree`")
            length, periodic = reference_horizon(self.reference, horizon)
            self.periodic = periodic
            self.period = length
            self.times = (
                np.linspace(0.0, length, int(n_points) + 1)[:-1]
                if periodic
                else np.linspace(0.0, length, int(n_points))
            )
            points = [self.desired(float(t)) for t in self.times]
        self.operating_points = [(np.asarray(x), np.asarray(u)) for x, u in points]
        self.designs = self._design_all(gamma, gamma_factor, progress)
        self.gamma = self.designs[0].gamma
        self.control_period = control_period
        self.sampled_checks = check_designs(self.designs, control_period,
                                            what=f"the {self.name} design")

    # ------------------------------------------------------------------ design
    def _problem(self, x0: FloatArray, u0: FloatArray, gamma: float) -> HinfProblem:
        n = self.robot.n_joints
        check_memory(estimate_memory(4 * n, self.degree, n, 2 * n), None,
                     f"a degree-{self.degree} design of a {n}-joint robot")
        sys_ = self.robot.taylor(x0, u0, max(self.degree, 1))
        sw, out, iw = self._penalty
        return HinfProblem(sys_, gamma, sw, out, iw)

    def _design_all(
        self, gamma: float | str, factor: float, show: bool | None
    ) -> list[HinfDesign]:
        problems = [self._problem(x, u, math.inf) for x, u in self.operating_points]
        if isinstance(gamma, str):
            if gamma != "auto":
                raise ParameterError(f"`gamma` must be a number > γ* or 'auto', got {gamma!r}")
            self.gamma_star = max(p.gamma_star for p in problems)
            g = factor * self.gamma_star
        else:
            g = as_real(gamma, "gamma", allow_inf=True)
            self.gamma_star = float("nan")
        out = []
        label = f"designing {self.name}"
        for (x0, u0), p in _progress(
            list(zip(self.operating_points, problems, strict=True)), label=label,
            enabled=show if len(problems) > 1 else False,
        ):
            key = _key(self.robot, x0, u0, self.degree, {**self._weights, "gamma": g})
            hit = _DESIGNS.get(key)
            if hit is None:
                problem = HinfProblem(p.sys, g, *self._penalty)
                problem._gamma_star = p._gamma_star  # known already (gamma="auto")
                design = solve_hji(problem, degree=self.degree, progress=False)
                _DESIGNS[key] = (design, g)
                hit = _DESIGNS[key]
            out.append(hit[0])
        return out

    # ----------------------------------------------------------------- control
    def _blend(self, t: float) -> tuple[int, int, float]:
        """Indices of the two designs bracketing ``t`` and the weight of the second."""
        m = len(self.designs)
        if m == 1:
            return 0, 0, 0.0
        if self.periodic:
            s = (t % self.period) / self.period * m
            i = int(math.floor(s)) % m
            return i, (i + 1) % m, s - math.floor(s)
        tt = min(max(t, float(self.times[0])), float(self.times[-1]))
        s = (tt - self.times[0]) / (self.times[-1] - self.times[0]) * (m - 1)
        i = min(int(math.floor(s)), m - 2)
        return i, i + 1, s - i

    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """α(x − x*(t)), blended between the bracketing designs."""
        e = x - x_star
        i, j, lam = self._blend(t)
        a = self.designs[i].feedback(e)
        if lam == 0.0 or i == j:
            return a
        return (1.0 - lam) * a + lam * self.designs[j].feedback(e)

    def worst_disturbance(self, t: float, x: FloatArray) -> FloatArray:
        """w*(x − x*(t)) of the (blended) design, shape (2n,)."""
        x_star, _ = self.desired(t)
        e = np.asarray(x, dtype=float) - x_star
        i, j, lam = self._blend(t)
        w = self.designs[i].worst_disturbance(e)
        if lam == 0.0 or i == j:
            return w
        return (1.0 - lam) * w + lam * self.designs[j].worst_disturbance(e)

    def value(self, t: float, x: FloatArray) -> float:
        """V(x − x*(t)) of the (blended) design."""
        x_star, _ = self.desired(t)
        e = np.asarray(x, dtype=float) - x_star
        i, j, lam = self._blend(t)
        v = float(self.designs[i].value(e))
        if lam == 0.0 or i == j:
            return v
        return (1.0 - lam) * v + lam * float(self.designs[j].value(e))

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "degree": self.degree,
            "gamma": self.gamma,
            "gamma_star": self.gamma_star,
            "schedule": self.schedule,
            "n_designs": len(self.designs),
            "hold": self.hold,
        }

    def __repr__(self) -> str:
        return (
            f"HinfTrackingController(degree={self.degree}, gamma={self.gamma:.4g}, "
            f"schedule={self.schedule!r}, designs={len(self.designs)})"
        )
