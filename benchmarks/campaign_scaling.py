"""Monte-Carlo campaign wall time: serial vs a 2-process pool vs a 2-worker dask cluster.

The campaign: the shipped 1-DOF arm (urdf/spong_1dof.urdf), the paper's degree-3 H∞
tracking controller designed on the nominal model, q_d = sin 5t, ±10 % parameter errors,
``--samples`` plants (default 200) of ``--t-final`` seconds (default 2 s) each.  Prints the
wall time of each executor, its speed-up over the serial run, and checks that every
sample's drawn parameters are bit-identical across executors and its metrics equal to
rounding (1e-12 relative: the samples run in lockstep batches whose size depends on the
executor).

Run:  python benchmarks/campaign_scaling.py              (200 plants, a few minutes)
      python benchmarks/campaign_scaling.py --samples 20 (quick)
"""

from __future__ import annotations

import argparse
import functools
import importlib.resources
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import table  # noqa: E402

import fjr_pin as fp  # noqa: E402
from fjr_pin.control import HinfTrackingController  # noqa: E402
from fjr_pin.sim.campaign import CampaignResult, monte_carlo  # noqa: E402


def identical(a: CampaignResult, b: CampaignResult) -> bool:
    """Same plants, seeds and outcomes; the same metrics to rounding (1e-12 relative)."""
    exact = (*a.parameter_names, "success", "seed")
    return a.metric_names == b.metric_names and all(
        np.array_equal(a.table[k], b.table[k]) for k in exact
    ) and all(np.allclose(a.table[k], b.table[k], rtol=1e-12, atol=1e-14, equal_nan=True)
              for k in a.metric_names)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--t-final", type=float, default=2.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    urdf = Path(str(importlib.resources.files("fjr_pin._urdf"))) / "spong_1dof.urdf"
    robot = fp.FlexibleJointRobot.from_urdf(urdf)
    ref = fp.Sinusoid(1.0, 5.0)
    ctrl = HinfTrackingController(robot, ref, degree=3, progress=False)
    common: dict[str, Any] = dict(
        t_final=args.t_final, n_samples=args.samples, relative=0.1, seed=0, progress=False
    )
    # warm-up (imports, feedforward caches) outside the timings
    monte_carlo(robot, ctrl, **(common | {"n_samples": 1}))

    results: dict[str, CampaignResult] = {}
    times: dict[str, float] = {}

    t0 = time.perf_counter()
    results["serial"] = monte_carlo(robot, ctrl, **common)
    times["serial"] = time.perf_counter() - t0

    factory = functools.partial(HinfTrackingController, degree=3, progress=False)
    with ProcessPoolExecutor(args.workers) as ex:
        ex.submit(int, 0).result()  # start the workers outside the timing
        t0 = time.perf_counter()
        results[f"ProcessPoolExecutor({args.workers})"] = monte_carlo(
            robot, factory, reference=ref, executor=ex, **common
        )
        times[f"ProcessPoolExecutor({args.workers})"] = time.perf_counter() - t0

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("dask.distributed not installed (pip install 'fjr-pin[distributed]'); skipped")
    else:
        with LocalCluster(n_workers=args.workers, processes=True, threads_per_worker=1,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            name = f"dask LocalCluster({args.workers})"
            t0 = time.perf_counter()
            results[name] = monte_carlo(robot, ctrl, executor=client.get_executor(), **common)
            times[name] = time.perf_counter() - t0

    ref_res = results["serial"]
    rows = [
        {
            "executor": name,
            "samples": res.n_samples,
            "wall": times[name],
            "per_sample": times[name] / res.n_samples,
            "speedup": times["serial"] / times[name],
            "identical": identical(ref_res, res),
        }
        for name, res in results.items()
    ]
    print(
        f"Campaign: spong_1dof, degree-3 H∞, sin 5t, ±10 %, {args.samples} plants × "
        f"{args.t_final:g} s; {os.cpu_count()} CPUs\n"
    )
    print(table(rows, [("executor", "executor"), ("samples", "plants"), ("wall", "wall [s]"),
                       ("per_sample", "s / plant"), ("speedup", "speed-up vs serial"),
                       ("identical", "identical to serial")]))
    print()
    print(ref_res.format_summary(["e_l2", "e_linf", "du_linf", "u_linf"]))
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
