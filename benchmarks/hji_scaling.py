"""HJI solver scaling on flexible-joint planar chains (issue targets in the README).

Prints n (states), design degree, number of unknowns (monomial basis, all degrees of V),
the Taylor-expansion time, the HJI solve time and the peak memory of the process, then the
cost of one ``design.feedback(x)`` call as a ratio to ``pinocchio.aba`` on the same arm.

Run:  python benchmarks/hji_scaling.py            (all cases, several minutes)
      python benchmarks/hji_scaling.py --quick    (the n = 28, degree 3 case only)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import isolated, table  # noqa: E402

CASES = [  # (links, degree, target seconds, target GiB)
    (7, 3, 2.0, None),
    (7, 5, 120.0, 8.0),
    (24, 3, 120.0, None),
]


def run_case(links: int, degree: int) -> dict[str, Any]:
    import numpy as np

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    x0, u0 = robot.equilibrium(np.full(links, 0.2))
    t0 = time.perf_counter()
    sys_ = robot.taylor(x0, u0, degree)
    t_taylor = time.perf_counter() - t0
    problem = fp.HinfProblem(sys_, 1e3)
    gamma = 2.0 * problem.gamma_star
    problem = fp.HinfProblem(sys_, gamma)
    t0 = time.perf_counter()
    design = fp.solve_hji(problem, degree=degree)
    t_solve = time.perf_counter() - t0
    unknowns = sum(problem.unknowns(degree).values())
    return {
        "n": robot.nx,
        "degree": degree,
        "unknowns": unknowns,
        "taylor_s": t_taylor,
        "solve_s": t_solve,
        "top_degree_s": design.solve_times[degree + 1] if degree >= 2 else 0.0,
        "gamma": gamma,
    }


def feedback_timing(links: int = 7, degree: int = 3, reps: int = 20000) -> dict[str, Any]:
    import numpy as np
    import pinocchio as pin

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    x0, u0 = robot.equilibrium(np.zeros(links))
    sys_ = robot.taylor(x0, u0, degree)
    gamma = 2.0 * fp.optimal_gamma(sys_)
    design = fp.solve_hji(fp.HinfProblem(sys_, gamma), degree=degree)
    rng = np.random.default_rng(0)
    x = 0.01 * rng.standard_normal(robot.nx)
    model, data = robot.model, robot.model.createData()
    q, v, tau = rng.standard_normal((3, links))

    def best(fn: Any) -> float:
        out = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(reps):
                fn()
            out.append((time.perf_counter() - t0) / reps)
        return min(out)

    t_fb = best(lambda: design.feedback(x))
    t_aba = best(lambda: pin.aba(model, data, q, v, tau))
    return {"n": robot.nx, "degree": degree, "feedback_us": t_fb * 1e6, "aba_us": t_aba * 1e6,
            "ratio": t_fb / t_aba}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only the n = 28, degree 3 case")
    args = ap.parse_args(argv)
    cases = CASES[:1] if args.quick else CASES
    rows = []
    for links, degree, target_s, target_gib in cases:
        print(f"running {links}-joint chain (n = {4 * links}), degree {degree} ...", flush=True)
        r = isolated(run_case, links, degree)
        r.setdefault("n", 4 * links)
        r.setdefault("degree", degree)
        r["target"] = f"≤ {target_s:g} s" + (f", ≤ {target_gib:g} GiB" if target_gib else "")
        if "error" in r:
            r["met"] = "NO: " + r["error"]
        else:
            ok = r["solve_s"] <= target_s and (
                target_gib is None or r["peak_rss_gib"] <= target_gib
            )
            r["met"] = "yes" if ok else "NO"
        rows.append(r)
    print()
    print(table(rows, [("n", "n"), ("degree", "degree"), ("unknowns", "unknowns (V)"),
                       ("taylor_s", "Taylor [s]"), ("solve_s", "HJI solve [s]"),
                       ("peak_rss_gib", "peak RSS [GiB]"), ("target", "target"),
                       ("met", "met")]))
    fb = isolated(feedback_timing)
    print()
    print(table([fb], [("n", "n"), ("degree", "degree"), ("feedback_us", "feedback(x) [µs]"),
                       ("aba_us", "pin.aba [µs]"), ("ratio", "ratio")]))
    print(f"feedback target ≤ 50 µs: {'met' if fb['feedback_us'] <= 50 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
