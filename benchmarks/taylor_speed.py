"""Speed of the robot Taylor expansions: Taylor-mode differentiation against the Chebyshev fit.

Targets: degree 3 of a 7-joint arm and degree 5 of the 2-DOF arm, each within 2 s, and the
default method (``jets``, exact) no slower than the fit (``chebyshev``) at degree 3 on 7
joints.  Prints robot, joints, degree, the expansion time of each method (best of 3), their
ratio and the targets.  Run:  python benchmarks/taylor_speed.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import fjr_pin as fp
from fjr_pin.robot.taylor import robot_taylor

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, reps: int = 3) -> float:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def main() -> int:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _util import table

    cases = [
        ("yang_fu_2dof", fp.FlexibleJointRobot.from_urdf(ROOT / "urdf" / "yang_fu_2dof.urdf"), 5),
        ("planar chain", fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0,
                                                            motor_inertia=0.1), 3),
        ("panda", fp.FlexibleJointRobot.from_example_robot_data("panda", stiffness=500.0,
                                                                motor_inertia=0.5), 3),
        ("planar chain", fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0,
                                                            motor_inertia=0.1), 5),
    ]
    rows = []
    rng = np.random.default_rng(0)
    for name, robot, degree in cases:
        n = robot.n_joints
        x0 = np.concatenate([0.3 * rng.standard_normal(n), 0.5 * rng.standard_normal(n),
                             0.3 * rng.standard_normal(n), 0.5 * rng.standard_normal(n)])
        u0 = rng.standard_normal(n)
        robot.taylor(x0, u0, degree)  # the direction tables, built once per (n, degree)
        sec = best_of(lambda r=robot, x=x0, u=u0, d=degree: robot_taylor(r, x, u, d))
        fit = best_of(lambda r=robot, x=x0, u=u0, d=degree:
                      robot_taylor(r, x, u, d, method="chebyshev"))
        target = (n == 7 and degree == 3) or (n == 2 and degree == 5)
        met = sec <= 2.0 and (sec <= fit or not (n == 7 and degree == 3))
        rows.append({
            "robot": name, "joints": n, "degree": degree, "jets": sec, "fit": fit,
            "ratio": f"{sec / fit:.2f}",
            "target": ("≤ 2 s, ≤ fit" if n == 7 else "≤ 2 s") if target else "(info)",
            "met": ("yes" if met else "NO") if target else "",
        })
    print(table(rows, [("robot", "robot"), ("joints", "joints"), ("degree", "degree"),
                       ("jets", "jets [s]"), ("fit", "Chebyshev fit [s]"),
                       ("ratio", "jets / fit"), ("target", "target"), ("met", "met")]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
