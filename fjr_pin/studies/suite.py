r"""The tracking benchmark suite: ``fjr-pin reproduce suite --out DIR`` (``--quick``).

Every controller runs on the same robots, references, plants and actuators:

* **Robots** (:data:`SUITE_ROBOTS`): the paper's 1-DOF arm, the Yang–Fu 2-DOF arm, and
  flexible-joint versions of the UR5 and the Franka Panda with per-joint springs and
  reflected rotor inertias (values and sources in :data:`SUITE_ROBOTS`).  For every joint
  √(k/J) and the twist-mode frequency √(k(1/J + 1/M_ii)) stay well below the 1 kHz
  hold's Nyquist frequency π/h ≈ 3142 rad/s.
* **References** (per robot, about a loaded mean pose q̄): ``slow`` q̄ + A sin t,
  ``fast`` q̄ + A sin 5t, and ``p2p`` a C⁴ rest-to-rest move q̄ − A → q̄ + A whose duration
  comes from the actuator limits (:func:`move_duration`: the quickest move whose
  feedforward uses at most 2/3 of every actuator), the same at every run length.
* **Plants**: the nominal model plus ``n_plants`` seeded ±10 % plants
  (``robot.perturbed(0.1, seed=s)``, s = 0, 1, …).
* **Conditions**: initial link error 0.05 rad on every joint (x0 = x*(0) + [0.05·1, 0,
  0, 0]), symmetric torque limits |u_j| ≤ ū_j [N·m] (the URDF ``<limit effort>`` of the
  arms; for the 1-DOF and 2-DOF arms, which have none, the documented values of
  :data:`SUITE_ROBOTS`), 1 kHz zero-order hold.
* **Controllers**: :class:`~fjr_pin.control.HinfTrackingController` at its defaults
  (degree 3) and at degrees 1 and 5, the scheduled design (``schedule="reference"``),
  and each baseline of :data:`~fjr_pin.control.tuning.BASELINE_SPACES`, tuned by the one
  protocol of :mod:`fjr_pin.control.tuning` (median ‖e‖₂ over the tuning plants, ranges
  widened until the optimum is interior or reported at the edge).  The H∞ rows are *not*
  tuned: they show what ``HinfTrackingController(robot, ref)`` gives a user.

The table gives, over the plants of each (robot, reference, controller): median and worst
‖e‖₂ [rad·s^½], the worst tail ‖e‖∞ (last 20 % of the run) [rad], the largest ‖u‖∞
(total torque) [N·m], the median ‖u‖₂ and ‖Δu‖₂ [N·m·s^½] and the median time spent
saturated (any joint at its limit) [s].  A failed run counts as ∞ in every median and
worst value.

**Done means** (issue "controllers that win"): on at least 3 of the 4 robots the default
H∞ design has the lowest robot score, and on the fourth it is within 1.5× of the best.
The robot score of a controller is the geometric mean over the three references of its
median ‖e‖₂ (:func:`done_means`).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fjr_pin._validation import FloatArray
from fjr_pin.control import HinfTrackingController
from fjr_pin.control.base import TrackingController
from fjr_pin.control.tuning import BASELINE_SPACES, GainSearch, median_objective, tune_gains
from fjr_pin.exceptions import FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import PointToPoint, Reference, Sinusoid
from fjr_pin.sim import SimulationResult, simulate, simulate_batch
from fjr_pin.sim.options import call_keywords
from fjr_pin.studies.common import StudyOptions, saturated_time, study_entry

__all__ = [
    "P2P_MARGIN",
    "P2P_STEP",
    "SUITE_ROBOTS",
    "SuiteOptions",
    "SuiteRobot",
    "SuiteRow",
    "default_controller",
    "done_means",
    "e_l2_or_inf",
    "evaluate",
    "is_variant",
    "feedforward_peak",
    "move_duration",
    "references",
    "run_suite",
    "saturated_time",
    "suite_study",
    "write_report",
]

#: the default controller whose ranking the Done-means judges
DEFAULT_CONTROLLER = "H∞ default (d=3)"


# ===================================================================== robots
@dataclass(frozen=True)
class SuiteRobot:
    """A suite robot: how to build it, its actuators, pose and reference amplitude."""

    name: str
    build: Callable[[], FlexibleJointRobot]
    torque_limit: tuple[float, ...]
    mean_pose: tuple[float, ...]
    amplitude: tuple[float, ...]
    parameters: str


def _spong() -> FlexibleJointRobot:
    from fjr_pin.robot.catalog import load_robot

    return load_robot("spong_1dof")


def _yang_fu() -> FlexibleJointRobot:
    from fjr_pin.robot.catalog import load_robot

    return load_robot("yang_fu_2dof")


UR5_STIFFNESS = (1.2e4, 1.2e4, 8.0e3, 2.0e3, 2.0e3, 2.0e3)
UR5_MOTOR_INERTIA = (1.0, 1.0, 0.6, 0.1, 0.1, 0.1)
PANDA_STIFFNESS = (1.0e4, 1.0e4, 1.0e4, 1.0e4, 2.0e3, 2.0e3, 1.0e3)
PANDA_MOTOR_INERTIA = (0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1)


def _ur5() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=UR5_STIFFNESS, motor_inertia=UR5_MOTOR_INERTIA)


def _panda() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_example_robot_data(
        "panda", stiffness=PANDA_STIFFNESS, motor_inertia=PANDA_MOTOR_INERTIA)


#: The suite's robots.  k [N·m/rad] and J [kg·m², link side] per joint for the arms are
#: harmonic-drive orders of magnitude: the large drives (UR5 joints 1–3, Panda 1–4) have
#: torsional stiffness 10⁴ N·m/rad and rotor inertia ~1e-4 kg·m² reflected through a
#: ~100:1 gear (J ≈ 0.5–1 kg·m²); the small wrist drives a fifth of the stiffness and a
#: tenth of the inertia.  Torque limits: the URDF effort limits (UR5 150/28 N·m, Panda
#: 87/12 N·m); for the paper's arms (no URDF limit) about 1.5× the largest feedforward
#: peak of the three references.
SUITE_ROBOTS: dict[str, SuiteRobot] = {
    "spong_1dof": SuiteRobot(
        "spong_1dof", _spong, (55.0,), (0.0,), (1.0,),
        "k = 100 N·m/rad, J = 1 kg·m² (the paper); ū = 55 N·m (1.5 × the 36.8 N·m peak "
        "of u* for the fast reference)"),
    "yang_fu_2dof": SuiteRobot(
        "yang_fu_2dof", _yang_fu, (135.0, 62.0), (1.0, 1.2), (0.5, 0.4),
        "k = 100 N·m/rad, J = 0.1 kg·m² (the paper); ū = 135, 62 N·m (1.5 × the u* peaks "
        "89.7, 41.1 N·m of the fast reference)"),
    "ur5": SuiteRobot(
        "ur5", _ur5, (150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
        (0.0, -1.57, 1.57, -1.57, -1.57, 0.0), (0.2,) * 6,
        "k = 1.2e4, 1.2e4, 8e3, 2e3, 2e3, 2e3 N·m/rad; J = 1, 1, 0.6, 0.1, 0.1, 0.1 kg·m²; "
        "ū = URDF effort (150, 150, 150, 28, 28, 28 N·m)"),
    "panda": SuiteRobot(
        "panda", _panda, (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
        (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785), (0.2,) * 7,
        "k = 1e4 (joints 1–4), 2e3, 2e3, 1e3 N·m/rad; J = 0.5 (1–4), 0.1 kg·m²; "
        "ū = URDF effort (87 ×4, 12 ×3 N·m)"),
}


def mode_frequencies(robot: FlexibleJointRobot, q: Sequence[float]) -> dict[str, FloatArray]:
    """√(k/J) and the twist-mode estimate √(k(1/J + 1/M_ii(q))) per joint [rad/s]."""
    k, J = robot.stiffness, robot.motor_inertia
    m = np.diag(robot.mass_matrix(np.asarray(q, dtype=float)))
    return {"motor": np.sqrt(k / J), "twist": np.sqrt(k * (1.0 / J + 1.0 / m))}


#: the point-to-point move may use at most 1/P2P_MARGIN of each actuator for its feedforward
#: (the same third left to the feedback as the paper arms' limits leave on the fast sinusoid)
P2P_MARGIN = 1.5
#: the move duration is a multiple of this [s]
P2P_STEP = 0.05


def feedforward_peak(robot: FlexibleJointRobot, ref: Reference, length: float,
                     points: int = 201) -> FloatArray:
    """P_j = max_t |u*_j(t)| [N·m] of the exact feedforward on ``points`` times in [0, length]."""
    from fjr_pin.robot.feedforward import InverseDynamics

    _, us = InverseDynamics(robot).feedforward(ref, np.linspace(0.0, length, points))
    return np.asarray(np.max(np.abs(us), axis=0), dtype=float)


def move_duration(spec: SuiteRobot, robot: FlexibleJointRobot | None = None, *,
                  margin: float = P2P_MARGIN, step: float = P2P_STEP,
                  longest: float = 10.0) -> float:
    r"""The point-to-point move's duration D [s], from the actuator limits alone.

    D is the shortest multiple of ``step`` for which the exact feedforward of the C⁴ move
    q̄ − A → q̄ + A stays within 1/``margin`` of every actuator,

    .. math::  \max_{t \in [0, D]} |u^*_j(t; D)| \le \bar u_j / \text{margin}
               \quad \forall j,

    so the move is feasible with the same headroom at every run length (it does not depend
    on the run's T).  The peak falls monotonically with D (inertial terms ∝ D⁻², the
    spring's jerk and snap terms ∝ D⁻³, D⁻⁴, gravity fixed), so D is found by bisection and
    checked on the ``step`` grid.

    Raises
    ------
    ParameterError
        If even a ``longest``-second move needs more (gravity alone exceeds the margin).
    """
    r = spec.build() if robot is None else robot
    q, a = np.asarray(spec.mean_pose), np.asarray(spec.amplitude)
    lim = np.asarray(spec.torque_limit, dtype=float) / margin

    def fits(D: float) -> bool:
        return bool(np.all(feedforward_peak(r, PointToPoint(q - a, q + a, duration=D), D)
                           <= lim))

    if not fits(longest):
        raise ParameterError(
            f"suite robot {spec.name!r}: even a {longest:g} s point-to-point move needs more "
            f"than 1/{margin:g} of the torque limits {spec.torque_limit}; raise the limits "
            f"or lower the amplitude")
    lo, hi = 0, int(math.ceil(longest / step))  # fits(hi·step), and D = 0 never fits
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if fits(mid * step):
            hi = mid
        else:
            lo = mid
    return round(hi * step, 10)


def references(spec: SuiteRobot, robot: FlexibleJointRobot | None = None
               ) -> dict[str, Reference]:
    """``slow`` q̄ + A sin t, ``fast`` q̄ + A sin 5t, ``p2p`` q̄ − A → q̄ + A.

    The point-to-point move starts at t = 0 and lasts :func:`move_duration` (from the
    actuator limits, independent of the run length).
    """
    q, a = np.asarray(spec.mean_pose), np.asarray(spec.amplitude)
    return {
        "slow": Sinusoid(a, 1.0, offset=q),
        "fast": Sinusoid(a, 5.0, offset=q),
        "p2p": PointToPoint(q - a, q + a, duration=move_duration(spec, robot)),
    }


# ===================================================================== options, rows
@dataclass(frozen=True)
class SuiteOptions:
    """Scale of the suite (``quick()`` is the CI scale).

    Attributes
    ----------
    t_final : float
        Length of every run [s].
    n_plants : int
        Perturbed plants besides the nominal one (seeds 0 … n_plants − 1).
    tune_plants : int
        Perturbed plants (seeds 0 …) used, with the nominal one, to tune the baselines.
    tune_t_final : float or None
        Run length of the tuning runs [s] (default ``t_final``).
    degrees : tuple of int
        H∞ degrees besides the default.
    max_joints_high_degree : int
        Degrees above 3 are run only on robots with at most this many joints (their
        evaluation cost grows as C(4n + d, d)); others get a "not run" row.
    points, rounds, max_widen : int
        Search settings of :func:`~fjr_pin.control.tuning.tune_gains`.
    robots, references, baselines : tuple of str
        What to run.
    relative, initial_error, control_period, rtol : float
        ±relative plant errors, initial link error [rad], hold period [s], integrator rtol.
    """

    t_final: float = 10.0
    n_plants: int = 20
    tune_plants: int = 2
    tune_t_final: float | None = None
    degrees: tuple[int, ...] = (1, 5)
    max_joints_high_degree: int = 2
    points: int = 4
    rounds: int = 2
    max_widen: int = 2
    robots: tuple[str, ...] = tuple(SUITE_ROBOTS)
    references: tuple[str, ...] = ("slow", "fast", "p2p")
    # the suite's recorded tables compare these four; "SP composite" joins on request
    baselines: tuple[str, ...] = ("motor PD", "composite PID", "composite H∞",
                                  "linear H∞ (tuned weight)")
    relative: float = 0.1
    initial_error: float = 0.05
    control_period: float = 1e-3
    rtol: float = 1e-6
    max_wall_time: float = 900.0

    @classmethod
    def quick(cls) -> SuiteOptions:
        """Tiny: 2 plants (nominal + 1), 0.6 s runs, degrees 1 and 3, a 3-point search."""
        return cls(t_final=0.6, n_plants=1, tune_plants=1, degrees=(1,),
                   max_joints_high_degree=0, points=3, rounds=1, max_widen=1)

    def scaled(self, **changes: Any) -> SuiteOptions:
        """A copy with the given fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class SuiteRow:
    """One (robot, reference, controller) line of the suite table (values over plants)."""

    robot: str
    reference: str
    controller: str
    settings: str
    n_plants: int
    n_success: int
    e_l2_median: float
    e_l2_worst: float
    e_tail_worst: float
    u_linf_max: float
    u_l2_median: float
    du_l2_median: float
    t_saturated_median: float
    note: str = ""
    tuning: GainSearch | None = field(default=None, repr=False, compare=False)

    HEADER = ("robot", "reference", "controller", "runs ok", "median ‖e‖₂", "worst ‖e‖₂",
              "worst tail ‖e‖∞", "max ‖u‖∞", "median ‖u‖₂", "median ‖Δu‖₂",
              "median t_sat [s]", "settings")

    def cells(self) -> list[Any]:
        """The row's values in :attr:`HEADER` order (settings with the note appended)."""
        return [self.robot, self.reference, self.controller,
                f"{self.n_success}/{self.n_plants}", self.e_l2_median, self.e_l2_worst,
                self.e_tail_worst, self.u_linf_max, self.u_l2_median, self.du_l2_median,
                self.t_saturated_median, self.settings + (f" — {self.note}" if self.note else "")]


def _summary(robot: str, ref: str, name: str, settings: str,
             results: Sequence[SimulationResult | None], limit: Sequence[float],
             note: str = "", tuning: GainSearch | None = None) -> SuiteRow:
    def vals(key: str) -> list[float]:
        return [r.metrics[key] if (r is not None and r.success) else math.inf for r in results]

    e = vals("e_l2")
    ok = sum(r is not None and r.success for r in results)
    tsat = [saturated_time(r, limit) if (r is not None and r.success) else math.inf
            for r in results]
    return SuiteRow(
        robot=robot, reference=ref, controller=name, settings=settings,
        n_plants=len(results), n_success=ok,
        e_l2_median=median_objective(e), e_l2_worst=float(np.max(e)),
        e_tail_worst=float(np.max(vals("e_linf_tail"))),
        u_linf_max=float(np.max(vals("u_linf"))),
        u_l2_median=median_objective(vals("u_l2")),
        du_l2_median=median_objective(vals("du_l2")),
        t_saturated_median=median_objective(tsat), note=note, tuning=tuning)


def _not_run(robot: str, ref: str, name: str, n: int, note: str) -> SuiteRow:
    inf = math.inf
    return SuiteRow(robot, ref, name, "", n, 0, inf, inf, inf, inf, inf, inf, inf, note)


# ===================================================================== running
def default_controller(robot: FlexibleJointRobot, ref: Reference, limit: Sequence[float],
                       horizon: float, **kw: Any) -> HinfTrackingController:
    """The suite's H∞ design: ``HinfTrackingController`` at its defaults (or ``kw``).

    Parameters
    ----------
    robot, ref
        Design model and reference.
    limit : (n,) sequence
        Torque limits ū_j [N·m], the same the simulations clip to.
    horizon : float
        Run length [s] the feedforward table is built for.
    **kw
        Any other :class:`~fjr_pin.control.HinfTrackingController` option (``degree``,
        ``schedule``, …).
    """
    return HinfTrackingController(robot, ref, horizon=horizon,
                                  torque_limit=np.asarray(limit, dtype=float), **kw)


def evaluate(pairs: Sequence[tuple[TrackingController, FlexibleJointRobot]],
             t_final: float, opt: SuiteOptions, limit: Sequence[float]
             ) -> list[SimulationResult | None]:
    """Simulate every (controller, plant) pair under the suite's conditions.

    Each loop starts at x*(0) plus ``opt.initial_error`` [rad] on every link, with the
    ``opt.control_period`` hold, ``opt.rtol`` and the torque limits ``limit`` [N·m].  The
    pairs run as one lockstep batch (:func:`~fjr_pin.sim.simulate_batch`); if the batch
    raises a library error the pairs run one at a time, so that only the failing pair is
    lost.  A pair whose run raises a library error is ``None`` (counted as failed; see
    :func:`e_l2_or_inf`).
    """
    if not pairs:
        return []
    kw: dict[str, Any] = {"control_period": opt.control_period, "rtol": opt.rtol,
                          "torque_limit": np.asarray(limit, dtype=float)}
    x0s = []
    for c, _ in pairs:
        x0 = np.array(c.desired(0.0)[0], dtype=float)
        x0[: c.n_joints] += opt.initial_error
        x0s.append(x0)
    if len(pairs) > 1:
        try:
            return list(simulate_batch([p for _, p in pairs], [c for c, _ in pairs], t_final,
                                       np.array(x0s), **call_keywords(
                                           {**kw, "max_wall_time": opt.max_wall_time
                                            * len(pairs)})))
        except FjrPinError:
            pass  # fall back to single runs, which isolate the failing pair
    out: list[SimulationResult | None] = []
    for (c, p), x0 in zip(pairs, x0s, strict=True):
        try:
            out.append(simulate(p, c, t_final, x0=x0, **call_keywords(
                {**kw, "max_wall_time": opt.max_wall_time})))
        except FjrPinError:
            out.append(None)
    return out


def e_l2_or_inf(r: SimulationResult | None) -> float:
    """‖e‖₂ [rad·s^½] of a successful run; ∞ for a failed or missing one."""
    return r.metrics["e_l2"] if (r is not None and r.success) else math.inf


def run_case(robot_name: str, ref_name: str, opt: SuiteOptions) -> list[SuiteRow]:
    """Suite rows of every controller on one (robot, reference) pair.

    H∞ rows at their defaults, the baselines tuned on the nominal + ``tune_plants`` plants,
    all evaluated on the nominal + ``n_plants`` plants.
    """
    spec = SUITE_ROBOTS[robot_name]
    robot = spec.build()
    ref = references(spec, robot)[ref_name]
    lim = spec.torque_limit
    T = opt.t_final
    plants = [robot] + [robot.perturbed(opt.relative, seed=s) for s in range(opt.n_plants)]
    tune_set = plants[: 1 + opt.tune_plants]
    t_tune = opt.tune_t_final or T
    rows: list[SuiteRow] = []
    hinf: list[tuple[str, dict[str, Any]]] = [(DEFAULT_CONTROLLER, {})]
    hinf += [(f"H∞ d={d}", {"degree": d}) for d in opt.degrees]
    hinf.append(("H∞ scheduled (d=3)", {"schedule": "reference"}))
    built: list[tuple[str, HinfTrackingController | None, str]] = []
    for name, kw in hinf:
        deg = int(kw.get("degree", 3))
        if deg > 3 and robot.n_joints > opt.max_joints_high_degree:
            built.append((name, None, f"not run: degree {deg} on {robot.n_joints} joints "
                          f"exceeds the suite's compute budget (max_joints_high_degree = "
                          f"{opt.max_joints_high_degree})"))
            continue
        try:
            built.append((name, default_controller(robot, ref, lim, T, **kw), ""))
        except FjrPinError as exc:
            built.append((name, None, f"design failed: {exc}"))
    live = [c for _, c, _ in built if c is not None]
    res = evaluate([(c, p) for c in live for p in plants], T, opt, lim)
    per = {id(c): res[i * len(plants):(i + 1) * len(plants)] for i, c in enumerate(live)}
    for name, c, note in built:
        if c is None:
            rows.append(_not_run(robot_name, ref_name, name, len(plants), note))
            continue
        settings = f"γ = {c.gamma:.4g} (γ* = {c.gamma_star:.4g}), untuned defaults"
        rows.append(_summary(robot_name, ref_name, name, settings, per[id(c)], lim))
    for bname in opt.baselines:
        space = BASELINE_SPACES[bname]

        def objective(gs: list[Mapping[str, float]], space: Any = space) -> list[float]:
            ctrls: list[TrackingController | None] = []
            for g in gs:
                try:
                    ctrls.append(space.build(robot, ref, g, T))
                except FjrPinError:
                    ctrls.append(None)
            ok = [c for c in ctrls if c is not None]
            rr = evaluate([(c, p) for c in ok for p in tune_set], t_tune, opt, lim)
            vals, i = [], 0
            for c in ctrls:
                if c is None:
                    vals.append(math.inf)
                    continue
                vals.append(median_objective(
                    [e_l2_or_inf(r) for r in rr[i * len(tune_set):(i + 1) * len(tune_set)]]))
                i += 1
            return vals

        search = tune_gains(objective, space.ranges, points=opt.points, rounds=opt.rounds,
                            max_widen=opt.max_widen, start=space.defaults, vectorized=True)
        if not math.isfinite(search.value):
            rows.append(_not_run(robot_name, ref_name, bname, len(plants),
                                 "cannot track: every tuning run failed in the searched "
                                 "ranges"))
            continue
        tuned = space.build(robot, ref, search.gains, T)
        rows.append(_summary(robot_name, ref_name, bname, "tuned: " + search.describe(),
                             evaluate([(tuned, p) for p in plants], T, opt, lim), lim,
                             tuning=search))
    return rows


def run_suite(opt: SuiteOptions, executor: Executor | None = None,
              progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None) -> list[SuiteRow]:
    """All (robot, reference) cases; ``executor`` runs them in parallel (heaviest first)."""
    for r in opt.robots:
        if r not in SUITE_ROBOTS:
            raise ParameterError(f"unknown suite robot {r!r}; choose from {sorted(SUITE_ROBOTS)}")
    cases = [(r, f) for r in opt.robots for f in opt.references]
    cases.sort(key=lambda c: -len(SUITE_ROBOTS[c[0]].torque_limit))
    if executor is None:
        it = (run_case(r, f, opt) for r, f in cases)
        results = list(progress(it) if progress else it)
    else:
        futs = [executor.submit(run_case, r, f, opt) for r, f in cases]
        results = [f.result() for f in (progress(futs) if progress else futs)]
    order = {(r, f): i for i, (r, f) in enumerate((r, f) for r in opt.robots
                                                   for f in opt.references)}
    pairs = sorted(zip(cases, results, strict=True), key=lambda p: order[p[0]])
    return [row for _, rows in pairs for row in rows]


# ===================================================================== verdict
@dataclass(frozen=True)
class RobotVerdict:
    """The Done-means judgement for one robot.

    ``best`` / ``ratio`` / ``default_wins`` are against the competitors (the tuned
    baselines); ``best_variant`` is the best of the default's own untuned H∞ alternatives
    (other degrees, the scheduled design), shown for information.
    """

    robot: str
    scores: Mapping[str, float]
    best: str
    default_score: float
    ratio: float
    default_wins: bool
    best_variant: str = ""


def is_variant(controller: str, default: str = DEFAULT_CONTROLLER) -> bool:
    """True for the default's own untuned H∞ alternatives (rows named ``"H∞ …"``)."""
    return controller != default and controller.startswith("H∞ ")


def done_means(rows: Sequence[SuiteRow], default: str = DEFAULT_CONTROLLER
               ) -> tuple[list[RobotVerdict], bool, str]:
    r"""Judge the Done-means on suite rows.

    For each robot and controller the score is the geometric mean over the references of
    the median ‖e‖₂ (∞ if any is ∞).  The issue's criterion compares the default with "all
    controllers tuned on the same actuators": the tuned baselines, i.e. every row except
    the default's own untuned H∞ alternatives (:func:`is_variant`; they are reported as
    ``best_variant``).  The default wins a robot if its score is the lowest of those (ties
    within 1e-12 relative count as wins); ``ratio`` = default score / best competitor's.
    The target holds if the default wins on ≥ ⌈3/4⌉ of the robots and is within 1.5× on
    the rest (for four robots: 3 wins, the fourth ≤ 1.5×).

    Returns (per-robot verdicts, holds, one-line summary).
    """
    by: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        by.setdefault(r.robot, {}).setdefault(r.controller, []).append(r.e_l2_median)
    verdicts = []
    for robot, ctrls in by.items():
        if default not in ctrls:
            raise ParameterError(f"robot {robot!r} has no {default!r} row")
        scores = {}
        for c, v in ctrls.items():
            a = np.asarray(v, dtype=float)
            scores[c] = math.inf if not np.all(np.isfinite(a)) or np.any(a <= 0) else \
                float(np.exp(np.mean(np.log(a))))
        field_ = [c for c in scores if not is_variant(c, default)]
        best = min(field_, key=lambda c: (scores[c], c != default))
        variants = [c for c in scores if is_variant(c, default)]
        best_var = min(variants, key=lambda c: scores[c]) if variants else ""
        ds, bs = scores[default], scores[best]
        ratio = ds / bs if math.isfinite(ds) and bs > 0 else math.inf
        wins = ratio <= 1.0 + 1e-12
        verdicts.append(RobotVerdict(robot, scores, default if wins else best, ds, ratio, wins,
                                     best_var))
    n = len(verdicts)
    need = math.ceil(0.75 * n)
    n_win = sum(v.default_wins for v in verdicts)
    within = all(v.ratio <= 1.5 for v in verdicts)
    holds = n > 0 and n_win >= need and within
    summary = (f"default H∞ lowest of the tuned controllers on {n_win}/{n} robots (need "
               f"{need}); worst ratio to the best "
               f"{max((v.ratio for v in verdicts), default=math.nan):.3g} (need ≤ 1.5): "
               + ("holds" if holds else "does NOT hold"))
    return verdicts, holds, summary


# ===================================================================== report
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "∞" if v > 0 else "—"
        a = abs(v)
        return f"{v:.3e}" if a != 0 and (a < 1e-3 or a >= 1e5) else f"{v:.4g}"
    return str(v)


def markdown_table(rows: Sequence[SuiteRow], *, settings: bool = True) -> str:
    """The suite table in Markdown (one line per robot, reference and controller)."""
    header = list(SuiteRow.HEADER if settings else SuiteRow.HEADER[:-1])
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        cells = r.cells() if settings else r.cells()[:-1]
        out.append("| " + " | ".join(_fmt(c) for c in cells) + " |")
    return "\n".join(out)


def robot_table() -> str:
    """The robots' parameters, torque limits and mode frequencies at the mean pose."""
    lines = ["| robot | joints | parameters | √(k/J) [rad/s] | twist mode at q̄ [rad/s] |",
             "|---|---|---|---|---|"]
    for spec in SUITE_ROBOTS.values():
        r = spec.build()
        f = mode_frequencies(r, spec.mean_pose)
        lines.append(f"| {spec.name} | {r.n_joints} | {spec.parameters} | "
                     f"{f['motor'].min():.0f}–{f['motor'].max():.0f} | "
                     f"{f['twist'].min():.0f}–{f['twist'].max():.0f} |")
    return "\n".join(lines)


def write_report(out_dir: str | Path, opt: SuiteOptions, *, workers: int = 1
                 ) -> tuple[Path, list[SuiteRow]]:
    """Run the suite and write ``report.md`` and ``suite.csv`` into ``out_dir``.

    ``out_dir`` is written as a result folder (:func:`fjr_pin._io.result_folder`): it
    must be new, empty or an earlier result folder of fjr_pin's, and only files fjr_pin
    wrote there are replaced; an interrupted run leaves it as it was.
    """
    from fjr_pin._io import writing_folder

    with writing_folder(out_dir, "out_dir") as out:
        rows = _write_report(out, opt, workers)
    return Path(out_dir) / "report.md", rows


def _write_report(out: Path, opt: SuiteOptions, workers: int) -> list[SuiteRow]:
    """The body of :func:`write_report`, writing into the folder ``out``."""
    import csv
    import io
    from concurrent.futures import ProcessPoolExecutor

    from fjr_pin._io import atomic_write_text

    t0 = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            rows = run_suite(opt, executor=ex)
    else:
        rows = run_suite(opt)
    wall = time.perf_counter() - t0
    verdicts, holds, summary = done_means(rows)
    lines = [
        "# Tracking benchmark suite", "",
        f"Runs of {opt.t_final:g} s, 1 kHz zero-order hold, integrator rtol {opt.rtol:g}; "
        f"the nominal plant and {opt.n_plants} seeded ±{opt.relative:.0%} plants "
        f"(`robot.perturbed({opt.relative:g}, seed=s)`, s = 0…{opt.n_plants - 1}); initial "
        f"link error {opt.initial_error:g} rad on every joint; torque limits as below.  H∞ "
        "rows: `HinfTrackingController(robot, ref, ...)` at its defaults (untuned).  "
        f"Baselines tuned on the nominal plant and {opt.tune_plants} perturbed plant(s) "
        f"(runs of {opt.tune_t_final or opt.t_final:g} s) for the median ‖e‖₂: "
        f"{opt.points}-point log grids, {opt.rounds} round(s), ranges widened up to "
        f"{opt.max_widen}× (`fjr_pin.control.tuning`).  Medians and worst values are over "
        "all the plants; a failed run counts as ∞.  Wall time "
        f"{wall:.0f} s.", "",
        "## Robots", "", robot_table(), "",
        "## Done means", "",
        "Robot score = geometric mean over the references of the median ‖e‖₂.  The default "
        "is judged against the tuned controllers (the baselines); its own untuned H∞ "
        "alternatives are listed in the last column.", "",
        "| robot | default H∞ score | best tuned controller | its score | ratio | default "
        "lowest | best own H∞ variant (untuned) |",
        "|---|---|---|---|---|---|---|",
    ]
    for v in verdicts:
        var = (f"{v.best_variant} {_fmt(v.scores[v.best_variant])}" if v.best_variant
               else "—")
        lines.append(f"| {v.robot} | {_fmt(v.default_score)} | {v.best} | "
                     f"{_fmt(v.scores[v.best])} | {_fmt(v.ratio)} | "
                     f"{'yes' if v.default_wins else 'no'} | {var} |")
    lines += ["", f"**{summary}**", "", "## Table", "", markdown_table(rows), ""]
    body = "\n".join(lines) + "\n"
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(SuiteRow.HEADER)
    for r in rows:
        w.writerow(r.cells())
    atomic_write_text(out / "report.md", body)
    atomic_write_text(out / "suite.csv", buf.getvalue())
    return rows


@study_entry
def suite_study(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """``fjr-pin reproduce suite``: write the suite report and return its path.

    The full suite (:class:`SuiteOptions` defaults; up to two worker processes), or the
    tiny :meth:`SuiteOptions.quick` scale when ``options.reduced``.
    """
    quick = options is not None and options.reduced
    opt = SuiteOptions.quick() if quick else SuiteOptions()
    workers = 1 if quick else min(2, os.cpu_count() or 1)
    path, _ = write_report(out_dir, opt, workers=workers)
    return Path(path)
