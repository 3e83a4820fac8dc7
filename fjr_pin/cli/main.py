"""The ``fjr-pin`` command line: one subcommand per stage of the pipeline.

``main(argv=None)`` is the entry point (tests call ``main([...])``); heavy imports happen
inside the subcommands.  User errors print one line to stderr with the fix and exit with
status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import warnings
from collections.abc import Sequence
from typing import Any, NoReturn

from fjr_pin.cli.values import (
    gamma_value,
    host_value,
    integer,
    number,
    numbers,
    path_value,
    reference_value,
)
from fjr_pin.exceptions import NotFoundError

__all__ = ["close_viewers", "get_argument_parser", "main"]


def _scalar_or_list(values: list[float] | None) -> Any:
    if values is None:
        return None
    return values[0] if len(values) == 1 else values


#: Python parameter names (as library messages quote them) → the option that sets them.
_OPTION_OF = {
    "stiffness": "--stiffness", "motor_inertia": "--motor-inertia", "degree": "--degree",
    "gamma": "--gamma", "gamma_factor": "--gamma-factor", "input_weight": "--input-weight",
    "state_weight": "--weights", "relative": "--plant-error", "seed": "--seed",
    "t_final": "--t-final", "control_period": "--control-period",
    "torque_limit": "--torque-limit", "x0": "--x0-offset", "out": "--out",
    "amplitude": "--reference AMP", "omega": "--reference OMEGA",
    "offset": "--reference OFFSET", "duration": "--reference DURATION",
    "q_start": "--reference Q0", "q_goal": "--reference Q1",
    "robot.stiffness": "--stiffness", "robot.motor_inertia": "--motor-inertia",
    "controller.gamma": "--gamma", "controller.degree": "--degree",
    "controller.state_weight": "--weights", "controller.input_weight": "--input-weight",
    "plant.relative_error": "--plant-error", "plant.seed": "--seed",
    "simulation.t_final": "--t-final", "simulation.control_period": "--control-period",
    "simulation.torque_limit": "--torque-limit", "simulation.x0_offset": "--x0-offset",
    "output.dir": "--out", "port": "--port", "host": "--host", "measure": "--sensors",
    "noise_std": "--noise", "resolution": "--resolution", "observer": "--observer",
    "time_limit": "--time-limit",
}


def cli_warning(warning: Warning, command: str | None) -> str:
    """A library warning in the words of the command in use, on one line.

    Worded once, here, from the warning's own fields (never by editing its text): a
    :class:`~fjr_pin.control.sampled.SamplingWarning` names the option
    (``--control-period``) or, for ``run``, the TOML key (``[simulation] control_period``)
    and the period to use; any other warning is its message, without the library file
    and line Python would print.
    """
    from fjr_pin.control.sampled import SamplingWarning

    if isinstance(warning, SamplingWarning):
        where = ("`control_period` in [simulation]" if command == "run"
                 else "`--control-period`")
        if warning.suggested_period is not None:
            advice = f"set {where} below {warning.suggested_period:.3g} s"
        else:
            advice = f"set a shorter {where}, or a slower design"
        return f"{_one_line(warning.finding)}; {advice}"
    return _one_line(str(warning))


def _warning_printer(command: str | None) -> Any:
    """A ``warnings.showwarning`` that prints ``fjr-pin: warning: ...`` (see cli_warning).

    Only user warnings are shown (the library's own, meshcat's …); numpy's floating-point
    runtime warnings and deprecation notes are not a user's business (``--debug`` shows
    every warning as Python does).
    """

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        if not issubclass(category, UserWarning) or issubclass(category, DeprecationWarning):
            return  # numpy's floating-point notes and deprecations say nothing to a user
        text = cli_warning(message, command) if isinstance(message, Warning) else str(message)
        print(f"fjr-pin: warning: {text}", file=sys.stderr if file is None else file)

    return show


def cli_words(exc: BaseException, command: str | None) -> str:
    """The message of a library error in the words of the command line.

    Options for parameter names (`stiffness` → `--stiffness`), CLI advice for Python advice.
    """
    from fjr_pin.exceptions import DegreeError, GammaError

    text = str(exc)
    if command in ("design", "simulate", "view") or command is None:
        if isinstance(exc, GammaError) and math.isfinite(exc.gamma_star):
            gs = exc.gamma_star
            return (
                f"`--gamma {exc.gamma:g}` must be above γ* = {gs:.4g} of the linearisation; "
                f"use `--gamma auto` (γ = 2γ* = {2 * gs:.4g}) or a value above γ*, e.g. "
                f"`--gamma {float(f'{1.5 * gs:.3g}'):g}`"
            )
        text = text.replace(" in '<command line>'", "").replace(" of '<command line>'", "")
        text = text.replace("[reference]", "`--reference`")
        text = re.sub(r"`([A-Za-z_][A-Za-z0-9_]*)=`",
                      lambda m: f"`{_OPTION_OF.get(m.group(1), m.group(1) + '=')}`", text)
        # a TOML key stays a key ("write a file ... with the key `stiffness`")
        text = re.sub(r"(?<!key )`([A-Za-z_][A-Za-z0-9_.]*)`",
                      lambda m: f"`{_OPTION_OF.get(m.group(1), m.group(1))}`", text)
        text = re.sub(r"\s*\(try `fp\.[^`]*`\)", "", text)
        text = re.sub(r"(?<![`\w-])control_period(?![`\w])", "`--control-period`", text)
    else:
        text = text.replace("`out`", "`--out`")
    if command != "design":  # only `design` takes --time-limit; the others its fallback
        text = text.replace(" (or pass `time_limit`; inf for none)", " (inf for none)")
    if command == "run" and isinstance(exc, DegreeError):
        # a TOML run sets the degree with the key `degree` of [controller]
        text = re.sub(r"\s*\(try `fp\.[^`]*`\)", "", text)
        text = re.sub(r"`degree` <= (\d+)", r"`degree` <= \1 in [controller]", text)
    if command == "run" and isinstance(exc, GammaError) and math.isfinite(exc.gamma_star):
        text = re.sub(r"\(try `fp\.[^`]*`\)",
                      '(or set gamma = "auto" in [controller])', text)
    return text


# ---------------------------------------------------------------- subcommands
def cmd_robots(args: argparse.Namespace) -> int:
    """List the robots that can be used by name."""
    from fjr_pin.robot.catalog import available_robots

    rows = available_robots()
    width = max(len(r.name) for r in rows)
    print(f"{'name':<{width}}  joints  source")
    for r in rows:
        print(f"{r.name:<{width}}  {r.n_joints:>6}  {r.source}")
    return 0


def _load(args: argparse.Namespace) -> Any:
    from fjr_pin.robot.catalog import load_robot

    kwargs = {
        "stiffness": _scalar_or_list(args.stiffness),
        "motor_inertia": _scalar_or_list(args.motor_inertia),
    }
    return load_robot(args.robot, **{k: v for k, v in kwargs.items() if v is not None})


def cmd_design(args: argparse.Namespace) -> int:
    """Design a nonlinear H∞ state feedback at an equilibrium of a robot."""
    import math

    import numpy as np

    from fjr_pin._memory import check_time
    from fjr_pin._validation import as_degree
    from fjr_pin.control.hinf import HinfTrackingController
    from fjr_pin.hinf.hji import estimate_seconds
    from fjr_pin.hinf.riccati import GAMMA_STAR_TESTS, check_riccati_time, gamma_star
    from fjr_pin.robot.reference import Constant

    robot = _load(args)
    # sized before the Taylor expansion: this command always bisects for γ*
    check_riccati_time(robot.nx, GAMMA_STAR_TESTS + 4, args.time_limit,
                       f"a design for {robot.name} (γ* bisection and Riccati solve)")
    as_degree(args.degree)  # the range first: its message is clearer than a time estimate
    if args.degree >= 2:
        check_time(estimate_seconds(robot.nx, args.degree), args.time_limit,
                   f"the degrees 3..{args.degree + 1} of a degree-{args.degree} design with "
                   f"n = {robot.nx} states", fix="lower `--degree`")
    n = robot.n_joints
    q = np.zeros(n) if args.q is None else np.asarray(args.q)
    if q.shape != (n,):
        from fjr_pin.exceptions import DimensionError

        raise DimensionError(
            f"`--q` needs {n} comma-separated values (one per joint), got {q.size}"
        )
    x0, u0 = robot.equilibrium(q)
    weights = None if args.weights is None else np.asarray(args.weights)
    # the library's controller designs it: one default penalty for both
    ctrl = HinfTrackingController(
        robot, Constant(q), gamma=args.gamma if args.gamma == "auto" else float(args.gamma),
        degree=args.degree, penalty=args.penalty,
        state_weight=None if weights is None else weights**2,
        input_weight=_scalar_or_list(args.input_weight), gamma_factor=args.gamma_factor,
        operating_point=(x0, u0), control_period=args.control_period,
        progress=not args.quiet)
    design = ctrl.designs[0]
    gamma = design.gamma
    C = np.asarray(design.h.homogeneous(1).T, dtype=float)  # z = C x + (0, u)
    gstar = ctrl.gamma_star if math.isfinite(ctrl.gamma_star) else gamma_star(
        design.system.A, design.system.B_u, design.system.B_w, C.T @ C, design.R)
    print(f"penalty          {ctrl.penalty}")
    print(f"robot            {robot.name} ({n} joints, n = {robot.nx} states)")
    # "+ 0.0" turns IEEE negative zeros into zeros, so nothing prints as "-0."
    print(f"operating point  q = {np.array2string(np.asarray(q) + 0.0, precision=4)} (equilibrium)")
    print(f"gamma*           {gstar:.6g}")
    print(f"gamma            {gamma:.6g}")
    print(f"degree           {args.degree} (V of degree {args.degree + 1})")
    sizes = ", ".join(f"k={k}: {v}" for k, v in design.sizes.items())
    times = ", ".join(
        f"k={k}: {v:.3g} s" for k, v in design.solve_times.items()
    )
    print(f"unknowns         {sizes}")
    print(f"solve times      {times}")
    eig = np.asarray(design.closed_loop_eigenvalues, dtype=complex)
    # display order that round-off cannot flip: real parts rounded to 1e-9 of the spectral
    # radius (a conjugate pair, or real parts equal up to round-off, tie), then +imag first
    tol = 1e-9 * max(float(np.max(np.abs(eig), initial=0.0)), 1e-300)
    eig = eig[np.lexsort((-eig.imag, np.round(eig.real / tol)))]
    print(f"closed loop      max Re λ = {eig.real.max():.4g}")
    print("eigenvalues      " + ", ".join(
        f"{e.real + 0.0:.4g}{e.imag + 0.0:+.4g}j" for e in eig))
    if args.out:
        path = _save_design(design, args, robot, q)
        print(f"wrote            {path}")
    return 0


def _robot_source(text: str) -> str:
    """What to record for a typed robot: an existing file as an absolute path, a name as it is."""
    import os

    return os.path.abspath(text) if os.path.isfile(text) else text


def _save_design(design: Any, args: argparse.Namespace, robot: Any, q: Any) -> Any:
    """Write ``design`` with what ``simulate`` needs to rebuild its robot and controller.

    ``metadata["cli"]`` records the robot as typed (``robot_source``), the equilibrium
    ``q`` and the γ request; the robot-aware saver (:mod:`fjr_pin.designio`) adds the
    robot's parameter record (K, J, dampings, joint names, model hash).
    """
    import dataclasses

    meta = dict(design.metadata)
    meta["cli"] = {
        "robot_source": _robot_source(args.robot),
        "q": [float(v) for v in q],
        "gamma_request": args.gamma,
        "gamma_factor": args.gamma_factor,
    }
    tagged = dataclasses.replace(design, metadata=meta)
    try:
        from fjr_pin.hinf.designio import save_design
    except ImportError:  # pragma: no cover - designio ships with the package
        return tagged.save(args.out, overwrite=args.overwrite)
    return save_design(tagged, args.out, robot, overwrite=args.overwrite)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Reproduce one of the paper's studies into an output folder."""
    from fjr_pin.studies import run_study

    path = run_study(args.study, args.out, quick=args.quick,
                     progress=None if not args.quiet else False)
    print(f"wrote {path}")
    for line in path.read_text().splitlines():
        if line.startswith("| ") and any(
            v in line for v in ("**holds**", "**does NOT hold**", "**not tested**")
        ):
            print(line)
    return 0


def _design_tables(path: str, args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """[robot] and [controller] tables for ``simulate`` from a design file."""
    from fjr_pin.exceptions import ParameterError
    from fjr_pin.hinf.hji import HinfDesign

    if args.gamma is not None or args.degree is not None:
        raise ParameterError(
            "`--gamma`/`--degree` apply when DESIGN is a robot name; the design file fixes "
            "γ and the degree (make another with `fjr-pin design`)"
        )
    design = HinfDesign.load(path)
    meta = design.metadata
    rec = meta.get("robot_record") or {}
    cli = meta.get("cli") or {}
    robot: dict[str, Any] = {}
    source = args.robot or cli.get("robot_source") or rec.get("name") or meta.get("robot")
    if source is None:
        raise ParameterError(
            f"design '{path}' records no robot (made from a user system?); simulate needs a "
            "robot design: pass `--robot NAME_OR_URDF`"
        )
    import os

    robot["path" if os.path.isfile(str(source)) else "name"] = str(source)
    for key in ("stiffness", "motor_inertia", "motor_damping", "link_damping"):
        if key in rec:
            robot[key] = [float(v) for v in rec[key]]
    if "joint_names" in rec:
        robot["joints"] = list(rec["joint_names"])
    for key, text in (("stiffness", args.stiffness), ("motor_inertia", args.motor_inertia)):
        if text is not None:
            robot[key] = _scalar_or_list(text)
    kind = args.controller or "hinf"
    ctrl: dict[str, Any] = {"type": kind}
    if kind == "hinf":  # the saved design itself, no solve
        ctrl["design"] = os.path.abspath(path)
    elif kind == "linear":
        from fjr_pin.cli.designfile import linear_table

        ctrl.update(linear_table(design, path))
    return robot, ctrl


def _is_design_file(text: str) -> bool:
    """Whether a DESIGN/ROBOT argument is a design file, judged by its content.

    A design file is an ``.npz``, i.e. a zip archive (it starts with ``PK``); a URDF, the
    TOML beside one, or a robot name are robots.  An existing file named ``*.npz`` that is
    not a zip archive is still taken as a design file, so that the design loader says
    what is wrong with it.
    """
    import os

    if not os.path.isfile(text):
        return False
    with open(text, "rb") as f:
        magic = f.read(4)
    return magic.startswith(b"PK") or text.lower().endswith(".npz")


def _name_tables(name: str, args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """[robot] and [controller] tables for ``simulate`` when DESIGN is a robot name."""
    import os

    from fjr_pin.exceptions import ParameterError

    if name.endswith(".npz"):
        from fjr_pin._io import missing_file

        raise NotFoundError(missing_file(name, "design file") + "; make one with "
                            "`fjr-pin design ROBOT --out FILE.npz`")
    if args.robot is not None:
        raise ParameterError(
            f"DESIGN '{name}' is not a design file, so it names the robot; drop `--robot`"
        )
    robot: dict[str, Any] = {("path" if os.path.isfile(name) else "name"): name}
    for key, text in (("stiffness", args.stiffness), ("motor_inertia", args.motor_inertia)):
        if text is not None:
            robot[key] = _scalar_or_list(text)
    kind = args.controller or "hinf"
    ctrl: dict[str, Any] = {"type": kind}
    if args.gamma is not None:
        if kind not in ("hinf", "linear", "composite-hinf"):
            raise ParameterError(f"`--gamma` does not apply to --controller {kind}")
        ctrl["gamma"] = args.gamma
    if args.degree is not None:
        if kind != "hinf":
            raise ParameterError(f"`--degree` applies to --controller hinf, not {kind}")
        ctrl["degree"] = args.degree
    return robot, ctrl


def _print_run(run: Any) -> None:
    res = run.result
    print(f"robot       {run.robot.name} (n = {run.robot.n_joints})")
    print(f"controller  {getattr(run.controller, 'name', '?')}")
    print(f"status      {res.status}" + (f" ({res.message})" if not res.success else ""))
    for k in ("e_l2", "e_linf", "du_l2", "du_linf", "u_linf"):
        if k in res.metrics:
            print(f"{k:<11} {res.metrics[k]:.6g}")
    if run.out_dir is not None:
        print(f"wrote       {run.out_dir} ({len(run.files)} files)")


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate a design (or a baseline on a robot) tracking a reference; write a result folder."""
    import os

    from fjr_pin.cli.experiment import Experiment, run_experiment

    is_design = _is_design_file(args.design)
    robot, ctrl = (_design_tables if is_design else _name_tables)(args.design, args)
    sim: dict[str, Any] = {"t_final": args.t_final, "control_period": args.control_period}
    if args.torque_limit is not None:
        sim["torque_limit"] = _scalar_or_list(args.torque_limit)
    if args.x0_offset is not None:
        sim["x0_offset"] = list(args.x0_offset)
    sensors = _sensors_table(args)
    raw = {
        "robot": robot,
        "controller": ctrl,
        "reference": dict(args.reference),
        "plant": {"relative_error": args.plant_error, "seed": args.seed},
        "simulation": sim,
        "output": {"dir": args.out, "animation": not args.no_animation},
        **({} if sensors is None else {"sensors": sensors}),
    }
    exp = Experiment.from_dict(
        raw, source="<command line>", base_dir=os.getcwd(),
        design_file=os.path.abspath(args.design) if is_design else None,
    )
    if is_design and "design" not in ctrl:  # else building the controller checks it
        _check_design(args.design, exp)
    # `--out` comes from the user's own command line, not from a file: any folder goes
    run = run_experiment(exp, progress=False if args.quiet else None,
                         allow_outside_output=True)
    _print_run(run)
    return 0 if run.result.success else 1


def _sensors_table(args: argparse.Namespace) -> dict[str, Any] | None:
    """[sensors] from ``--sensors q,theta --noise 1e-4 [--resolution C] [--observer O]``."""
    from fjr_pin.exceptions import ParameterError

    if args.sensors is None:
        given = [o for o, v in (("--noise", args.noise), ("--resolution", args.resolution),
                                ("--observer", args.observer)) if v is not None]
        if given:
            raise ParameterError(
                f"{', '.join(given)} needs --sensors (the measured signals, e.g. "
                "--sensors q,theta)"
            )
        return None
    table: dict[str, Any] = {
        "measure": [s.strip() for s in args.sensors.split(",") if s.strip()],
        "seed": args.seed,
    }
    if args.noise is not None:
        table["noise_std"] = _scalar_or_list(args.noise)
    if args.resolution is not None:
        table["resolution"] = args.resolution
    if args.observer is not None:
        table["observer"] = args.observer
    return table


def _check_design(path: str, exp: Any) -> None:
    """Refuse a design file saved for another robot than the one the run rebuilds."""
    from fjr_pin.cli.experiment import build_robot

    try:
        from fjr_pin.hinf.designio import load_design
    except ImportError:  # pragma: no cover
        return
    robot = build_robot(exp)
    load_design(path, robot)


def cmd_run(args: argparse.Namespace) -> int:
    """Run the experiment described in a TOML file."""
    from pathlib import Path

    from fjr_pin.cli.experiment import load_experiment, run_experiment

    exp = load_experiment(args.experiment)
    if args.t_final is not None:
        exp = exp.with_overrides(simulation={"t_final": args.t_final})
    if args.no_animation:
        exp = exp.with_overrides(output={"animation": False})
    out = args.out
    if out is None and exp.config["output"].get("dir") is None:
        out = str(Path("out") / Path(args.experiment).stem)
    run = run_experiment(exp, out, progress=False if args.quiet else None,
                         allow_outside_output=bool(args.allow_outside_output))
    _print_run(run)
    return 0 if run.result.success else 1


# -------------------------------------------------------------- live viewer
def close_viewers() -> None:
    """Stop the meshcat servers started by ``view`` in this process (detached ones too)."""
    from fjr_pin import viz

    viz.close_servers()


def cmd_view(args: argparse.Namespace) -> int:
    """Serve the animation of a result folder, or of a freshly run experiment, in meshcat."""
    import time
    import warnings
    from pathlib import Path

    from fjr_pin import viz
    from fjr_pin.cli.experiment import load_experiment, load_run, run_experiment
    from fjr_pin.sim.folder import robot_from_table
    from fjr_pin.viz.server import ExposedServerWarning, start_server

    target = Path(args.target)
    result: Any
    if target.is_dir():
        _, result = load_run(target)
        robot = robot_from_table(result.robot, target)
    elif target.is_file():
        exp = load_experiment(target)
        if args.t_final is not None:
            exp = exp.with_overrides(simulation={"t_final": args.t_final})
        run = run_experiment(exp, write=False, progress=False if args.quiet else None)
        robot, result = run.robot, run.result
    else:
        raise NotFoundError(
            f"'{target}' does not exist; pass a result folder of `fjr-pin simulate`/`run` "
            "(or of `result.save(dir)`) or an experiment TOML"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ExposedServerWarning)
        server = start_server(args.host, args.port, detach=args.no_block)
    for w in caught:
        print(f"fjr-pin: warning: {w.message}", file=sys.stderr)
    try:
        viz.serve(robot, result, zmq_url=server.zmq_url, ghosts=args.ghosts)
    except BaseException:
        close_viewers()
        raise
    print(f"viewer at {server.web_url}", flush=True)
    if args.no_block:
        print(f"serving in the background (pid {server.pid}); stop it with `kill "
              f"{server.pid}`", flush=True)
        return 0
    print("serving; press Ctrl-C to stop", flush=True)
    import signal

    def _stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop)  # `kill PID` stops the servers too
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print(f"\nstopped {server.web_url}")
    finally:
        close_viewers()
    return 0


# ------------------------------------------------------------------- parser
class ArgumentParser(argparse.ArgumentParser):
    """Argparse without the usage block: a parse error raises a ``CommandLineError``."""

    def error(self, message: str) -> NoReturn:
        from fjr_pin.exceptions import CommandLineError

        m = re.match(r"argument ([^:]+): (.*)$", message, flags=re.S)
        if m:
            option, rest = m.group(1).split("/")[0], m.group(2)
            if rest == "expected one argument":
                rest += f" (write a value starting with '-' as `{option}=VALUE`)"
            if rest.startswith(f"`{option}"):
                message = rest
            else:
                message = f"`{option}` {rest}" if option.startswith("-") else f"{option}: {rest}"
        raise CommandLineError(f"{message} (see `{self.prog} --help`)")



def _robot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stiffness", type=numbers("--stiffness", lo=0.0),
                   help="spring stiffness K [N·m/rad], scalar or a,b,c")
    p.add_argument("--motor-inertia", type=numbers("--motor-inertia", lo=0.0),
                   help="motor inertia J [kg·m²], scalar or a,b,c")


def get_argument_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fjr-pin`` (one subparser per stage)."""
    ap = ArgumentParser(
        prog="fjr-pin",
        description="Flexible-joint robots from URDF and nonlinear H∞ tracking control.",
    )
    ap.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    sub.required = True

    p = sub.add_parser("robots", help="list the robots that can be used by name")
    p.set_defaults(func=cmd_robots)

    p = sub.add_parser("design", help="design a nonlinear H∞ feedback for a robot")
    p.add_argument("robot", help="a name from `fjr-pin robots`, a URDF path, or a TOML beside one")
    _robot_options(p)
    p.add_argument("--gamma", default="auto", type=gamma_value(),
                   help="attenuation γ > γ*, or 'auto' (default)")
    p.add_argument("--gamma-factor", type=number("--gamma-factor", lo=1.0), default=2.0,
                   help="γ = factor·γ* when --gamma auto (default 2)")
    p.add_argument("--degree", type=integer("--degree", 1), default=3,
                   help="degree of the feedback (default 3)")
    p.add_argument("--q", type=numbers("--q"),
                   help="joint positions of the equilibrium [rad], a,b,c (default 0)")
    p.add_argument("--weights", type=numbers("--weights", lo=0.0, lo_open=False),
                   help="output weights: h_i = w_i x_i, comma list of 4n values")
    p.add_argument("--input-weight", type=numbers("--input-weight", lo=0.0),
                   help="R, scalar or one value per joint")
    p.add_argument("--penalty", choices=["auto", "paper"], default="auto",
                   help="without --weights/--input-weight: 'auto' (default, the library's "
                   "robot-aware Q, R) or 'paper' (z = [x; u], Q = I, R = I)")
    p.add_argument("--control-period", type=number("--control-period", lo=0.0), default=1e-3,
                   help="zero-order-hold period [s] the design is checked (and the auto "
                   "penalty shaped) for (default 1e-3)")
    p.add_argument("--out", type=path_value("--out"), help="write the design to this .npz file")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the --out file even if it is not an fjr_pin design file")
    p.add_argument("--time-limit", type=number("--time-limit", lo=0.0, allow_inf=True),
                   help="refuse the design if its estimated time exceeds this many seconds "
                   "(default: no limit, or the environment variable FJR_PIN_TIME_LIMIT)")
    p.add_argument("--quiet", action="store_true", help="no per-degree progress lines")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("reproduce", help="reproduce a study of the paper")
    p.add_argument("study", choices=["paper-1dof", "paper-2dof", "ur5", "suite"],
                   help="which study (suite: the tracking benchmark suite)")
    p.add_argument("--out", type=path_value("--out"), required=True,
                   help="output folder (report.md, CSV, PNG, HTML)")
    p.add_argument("--quick", action="store_true",
                   help="reduced length (2 s runs, few samples), as in CI")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "simulate", help="simulate a design tracking a reference; write a result folder",
        description="Simulate a design file (from `fjr-pin design`) or a robot with a baseline "
        "controller, and write metrics.json, report.md, PNG plots, animation.html, result.npz "
        "and run.json into --out.",
    )
    p.add_argument("design", metavar="DESIGN",
                   help="a design .npz from `fjr-pin design`, or a robot name/URDF")
    p.add_argument("--reference", required=True, type=reference_value,
                   help="sin:AMP:OMEGA[:OFFSET] or p2p:Q0:Q1:DURATION; per-joint values "
                   "comma-separated (sin:0.5,0.3:2) [rad, rad/s, s]")
    p.add_argument("--t-final", type=number("--t-final", lo=0.0), required=True,
                   help="simulated time T [s]")
    p.add_argument("--controller", choices=["hinf", "linear", "composite-pid",
                                             "composite-hinf", "motor-pd", "sp-composite"],
                   help="controller (default hinf; with a design file hinf/linear use its γ)")
    p.add_argument("--plant-error", type=number("--plant-error", lo=0.0, lo_open=False),
                   default=0.0,
                   help="relative parameter error of the simulated plant, e.g. 0.1 = ±10 %%")
    p.add_argument("--seed", type=integer("--seed", 0), default=0,
                   help="seed of the plant error draw")
    p.add_argument("--robot", type=path_value("--robot"),
                   help="the robot, when it is not where the design file says")
    _robot_options(p)
    p.add_argument("--gamma", type=gamma_value(),
                   help="γ or 'auto' (only when DESIGN is a robot name)")
    p.add_argument("--degree", type=integer("--degree", 1),
                   help="feedback degree (only when DESIGN is a robot)")
    p.add_argument("--control-period", type=number("--control-period", lo=0.0),
                   default=1e-3, help="zero-order-hold period [s] (default 1e-3)")
    p.add_argument("--torque-limit",
                   type=numbers("--torque-limit", lo=0.0, allow_inf=True),
                   help="saturation |u_j| ≤ limit [N·m], scalar or a,b,c")
    p.add_argument("--x0-offset", type=numbers("--x0-offset"),
                   help="x(0) = x*(0) + offset, 4n comma-separated values")
    p.add_argument("--out", type=path_value("--out"), required=True, help="output folder")
    p.add_argument("--no-animation", action="store_true", help="do not write animation.html")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--sensors", type=path_value("--sensors"),
                   help="output feedback: measured signals, a comma list of q, theta, qdot, "
                   "thetadot (default: the full state)")
    p.add_argument("--noise", type=numbers("--noise", lo=0.0, lo_open=False),
                   help="white measurement noise std [rad, rad/s], scalar or one "
                   "per signal (with --sensors)")
    p.add_argument("--resolution", type=number("--resolution", lo=0.0),
                   help="encoder counts per revolution, e.g. 131072 (with --sensors)")
    p.add_argument("--observer", choices=["auto", "ekf", "hinf"],
                   help="state observer (with --sensors; default auto)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("run", help="run an experiment described in a TOML file",
                       description="Run an experiment TOML (see experiments/ and "
                       "fjr_pin.experiment for the schema).")
    p.add_argument("experiment", metavar="EXPERIMENT.toml", help="the experiment file")
    p.add_argument("--t-final", type=number("--t-final", lo=0.0),
                   help="override [simulation] t_final [s]")
    p.add_argument("--out", type=path_value("--out"),
                   help="override [output] dir (default out/<file stem>)")
    p.add_argument("--no-animation", action="store_true", help="do not write animation.html")
    p.add_argument("--allow-outside-output", action="store_true",
                   help="let [output] dir be an absolute path or lead outside the "
                   "experiment file's folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("view", help="serve an animation live in meshcat (loopback)",
                       description="Serve the animation of a result folder (written by "
                       "simulate/run) or of an experiment TOML (run first, nothing written) "
                       "on 127.0.0.1 until Ctrl-C.")
    p.add_argument("target", metavar="RESULT_DIR|EXPERIMENT.toml")
    p.add_argument("--port", type=integer("--port", 1, 65535),
                   help="web port (default: the first free one from 7000)")
    p.add_argument("--host", default="127.0.0.1", type=host_value,
                   help="address the web page listens on (default 127.0.0.1, this machine "
                   "only; another address is reachable from other machines: a warning "
                   "is printed)")
    p.add_argument("--t-final", type=number("--t-final", lo=0.0),
                   help="override t_final of an experiment TOML [s]")
    p.add_argument("--ghosts", choices=("thin", "solid"), default="thin",
                   help="draw the motor/reference/estimate ghosts as thin stick figures "
                   "over the robot (default) or as solid translucent copies of its shapes")
    p.add_argument("--no-block", action="store_true",
                   help="start the server in the background and return once its URL "
                   "answers; prints the URL and the server's pid (stop it with kill PID)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_view)
    return ap


def _one_line(text: str) -> str:
    """Multi-line messages (lists of differences) joined with "; "."""
    parts = [p.strip().lstrip("- ").strip() for p in text.splitlines()]
    return "; ".join(p for p in parts if p).replace(":; ", ": ")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fjr-pin`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    0 success, 1 a run that diverged (or an internal error), 2 a user error (one line on
    stderr in the command line's words), 130 interrupted by Ctrl-C.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv[:1]
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        args = get_argument_parser().parse_args(argv)
        if debug:  # Python's own warnings, with their files and lines
            return int(args.func(args))
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(command)
            return int(args.func(args))
    except BrokenPipeError:
        # the reader went away (`fjr-pin robots | head`): stop quietly, like other tools
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces a closed stdout
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        # Ctrl-C: one line and the shell's convention 128 + SIGINT; files and result
        # folders are written atomically, so an interrupted command leaves no partial one
        if debug:
            raise
        print("fjr-pin: interrupted", file=sys.stderr)
        return 130
    except MemoryError as exc:
        if debug:
            raise
        less = {
            "run": "a shorter --t-final, or in the experiment file a longer [simulation] "
                   "control_period or output_period, a larger record_every, a lower "
                   "[controller] degree",
            "design": "a lower --degree",
        }.get(command or "", "a shorter --t-final, a longer --control-period, a lower "
                             "--degree")
        print(f"fjr-pin: error: not enough memory for this request ({_one_line(str(exc))}); "
              f"ask for less ({less})", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI turns user errors into one line
        if debug:
            raise
        from fjr_pin.exceptions import FjrPinError

        if isinstance(exc, (FjrPinError, FileNotFoundError, PermissionError)):
            print(f"fjr-pin: error: {_one_line(cli_words(exc, command))}", file=sys.stderr)
            return 2
        if isinstance(exc, OSError) and exc.errno is not None:  # a full disk, a device …
            from fjr_pin._io import output_error

            where = exc.filename if exc.filename is not None else "a file"
            print(f"fjr-pin: error: {_one_line(str(output_error(where, exc, 'use')))}",
                  file=sys.stderr)
            return 2
        print(
            f"fjr-pin: internal error: {type(exc).__name__}: {_one_line(str(exc))} "
            "(rerun with --debug)", file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
