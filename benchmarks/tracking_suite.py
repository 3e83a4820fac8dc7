"""The tracking benchmark suite: every controller on the same robots, plants and actuators.

Prints the suite table (median and worst ‖e‖₂, worst tail ‖e‖∞, max ‖u‖∞, median ‖u‖₂,
‖Δu‖₂ and time saturated over the nominal + perturbed plants; see
``fjr_pin.studies.suite``), the Done-means verdict, and the cost of the run: wall time,
simulated plant-seconds, and the wall time per simulated 1 ms interval as a ratio to one
``pinocchio.aba`` call on the UR5, measured in the same run.

Run: ``python benchmarks/tracking_suite.py [--quick] [--plants 20] [--t-final 10]
[--tune-plants 2] [--points 4] [--rounds 2] [--max-widen 2]
[--robots spong_1dof,yang_fu_2dof,ur5,panda] [--workers 2] [--out DIR]``.
``fjr-pin reproduce suite --out DIR`` runs the same at the full scale and writes report.md.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pinocchio as pin

from fjr_pin.studies import suite as S


def _aba_time() -> float:
    robot = S.SUITE_ROBOTS["ur5"].build()
    m = robot.model
    d = m.createData()
    q, v, tau = pin.neutral(m), np.zeros(m.nv), np.zeros(m.nv)
    for _ in range(200):
        pin.aba(m, d, q, v, tau)
    t0 = time.perf_counter()
    for _ in range(5000):
        pin.aba(m, d, q, v, tau)
    return (time.perf_counter() - t0) / 5000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the CI scale (2 plants, 0.6 s)")
    ap.add_argument("--plants", type=int, default=None, help="perturbed plants (default 20)")
    ap.add_argument("--t-final", type=float, default=None, help="run length [s] (default 10)")
    ap.add_argument("--tune-plants", type=int, default=None,
                    help="perturbed plants used (with the nominal one) for tuning (default 2)")
    ap.add_argument("--points", type=int, default=None, help="tuning grid points (default 4)")
    ap.add_argument("--rounds", type=int, default=None, help="tuning rounds (default 2)")
    ap.add_argument("--max-widen", type=int, default=None,
                    help="range widenings per gain (default 2)")
    ap.add_argument("--robots", default=None, help="comma-separated suite robots")
    ap.add_argument("--workers", type=int, default=2, help="processes (cases in parallel)")
    ap.add_argument("--out", default=None, help="also write report.md and suite.csv here")
    a = ap.parse_args(argv)
    opt = S.SuiteOptions.quick() if a.quick else S.SuiteOptions()
    changes: dict[str, object] = {}
    if a.plants is not None:
        changes["n_plants"] = a.plants
    if a.t_final is not None:
        changes["t_final"] = a.t_final
    if a.tune_plants is not None:
        changes["tune_plants"] = a.tune_plants
    for key in ("points", "rounds", "max_widen"):
        if getattr(a, key) is not None:
            changes[key] = getattr(a, key)
    if a.robots:
        changes["robots"] = tuple(a.robots.split(","))
    opt = opt.scaled(**changes)
    aba = _aba_time()
    t0 = time.perf_counter()
    if a.out:
        _, rows = S.write_report(a.out, opt, workers=a.workers)
    elif a.workers > 1:
        with ProcessPoolExecutor(a.workers) as ex:
            rows = S.run_suite(opt, executor=ex)
    else:
        rows = S.run_suite(opt)
    wall = time.perf_counter() - t0
    print(S.markdown_table(rows))
    print()
    print(S.done_means(rows)[2])
    cases = len(opt.robots) * len(opt.references)
    print(f"\nwall {wall:.0f} s for {cases} cases × {1 + opt.n_plants} plants × "
          f"{opt.t_final:g} s (workers {a.workers}); pinocchio.aba on the UR5 "
          f"{aba * 1e6:.2f} µs (measured in this run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
