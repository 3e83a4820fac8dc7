"""HJI solver scaling on flexible-joint planar chains (issue 12 targets, README "Performance").

Each case runs in a fresh process: Taylor expansion of the chain at q = 0.2 rad, the game
Riccati equation (γ = 2γ*, or γ = ∞ for the HJB cases), then ``solve_hji``.  In the same
process ``pinocchio.aba`` on the same chain is timed before and after the solve, and the
solve is quoted as a ratio to it (wall clock and CPU time), so that figures taken on a busy
machine stay comparable.  The scaling columns divide the time of the top degree ``k`` by
``N_k·n`` (unknowns of that degree times states): flat means the cost grows like
unknowns × n.

Every case solves twice in its process: the first call (``solve_cpu_s``: it pays the
one-off costs of a process — importing numba, loading the cached kernels, building the
monomial index tables) and the same problem again (``again_cpu_s``, the minimum over
``--repeat`` calls); ``first_ratio`` is their ratio.

``--scaling`` runs the HJB chains n = 16 … 128 (V degree 4) and fits the exponent ``p`` of
CPU time ∝ unknowns^p by least squares on log–log axes, over all sizes and over n ≥ 64
(the target: p ≤ 1.15 from n = 64 to n = 128), for the repeated calls and for the first.

Run:  python benchmarks/hji_scaling.py                   (all cases; minutes)
      python benchmarks/hji_scaling.py --quick           (n = 28, degree 4, and feedback)
      python benchmarks/hji_scaling.py --cases hji28d4 hjb64d3 --feedback
      python benchmarks/hji_scaling.py --scaling [--sizes 16 32 64] [--record]
      python benchmarks/hji_scaling.py --cases hjb64d3 hji96d3 --loaded
                                  (each case also after a 2-link solve has loaded numba
                                  and the solver kernels; their load is reported apart)
The targets in seconds are judged on the solve's CPU time (one thread: ``--threads 1``, the
default, sets the BLAS and numba thread counts of every case's process).
``--record`` appends one line to ``benchmarks/history.jsonl`` (commit, machine and load,
the ``pin.aba`` calibration of each case, the figures; the docs' performance page shows
the latest); ``--json FILE`` also appends one row per case to ``FILE``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import append_history, isolated, table  # noqa: E402

# name: (links, degree, gamma: "2x" = 2γ*, "inf" = HJB; target kind, target value)
CASES: dict[str, tuple[int, int, str, str, float]] = {
    "hji28d4": (7, 4, "2x", "aba", 1.5e6),
    "hji28d5": (7, 5, "2x", "s", 20.0),
    "hji96d3": (24, 3, "2x", "s", 15.0),
    "hjb8d3": (2, 3, "inf", "", 0.0),
    "hjb16d3": (4, 3, "inf", "", 0.0),
    "hjb28d3": (7, 3, "inf", "", 0.0),
    "hjb32d3": (8, 3, "inf", "", 0.0),
    "hjb48d3": (12, 3, "inf", "", 0.0),
    "hjb64d3": (16, 3, "inf", "first", 1.3),
    "hjb96d3": (24, 3, "inf", "", 0.0),
    "hjb128d3": (32, 3, "inf", "", 0.0),
}
QUICK = ["hji28d4"]
#: the HJB chains of ``--scaling`` (n = 4 × links), V degree 4
SCALING = [16, 32, 48, 64, 96, 128]
#: exponent target of the fit over n ≥ 64: time ∝ unknowns^p, p ≤ this
SCALING_EXPONENT = 1.15


def _aba_timer(links: int, reps: int = 20000) -> tuple[float, float]:
    """Seconds per ``pinocchio.aba`` call on the ``links``-joint chain (wall, CPU; best of 3)."""
    import numpy as np
    import pinocchio as pin

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    model, data = robot.model, robot.model.createData()
    q, v, tau = np.random.default_rng(0).standard_normal((3, links))
    wall, cpu = [], []
    for _ in range(3):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(reps):
            pin.aba(model, data, q, v, tau)
        wall.append((time.perf_counter() - w0) / reps)
        cpu.append((time.process_time() - c0) / reps)
    return min(wall), min(cpu)


def preload_kernels() -> float:
    """Import numba and load every cached solver kernel: one solve of the 2-link chain with
    the kernel threshold at 0.  Returns its CPU seconds (the one-off cost per process)."""
    import numpy as np

    import fjr_pin as fp
    from fjr_pin.hinf import trikernels

    c0 = time.process_time()
    saved = trikernels.KERNEL_MIN_UNKNOWNS
    try:
        trikernels.KERNEL_MIN_UNKNOWNS = 0
        robot = fp.FlexibleJointRobot.planar_chain(2, stiffness=100.0, motor_inertia=0.1)
        x0, u0 = robot.equilibrium(np.full(2, 0.2))
        fp.solve_hji(fp.HinfProblem(robot.taylor(x0, u0, 3), float("inf")), degree=3)
    finally:
        trikernels.KERNEL_MIN_UNKNOWNS = saved
    return time.process_time() - c0


def run_case(links: int, degree: int, gamma: str, preload: bool = False,
             repeat: int = 1) -> dict[str, Any]:
    import numpy as np

    import fjr_pin as fp
    from fjr_pin._memory import available_memory
    from fjr_pin.hinf.polynomials import n_monomials

    preload_s = preload_kernels() if preload else float("nan")
    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    x0, u0 = robot.equilibrium(np.full(links, 0.2))
    t0 = time.perf_counter()
    sys_ = robot.taylor(x0, u0, degree)
    t_taylor = time.perf_counter() - t0
    g = float("inf") if gamma == "inf" else 2.0 * fp.optimal_gamma(sys_)
    problem = fp.HinfProblem(sys_, g)
    problem.riccati()
    aba_w0, aba_c0 = _aba_timer(links)
    # the solver's memory estimate is conservative; a benchmark may use 90 % of what is free
    budget = int(0.9 * available_memory())
    w0, c0 = time.perf_counter(), time.process_time()
    design = fp.solve_hji(problem, degree=degree, memory_limit=budget)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    top = degree + 1
    top_s = design.solve_times[top]
    again = []
    del design  # its memory is free for the repeated solves
    for _ in range(repeat):
        c1 = time.process_time()
        fp.solve_hji(problem, degree=degree, memory_limit=budget)
        again.append(time.process_time() - c1)
    aba_w1, aba_c1 = _aba_timer(links)
    aba_w, aba_c = 0.5 * (aba_w0 + aba_w1), 0.5 * (aba_c0 + aba_c1)
    n = robot.nx
    n_top = n_monomials(n, top)
    again_cpu = min(again) if again else float("nan")
    return {
        "n": n,
        "degree": degree,
        "gamma": "∞" if gamma == "inf" else "2γ*",
        "start": "kernels loaded" if preload else "fresh process",
        "preload_cpu_s": preload_s,
        "unknowns": sum(problem.unknowns(degree).values()),
        "taylor_s": t_taylor,
        "solve_s": wall,
        "solve_cpu_s": cpu,
        "aba_us": aba_w * 1e6,
        "aba_cpu_us": aba_c * 1e6,
        "ratio": wall / aba_w,
        "ratio_cpu": cpu / aba_c,
        "again_cpu_s": again_cpu,
        "again_ratio_cpu": again_cpu / aba_c,
        "first_ratio": cpu / again_cpu,
        "top_s": top_s,
        "top_ns_per_unknown_n": top_s / (n_top * n) * 1e9,
        "top_aba_per_unknown_n": top_s / (n_top * n) / aba_w,
    }


def feedback_timing(links: int = 7, degree: int = 3, reps: int = 20000) -> dict[str, Any]:
    import numpy as np
    import pinocchio as pin

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    # the cases' equilibrium: at q = 0 the chain's degree-2 terms vanish by symmetry and the
    # Taylor accuracy check refuses degree 3
    x0, u0 = robot.equilibrium(np.full(links, 0.2))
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

    t_aba0 = best(lambda: pin.aba(model, data, q, v, tau))
    t_fb = best(lambda: design.feedback(x))
    t_aba1 = best(lambda: pin.aba(model, data, q, v, tau))
    t_aba = 0.5 * (t_aba0 + t_aba1)
    return {"n": robot.nx, "degree": degree, "feedback_us": t_fb * 1e6, "aba_us": t_aba * 1e6,
            "ratio": t_fb / t_aba, "target": "≤ 5× aba",
            "met": "yes" if t_fb / t_aba <= 5.0 else "NO"}


def _target(kind: str, value: float, row: dict[str, Any]) -> tuple[str, str]:
    if "error" in row:
        return "", "NO: " + str(row["error"])
    if kind == "aba":
        return f"≤ {value:.2g} aba", "yes" if row["ratio"] <= value else "NO"
    if kind == "s":  # CPU time of the single-threaded solve: what it takes on a free core
        return f"≤ {value:g} s CPU", "yes" if row["solve_cpu_s"] <= value else "NO"
    if kind == "first" and math.isfinite(row.get("first_ratio", math.nan)):
        return (f"first call ≤ {value:g}× the next",
                "yes" if row["first_ratio"] <= value else "NO")
    return "(scaling)", ""


def fit_exponent(rows: list[dict[str, Any]], key: str, n_min: int = 0) -> float:
    """Least-squares slope of log(``row[key]``) against log(unknowns), rows with n ≥ n_min."""
    pts = [(math.log(r["unknowns"]), math.log(r[key])) for r in rows
           if "error" not in r and r.get("n", 0) >= n_min and r.get(key, 0) > 0
           and math.isfinite(r[key])]
    if len(pts) < 2:
        return math.nan
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    sxx = sum((x - mx) ** 2 for x, _ in pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sxx if sxx > 0 else math.nan


def scaling_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The fitted exponents of the ``--scaling`` run, one row per fit."""
    out = []
    for key, label in (("again_cpu_s", "repeated call"), ("solve_cpu_s", "first call")):
        for n_min, span in ((0, "all n"), (64, "n ≥ 64")):
            p = fit_exponent(rows, key, n_min)
            ns = [r["n"] for r in rows if "error" not in r and r.get("n", 0) >= n_min]
            row: dict[str, Any] = {"case": f"fit, {label}, {span}",
                                   "sizes": " ".join(str(v) for v in ns), "exponent": p,
                                   "target": "", "met": ""}
            if n_min == 64 and key == "again_cpu_s":
                row["target"] = f"≤ {SCALING_EXPONENT:g}"
                row["met"] = "yes" if p <= SCALING_EXPONENT else "NO"
            out.append(row)
    return out


def _machine() -> dict[str, Any]:
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
            cwd=Path(__file__).resolve().parent, check=False,
        ).stdout.strip()
    except OSError:
        commit = ""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {"commit": commit, "machine": platform.node(), "cpus": os.cpu_count(),
            "load_1min": load, "python": platform.python_version(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="only n = 28, degree 4, and feedback")
    ap.add_argument("--cases", nargs="*", choices=sorted(CASES), help="cases to run")
    ap.add_argument("--no-feedback", action="store_true", help="skip the feedback(x) timing")
    ap.add_argument("--feedback", action="store_true",
                    help="time feedback(x) also when --cases is given")
    ap.add_argument("--loaded", action="store_true",
                    help="also run each case after numba and the solver kernels are loaded "
                         "(a 2-link solve first, its CPU time reported as 'kernel load')")
    ap.add_argument("--scaling", action="store_true",
                    help="the HJB chains n = 16 … 128 (V degree 4) and the fitted exponent")
    ap.add_argument("--sizes", nargs="*", type=int,
                    help=f"the n of --scaling (multiples of 4; default {SCALING})")
    ap.add_argument("--repeat", type=int, default=1,
                    help="repeated solves per case after the first (their minimum is kept)")
    ap.add_argument("--record", action="store_true",
                    help="append the run to benchmarks/history.jsonl (the docs' tables)")
    ap.add_argument("--json", type=Path, help="append one JSON row per case to this file")
    ap.add_argument("--threads", type=int, default=1,
                    help="BLAS and numba threads of the solve (default 1: PPR ran on one)")
    args = ap.parse_args(argv)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS"):
        os.environ[var] = str(args.threads)  # inherited by every case's fresh process
    if args.scaling:
        sizes = args.sizes or SCALING
        bad = [v for v in sizes if v % 4 or v < 8]
        if bad:
            ap.error(f"--sizes must be multiples of 4, at least 8 (4 states per link): {bad}")
        for v in sizes:
            CASES.setdefault(f"hjb{v}d3", (v // 4, 3, "inf", "", 0.0))
        names = [f"hjb{v}d3" for v in sizes]
    else:
        names = args.cases or (QUICK if args.quick else list(CASES))
    meta = _machine()
    rows = []
    for name, preload in [(nm, p) for nm in names for p in ((False, True) if args.loaded
                                                           else (False,))]:
        links, degree, gamma, kind, value = CASES[name]
        print(f"running {name}: {links}-joint chain (n = {4 * links}), degree {degree}, "
              f"γ = {gamma}{', kernels loaded' if preload else ''} ...", flush=True)
        r = isolated(run_case, links, degree, gamma, preload, args.repeat)
        r.setdefault("n", 4 * links)
        r.setdefault("degree", degree)
        r["case"] = name
        r["target"], r["met"] = _target(kind, value, r)
        rows.append(r)
        if "error" in r:
            print(f"  {name}: {r['error']}", flush=True)
        else:
            print(f"  {name}: solve {r['solve_s']:.3g} s = {r['ratio']:.3g} aba "
                  f"(CPU {r['solve_cpu_s']:.3g} s = {r['ratio_cpu']:.3g} aba; again "
                  f"{r['again_cpu_s']:.3g} s), target {r['target']}: {r['met']}", flush=True)
    print(f"\ncommit {meta['commit']}, {meta['cpus']} CPUs, load average "
          f"{meta['load_1min']:.1f} at start\n")
    print(table(rows, [
        ("case", "case"), ("start", "start"), ("n", "n"), ("degree", "degree"), ("gamma", "γ"),
        ("unknowns", "unknowns (V)"), ("preload_cpu_s", "kernel load CPU [s]"),
        ("taylor_s", "Taylor [s]"), ("solve_s", "solve [s]"),
        ("solve_cpu_s", "solve CPU [s]"), ("again_cpu_s", "again CPU [s]"),
        ("first_ratio", "first / again"), ("aba_us", "aba [µs]"), ("ratio", "solve / aba"),
        ("ratio_cpu", "CPU / aba CPU"), ("peak_rss_gib", "peak RSS [GiB]"),
        ("target", "target"), ("met", "met"),
    ]))
    print("\nCost of the top degree k = degree + 1 per unknown of that degree per state:")
    print(table(rows, [
        ("case", "case"), ("n", "n"), ("top_s", "top degree [s]"),
        ("top_ns_per_unknown_n", "ns / (N_k·n)"), ("top_aba_per_unknown_n", "aba / (N_k·n)"),
    ]))
    fits = scaling_rows(rows) if args.scaling else []
    if fits:
        print("\nCPU time ∝ unknowns^p (least squares on log–log axes):")
        print(table(fits, [("case", "fit"), ("sizes", "n"), ("exponent", "p"),
                           ("target", "target"), ("met", "met")]))
    if args.feedback or not (args.no_feedback or args.cases or args.scaling):
        fb = isolated(feedback_timing)
        print()
        print(table([fb], [("n", "n"), ("degree", "degree"), ("feedback_us", "feedback(x) [µs]"),
                           ("aba_us", "pin.aba [µs]"), ("ratio", "ratio"), ("target", "target"),
                           ("met", "met")]))
        rows.append({"case": "feedback28d3", **fb})
    if args.record:
        append_history("hji_scaling", rows, calibration={
            str(r["case"]): float(r["aba_us"]) for r in rows if "aba_us" in r})
        if fits:
            append_history("hji_scaling_fit", fits, calibration={})
    if args.json:
        from fjr_pin._io import atomic_write_text

        old = args.json.read_text(encoding="utf-8") if args.json.exists() else ""
        new = "".join(json.dumps({**meta, **r}, default=str) + "\n" for r in rows)
        atomic_write_text(args.json, old + new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
