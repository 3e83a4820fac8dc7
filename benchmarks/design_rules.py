"""Choosing the default H∞ design's rules on the *tune* half of the random arms only.

The held-out benchmark (``benchmarks/heldout_arms.py``) splits its random arms into a tune
half (even indices) and a report half (odd ones).  This script is the tune half's bench:
it refuses report-half arms.  It runs the same tasks, torque-limit rule, initial error and
1 kHz hold as ``heldout_arms.py`` (it imports them), on the nominal plant and ``--plants``
±10 % plants, and compares variants of ``HinfTrackingController`` given as keyword sets.

Two steps, so that the (costly) baseline tuning runs once:

``python benchmarks/design_rules.py baselines --out base.json [--arms 0,2,4]``
    tunes ``MotorPD`` and ``SPComposite`` per arm and task on the nominal plant (the
    protocol of ``heldout_arms.py``) and stores their median ‖e‖₂ and tail error.

``python benchmarks/design_rules.py hinf --base base.json --variant NAME=JSON ...``
    runs each H∞ variant (``default={}``, ``sched={"schedule": "reference"}``, …; the JSON
    is keyword arguments of ``HinfTrackingController``) and prints, per case, the median
    ‖e‖₂, the tail error (max |e| over the last 20 % of the run) and the ratio to the best
    tuned baseline; per arm, the score (geometric mean over the tasks) and its ratio.

Defaults are short (5 s runs, nominal + 2 plants) to spare the CPU; ``--t-final 10
--plants 5`` is the held-out benchmark's setting.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import heldout_arms as ha  # noqa: E402

import fjr_pin as fp  # noqa: E402
from fjr_pin.control import BASELINE_SPACES, HinfTrackingController, tune_gains  # noqa: E402
from fjr_pin.exceptions import FjrPinError  # noqa: E402
from fjr_pin.robot.random_arms import random_arm  # noqa: E402


def tune_arms(spec: str) -> list[int]:
    """Arm indices from ``"0,2,4"`` or ``"all"`` (the even ones < 30); odd ones refused."""
    idx = list(range(0, 30, 2)) if spec == "all" else [int(s) for s in spec.split(",")]
    bad = [i for i in idx if random_arm(i).half != "tune"]
    if bad:
        raise SystemExit(f"arms {bad} belong to the report half; this script uses the tune "
                         "half only (even indices)")
    return idx


def setting(arm: int, task: str, t_final: float, plants: int
            ) -> tuple[fp.FlexibleJointRobot, fp.Reference, np.ndarray,
                       list[fp.FlexibleJointRobot]]:
    """Robot, reference, torque limit and plants (nominal first) of one case."""
    robot = random_arm(arm).robot()
    ref = ha.reference(task, robot.n_joints)
    limit = ha.torque_limit(robot, ref, t_final)
    plants = [robot] + [robot.perturbed(0.1, seed=100 + s) for s in range(plants)]
    return robot, ref, limit, plants


def score(ctrl: Any, task: str, t_final: float, limit: np.ndarray,
          plants: list[fp.FlexibleJointRobot]) -> tuple[float, float]:
    """Median (‖e‖₂, tail) over the plants."""
    vals = [ha.run(p, ctrl, task, t_final, limit) for p in plants]
    return (float(np.median([v[0] for v in vals])), float(np.median([v[1] for v in vals])))


def baselines(arms: list[int], tasks: list[str], t_final: float, plants: int
              ) -> list[dict[str, Any]]:
    """Tune each baseline per arm and task on the nominal plant; score it on all plants."""
    rows = []
    for arm in arms:
        for task in tasks:
            t0 = time.process_time()
            robot, ref, limit, ps = setting(arm, task, t_final, plants)
            row: dict[str, Any] = {"arm": arm, "task": task}
            for name in ha.BASELINES:
                space = BASELINE_SPACES[name]

                def objective(g: Mapping[str, float], space: Any = space,
                              robot: Any = robot, ref: Any = ref, task: str = task,
                              limit: Any = limit) -> float:
                    try:
                        c = space.build(robot, ref, g, t_final)
                    except FjrPinError:
                        return math.inf
                    return ha.run(robot, c, task, t_final, limit)[0]

                search = tune_gains(objective, space.ranges, points=4, rounds=2,
                                    max_widen=1, start=space.defaults)
                ctrl = space.build(robot, ref, search.gains, t_final)
                row[name] = score(ctrl, task, t_final, limit, ps)
            row["cpu_s"] = time.process_time() - t0
            print(f"arm{arm:02d} {task:<4} " + "  ".join(
                f"{m} {row[m][0]:.3g}/{row[m][1]:.2g}" for m in ha.BASELINES)
                + f"  ({row['cpu_s']:.0f} s)", flush=True)
            rows.append(row)
    return rows


def hinf(arms: list[int], tasks: list[str], t_final: float, plants: int,
         variants: dict[str, dict[str, Any]], base: list[dict[str, Any]]) -> None:
    """Score every variant per case; print the ratios to the best tuned baseline."""
    names = [m for m in ha.BASELINES if base and all(m in r for r in base)]
    best = {(r["arm"], r["task"]): min(r[m][0] for m in names) for r in base}
    best_tail = {(r["arm"], r["task"]): min(r[m][1] for m in names) for r in base}
    scores: dict[str, dict[tuple[int, str], float]] = {v: {} for v in variants}
    for arm in arms:
        for task in tasks:
            robot, ref, limit, ps = setting(arm, task, t_final, plants)
            parts = []
            for name, kw in variants.items():
                t0 = time.process_time()
                try:
                    ctrl = HinfTrackingController(robot, ref, torque_limit=limit,
                                                  progress=False, **kw)
                    e2, tail = score(ctrl, task, t_final, limit, ps)
                except FjrPinError as exc:
                    e2, tail = math.inf, math.inf
                    print(f"  {name}: {type(exc).__name__}: {str(exc)[:120]}")
                scores[name][(arm, task)] = e2
                b = best.get((arm, task), math.nan)
                parts.append(f"{name} {e2:.3g} ({e2 / b:.2f}x) tail {tail:.2g}"
                             f"/{best_tail.get((arm, task), math.nan):.2g}"
                             f" [{time.process_time() - t0:.0f}s]")
            print(f"arm{arm:02d} {task:<4} best {best.get((arm, task), math.nan):.3g}  "
                  + "  ".join(parts), flush=True)
    print("per arm: ratio of the score (geometric mean over the tasks) to the best "
          "baseline's")
    for name in variants:
        ratios = []
        for arm in arms:
            keys = [(arm, t) for t in tasks if (arm, t) in best]
            if not keys:
                continue
            mine = ha.gmean([scores[name][k] for k in keys])
            per_baseline = [ha.gmean([next(r[m][0] for r in base if (r["arm"], r["task"]) == k)
                                      for k in keys]) for m in names]
            ratios.append(mine / min(per_baseline))
        r = np.array(ratios)
        print(f"{name:<12} " + " ".join(f"{v:.2f}" for v in r)
              + (f"  | <=1.0: {np.mean(r <= 1.0):.0%}, <=1.25: {np.mean(r <= 1.25):.0%}, "
                 f"worst {np.max(r):.2f}" if r.size else ""))


def _write_json(path: Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (a temporary file in the folder, then a rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run one of the two steps."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", choices=["baselines", "hinf"])
    ap.add_argument("--arms", default="0,2,4,6", help="even indices, or 'all'")
    ap.add_argument("--tasks", default="sine,move,hold,step")
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--plants", type=int, default=2)
    ap.add_argument("--out", type=Path, help="baselines: the JSON file to write (merged)")
    ap.add_argument("--base", type=Path, help="hinf: the baselines' JSON file")
    ap.add_argument("--variant", action="append", default=[],
                    help="NAME=JSON keyword arguments of HinfTrackingController")
    a = ap.parse_args(argv)
    arms = tune_arms(a.arms)
    tasks = a.tasks.split(",")
    if a.step == "baselines":
        if a.out is None:
            raise SystemExit("baselines needs --out FILE")
        old = json.loads(a.out.read_text()) if a.out.exists() else []
        new = baselines(arms, tasks, a.t_final, a.plants)
        done = {(r["arm"], r["task"]) for r in new}
        _write_json(a.out, [r for r in old if (r["arm"], r["task"]) not in done] + new)
        return 0
    variants: dict[str, dict[str, Any]] = {}
    for v in a.variant or ["default={}"]:
        name, _, kw = v.partition("=")
        variants[name] = json.loads(kw or "{}")
    base = json.loads(a.base.read_text()) if a.base is not None else []
    hinf(arms, tasks, a.t_final, a.plants, variants, base)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
