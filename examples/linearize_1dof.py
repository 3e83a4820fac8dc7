"""Load the paper's 1-DOF flexible-joint robot, print its linearisation, γ* and a
degree-3 nonlinear H∞ design at the hanging equilibrium.

Run:  python examples/linearize_1dof.py [--out DIR]
Writes DIR/linearization_1dof.txt (default DIR: out/linearize_1dof).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import fjr_pin as fp

URDF = Path(__file__).resolve().parents[1] / "urdf" / "spong_1dof.urdf"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/linearize_1dof", help="output folder")
    args = ap.parse_args(argv)
    robot = fp.FlexibleJointRobot.from_urdf(URDF)
    x0, u0 = robot.equilibrium(np.zeros(1))
    lin = robot.linearize(x0, u0)
    sys_ = robot.taylor(x0, u0, degree=3)
    gamma_star = fp.optimal_gamma(sys_)
    design = fp.solve_hji(fp.HinfProblem(sys_, 2.0 * gamma_star), degree=3)
    np.set_printoptions(precision=4, suppress=True)
    lines = [
        f"{robot}",
        "state x = [q, dq, theta, dtheta], hanging equilibrium x0 = 0",
        f"A =\n{lin.A}",
        f"B_u =\n{lin.B_u}",
        f"B_w =\n{lin.B_w}",
        f"open-loop eigenvalues: {np.linalg.eigvals(lin.A)}",
        f"gamma* (z = [x; u], Q = I, R = 1): {gamma_star:.6f}",
        f"degree-3 design at gamma = 2 gamma*: closed-loop eigenvalues "
        f"{design.closed_loop_eigenvalues}",
        f"feedback u(x) at x = [0.1, 0, 0, 0]: {design.feedback(np.array([0.1, 0, 0, 0]))}",
    ]
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "linearization_1dof.txt").write_text(text + "\n")
    print(f"\nwrote {out / 'linearization_1dof.txt'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
