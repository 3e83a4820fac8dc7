"""Held-out benchmark: the default H∞ controller against tuned baselines on random arms.

Arms
    ``arm00`` … from :mod:`fjr_pin.robot.random_arms` (spatial, 2–7 joints, harmonic
    drives k ∈ [3e3, 3e4] N·m/rad, J ∈ [0.05, 1] kg·m², a tool payload; the distribution
    is in that module's docstring).  Even indices form the ``tune`` half, for choosing
    rules and constants; odd ones the ``report`` half, touched only to report.  The
    catalogue's example-robot-data arms that the tracking suite does not use as they are
    (``CATALOGUE``: UR5, Panda, UR3, UR10, Kinova, xArm7, Z1, double pendulum) join the
    report half, with drives drawn from the same k, J distribution (seeded by the name).

Tasks, around the pose q_c = (0, 0.3, −0.3, 0.3, …) [rad]
    - ``sine``: q_d = q_c + 0.2 sin(1.0 t) + 0.1 sin(3.1 t + 0.5) on every joint;
    - ``move``: a rest-to-rest C⁴ move from q_c − 0.45 to q_c + 0.45 (0.9 rad) in 2 s,
      held at q_c − 0.45 for the first second and at q_c + 0.45 after t = 3 s;
    - ``hold``: q_d = q_c;
    - ``step``: q_d = q_c with a link-side torque step at t = 1 s of 20 % of each joint's
      torque limit.

Torque limits (:func:`torque_limit`)
    ū_j = max over i ≥ j of 2·max(max_t |u*_i(t)|, G_i) + 1 N·m, G_i the largest gravity
    torque of joint i over random poses: a drive sized to hold the arm in any pose and to
    give the task's feedforward, twice over, and no weaker than a drive it carries.

Conditions
    Every run starts at x*(0) + 0.05 rad on every link, with a 1 kHz zero-order hold.
    Plants: the nominal one plus ``--plants`` ±10 % plants
    (``robot.perturbed(0.1, seed=100 + s)``).

Controllers
    ``default H∞`` is ``HinfTrackingController(robot, ref, torque_limit=ū)``, as a user
    gets it.  Every baseline of ``--baselines`` (default: all of
    :data:`fjr_pin.control.BASELINE_SPACES`) is tuned per arm and task on the nominal
    plant by the project's protocol (:func:`fjr_pin.control.tune_gains`: log-spaced
    coordinate search of its gains, ranges widened while the optimum is on an edge).
    ``tuned H∞`` is the H∞ design tuned by the same protocol over its penalty knobs
    (:data:`HINF_KNOBS`: ``tracking_tolerance`` and ``design_error``).

Scores
    Per case (arm, task) and controller: the median ‖e‖₂ over all plants [rad·s^½] and the
    median tail error max |e| over the last 20 % of the run over the ±10 % plants [rad].
    Per arm: the score of a controller is the geometric mean over the tasks of its median
    ‖e‖₂; the ratio is its score over the best tuned baseline's score (the baseline with
    the lowest score on that arm); the tail is the geometric mean over the tasks of the
    median tail error.  The per-task ratio is the default's median ‖e‖₂ over the lowest
    baseline median of that task.  Per class of arms (2–3, 4–5, 6–7 joints, catalogue):
    the geometric mean of the default's ratios and the worst arm.

Checks (printed as PASS/FAIL for each half)
    1. default ratio ≤ 1.0 on at least 80 % of the arms;
    2. default ratio ≤ 1.25 on every arm;
    3. default tail ≤ the best baseline's tail on at least 80 % of the arms;
    4. no (arm, task) with a per-task ratio above 1.5;
    5. tuned H∞: geometric mean of its ratios over the arms ≤ 0.8.

Output
    Per-case lines as they finish (with the CPU time of the case and the time left), the
    per-arm table, the class table and the checks; a JSON result file (``--out``,
    rewritten atomically after every case) that ``--resume`` continues and
    ``benchmarks/heldout_table.py`` turns into the README and docs table; with
    ``--record``, the per-arm rows in ``benchmarks/history.jsonl`` for the performance
    page.

Run::

    python benchmarks/heldout_arms.py --quick                        # a few minutes
    python benchmarks/heldout_arms.py --half tune --jobs 2           # the tune half
    python benchmarks/heldout_arms.py --half report --jobs 2 --record --resume

An estimate of the run's CPU time is printed before it starts (:func:`estimate_cpu`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

import fjr_pin as fp
from fjr_pin.control import BASELINE_SPACES, HinfTrackingController, tune_gains
from fjr_pin.control.auto_penalty import DESIGN_ERROR, TRACKING_TOLERANCE
from fjr_pin.exceptions import FjrPinError
from fjr_pin.robot.random_arms import random_arm

sys.path.insert(0, str(Path(__file__).resolve().parent))

TASKS = ("sine", "move", "hold", "step")
BASELINES = tuple(BASELINE_SPACES)
DEFAULT, TUNED = "default H∞", "tuned H∞"
#: the catalogue's example-robot-data arms of the report half
CATALOGUE = ("ur5", "panda", "ur3", "ur10", "kinova", "xarm7", "z1", "double_pendulum")
#: the tuned H∞ design's knobs and their initial search ranges (the auto penalty's
#: tolerated tracking error e [rad] and design initial error e₀ [rad])
HINF_KNOBS: dict[str, tuple[float, float]] = {"tracking_tolerance": (2e-3, 5e-2),
                                              "design_error": (0.01, 0.25)}
INITIAL_ERROR = 0.05  # [rad] on every link
PERIOD = 1e-3  # [s]
RESULT_SCHEMA = 1
RESULTS = Path(__file__).resolve().parent / "results"


@dataclass(frozen=True)
class Case:
    """One (arm, task) case of the benchmark and the settings that decide its numbers."""

    arm: str            # "arm07" or a catalogue name
    task: str
    t_final: float
    plants: int
    points: int
    rounds: int
    baselines: tuple[str, ...]
    tuned_hinf: bool

    @property
    def key(self) -> str:
        """A text that names the case and its settings (what ``--resume`` matches)."""
        return json.dumps(asdict(self), sort_keys=True)


# ----------------------------------------------------------------------------- set-up
def arm_names(count: int) -> list[str]:
    """``arm00`` … ``arm<count − 1>``."""
    return [f"arm{i:02d}" for i in range(count)]


def arm_half(arm: str) -> str:
    """The half of an arm name: random arms by index parity, catalogue arms ``report``."""
    return random_arm(int(arm[3:])).half if arm.startswith("arm") else "report"


def build_robot(arm: str) -> tuple[fp.FlexibleJointRobot, str]:
    """The robot of an arm name and its half."""
    if arm.startswith("arm"):
        a = random_arm(int(arm[3:]))
        return a.robot(), a.half
    rng = np.random.default_rng(zlib.crc32(arm.encode()))  # a catalogue arm: drawn drives
    n = fp.load_robot(arm, stiffness=1e4, motor_inertia=0.3).n_joints
    k = np.exp(rng.uniform(np.log(3e3), np.log(3e4), n))
    J = np.exp(rng.uniform(np.log(0.05), np.log(1.0), n))
    return fp.load_robot(arm, stiffness=k, motor_inertia=J), "report"


def arm_class(arm: str, n: int) -> str:
    """The class of an arm for the per-class scores."""
    if not arm.startswith("arm"):
        return "catalogue arms"
    return "2–3 joints" if n <= 3 else "4–5 joints" if n <= 5 else "6–7 joints"


def reference(task: str, n: int) -> fp.Reference:
    """The task's link reference for an n-joint arm."""
    qc = np.array([0.0] + [0.3 * (-1) ** j for j in range(n - 1)])
    if task == "sine":
        return (fp.Sinusoid(np.full(n, 0.2), 1.0, offset=qc)
                + fp.Sinusoid(np.full(n, 0.1), 3.1, phase=0.5))
    if task == "move":
        return fp.PointToPoint(qc - 0.45, qc + 0.45, 2.0, t_start=1.0)
    return fp.Constant(qc)


def torque_limit(robot: fp.FlexibleJointRobot, ref: fp.Reference, t_final: float
                 ) -> np.ndarray:
    """ū_j = max_{i ≥ j} (2·max(max_t |u*_i(t)|, G_i) + 1 N·m).

    G_i = max |g_i(q)| over 64 random poses (uniform in [−π, π] per joint): a drive is
    sized to hold the arm against gravity in any pose, and to give the task's feedforward,
    twice over; and, as in industrial arms, no drive is weaker than one it carries (the
    maximum over the joints after it), so a base yaw that gravity does not load gets the
    shoulder's rating.
    """
    inv = fp.InverseDynamics(robot)
    _, us = inv.feedforward(ref, np.linspace(0.0, t_final, 401))
    n = robot.n_joints
    poses = np.random.default_rng(0).uniform(-np.pi, np.pi, (64, n))
    grav = np.max([np.abs(robot.nonlinear_effects(q, np.zeros(n))) for q in poses], axis=0)
    own = 2.0 * np.maximum(np.max(np.abs(us), axis=0), grav) + 1.0
    return np.maximum.accumulate(own[::-1])[::-1]


# ----------------------------------------------------------------------------- runs
def run(plant: fp.FlexibleJointRobot, ctrl: Any, task: str, t_final: float,
        limit: np.ndarray) -> tuple[float, float]:
    """(‖e‖₂ [rad·s^½], tail max |e| [rad]) of one closed loop; (inf, inf) if it fails."""
    n = plant.n_joints
    x0 = np.array(ctrl.desired(0.0)[0], dtype=float)
    x0[:n] += INITIAL_ERROR
    dist: Callable[[float], np.ndarray] | None = None
    if task == "step":
        w = np.concatenate([0.2 * limit, np.zeros(n)])

        def dist(t: float) -> np.ndarray:
            return w if t >= 1.0 else np.zeros(2 * n)
    try:
        res = fp.simulate(plant, ctrl, t_final, x0=x0, disturbance=dist,
                          options=fp.SimulationOptions(control_period=PERIOD,
                                                       torque_limit=limit, rtol=1e-6))
    except (FjrPinError, ArithmeticError, ValueError, np.linalg.LinAlgError):
        return math.inf, math.inf  # a loop that fails counts as ∞
    if not res.success:
        return math.inf, math.inf
    e = np.asarray(res.e)
    if not np.all(np.isfinite(e)):
        return math.inf, math.inf
    tail = np.asarray(res.t) >= 0.8 * t_final
    return float(res.metrics["e_l2"]), float(np.max(np.abs(e[tail])))


def hinf_builder(limit: np.ndarray) -> Callable[..., Any]:
    """``build(robot, ref, gains, horizon)`` of the tuned H∞ design (knobs :data:`HINF_KNOBS`)."""
    def build(robot: fp.FlexibleJointRobot, ref: fp.Reference, g: Mapping[str, float],
              horizon: float | None) -> Any:
        return HinfTrackingController(robot, ref, torque_limit=limit, progress=False,
                                      tracking_tolerance=g["tracking_tolerance"],
                                      design_error=g["design_error"])
    return build


def _tuned(case: Case, robot: fp.FlexibleJointRobot, ref: fp.Reference, limit: np.ndarray,
           build: Callable[..., Any], ranges: Mapping[str, tuple[float, float]],
           start: Mapping[str, float]) -> tuple[Any, dict[str, Any]]:
    """Tune one family on the nominal plant: (its controller or None, a record)."""
    def objective(g: Mapping[str, float]) -> float:
        try:
            c = build(robot, ref, g, case.t_final)
        except (FjrPinError, np.linalg.LinAlgError):
            return math.inf
        return run(robot, c, case.task, case.t_final, limit)[0]

    search = tune_gains(objective, ranges, points=case.points, rounds=case.rounds,
                        max_widen=1, start=start)
    rec: dict[str, Any] = {"gains": dict(search.gains), "at_edge": dict(search.at_edge),
                           "evaluations": len(search.evaluations)}
    try:
        return build(robot, ref, search.gains, case.t_final), rec
    except (FjrPinError, np.linalg.LinAlgError) as exc:
        rec["error"] = str(exc)[:200]
        return None, rec


def run_case(case: Case) -> dict[str, Any]:
    """Tune the baselines (and the tuned H∞) on the nominal plant, then score every
    controller on all plants: the case's record for the result file."""
    t0 = time.process_time()
    robot, half = build_robot(case.arm)
    ref = reference(case.task, robot.n_joints)
    limit = torque_limit(robot, ref, case.t_final)
    plants = [robot] + [robot.perturbed(0.1, seed=100 + s) for s in range(case.plants)]
    ctrls: dict[str, Any] = {}
    recs: dict[str, dict[str, Any]] = {}
    try:
        ctrls[DEFAULT] = HinfTrackingController(robot, ref, torque_limit=limit, progress=False)
        recs[DEFAULT] = {}
    except (FjrPinError, np.linalg.LinAlgError) as exc:
        ctrls[DEFAULT], recs[DEFAULT] = None, {"error": str(exc)[:200]}
    if case.tuned_hinf:
        ctrls[TUNED], recs[TUNED] = _tuned(
            case, robot, ref, limit, hinf_builder(limit), HINF_KNOBS,
            {"tracking_tolerance": TRACKING_TOLERANCE, "design_error": DESIGN_ERROR})
    for name in case.baselines:
        space = BASELINE_SPACES[name]
        ctrls[name], recs[name] = _tuned(case, robot, ref, limit, space.build, space.ranges,
                                         space.defaults)
    for name, c in ctrls.items():
        vals = [run(p, c, case.task, case.t_final, limit) if c is not None
                else (math.inf, math.inf) for p in plants]
        recs[name]["e_l2"] = [v[0] for v in vals]
        recs[name]["tail"] = [v[1] for v in vals]
    return {"key": case.key, "arm": case.arm, "half": half, "n": robot.n_joints,
            "class": arm_class(case.arm, robot.n_joints), "task": case.task,
            "torque_limit": [float(v) for v in limit], "controllers": recs,
            "cpu_s": time.process_time() - t0}


# ----------------------------------------------------------------------------- cost
#: CPU cost model of :func:`estimate_cpu`, measured on the machine of the project's
#: benchmarks and scaled by the pin.aba time of this run: [s] per simulated second of a
#: baseline loop, of an H∞ loop per joint², of one H∞ design per joint, and the pin.aba
#: CPU time [s] of ``random_arm(0)`` on that machine.
COST_BASELINE_SIM, COST_HINF_SIM, COST_HINF_DESIGN, COST_ABA = 0.06, 0.032, 0.22, 1.0e-6


def _evaluations(m: int, points: int, rounds: int) -> int:
    """About how many evaluations a search of m gains makes (first sweep, refinements,
    a widening on one edge)."""
    return m * (points + (rounds - 1) * (points - 2) + (points - 1) // 2)


def estimate_cpu(case: Case, n: int, speed: float = 1.0) -> float:
    """Estimated CPU time [s] of one case on an n-joint arm (``speed``: this machine's
    pin.aba time over the cost model's)."""
    sims = (1 + case.plants) * case.t_final
    base = sum(_evaluations(len(BASELINE_SPACES[b].ranges), case.points, case.rounds)
               * case.t_final + sims for b in case.baselines) * COST_BASELINE_SIM
    hinf_runs = 1 + (_evaluations(len(HINF_KNOBS), case.points, case.rounds)
                     if case.tuned_hinf else 0)
    hinf = (COST_HINF_SIM * n * n * (sims * (1 + case.tuned_hinf)
                                      + (hinf_runs - 1) * case.t_final)
            + COST_HINF_DESIGN * n * hinf_runs)
    return speed * (base + hinf)


def machine_speed() -> float:
    """This machine's pin.aba CPU time on ``random_arm(0)`` over :data:`COST_ABA`."""
    from _util import aba_seconds

    return aba_seconds(random_arm(0).robot().model, reps=1000, rounds=3,
                       clock=time.process_time) / COST_ABA


# ----------------------------------------------------------------------------- summary
def gmean(values: Sequence[float]) -> float:
    """Geometric mean (inf if any value is not finite and positive; nan if empty)."""
    if not values:
        return math.nan
    if any(not math.isfinite(v) or v <= 0 for v in values):
        return math.inf
    return float(math.exp(sum(math.log(v) for v in values) / len(values)))


def _ratio(a: float, b: float) -> float:
    if math.isfinite(b) and b > 0:
        return a / b
    return math.nan if not math.isfinite(a) else 0.0


def case_figures(rec: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """{controller: (median ‖e‖₂ over all plants, median tail over the ±10 % plants)}."""
    out = {}
    for name, c in rec["controllers"].items():
        e, tail = c["e_l2"], c["tail"]
        perturbed = tail[1:] or tail
        out[name] = (float(np.median(e)), float(np.median(perturbed)))
    return out


def summarise(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per-arm scores, per-class scores and the checks of every half present."""
    arms: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        arms.setdefault(r["arm"], []).append(r)
    per_arm = []
    for arm, rs in arms.items():
        figs = [case_figures(r) for r in rs]
        names = list(figs[0])
        score = {m: gmean([f[m][0] for f in figs]) for m in names}
        tail = {m: gmean([f[m][1] for f in figs]) for m in names}
        bases = [m for m in names if m in BASELINE_SPACES]
        best = min(bases, key=lambda m: score[m]) if bases else None
        row: dict[str, Any] = {"arm": arm, "half": rs[0]["half"], "n": rs[0]["n"],
                               "class": rs[0]["class"], "tasks": [r["task"] for r in rs],
                               "score": score, "tail": tail, "best baseline": best}
        if best is not None:
            row["ratio"] = {m: _ratio(score[m], score[best]) for m in (DEFAULT, TUNED)
                            if m in score}
            row["tail ratio"] = _ratio(tail[DEFAULT], tail[best])
            row["task ratio"] = {
                r["task"]: _ratio(f[DEFAULT][0], min(f[m][0] for m in bases))
                for r, f in zip(rs, figs, strict=True)}
        per_arm.append(row)
    halves = {}
    for half in ("tune", "report"):
        rows = [a for a in per_arm if a["half"] == half and "ratio" in a]
        if rows:
            halves[half] = half_summary(rows)
    return {"arms": per_arm, "halves": halves}


def half_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Classes, worst arm and the checks over the arms of one half."""
    ratio = np.array([a["ratio"][DEFAULT] for a in rows], dtype=float)
    ratio = np.where(np.isnan(ratio), np.inf, ratio)
    tail_ok = np.array([a["tail ratio"] <= 1.0 for a in rows])
    task_ratios = [(a["arm"], t, v) for a in rows for t, v in a["task ratio"].items()]
    worst_task = max(task_ratios, key=lambda x: (math.inf if math.isnan(x[2]) else x[2]))
    worst = rows[int(np.argmax(ratio))]
    classes = {}
    for cls in sorted({a["class"] for a in rows}):
        sel = [a for a in rows if a["class"] == cls]
        r = [a["ratio"][DEFAULT] for a in sel]
        w = max(sel, key=lambda a: a["ratio"][DEFAULT])
        classes[cls] = {
            "arms": len(sel), "score": gmean(r),
            "tuned": gmean([a["ratio"][TUNED] for a in sel]) if all(
                TUNED in a["ratio"] for a in sel) else math.nan,
            "share <= 1": float(np.mean(np.array(r) <= 1.0)), "worst arm": w["arm"],
            "worst": w["ratio"][DEFAULT],
            "tail": gmean([a["tail"][DEFAULT] for a in sel]),
            "tail best": gmean([a["tail"][a["best baseline"]] for a in sel]),
            "tail no larger": float(np.mean([a["tail ratio"] <= 1.0 for a in sel]))}
    tuned = [a["ratio"][TUNED] for a in rows if TUNED in a["ratio"]]
    tuned_g = gmean(tuned) if len(tuned) == len(rows) else math.nan
    checks = {
        "default ≤ 1.0× the best tuned baseline on ≥ 80 % of the arms":
            (bool(np.mean(ratio <= 1.0) >= 0.8), f"{np.mean(ratio <= 1.0):.0%}"),
        "default ≤ 1.25× on every arm":
            (bool(np.all(ratio <= 1.25)), f"worst {worst['arm']} {np.max(ratio):.3g}×"),
        "tail error under ±10 % no larger on ≥ 80 % of the arms":
            (bool(np.mean(tail_ok) >= 0.8), f"{np.mean(tail_ok):.0%}"),
        "no task worse than 1.5×":
            (bool(worst_task[2] <= 1.5),
             f"worst {worst_task[0]} {worst_task[1]} {worst_task[2]:.3g}×"),
        "tuned H∞ ≤ 0.8× the best tuned baseline (geometric mean over the arms)":
            (bool(tuned_g <= 0.8), f"{tuned_g:.3g}×" if tuned else "not run"),
    }
    return {"arms": len(rows), "classes": classes, "worst arm": worst["arm"],
            "worst ratio": float(np.max(ratio)), "share <= 1": float(np.mean(ratio <= 1.0)),
            "share <= 1.25": float(np.mean(ratio <= 1.25)),
            "tail no larger": float(np.mean(tail_ok)), "tuned H∞": tuned_g,
            "worst task": list(worst_task),
            "checks": {k: {"pass": v[0], "value": v[1]} for k, v in checks.items()}}


# ----------------------------------------------------------------------------- output
def case_line(r: dict[str, Any]) -> str:
    """One finished case: the median ‖e‖₂ of each controller."""
    figs = case_figures(r)
    vals = "  ".join(f"{m} {v[0]:.3g}" for m, v in figs.items())
    return f"{r['arm']} {r['task']:<4} {vals}  ({r['cpu_s']:.0f} s CPU)"


def print_summary(summary: dict[str, Any]) -> None:
    """The per-arm table, the class tables and the checks."""
    arms = summary["arms"]
    if not arms:
        return
    names = list(arms[0]["score"])
    print("\nper arm: score = geometric mean over the tasks of the median ‖e‖₂ [rad·s^½]; "
          "ratio = score / best tuned baseline's; tail = geometric mean over the tasks of "
          "the median max |e| of the last 20 % over the ±10 % plants [rad]")
    short = {m: m.replace("linear H∞ (tuned weight)", "linear H∞") for m in names}
    print(f"{'arm':<16} {'half':<6} {'n':>1} " + " ".join(f"{short[m]:>13}" for m in names)
          + f" {'best':>13} {'ratio':>6} {'tuned':>6} {'tail def':>9} {'tail best':>9}")
    for a in arms:
        r = a.get("ratio", {})
        best = a["best baseline"]
        print(f"{a['arm']:<16} {a['half']:<6} {a['n']:>1} "
              + " ".join(f"{a['score'][m]:>13.4g}" for m in names)
              + f" {short.get(best, '—'):>13} {r.get(DEFAULT, math.nan):>6.3g}"
              f" {r.get(TUNED, math.nan):>6.3g} {a['tail'][DEFAULT]:>9.3g}"
              f" {a['tail'][best] if best else math.nan:>9.3g}")
    for half, h in summary["halves"].items():
        print(f"\n{half} half, {h['arms']} arms: default / best tuned baseline per class")
        print(f"{'class':<15} {'arms':>4} {'score':>6} {'tuned':>6} {'<= 1':>5} "
              f"{'worst arm':>16} {'worst':>6} {'tail def':>9} {'tail best':>9}")
        for cls, c in h["classes"].items():
            print(f"{cls:<15} {c['arms']:>4} {c['score']:>6.3g} {c['tuned']:>6.3g} "
                  f"{c['share <= 1']:>5.0%} {c['worst arm']:>16} {c['worst']:>6.3g} "
                  f"{c['tail']:>9.3g} {c['tail best']:>9.3g}")
        for name, chk in h["checks"].items():
            print(f"  {'PASS' if chk['pass'] else 'FAIL'}  {name}: {chk['value']}")


def write_result(path: Path, config: dict[str, Any], records: Sequence[dict[str, Any]]
                 ) -> None:
    """The result file: settings, every case record and the summary (atomic rewrite)."""
    from fjr_pin._io import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"schema": RESULT_SCHEMA, "benchmark": "heldout_arms", "config": config,
           "cases": list(records), "summary": summarise(records)}
    atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True, default=float,
                                       allow_nan=True) + "\n")


def read_result(path: Path) -> dict[str, Any]:
    """A result file written by :func:`write_result` (checked schema)."""
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    if doc.get("schema") != RESULT_SCHEMA or doc.get("benchmark") != "heldout_arms":
        raise SystemExit(f"{path} is not a heldout_arms result file (schema "
                         f"{RESULT_SCHEMA}); run benchmarks/heldout_arms.py --out {path}")
    return doc


def history_rows(summary: dict[str, Any], config: dict[str, Any]) -> list[dict[str, Any]]:
    """The per-arm and per-half rows that ``--record`` appends to the history."""
    rows: list[dict[str, Any]] = []
    for a in summary["arms"]:
        if "ratio" not in a:
            continue
        rows.append({"case": f"{a['arm']} ({a['n']} joints, {a['half']} half)",
                     "ratio default": a["ratio"][DEFAULT],
                     "ratio tuned H∞": a["ratio"].get(TUNED, math.nan),
                     "best baseline": a["best baseline"],
                     "tail default [rad]": a["tail"][DEFAULT],
                     "tail best [rad]": a["tail"][a["best baseline"]],
                     "tasks": len(a["tasks"]), "t_final [s]": config["t_final"],
                     "plants": config["plants"] + 1})
    for half, h in summary["halves"].items():
        rows.append({"case": f"{half} half ({h['arms']} arms)",
                     "share <= 1": h["share <= 1"], "worst arm": h["worst arm"],
                     "worst ratio": h["worst ratio"], "tail no larger": h["tail no larger"],
                     "tuned H∞": h["tuned H∞"], "t_final [s]": config["t_final"],
                     "plants": config["plants"] + 1})
    return rows


# ----------------------------------------------------------------------------- main
def parse_arms(text: str | None, half: str, catalogue: bool, default_count: int
               ) -> list[str]:
    """The arm names of ``--arms`` (a count of random arms, or names separated by commas)
    restricted to ``half``, plus the catalogue arms in the report half."""
    if text is not None and not text.strip().isdigit():
        names = [s.strip() for s in text.split(",") if s.strip()]
        bad = [s for s in names if not (s in CATALOGUE or (
            s.startswith("arm") and s[3:].isdigit()))]
        if bad:
            raise SystemExit(f"--arms: unknown arm {bad[0]!r}; give a count, arm<i> or one "
                             f"of {', '.join(CATALOGUE)}")
        return [s for s in names if half == "both" or arm_half(s) == half]
    count = default_count if text is None else int(text)
    arms = [a for a in arm_names(count) if half == "both" or arm_half(a) == half]
    if catalogue and half != "tune":
        arms += list(CATALOGUE)
    return arms


def main(argv: list[str] | None = None) -> int:
    """Parse the options, run the cases (``--jobs`` processes), print and write the results."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--half", choices=["tune", "report", "both"], default="both",
                    help="which half of the arms (the catalogue arms are in 'report')")
    ap.add_argument("--arms", default=None,
                    help="a count N (random arms 0 … N − 1, default 30) or names "
                         "separated by commas (arm03,ur5)")
    ap.add_argument("--tasks", default=",".join(TASKS), help="tasks separated by commas")
    ap.add_argument("--quick", action="store_true",
                    help="4 arms, tasks sine and step, 2 s, one ±10 %% plant, two baselines, "
                         "a coarse search, no catalogue arms")
    ap.add_argument("--t-final", type=float, default=10.0, help="run length [s]")
    ap.add_argument("--plants", type=int, default=5, help="±10 %% plants besides the nominal")
    ap.add_argument("--baselines", default=",".join(BASELINES),
                    help="tuned baselines separated by commas (names of BASELINE_SPACES)")
    ap.add_argument("--no-tuned-hinf", action="store_true", help="skip the tuned H∞ row")
    ap.add_argument("--no-catalogue", action="store_true",
                    help="leave out the catalogue arms of the report half")
    ap.add_argument("--points", type=int, default=4, help="grid points per gain sweep")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of the coordinate search")
    ap.add_argument("--jobs", "--workers", type=int, default=1, dest="jobs",
                    help="processes running cases in parallel")
    ap.add_argument("--out", type=Path, default=None,
                    help="result file (JSON, rewritten after every case; default "
                         "benchmarks/results/heldout_<half>[_quick].json)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the cases of --out that have the same settings")
    ap.add_argument("--estimate", action="store_true",
                    help="print the time estimate and stop")
    ap.add_argument("--record", action="store_true",
                    help="append the per-arm rows to benchmarks/history.jsonl")
    a = ap.parse_args(argv)
    if a.out is None:
        a.out = RESULTS / f"heldout_{a.half}{'_quick' if a.quick else ''}.json"
    tasks = tuple(s.strip() for s in a.tasks.split(",") if s.strip())
    baselines = tuple(s.strip() for s in a.baselines.split(",") if s.strip())
    default_count = 30
    if a.quick:
        default_count, a.t_final, a.plants, a.points, a.rounds = 4, 2.0, 1, 3, 1
        if a.tasks == ",".join(TASKS):
            tasks = ("sine", "step")
        if a.baselines == ",".join(BASELINES):
            baselines = ("motor PD", "SP composite")
    for t in tasks:
        if t not in TASKS:
            raise SystemExit(f"--tasks: unknown task {t!r}; choose from {', '.join(TASKS)}")
    for b in baselines:
        if b not in BASELINE_SPACES:
            raise SystemExit(f"--baselines: unknown baseline {b!r}; choose from "
                             f"{', '.join(BASELINE_SPACES)}")
    if a.jobs < 1:
        raise SystemExit(f"--jobs must be >= 1, got {a.jobs}")
    arms = parse_arms(a.arms, a.half, not (a.no_catalogue or a.quick), default_count)
    cases = [Case(arm, t, a.t_final, a.plants, a.points, a.rounds, baselines,
                  not a.no_tuned_hinf) for arm in arms for t in tasks]
    config = {"half": a.half, "arms": arms, "tasks": list(tasks), "t_final": a.t_final,
              "plants": a.plants, "baselines": list(baselines),
              "tuned_hinf": not a.no_tuned_hinf, "points": a.points, "rounds": a.rounds,
              "quick": a.quick}
    done: dict[str, dict[str, Any]] = {}
    if a.resume and a.out.exists():
        keys = {c.key for c in cases}
        done = {r["key"]: r for r in read_result(a.out)["cases"] if r["key"] in keys}
    todo = [c for c in cases if c.key not in done]
    speed = machine_speed()
    joints = {arm: build_robot(arm)[0].n_joints for arm in arms}
    est = {c.key: estimate_cpu(c, joints[c.arm], speed) for c in todo}
    total = sum(est.values())
    print(f"{len(cases)} cases ({len(arms)} arms x {len(tasks)} tasks), {a.t_final:g} s, "
          f"nominal + {a.plants} plants, baselines {', '.join(baselines)}"
          f"{'' if a.no_tuned_hinf else ' + tuned H∞'}; {len(done)} kept from {a.out}; "
          f"estimated {total / 3600:.2f} h CPU, {total / 3600 / a.jobs:.2f} h wall on "
          f"{a.jobs} process(es) with the cores to themselves", flush=True)
    if a.estimate:
        return 0
    records = list(done.values())
    t0 = time.perf_counter()
    spent_est = 0.0
    failed: list[str] = []

    def finished(r: dict[str, Any]) -> None:
        nonlocal spent_est
        records.append(r)
        spent_est += est[r["key"]]
        write_result(a.out, config, records)
        wall = time.perf_counter() - t0
        left = (total - spent_est) * wall / max(spent_est, 1e-9)
        print(f"  [{len(records)}/{len(cases)}] {case_line(r)}; {wall / 60:.1f} min, "
              f"about {left / 60:.0f} min left", flush=True)

    if a.jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(a.jobs) as pool:
            futures = {pool.submit(run_case, c): c for c in
                       sorted(todo, key=lambda c: -est[c.key])}
            for fut in as_completed(futures):
                try:
                    finished(fut.result())
                except Exception as exc:  # noqa: BLE001 - reported; --resume redoes it
                    c = futures[fut]
                    failed.append(f"{c.arm} {c.task}: {type(exc).__name__}: {exc}")
                    print(f"  case {failed[-1]}; --resume runs it again", flush=True)
    else:
        for c in todo:
            try:
                finished(run_case(c))
            except Exception as exc:  # noqa: BLE001 - reported; --resume redoes it
                failed.append(f"{c.arm} {c.task}: {type(exc).__name__}: {exc}")
                print(f"  case {failed[-1]}; --resume runs it again", flush=True)
    order = {c.key: i for i, c in enumerate(cases)}
    records.sort(key=lambda r: order.get(r["key"], len(order)))
    write_result(a.out, config, records)
    summary = summarise(records)
    print_summary(summary)
    print(f"\nresult file {a.out}; wall {time.perf_counter() - t0:.0f} s, CPU of the cases "
          f"{sum(r['cpu_s'] for r in records):.0f} s (estimated {total:.0f} s)")
    if failed:
        print(f"{len(failed)} case(s) failed and are not in the result file")
    if a.record:
        from _util import append_history

        append_history("heldout_arms" + ("_quick" if a.quick else ""),
                       history_rows(summary, config), calibration={})
        print("appended to benchmarks/history.jsonl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
