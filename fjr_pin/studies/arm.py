"""The same comparison on an example-robot-data arm (UR5 by default)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Sinusoid
from fjr_pin.studies.common import (
    Report,
    StudyOptions,
    animation,
    comparison,
    study_entry,
)

__all__ = ["arm_study"]


@study_entry
def arm_study(out_dir: str | Path, *, name: str = "ur5", stiffness: float = 500.0,
              motor_inertia: float = 0.5, options: StudyOptions | None = None) -> Path:
    """The same comparison on an example-robot-data arm: point-to-point and sinusoid."""
    from fjr_pin.robot.reference import PointToPoint

    opt = options or StudyOptions()
    out = Path(out_dir)
    t0 = time.perf_counter()
    robot = FlexibleJointRobot.from_example_robot_data(name, stiffness=stiffness,
                                                       motor_inertia=motor_inertia)
    n = robot.n_joints
    rep = Report(f"Flexible-joint {name}: controller comparison", out)
    q0 = np.zeros(n)
    q1 = np.full(n, 0.3) * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    T = opt.t_final
    ref_p2p = PointToPoint(q0, q1, duration=0.6 * T)
    plant = robot.perturbed(0.1, seed=0)
    off = np.zeros(4 * n)
    off[:n] = 0.05
    rep.h2(f"Point-to-point: 0 → ±0.3 rad on every joint in {0.6 * T:g} s")
    w = (100.0, 10.0, 100.0, 10.0)
    rep.para("Plant with ±10 % parameter errors (seed 0), initial link error 0.05 rad on "
             "every joint.  The H∞ designs are shown with the default penalty z = [x; u] "
             "and with the weighted penalty h = [100q, 10q̇, 100θ, 10θ̇] (the form of the "
             "paper's Table II): with unit weights the feedback is weak against the "
             "UR5's gravity torques.")
    runs = comparison(robot, ref_p2p, T, rep, f"{name}_p2p", off, horizon=T,
                       show=opt.progress, plant=plant, weights=w)
    rep.h2("Sinusoid: q_d = 0.2 sin(2t) on every joint")
    rep.para("Same perturbed plant and initial error.")
    comparison(robot, Sinusoid(0.2, 2.0, n_joints=n), T, rep, f"{name}_sin", off,
                show=opt.progress, plant=plant, weights=w)
    if opt.animation and "nonlinear H∞ (d=3)" in runs:
        animation(robot, runs["nonlinear H∞ (d=3)"], out, rep)
    setup = (f"Robot `{name}` from example-robot-data with k = {stiffness:g} N·m/rad and "
             f"J = {motor_inertia:g} kg·m² on every joint.  Runs of {T:g} s, 1 kHz ZOH.  "
             f"Wall time {time.perf_counter() - t0:.1f} s.")
    return rep.write(setup)


