"""Cold-start cost per entry point: the first run with an empty numba cache against a warm one.

Each entry point runs in a new process twice with ``NUMBA_CACHE_DIR`` set to a new empty
folder: the first run compiles every kernel it uses and fills the cache ("cold"), the
second loads them ("warm").  The CPU time of each process (user + system, from
``getrusage`` of the children) and its wall time are reported, and their difference is the
cost of compiling.  The entry points:

* ``solve_hji``: the HJB of the 16-link chain at q = 0.2 rad (n = 64, V degree 4: the
  degree large enough for the solver's compiled kernels), from a script;
* ``reproduce``: the main job, ``fjr-pin reproduce paper-1dof --quick``;
* ``simulate``: ``fjr-pin simulate ur5 --reference sin:0.3:2 --stiffness 2e4
  --motor-inertia 0.5 --t-final 2 --no-animation``.

Run:  python benchmarks/cold_start.py [--entries solve_hji reproduce simulate] [--record]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import aba_seconds, append_history, table  # noqa: E402

_SOLVE = """
import numpy as np, fjr_pin as fp
robot = fp.FlexibleJointRobot.planar_chain(16, stiffness=100.0, motor_inertia=0.1)
x0, u0 = robot.equilibrium(np.full(16, 0.2))
problem = fp.HinfProblem(robot.taylor(x0, u0, 3), float("inf"))
fp.solve_hji(problem, degree=3)
"""


def _commands(out: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-c", "import sys, fjr_pin_entry; sys.exit(fjr_pin_entry.main())"]
    return {
        "solve_hji": [sys.executable, "-c", _SOLVE],
        "reproduce": [*cli, "reproduce", "paper-1dof", "--quick", "--quiet", "--out",
                      str(out / "paper-1dof")],
        "simulate": [*cli, "simulate", "ur5", "--reference", "sin:0.3:2", "--stiffness", "2e4",
                     "--motor-inertia", "0.5", "--t-final", "2", "--no-animation", "--quiet",
                     "--out", str(out / "simulate")],
    }


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """CPU (user + system of the child) and wall seconds of one run."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"{' '.join(cmd[:4])} … failed: " + " / ".join(tail))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--entries", nargs="*", default=["solve_hji", "reproduce", "simulate"],
                    choices=["solve_hji", "reproduce", "simulate"])
    ap.add_argument("--record", action="store_true", help="append to benchmarks/history.jsonl")
    args = ap.parse_args(argv)
    import fjr_pin as fp

    aba = aba_seconds(fp.FlexibleJointRobot.planar_chain(2, stiffness=100.0,
                                                         motor_inertia=0.1).model,
                      clock=time.process_time)
    rows = []
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        for name in args.entries:
            cache = tmp / f"cache-{name}"
            cache.mkdir()
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), OMP_NUM_THREADS="1",
                       OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
            cmd = _commands(tmp / name)[name]
            cold = _run(cmd, env)
            warm = _run(cmd, env)
            rows.append({"case": name, "cold_cpu_s": cold[0], "warm_cpu_s": warm[0],
                         "compile_cpu_s": cold[0] - warm[0], "cold_wall_s": cold[1],
                         "warm_wall_s": warm[1], "cached_kernels": sum(
                             1 for p in cache.rglob("*.nbi"))})
            print(f"  {name}: cold {cold[0]:.3g} s CPU, warm {warm[0]:.3g} s CPU", flush=True)
    print(table(rows, [("case", "entry point"), ("cold_cpu_s", "cold CPU [s]"),
                       ("warm_cpu_s", "warm CPU [s]"), ("compile_cpu_s", "difference [s]"),
                       ("cold_wall_s", "cold wall [s]"), ("warm_wall_s", "warm wall [s]"),
                       ("cached_kernels", "kernels cached")]))
    if args.record:
        append_history("cold_start", rows, calibration={"aba_cpu_us": aba * 1e6})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
