"""The ``fjr-pin`` command line: one subcommand per stage of the pipeline.

``main(argv=None)`` is the entry point (tests call ``main([...])``); heavy imports happen
inside the subcommands.  User errors print one line to stderr with the fix and exit with
status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["get_argument_parser", "main"]


def _floats(text: str, name: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        from .exceptions import ParameterError

        raise ParameterError(
            f"`{name}` must be a number or a comma-separated list of numbers, got {text!r}"
        ) from None


def _scalar_or_list(text: str | None, name: str) -> Any:
    if text is None:
        return None
    vals = _floats(text, name)
    return vals[0] if len(vals) == 1 else vals


# ---------------------------------------------------------------- subcommands
def cmd_robots(args: argparse.Namespace) -> int:
    """List the robots that can be used by name."""
    from .robots import available_robots

    rows = available_robots()
    width = max(len(r.name) for r in rows)
    print(f"{'name':<{width}}  joints  source")
    for r in rows:
        print(f"{r.name:<{width}}  {r.n_joints:>6}  {r.source}")
    return 0


def _load(args: argparse.Namespace) -> Any:
    from .robots import load_robot

    kwargs = {
        "stiffness": _scalar_or_list(args.stiffness, "--stiffness"),
        "motor_inertia": _scalar_or_list(args.motor_inertia, "--motor-inertia"),
    }
    return load_robot(args.robot, **{k: v for k, v in kwargs.items() if v is not None})


def cmd_design(args: argparse.Namespace) -> int:
    """Design a nonlinear H∞ state feedback at an equilibrium of a robot."""
    import math

    import numpy as np

    from .hji import HinfProblem, solve_hji

    robot = _load(args)
    n = robot.n_joints
    q = np.zeros(n) if args.q is None else np.asarray(_floats(args.q, "--q"))
    if q.shape != (n,):
        from .exceptions import DimensionError

        raise DimensionError(
            f"`--q` needs {n} comma-separated values (one per joint), got {q.size}"
        )
    x0, u0 = robot.equilibrium(q)
    sys_ = robot.taylor(x0, u0, args.degree)
    weights = None if args.weights is None else np.asarray(_floats(args.weights, "--weights"))
    state_weight = None if weights is None else weights**2
    input_weight = _scalar_or_list(args.input_weight, "--input-weight")
    base = HinfProblem(sys_, math.inf, state_weight, None, input_weight)
    gstar = base.gamma_star
    gamma = args.gamma_factor * gstar if args.gamma == "auto" else float(args.gamma)
    problem = HinfProblem(sys_, gamma, state_weight, None, input_weight)
    design = solve_hji(problem, degree=args.degree, progress=not args.quiet)
    print(f"robot            {robot.name} ({n} joints, n = {robot.nx} states)")
    print(f"operating point  q = {np.array2string(q, precision=4)} (equilibrium)")
    print(f"gamma*           {gstar:.6g}")
    print(f"gamma            {gamma:.6g}")
    print(f"degree           {args.degree} (V of degree {args.degree + 1})")
    sizes = ", ".join(f"k={k}: {v}" for k, v in design.sizes.items())
    times = ", ".join(
        f"k={k}: {v:.3g} s" for k, v in design.solve_times.items()
    )
    print(f"unknowns         {sizes}")
    print(f"solve times      {times}")
    eig = np.sort_complex(design.closed_loop_eigenvalues)
    print(f"closed loop      max Re λ = {eig.real.max():.4g}")
    print("eigenvalues      " + ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" for e in eig))
    if args.out:
        path = design.save(args.out)
        print(f"wrote            {path}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Reproduce one of the paper's studies into an output folder."""
    from .studies import run_study

    path = run_study(args.study, args.out, quick=args.quick,
                     progress=None if not args.quiet else False)
    print(f"wrote {path}")
    for line in path.read_text().splitlines():
        if line.startswith("| ") and ("holds" in line or "not tested" in line):
            print(line)
    return 0


def _pending(stage: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        print(f"fjr-pin {stage}: not implemented yet in this version", file=sys.stderr)
        return 2

    return run


# ------------------------------------------------------------------- parser
def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fjr-pin`` (one subparser per stage)."""
    ap = argparse.ArgumentParser(
        prog="fjr-pin",
        description="Flexible-joint robots from URDF and nonlinear H∞ tracking control.",
    )
    ap.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("robots", help="list the robots that can be used by name")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("design", help="design a nonlinear H∞ feedback for a robot")
    p.add_argument("robot", help="a name from `fjr-pin robots`, a URDF path, or a TOML beside one")
    p.add_argument("--stiffness", help="spring stiffness K [N·m/rad], scalar or a,b,c")
    p.add_argument("--motor-inertia", help="motor inertia J [kg·m²], scalar or a,b,c")
    p.add_argument("--gamma", default="auto", help="attenuation γ > γ*, or 'auto' (default)")
    p.add_argument("--gamma-factor", type=float, default=2.0,
                   help="γ = factor·γ* when --gamma auto (default 2)")
    p.add_argument("--degree", type=int, default=3, help="degree of the feedback (default 3)")
    p.add_argument("--q", help="joint positions of the equilibrium [rad], a,b,c (default 0)")
    p.add_argument("--weights", help="output weights: h_i = w_i x_i, comma list of 4n values")
    p.add_argument("--input-weight", help="R, scalar or one value per joint")
    p.add_argument("--out", help="write the design to this .npz file")
    p.add_argument("--quiet", action="store_true", help="no per-degree progress lines")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("reproduce", help="reproduce a study of the paper")
    p.add_argument("study", choices=["paper-1dof", "paper-2dof", "ur5"],
                   help="which study")
    p.add_argument("--out", required=True, help="output folder (report.md, CSV, PNG, HTML)")
    p.add_argument("--quick", action="store_true",
                   help="reduced length (2 s runs, few samples), as in CI")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)

    for name, text in (
        ("simulate", "simulate a design tracking a reference"),
        ("view", "serve an animation in meshcat"),
        ("run", "run an experiment described in a TOML file"),
    ):
        p = sub.add_parser(name, help=text)
        p.add_argument("rest", nargs="*")
        p.set_defaults(func=_pending(name))
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fjr-pin`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    ap = get_argument_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args))
    except Exception as exc:  # noqa: BLE001 - the CLI turns user errors into one line
        from .exceptions import FjrPinError

        if args.debug:
            raise
        if isinstance(exc, (FjrPinError, FileNotFoundError, PermissionError)):
            print(f"fjr-pin: error: {exc}", file=sys.stderr)
            return 2
        print(
            f"fjr-pin: internal error: {type(exc).__name__}: {exc} (rerun with --debug)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
