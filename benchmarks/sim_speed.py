"""Simulation speed: closed-loop H∞ tracking at 1 kHz, wall time vs real time.

Target (issue): 10 s of the 7-joint planar chain under ``HinfTrackingController(degree=3)``
at 1 kHz in ≤ 2 s (≥ 5× faster than real time).  The one-off feedforward precompute
(``controller.prepare``) is reported separately.  Reference costs measured in the same run:
one ``pinocchio.aba`` call and one ``FlexibleJointRobot.dynamics`` call; ``interval/aba
(CPU)`` is the CPU time of one control interval over the CPU time of one ``pinocchio.aba``
(target ≤ 12 for the 7-joint chain, degree 3; ``batch_speed.py --interval-only`` gives the
median of interleaved rounds).

Run: ``python benchmarks/sim_speed.py [--t-final 10] [--quick]``.
"""

from __future__ import annotations

import argparse
import importlib.resources
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin.control import HinfTrackingController
from fjr_pin.sim.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import aba_seconds, table  # noqa: E402

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))


def _per_call(fn: Any, reps: int = 2000) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def case(label: str, robot: fp.FlexibleJointRobot, ref: fp.Reference, t_final: float,
         penalty: str = "auto") -> dict:
    t0 = time.perf_counter()
    ctrl = HinfTrackingController(robot, ref, degree=3, progress=False,
                                  penalty=penalty)  # type: ignore[arg-type]
    t_design = time.perf_counter() - t0
    h = 1e-3
    n_int = int(round(t_final / h))
    times = np.arange(n_int + 1) * h
    times[-1] = t_final
    t0 = time.perf_counter()
    ctrl.prepare(times[:-1].copy(), h)  # the same call simulate makes; cached afterwards
    t_prepare = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(robot, ctrl, 10 * h)  # one-off loads: numba and the compiled kernels' caches
    t_warm = time.perf_counter() - t0
    c0 = time.process_time()
    res = simulate(robot, ctrl, t_final)
    cpu = time.process_time() - c0 - res.timings["prepare"]
    run = res.wall_time - res.timings["prepare"]
    aba_cpu = aba_seconds(robot.model, clock=time.process_time)
    m = robot.model
    d = m.createData()
    z = np.zeros(robot.n_joints)
    x = np.zeros(robot.nx)
    aba = _per_call(lambda: pin.aba(m, d, z, z, z))
    dyn = _per_call(lambda: robot.dynamics(x, z), 500)
    per_interval = run / n_int
    return {
        "robot": label,
        "ctrl": ctrl.name,
        "t_final": t_final,
        "design_s": t_design,
        "prepare_s": t_prepare,
        "warm_s": t_warm,
        "wall_s": run,
        "rt_factor": t_final / run,
        "steps": res.n_steps,
        "rejected": res.n_rejected,
        "ctrl_s": res.timings["controller"],
        "plant_rk_s": res.timings["integrator"],
        "ctrl_us": 1e6 * res.timings["controller"] / n_int,
        "rk_us": 1e6 * res.timings["integrator"] / n_int,
        "aba_us": 1e6 * aba,
        "ctrl_per_aba": res.timings["controller"] / n_int / aba,
        "dyn_us": 1e6 * dyn,
        "interval_us": 1e6 * per_interval,
        "interval_per_aba_cpu": cpu / n_int / aba_cpu,
        "e_tail": res.metrics["e_linf_tail"],
        "status": res.status,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-final", type=float, default=10.0)
    p.add_argument("--quick", action="store_true", help="only the 7-joint case")
    a = p.parse_args(argv)
    rows = []
    if not a.quick:
        spong = fp.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
        rows.append(case("spong_1dof", spong, fp.Sinusoid(1.0, 5.0), a.t_final))
        yf = fp.FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
        rows.append(case("yang_fu_2dof", yf, fp.Sinusoid(0.5, 2.0), a.t_final))
    chain = fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    rows.append(case("planar_chain(7)", chain, fp.Sinusoid(0.3, 2.0), a.t_final))
    print(f"1 kHz zero-order hold, DOP5(4) rtol=1e-8 atol=1e-10; t_final = {a.t_final} s")
    print(
        table(
            rows,
            [
                ("robot", "robot"),
                ("ctrl", "controller"),
                ("t_final", "t_final [s]"),
                ("design_s", "design [s]"),
                ("prepare_s", "prepare [s]"),
                ("warm_s", "warm-up [s]"),
                ("wall_s", "wall [s]"),
                ("rt_factor", "× real time"),
                ("steps", "RK steps"),
                ("rejected", "rejected"),
                ("ctrl_s", "controller [s]"),
                ("plant_rk_s", "plant+RK [s]"),
                ("ctrl_us", "ctrl/sample [µs]"),
                ("rk_us", "plant+RK/interval [µs]"),
                ("aba_us", "aba [µs]"),
                ("ctrl_per_aba", "ctrl/aba"),
                ("dyn_us", "robot.dynamics [µs]"),
                ("interval_per_aba_cpu", "interval/aba (CPU)"),
                ("e_tail", "e tail [rad]"),
                ("status", "status"),
            ],
        )
    )
    print("wall = simulate() without prepare (precomputed once, cached in the controller) "
          "and after a 10-sample warm-up run (first loads of numba and the compiled kernels).")


if __name__ == "__main__":
    main()
