"""Stiff simulation: a harmonic-drive UR5 (k = 1e5 N·m/rad, J = 0.5 kg·m² per joint) under
linear H∞ tracking at 1 kHz, DOPRI5 against DOP853 inside the hold intervals.

Prints, per method: wall time for ``--t-final`` seconds (target: 10 s simulated in < 10 s),
right-hand-side evaluations, steps and rejections, the cost per evaluation relative to one
``pinocchio.aba`` call measured in the same run, and the accuracy: the largest state
difference to a reference run (DOP853, rtol = 1e-11) over the first ``--t-check`` seconds.

Run: ``python benchmarks/stiff_sim.py [--t-final 10] [--t-check 1]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin.control import HinfTrackingController
from fjr_pin.sim.engine.reference import integrate_hold
from fjr_pin.sim.integrators import get_tableau
from fjr_pin.sim.plant import Plant as _Plant

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import table  # noqa: E402

H = 1e-3


def zoh_run(robot: fp.FlexibleJointRobot, ctrl: Any, t_final: float, method: str,
            rtol: float = 1e-8, atol: float = 1e-10) -> dict[str, Any]:
    """Zero-order-hold loop (as ``simulate``'s sampled mode) with ``integrate_hold``."""
    plant = _Plant(robot)
    n_int = int(round(t_final / H))
    times = np.arange(n_int + 1) * H
    ctrl.prepare(times[:-1].copy(), H)
    tab = get_tableau(method)
    y = np.array(ctrl.desired(0.0)[0], dtype=float)
    f = np.empty_like(y)
    u_box = [np.zeros(robot.n_joints)]

    def rhs(t: float, yy: np.ndarray, out: np.ndarray) -> None:
        plant.rhs(yy, u_box[0], None, out)

    X = np.empty((n_int + 1, y.size))
    X[0] = y
    h = H
    evals = steps = rej = 0
    t0 = time.perf_counter()
    t_ctrl = 0.0
    for k in range(n_int):
        c0 = time.perf_counter()
        u = np.asarray(ctrl.sampled(float(times[k]), y, H), dtype=float)
        t_ctrl += time.perf_counter() - c0
        if k == 0:
            u_box[0] = u
            rhs(0.0, y, f)
            evals += 1
        else:
            f[3 * robot.n_joints:] += (u - u_box[0]) * plant.Jinv  # FSAL: torque jump
            u_box[0] = u
        r = integrate_hold(tab, rhs, float(times[k]), float(times[k + 1]), y, f, h,
                           rtol=rtol, atol=atol, hmin=1e-12 * H, threshold=1e3)
        if r.status != "ok":
            return {"status": f"{r.status} at t = {r.t:.4g}"}
        y, f, h = r.y, r.f, r.h_next
        evals += r.evaluations
        steps += r.steps
        rej += r.rejected
        X[k + 1] = y
    wall = time.perf_counter() - t0
    return {"status": "completed", "wall_s": wall, "ctrl_s": t_ctrl, "evals": evals,
            "steps": steps, "rejected": rej, "X": X}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-final", type=float, default=10.0)
    p.add_argument("--t-check", type=float, default=1.0)
    a = p.parse_args(argv)
    robot = fp.FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=1e5, motor_inertia=0.5)
    lin = robot.linearize(*robot.equilibrium(np.zeros(6)))
    fastest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(lin.A)))))
    ctrl = HinfTrackingController(robot, fp.Sinusoid(0.2, 2.0), degree=1, progress=False)
    m = robot.model
    d = m.createData()
    z = np.zeros(6)
    reps = 5000
    pin.aba(m, d, z, z, z)
    t0 = time.perf_counter()
    for _ in range(reps):
        pin.aba(m, d, z, z, z)
    aba = (time.perf_counter() - t0) / reps
    ref = zoh_run(robot, ctrl, a.t_check, "DOP853", rtol=1e-11, atol=1e-13)
    rows = []
    for method in ("DOPRI5", "DOP853"):
        chk = zoh_run(robot, ctrl, a.t_check, method)
        full = zoh_run(robot, ctrl, a.t_final, method)
        row: dict[str, Any] = {"method": method, "status": full["status"]}
        if "wall_s" in full:
            row.update(
                wall_s=full["wall_s"], rt=a.t_final / full["wall_s"], evals=full["evals"],
                steps=full["steps"], rejected=full["rejected"],
                evals_per_hold=full["evals"] / (a.t_final / H),
                us_per_eval=1e6 * (full["wall_s"] - full["ctrl_s"]) / full["evals"],
                per_aba=(full["wall_s"] - full["ctrl_s"]) / full["evals"] / aba,
                err=float(np.max(np.abs(chk["X"] - ref["X"]))),
            )
        rows.append(row)
    print(f"UR5, k = 1e5 N·m/rad, J = 0.5 kg·m²; fastest plant mode {fastest:.4g} rad/s; "
          f"linear H∞ tracking at 1 kHz; rtol = 1e-8, atol = 1e-10; t_final = {a.t_final} s; "
          f"pin.aba = {1e6 * aba:.2f} µs")
    print(table(rows, [
        ("method", "method"), ("status", "status"), ("wall_s", "wall [s]"),
        ("rt", "× real time"), ("evals", "rhs evaluations"), ("evals_per_hold", "evals/hold"),
        ("steps", "steps"), ("rejected", "rejected"), ("us_per_eval", "µs/eval (plant+RK)"),
        ("per_aba", "eval/aba"), ("err", f"max |x − x_ref| over {a.t_check} s"),
    ]))
    print("wall excludes the one-off feedforward precompute (controller.prepare); the "
          "reference run is DOP853 at rtol = 1e-11.")


if __name__ == "__main__":
    main()
