"""Hold-out check of a tracking-suite run: longer runs on plants no tuning saw.

Reads the ``suite.csv`` that ``benchmarks/tracking_suite.py --out DIR`` wrote, rebuilds
every tuned baseline with the gains recorded there (the ``name = value (…)`` pairs of its
settings column), and runs the default ``HinfTrackingController(robot, ref)`` and those
baselines on the nominal plant plus ``--plants`` ±10 % plants with seeds
``--seed0``, ``--seed0`` + 1, … (by default 100 …, disjoint from the suite's 0 …) for
``--t-final`` seconds, from the suite's conditions (0.05 rad initial link error, the
suite's torque limits, 1 kHz hold).  Prints the median and worst ‖e‖₂ [rad·s^½] per
(reference, controller) and the robot score (geometric mean over the references of the
median), the Done-means measure of ``fjr_pin.studies.suite``.

The baselines keep gains tuned on the suite's run length: a gain that was good for 1 s may
not be for 10 s, so this check can favour the untuned default; it says whether the
suite's ranking survives new plants and a longer horizon, not what a re-tuning would give.

Run: ``python benchmarks/suite_holdout.py DIR/suite.csv --robot ur5 [--t-final 10]
[--plants 5] [--seed0 100]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import time
from pathlib import Path

import numpy as np

from fjr_pin.control.base import TrackingController
from fjr_pin.control.tuning import BASELINE_SPACES, median_objective
from fjr_pin.studies import suite as S

_GAIN = re.compile(r"(\w+) = ([-+0-9.e]+) \(")


def tuned_gains(settings: str) -> dict[str, float]:
    """The ``name = value (interior …)`` pairs of a suite row's settings text."""
    return {k: float(v) for k, v in _GAIN.findall(settings)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", type=Path, help="suite.csv of a tracking_suite.py run")
    ap.add_argument("--robot", required=True, choices=sorted(S.SUITE_ROBOTS))
    ap.add_argument("--t-final", type=float, default=10.0, help="run length [s]")
    ap.add_argument("--plants", type=int, default=5, help="perturbed plants (besides nominal)")
    ap.add_argument("--seed0", type=int, default=100, help="first perturbed plant's seed")
    a = ap.parse_args(argv)
    with a.csv.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    spec = S.SUITE_ROBOTS[a.robot]
    robot = spec.build()
    plants = [robot] + [robot.perturbed(0.1, seed=a.seed0 + s) for s in range(a.plants)]
    opt = S.SuiteOptions(t_final=a.t_final, n_plants=a.plants)
    medians: dict[str, list[float]] = {}
    for ref_name, ref in S.references(spec, robot).items():
        ctrls: dict[str, TrackingController] = {
            S.DEFAULT_CONTROLLER: S.default_controller(robot, ref, spec.torque_limit, a.t_final)}
        for r in rows:
            if (r["robot"], r["reference"]) == (a.robot, ref_name) \
                    and r["controller"] in BASELINE_SPACES:
                ctrls[r["controller"]] = BASELINE_SPACES[r["controller"]].build(
                    robot, ref, tuned_gains(r["settings"]), a.t_final)
        if len(ctrls) == 1:
            raise SystemExit(f"{a.csv} has no tuned baseline rows for {a.robot}/{ref_name}")
        for name, c in ctrls.items():
            t0 = time.process_time()
            res = S.evaluate([(c, p) for p in plants], a.t_final, opt,
                                    spec.torque_limit)
            e = [S.e_l2_or_inf(r) for r in res]
            medians.setdefault(name, []).append(median_objective(e))
            print(f"{a.robot} {ref_name:5s} {name:26s} median {median_objective(e):.4g} "
                  f"worst {max(e):.4g}  ({time.process_time() - t0:.0f} s CPU)", flush=True)
    print(f"\nrobot scores, {a.t_final:g} s, nominal + {a.plants} plants "
          f"(seeds {a.seed0}…{a.seed0 + a.plants - 1}):")
    for name, v in medians.items():
        score = math.exp(float(np.mean(np.log(v)))) if all(map(math.isfinite, v)) else math.inf
        print(f"  {name:26s} {score:.4g}  " + " / ".join(f"{x:.4g}" for x in v))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
