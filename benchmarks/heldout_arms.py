"""Held-out benchmark: the default H∞ controller against tuned baselines on random arms.

The arms come from :mod:`fjr_pin.robot.random_arms` (spatial, 2–7 joints, harmonic drives
k ∈ [3e3, 3e4] N·m/rad, J ∈ [0.05, 1] kg·m², a tool payload; the distribution is in that
module's docstring).  Even indices form the ``tune`` half, for choosing rules and
constants; odd ones the ``report`` half, touched only to report.  ``--catalogue`` adds the
UR5 and the Panda (with the same drive distribution) to the report half.

Tasks, around the pose q_c = (0, 0.3, −0.3, 0.3, …) [rad]:

- ``sine``: q_d = q_c + 0.2 sin(1.0 t) + 0.1 sin(3.1 t + 0.5) on every joint;
- ``move``: a rest-to-rest C⁴ move from q_c − 0.45 to q_c + 0.45 (0.9 rad) in 2 s,
  starting at t = 1 s, then a hold;
- ``hold``: q_d = q_c;
- ``step``: q_d = q_c with a link-side torque step at t = 1 s of 20 % of each joint's
  torque limit.

Torque limits: ū_j = max over i ≥ j of 2·max(max_t |u*_i(t)|, G_i) + 1 N·m, G_i the
largest gravity torque of joint i over random poses (a drive sized to hold the arm in any
pose and to give the task's feedforward, twice over, and no weaker than a drive it
carries; see :func:`torque_limit`).  Every run starts at
x*(0) + 0.05 rad on every link, with a 1 kHz hold.  Plants: the nominal one plus
``--plants`` ±10 % plants (seeds 100, 101, …).

Controllers: the default ``HinfTrackingController(robot, ref)``; ``MotorPD`` and
``SPComposite``, each tuned per arm and task on the nominal plant by the project's
tuning protocol (:func:`fjr_pin.control.tune_gains` over ``BASELINE_SPACES``).

Printed: per arm, the score of each controller (geometric mean over the tasks of the
median ‖e‖₂ over the plants [rad·s^½]), the ratio of the default to the best baseline,
and the median tail error (max |e| over the last 20 % of the run); then, per half, the
share of arms with ratio ≤ 1.0 and ≤ 1.25.

Run: ``python benchmarks/heldout_arms.py [--quick] [--arms 30] [--half report]
[--t-final 10] [--plants 5] [--workers 2] [--catalogue]``.  The full run is hours of CPU
on two cores; ``--quick`` (4 arms, 2 tasks, 2 s, one perturbed plant, a coarse search)
takes a few minutes.
"""

from __future__ import annotations

import argparse
import math
import time
import zlib
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

import fjr_pin as fp
from fjr_pin.control import BASELINE_SPACES, HinfTrackingController, tune_gains
from fjr_pin.exceptions import FjrPinError
from fjr_pin.robot.random_arms import random_arm

TASKS = ("sine", "move", "hold", "step")
BASELINES = ("motor PD", "SP composite")
INITIAL_ERROR = 0.05  # [rad] on every link
PERIOD = 1e-3  # [s]


@dataclass(frozen=True)
class Case:
    """One (arm, task) case of the benchmark."""

    arm: str            # "arm07" or a catalogue name
    task: str
    t_final: float
    plants: int
    points: int
    rounds: int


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


def run(plant: fp.FlexibleJointRobot, ctrl: Any, task: str, t_final: float,
        limit: np.ndarray) -> tuple[float, float]:
    """(‖e‖₂, tail max |e|) of one closed loop; (inf, inf) if it fails."""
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
    except FjrPinError:
        return math.inf, math.inf
    if not res.success:
        return math.inf, math.inf
    e = np.asarray(res.e)
    tail = np.asarray(res.t) >= 0.8 * t_final
    return float(res.metrics["e_l2"]), float(np.max(np.abs(e[tail])))


def run_case(case: Case) -> dict[str, Any]:
    """Tune the baselines on the nominal plant, then score every controller on all plants."""
    t0 = time.process_time()
    robot, half = build_robot(case.arm)
    ref = reference(case.task, robot.n_joints)
    limit = torque_limit(robot, ref, case.t_final)
    plants = [robot] + [robot.perturbed(0.1, seed=100 + s) for s in range(case.plants)]
    ctrls: dict[str, Any] = {}
    gains: dict[str, Mapping[str, float]] = {}
    try:
        ctrls["default H∞"] = HinfTrackingController(robot, ref, torque_limit=limit,
                                                     progress=False)
    except FjrPinError as exc:
        ctrls["default H∞"] = None
        gains["default H∞"] = {"error": str(exc)[:80]}  # type: ignore[dict-item]
    for name in BASELINES:
        space = BASELINE_SPACES[name]

        def objective(g: Mapping[str, float], space: Any = space) -> float:
            try:
                c = space.build(robot, ref, g, case.t_final)
            except FjrPinError:
                return math.inf
            return run(robot, c, case.task, case.t_final, limit)[0]

        search = tune_gains(objective, space.ranges, points=case.points, rounds=case.rounds,
                            max_widen=1, start=space.defaults)
        gains[name] = dict(search.gains)
        ctrls[name] = space.build(robot, ref, search.gains, case.t_final)
    out: dict[str, Any] = {"arm": case.arm, "half": half, "n": robot.n_joints,
                           "task": case.task, "gains": gains}
    for name, c in ctrls.items():
        vals = [run(p, c, case.task, case.t_final, limit) if c is not None
                else (math.inf, math.inf) for p in plants]
        out[name] = (float(np.median([v[0] for v in vals])),
                     float(np.median([v[1] for v in vals])))
    out["cpu_s"] = time.process_time() - t0
    return out


def case_line(r: dict[str, Any]) -> str:
    """One finished case: its median ‖e‖₂ per controller, so a partial run still informs."""
    vals = "  ".join(f"{m} {r[m][0]:.3g}" for m in ("default H∞", *BASELINES))
    return f"{r['arm']} {r['task']:<4} {vals}  ({r['cpu_s']:.0f} s CPU)"


def gmean(values: list[float]) -> float:
    """Geometric mean (inf if any value is)."""
    if any(not math.isfinite(v) or v <= 0 for v in values):
        return math.inf
    return float(math.exp(sum(math.log(v) for v in values) / len(values)))


def main(argv: list[str] | None = None) -> int:
    """Parse the options, run the cases (in parallel with ``--workers``), print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 arms, sine and hold, 2 s")
    ap.add_argument("--arms", type=int, default=30, help="random arms 0 … N − 1")
    ap.add_argument("--half", choices=["tune", "report", "both"], default="both")
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--plants", type=int, default=5, help="±10 %% plants besides nominal")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--catalogue", action="store_true", help="add the UR5 and the Panda")
    ap.add_argument("--record", action="store_true",
                    help="append the per-arm rows to benchmarks/history.jsonl")
    a = ap.parse_args(argv)
    tasks: tuple[str, ...] = TASKS
    points, rounds = 4, 2
    if a.quick:
        a.arms, a.t_final, a.plants, tasks, points, rounds = 4, 2.0, 1, ("sine", "hold"), 3, 1
    arms = [f"arm{i:02d}" for i in range(a.arms)
            if a.half == "both" or random_arm(i).half == a.half]
    if a.catalogue and a.half != "tune":
        arms += ["ur5", "panda"]
    cases = [Case(arm, t, a.t_final, a.plants, points, rounds) for arm in arms for t in tasks]
    print(f"{len(cases)} cases ({len(arms)} arms x {len(tasks)} tasks), {a.t_final} s, "
          f"nominal + {a.plants} plants, {a.workers} worker(s)", flush=True)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as pool:
            for i, r in enumerate(pool.map(run_case, cases), 1):
                rows.append(r)
                print(f"  [{i}/{len(cases)}] " + case_line(r), flush=True)
    else:
        for i, c in enumerate(cases, 1):
            rows.append(run_case(c))
            print(f"  [{i}/{len(cases)}] " + case_line(rows[-1]), flush=True)
    names = ["default H∞", *BASELINES]
    print("\nper arm: score = geometric mean over the tasks of the median ‖e‖₂ [rad·s^½]; "
          "ratio = default / best baseline; tail = median max |e| of the last 20 % [rad]")
    print(f"{'arm':<8} {'half':<7} {'n':>2}  " + "  ".join(f"{m:>13}" for m in names)
          + f"  {'ratio':>6}  {'tail def.':>9}  {'tail best':>9}")
    by_half: dict[str, list[float]] = {"tune": [], "report": []}
    records: list[dict[str, Any]] = []
    for arm in arms:
        rs = [r for r in rows if r["arm"] == arm]
        scores = {m: gmean([r[m][0] for r in rs]) for m in names}
        best = min(BASELINES, key=lambda m: scores[m])
        ratio = scores["default H∞"] / scores[best] if math.isfinite(scores[best]) else math.nan
        tail_d = float(np.median([r["default H∞"][1] for r in rs]))
        tail_b = float(np.median([r[best][1] for r in rs]))
        by_half[rs[0]["half"]].append(ratio)
        records.append({"case": f"{arm} ({rs[0]['n']} joints, {rs[0]['half']} half)",
                        **{f"score {m}": scores[m] for m in names}, "ratio": ratio,
                        "tail default [rad]": tail_d, "tail best [rad]": tail_b,
                        "tasks": len(rs), "t_final [s]": a.t_final,
                        "plants": a.plants + 1})
        print(f"{arm:<8} {rs[0]['half']:<7} {rs[0]['n']:>2}  "
              + "  ".join(f"{scores[m]:>13.4g}" for m in names)
              + f"  {ratio:>6.2f}  {tail_d:>9.3g}  {tail_b:>9.3g}")
    for half, ratios in by_half.items():
        if ratios:
            r = np.array(ratios)
            print(f"{half} half: {len(r)} arms, default <= 1.0x the best baseline on "
                  f"{np.mean(r <= 1.0):.0%}, <= 1.25x on {np.mean(r <= 1.25):.0%}, "
                  f"worst {np.nanmax(r):.2f}x")
    print(f"wall {time.perf_counter() - t0:.0f} s")
    if a.record:
        from _util import append_history

        append_history("heldout_arms" + ("_quick" if a.quick else ""), records,
                       calibration={})
        print("appended to benchmarks/history.jsonl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
