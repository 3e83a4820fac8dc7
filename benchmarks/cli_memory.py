"""Peak memory of a whole ``fjr-pin simulate`` run with plots, as t_final grows (issue 12).

Target: ``fjr-pin simulate … --t-final 20`` (design, simulation, metrics, PNG plots,
``animation.html``, ``result.npz``) peaks at ≤ 1 GB, and the peak stays flat as t_final
grows: every evaluation over the trajectory (V(x), w*(x), plots) works in chunks, so the
run's memory is O(samples × states), never O(samples × monomials).

Each run is a fresh child process ``python -c "fjr_pin.cli.main.main([...])"``; its peak
resident set size is the child's ``ru_maxrss`` from ``os.wait4`` (Linux: KiB), its time
the child's user + system CPU and wall clock.  The table also gives the growth of the
peak per simulated second, (RSS(T_max) − RSS(T_min)) / (T_max − T_min): flat means a
few MB/s at most (the trajectory itself is 1000 samples/s × 8n + u, w … floats, about
0.3 MB/s for a 6-joint arm).

The robots are the tracking suite's (``fjr_pin.studies.suite``): its springs, rotors,
torque limits and slow reference q̄ + A sin t.

Run:  python benchmarks/cli_memory.py                       (UR5 degree 3, Panda degree 3;
                                                             t_final = 5, 10, 20 s)
      python benchmarks/cli_memory.py --robots ur5:3 --t-final 5 20
Every run appends one line to ``benchmarks/history.jsonl``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import aba_seconds, append_history, table  # noqa: E402

from fjr_pin.studies import suite as S  # noqa: E402

#: the suite's springs and rotors of the arms (k [N·m/rad], J [kg·m²])
ROBOT_OPTIONS = {"ur5": (S.UR5_STIFFNESS, S.UR5_MOTOR_INERTIA),
                 "panda": (S.PANDA_STIFFNESS, S.PANDA_MOTOR_INERTIA)}


def _csv(v: tuple[float, ...]) -> str:
    return ",".join(f"{x:g}" for x in v)


def cli_args(robot: str, degree: int, t_final: float, out: Path) -> list[str]:
    """The ``fjr-pin simulate`` arguments: the suite robot's slow reference q̄ + A sin t,
    its torque limits and (for the arms) its springs and rotors."""
    spec = S.SUITE_ROBOTS[robot]
    args = ["simulate", robot, "--reference",
            f"sin:{_csv(spec.amplitude)}:1:{_csv(spec.mean_pose)}",
            "--torque-limit", _csv(spec.torque_limit),
            "--t-final", f"{t_final:g}", "--degree", str(degree), "--out", str(out),
            "--quiet"]
    if robot in ROBOT_OPTIONS:
        k, J = ROBOT_OPTIONS[robot]
        args += ["--stiffness", _csv(k), "--motor-inertia", _csv(J)]
    return args


def run_child(robot: str, degree: int, t_final: float, out: Path) -> dict[str, Any]:
    """One ``fjr-pin simulate`` in a fresh process: exit status, peak RSS [MB], times [s]."""
    args = cli_args(robot, degree, t_final, out)
    code = f"import sys; from fjr_pin.cli.main import main; sys.exit(main({args!r}))"
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace").strip() if proc.stderr else ""
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"robot": robot, "degree": degree, "t_final": t_final,
            "status": proc.returncode, "peak_MB": usage.ru_maxrss / 1024.0,
            "cpu_s": usage.ru_utime + usage.ru_stime, "wall_s": wall,
            "plots": len(list(out.glob("*.png"))),
            "html": (out / "animation.html").is_file(),
            "error": err.splitlines()[-1] if (proc.returncode and err) else ""}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["ur5:3", "panda:3"],
                    help="robot:degree pairs (bundled robot names)")
    ap.add_argument("--t-final", nargs="+", type=float, default=[5.0, 10.0, 20.0])
    a = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for spec in a.robots:
            robot, _, deg = spec.partition(":")
            for T in a.t_final:
                out = Path(tmp) / f"{robot}_{T:g}"
                r = run_child(robot, int(deg or 3), T, out)
                rows.append(r)
                print(f"{robot} d{r['degree']} T={T:g} s: status {r['status']}, peak "
                      f"{r['peak_MB']:.0f} MB, {r['cpu_s']:.1f} s CPU {r['error']}",
                      flush=True)
    for spec in a.robots:
        robot = spec.partition(":")[0]
        mine = [r for r in rows if r["robot"] == robot and r["status"] == 0]
        if len(mine) >= 2:
            lo, hi = mine[0], mine[-1]
            slope = (hi["peak_MB"] - lo["peak_MB"]) / (hi["t_final"] - lo["t_final"])
            for r in mine:
                r["growth_MB_per_s"] = slope
    import pinocchio as pin

    model = pin.buildSampleModelManipulator()
    calib = {"aba_manipulator_cpu": 1e6 * aba_seconds(model)}
    print(table(rows, [("robot", "robot"), ("degree", "degree"), ("t_final", "t_final [s]"),
                       ("status", "exit"), ("peak_MB", "peak RSS [MB]"),
                       ("growth_MB_per_s", "growth [MB/s]"), ("cpu_s", "CPU [s]"),
                       ("wall_s", "wall [s]"), ("plots", "PNG"), ("html", "animation")]))
    append_history("cli_memory", rows, calibration=calib)
    return 0 if all(r["status"] == 0 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
