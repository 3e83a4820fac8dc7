"""Simulate the paper's 1-DOF flexible-joint robot under the nonlinear H∞ tracking
controller and write its plots and a meshcat animation page.

Run:  python examples/animate_1dof.py [--out DIR] [--t-final SECONDS]
Writes the result folder DIR (default out/animate_1dof): tracking_error.png, effort.png,
spring_twist.png, value.png, animation.html, metrics.json, report.md, result.npz, run.json
and COMPLETE.json.  Open animation.html in a browser (no
network needed); append ``#t=1.5`` to the URL to hold the animation at t = 1.5 s.
The link is drawn opaque, the motor (θ) as an orange ghost, the reference as a green one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import fjr_pin as fp

URDF = Path(__file__).resolve().parents[1] / "urdf" / "spong_1dof.urdf"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/animate_1dof", help="output folder")
    ap.add_argument("--t-final", type=float, default=4.0, help="simulated time [s]")
    args = ap.parse_args(argv)

    from fjr_pin.control import HinfTrackingController
    from fjr_pin.sim.simulate import simulate

    robot = fp.FlexibleJointRobot.from_urdf(URDF)
    reference = fp.Sinusoid(1.0, 5.0)  # q_d = sin(5 t) [rad]
    controller = HinfTrackingController(robot, reference, degree=3, progress=False)
    plant = robot.perturbed(relative=0.1, seed=0)  # the "true" robot: ±10 % parameters
    result = simulate(plant, controller, args.t_final)

    # the result folder (plots, animation, metrics): a later run replaces only its own files
    out = result.save(Path(args.out), robot=robot, value_fn=controller.value)
    paths = sorted(out.iterdir())
    m = result.metrics
    print(f"{controller.name}, gamma = {controller.gamma:.3f}: success = {result.success}, "
          f"|e|inf = {m['e_linf']:.3g} rad, |du|inf = {m['du_linf']:.3g} N·m")
    for p in paths:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
