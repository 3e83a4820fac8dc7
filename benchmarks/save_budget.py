"""The cost of ``result.save`` for a 5 s, 1 kHz run of the UR5: CPU time and HTML size.

The run is the one of ``tests/test_save_budget.py`` (a linear H∞ design tracking a sine on
a ±10 % plant from a 0.2 rad offset).  The first save of a process also imports
matplotlib and meshcat and loads the URDF's meshes, once; the best of ``--repeat`` later
saves is the save's own work.  Target: at most 3 s of CPU and 3 MB of ``animation.html``.

Run: ``python benchmarks/save_budget.py [--repeat 3] [--record]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import fjr_pin as fp


def main(argv: list[str] | None = None) -> int:
    """Simulate, save once to warm up, then time ``--repeat`` saves; print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--record", action="store_true", help="append to benchmarks/history.jsonl")
    a = ap.parse_args(argv)
    robot = fp.FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=[800, 800, 500, 200, 200, 100], motor_inertia=0.5,
        motor_damping=0.3, link_damping=0.1)
    q = np.zeros(6)
    q[1] = -0.5
    ctrl = fp.HinfTrackingController(robot, fp.Sinusoid(0.2, 1.0, offset=list(q)), degree=1,
                                     progress=False)
    x0 = ctrl.desired(0.0)[0] + np.r_[0.2 * np.ones(6), np.zeros(18)]
    result = fp.simulate(robot.perturbed(relative=0.1, seed=1), ctrl, 5.0, x0=x0)
    with tempfile.TemporaryDirectory() as tmp:
        result.save(Path(tmp) / "warm", value_fn=ctrl.value)
        times = []
        for k in range(a.repeat):
            t0 = time.process_time()
            result.save(Path(tmp) / f"r{k}", value_fn=ctrl.value)
            times.append(time.process_time() - t0)
        html = (Path(tmp) / "r0" / "animation.html").stat().st_size / 1e6
    row = {"case": "result.save, UR5, 5 s at 1 kHz", "cpu [s]": min(times),
           "animation.html [MB]": html}
    print(f"{row['case']}: {row['cpu [s]']:.2f} s CPU (best of {a.repeat}; target <= 3), "
          f"animation.html {html:.2f} MB (target <= 3)")
    if a.record:
        from _util import append_history

        append_history("save_budget", [row], calibration={})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
