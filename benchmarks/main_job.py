"""The main job in units of ``pin.aba``: ``fjr-pin reproduce paper-1dof`` (full study).

Runs the study in this process and divides its wall time and its CPU time by the wall and
CPU time of one ``pinocchio.aba`` call on the 1-DOF arm, measured in the same run (before
and after the study; the mean is used); on a shared machine the CPU ratio is the one to
compare.  Target (issue 12): ≤ 3e7 aba.  The machine is shared: the load
average is printed and stored with the row in ``benchmarks/history.jsonl``.

Run:  python benchmarks/main_job.py [--out DIR] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import aba_seconds, append_history, machine, table  # noqa: E402

from fjr_pin.robot.catalog import load_robot  # noqa: E402
from fjr_pin.studies import run_study  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    p.add_argument("--quick", action="store_true", help="the reduced CI study")
    a = p.parse_args(argv)
    model = load_robot("spong_1dof").model
    before = aba_seconds(model)
    cpu_before = aba_seconds(model, clock=time.process_time)
    load0 = machine()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out) if a.out else Path(tmp) / "paper-1dof"
        t0, c0 = time.perf_counter(), time.process_time()
        run_study("paper-1dof", out, quick=a.quick, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    after = aba_seconds(model)
    cpu_after = aba_seconds(model, clock=time.process_time)
    aba = 0.5 * (before + after)
    aba_cpu = 0.5 * (cpu_before + cpu_after)
    # on a shared machine wall time counts the other processes too: the CPU ratio is the
    # one to compare (both clocks measured in this run)
    row = {"case": "reproduce paper-1dof" + (" --quick" if a.quick else ""), "wall [s]": wall,
           "cpu [s]": cpu, "aba [µs]": 1e6 * aba,
           "aba before/after [µs]": f"{1e6 * before:.3g}/{1e6 * after:.3g}",
           "aba cpu [µs]": 1e6 * aba_cpu, "wall / aba": wall / aba, "cpu / aba cpu": cpu / aba_cpu,
           "target": "≤ 3e7", "met (cpu)": cpu / aba_cpu <= 3e7,
           "load 1m start/end": f"{load0['load_1m']:.2f}/{machine()['load_1m']:.2f}"}
    print(table([row], [(k, k) for k in row]))
    append_history("main_job", [row], calibration={"spong_1dof": 1e6 * aba})


if __name__ == "__main__":
    main()
