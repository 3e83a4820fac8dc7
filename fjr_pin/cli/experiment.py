r"""Experiments described in one TOML file: ``fjr-pin run experiment.toml``.

An experiment names a robot, a controller, a reference, the plant error, the simulation
and the output folder::

    [robot]        # exactly one of name / path
    name = "spong_1dof"          # a name from `fjr-pin robots`, or path = "arm.urdf"
    stiffness = 100.0            # K [N·m/rad], scalar or one per joint (optional)
    motor_inertia = 1.0          # J [kg·m²] (optional); also motor_damping, link_damping,
                                 # joints = ["j1", ...]

    [controller]
    type = "hinf"                # hinf | linear | composite-pid | composite-hinf | motor-pd
                                 # | sp-composite
    degree = 3                   # hinf only
    # operating_point = [0.0]    # q [rad] of the equilibrium the fixed schedule designs
    #                            # at (default: the reference's mean position)
    # design = "d.npz"           # run a saved design (`fjr-pin design --out`) as it is,
    #                            # with no solve; it must be a design of [robot]
    gamma = "auto"               # "auto" (= gamma_factor·γ*) or a number > γ*

    [reference]
    type = "sin"                 # q_d = offset + amplitude·sin(omega·t + phase)
    amplitude = 1.0              # [rad], scalar or one per joint
    omega = 5.0                  # [rad/s]
    # or: type = "p2p"; start = [...]; goal = [...]; duration = 2.0
    #     (degree-9 rest-to-rest polynomial; [rad], [s])

    [plant]
    relative_error = 0.0         # the simulated plant is robot.perturbed(relative_error, seed)
    seed = 0

    [simulation]
    t_final = 10.0               # [s]
    control_period = 1e-3        # zero-order hold [s]
    # torque_limit = 50.0        # |u_j| ≤ limit [N·m] (optional)
    # x0_offset = [0.1, 0, 0, 0] # x(0) = x*(0) + offset, (4n,) (optional)

    [sensors]                    # optional: output feedback (none = full state)
    measure = ["q", "theta"]     # any of q, theta, qdot, thetadot
    noise_std = 1e-4             # white noise [rad, rad/s], scalar or one per signal
    # resolution = 131072        # encoder counts per revolution (2^17)
    seed = 0                     # noise seed
    observer = "auto"            # auto | ekf | hinf  (fjr_pin.control.observers)

    [output]
    dir = "out/experiment"       # relative to this file's folder, and inside it
    animation = true             # write animation.html
    plots = true                 # write the PNG plots

Every key of every table is listed in :data:`~fjr_pin.cli.schema.SCHEMA`, which is derived
from typed dataclasses and, for ``[controller]``, from the controllers' own signatures.
:func:`load_experiment` checks the file strictly: an unknown table or key raises
:class:`~fjr_pin.exceptions.ConfigError`
with the closest valid name ("did you mean"), a wrong type raises it naming the key, the
expected type and the value found.  Values are checked further (signs, lengths) by the
library objects they are passed to.  A robot ``path`` is relative to the TOML file's
folder.

:func:`run_experiment` builds everything, simulates and writes the result folder of
:mod:`fjr_pin.sim.folder` (metrics.json, report.md, plots, animation.html, result.npz,
run.json with the full validated configuration under ``experiment``, and the completion
marker), which ``fjr-pin view DIR`` and :func:`load_run` read back.
"""

from __future__ import annotations

import difflib
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from fjr_pin._io import check_output_path, missing_file
from fjr_pin._validation import as_count, as_real_array
from fjr_pin.cli.schema import CONTROLLER_CLASSES, CONTROLLERS, REFERENCES, SCHEMA
from fjr_pin.exceptions import ConfigError, NotFoundError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.control.base import TrackingController
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference
    from fjr_pin.sim.options import SimulationOptions
    from fjr_pin.sim.sensors import Sensors
    from fjr_pin.sim.simulate import SimulationResult

__all__ = [
    "CONTROLLERS",
    "REFERENCES",
    "SCHEMA",
    "Experiment",
    "ExperimentRun",
    "build_controller",
    "build_reference",
    "build_robot",
    "build_sensors",
    "load_experiment",
    "load_run",
    "parse_reference_spec",
    "run_experiment",
]


_REQUIRED_TABLES = ("robot", "reference")


# ------------------------------------------------------------------ validation
def _suggest(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean `{close[0]}`?" if close else ""


def _got(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _validate(raw: Mapping[str, Any], source: str) -> dict[str, dict[str, Any]]:
    """Check ``raw`` against :data:`SCHEMA`; return the tables with defaults filled in."""
    where = f" in '{source}'"
    if not isinstance(raw, Mapping):
        raise ConfigError(f"the experiment{where} must be a table of tables, got {_got(raw)}")
    for table in raw:
        if table not in SCHEMA:
            raise ConfigError(
                f"unknown table [{table}]{where}{_suggest(table, list(SCHEMA))} "
                f"(tables: {', '.join(f'[{t}]' for t in SCHEMA)})"
            )
        if not isinstance(raw[table], Mapping):
            raise ConfigError(f"[{table}]{where} must be a table, got {_got(raw[table])}")
    for table in _REQUIRED_TABLES:
        if table not in raw:
            raise ConfigError(f"the experiment{where} has no [{table}] table; add one")
    out: dict[str, dict[str, Any]] = {}
    for table, keys in SCHEMA.items():
        given = dict(raw.get(table, {}))
        for key, value in given.items():
            if key not in keys:
                raise ConfigError(
                    f"unknown key `{table}.{key}`{where}{_suggest(key, list(keys))} "
                    f"(keys of [{table}]: {', '.join(keys)})"
                )
            kind = keys[key][0]
            if not kind.accepts(value):
                raise ConfigError(
                    f"`{table}.{key}`{where} must be {kind.text}, got {_got(value)}"
                )
        out[table] = given
    _check_variants(out, where)
    return out


#: [controller] keys a saved design fixes (``design = "file.npz"``): no defaults for them.
_DESIGN_FIXED = ("gamma", "degree", "penalty", "integral_action", "schedule", "gamma_factor",
                 "tracking_tolerance", "rate_tolerance", "design_error", "integral_ratio",
                 "n_points")


def _check_variants(cfg: dict[str, dict[str, Any]], where: str) -> None:
    """Per-type keys of [controller] / [reference], required keys, defaults."""
    robot = cfg["robot"]
    if ("name" in robot) == ("path" in robot):
        raise ConfigError(
            f"[robot]{where} needs exactly one of `name` (see `fjr-pin robots`) or `path` "
            f"(a URDF file), got {'both' if 'name' in robot else 'neither'}"
        )
    for table, variants in (("controller", CONTROLLERS), ("reference", REFERENCES)):
        sect = cfg[table]
        default_type = SCHEMA[table]["type"][1]
        if "type" not in sect:
            if default_type is ...:
                raise ConfigError(
                    f"`{table}.type`{where} is required: one of "
                    + ", ".join(f'"{t}"' for t in variants)
                )
            sect["type"] = default_type
        kind = sect["type"]
        allowed = variants[kind]
        for key in sect:
            if key != "type" and key not in allowed:
                raise ConfigError(
                    f"`{table}.{key}`{where} does not apply to type \"{kind}\" "
                    f"(its keys: {', '.join(allowed)})"
                )
        for key in allowed:
            default = allowed[key] if isinstance(allowed, Mapping) else SCHEMA[table][key][1]
            if "design" in sect and key in _DESIGN_FIXED:
                continue  # the design file's, not a default (run.json records what ran)
            if key not in sect:
                if default is ...:
                    raise ConfigError(
                        f"`{table}.{key}`{where} is required for type \"{kind}\""
                    )
                if default is not None:
                    sect[key] = default
    for table in ("plant", "simulation", "output"):
        for key, (_, default) in SCHEMA[table].items():
            if key not in cfg[table] and default is not None and default is not ...:
                cfg[table][key] = default


# ------------------------------------------------------------------ experiment
@dataclass(frozen=True)
class Experiment:
    """A validated experiment: ``config[table][key]`` with the defaults filled in.

    Attributes
    ----------
    config : dict
        The tables of :data:`SCHEMA` (``robot``, ``controller``, ``reference``, ``plant``,
        ``simulation``, ``output``).
    source : str
        Where it came from (a file name, or ``"<command line>"``), for messages.
    base_dir : str
        Folder against which a relative robot ``path`` is resolved.
    design_file : str or None
        The design file a ``simulate`` run was built from (recorded in ``run.json``).
    """

    config: dict[str, dict[str, Any]]
    source: str = "<experiment>"
    base_dir: str = "."
    design_file: str | None = None

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], *, source: str = "<experiment>",
                  base_dir: str | os.PathLike[str] = ".",
                  design_file: str | None = None) -> Experiment:
        """Validate ``raw`` (the TOML's tables) strictly; see the module docstring."""
        return cls(_validate(raw, source), source, str(base_dir), design_file)

    def section(self, table: str) -> dict[str, Any]:
        """A copy of one table."""
        return dict(self.config[table])

    def with_overrides(self, **tables: Mapping[str, Any]) -> Experiment:
        """A re-validated copy with keys of some tables replaced (``simulation={...}``)."""
        raw = {k: dict(v) for k, v in self.config.items()}
        for table, values in tables.items():
            raw.setdefault(table, {}).update(values)
        return Experiment.from_dict(raw, source=self.source, base_dir=self.base_dir,
                                    design_file=self.design_file)

    def robot_path(self) -> str:
        """The robot's name, or its path resolved against :attr:`base_dir`."""
        r = self.config["robot"]
        if "name" in r:
            return str(r["name"])
        p = Path(str(r["path"])).expanduser()
        return str(p if p.is_absolute() else (Path(self.base_dir) / p).resolve())

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The configuration as plain data (a robot path made absolute)."""
        cfg = {k: dict(v) for k, v in self.config.items()}
        if "path" in cfg["robot"]:
            cfg["robot"]["path"] = self.robot_path()
        return cfg


def load_experiment(path: str | os.PathLike[str]) -> Experiment:
    """Read and validate an experiment TOML file (see the module docstring).

    Raises
    ------
    FileNotFoundError
        No such file.
    ConfigError
        Not valid TOML, an unknown table or key (with a suggestion), or a wrong type.
    """
    p = Path(path)
    if not p.is_file():
        raise NotFoundError(missing_file(p, "experiment file") + "; check the path")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"experiment file '{p.name}' is not UTF-8 text ({exc.reason} at byte {exc.start}); "
            f"save it as UTF-8."
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"'{p.name}' is not valid TOML: {exc}") from None
    return Experiment.from_dict(raw, source=p.name, base_dir=p.parent.resolve())


# ------------------------------------------------------------------ reference specs
def _spec_numbers(text: str, what: str, spec: str) -> float | list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError(
            f"`--reference {spec}`: {what} must be a number or comma-separated numbers "
            f"(one per joint), got {text!r}"
        ) from None
    return vals[0] if len(vals) == 1 else vals


def parse_reference_spec(spec: str) -> dict[str, Any]:
    """Turn ``sin:AMP:OMEGA[:OFFSET]`` or ``p2p:Q0:Q1:DURATION`` into a [reference] table.

    Per-joint values are comma-separated (``sin:0.5,0.3:2``); a single value applies to
    every joint.  AMP, OFFSET, Q0, Q1 in [rad], OMEGA in [rad/s], DURATION in [s].
    """
    parts = spec.split(":")
    kind = parts[0].strip().lower()
    if kind == "sin" and len(parts) in (3, 4):
        out: dict[str, Any] = {
            "type": "sin",
            "amplitude": _spec_numbers(parts[1], "AMP", spec),
            "omega": _spec_numbers(parts[2], "OMEGA", spec),
        }
        if len(parts) == 4:
            out["offset"] = _spec_numbers(parts[3], "OFFSET", spec)
        return out
    if kind == "p2p" and len(parts) == 4:
        dur = _spec_numbers(parts[3], "DURATION", spec)
        if isinstance(dur, list):
            raise ParameterError(f"`--reference {spec}`: DURATION must be one number [s]")
        return {
            "type": "p2p",
            "start": _spec_numbers(parts[1], "Q0", spec),
            "goal": _spec_numbers(parts[2], "Q1", spec),
            "duration": dur,
        }
    raise ParameterError(
        f"`--reference` must be sin:AMP:OMEGA[:OFFSET] or p2p:Q0:Q1:DURATION "
        f"(per-joint values comma-separated, e.g. sin:0.5,0.3:2), got {spec!r}"
    )


# ------------------------------------------------------------------ builders
def _robot_kwargs(exp: Experiment) -> dict[str, Any]:
    r = exp.config["robot"]
    return {k: v for k, v in r.items() if k not in ("name", "path")}


def build_robot(exp: Experiment) -> FlexibleJointRobot:
    """The nominal (design) robot of ``exp``."""
    from fjr_pin.robot.catalog import load_robot

    return load_robot(exp.robot_path(), **_robot_kwargs(exp))


def build_plant(exp: Experiment, robot: FlexibleJointRobot) -> FlexibleJointRobot:
    """The simulated plant: ``robot`` itself, or ``robot.perturbed(relative_error, seed)``."""
    p = exp.config["plant"]
    rel = float(p["relative_error"])
    seed = as_count(p["seed"], "plant.seed", minimum=0,
                    hint=" (it seeds the plant's parameter draw, not [sensors])")
    if rel == 0.0:
        return robot
    kw = {"parameters": tuple(p["parameters"])} if "parameters" in p else {}
    return robot.perturbed(rel, seed, **kw)


def build_reference(exp: Experiment, n_joints: int) -> Reference:
    """The joint reference q_d(t) of ``exp`` for a robot with ``n_joints`` joints."""
    from fjr_pin.exceptions import DimensionError
    from fjr_pin.robot.reference import PointToPoint, Sinusoid

    r = exp.config["reference"]
    try:
        if r["type"] == "sin":
            return Sinusoid(r["amplitude"], r["omega"], r["offset"], r["phase"],
                            n_joints=n_joints)
        return PointToPoint(r["start"], r["goal"], r["duration"], r["t_start"],
                            n_joints=n_joints)
    except (ParameterError, DimensionError) as exc:
        raise type(exc)(
            f"[reference] of '{exp.source}' for a robot with n = {n_joints} joints (give one "
            f"value, or n comma-separated / listed values, per quantity): {exc}"
        ) from exc


def build_sensors(exp: Experiment) -> Sensors | None:
    """The [sensors] of ``exp`` (``None`` without ``measure``: full-state feedback)."""
    from fjr_pin.sim.sensors import Sensors

    sens = exp.config["sensors"]
    if "measure" not in sens:
        if sens:
            raise ConfigError(
                f"[sensors] in '{exp.source}' has no `measure`; add measure = [\"q\", "
                f"\"theta\"] (or any of q, theta, qdot, thetadot), or drop the table"
            )
        return None
    seed = as_count(sens.get("seed", 0), "sensors.seed", minimum=0,
                    hint=" (it seeds the measurement noise, not [plant])")
    return Sensors(sens["measure"], noise_std=sens.get("noise_std", 0.0),
                   resolution=sens.get("resolution"), seed=seed)


def _horizon(exp: Experiment) -> float:
    return float(exp.config["simulation"]["t_final"])


def build_controller(exp: Experiment, robot: FlexibleJointRobot, reference: Reference, *,
                     progress: bool | None = None) -> TrackingController:
    """The controller of ``exp`` on the design model ``robot``."""
    c = {k: v for k, v in exp.config["controller"].items() if k != "type"}
    kind = exp.config["controller"]["type"]
    if "state_weight" in c:
        c["state_weight"] = as_real_array(c["state_weight"], "controller.state_weight")
    if "operating_point" in c:
        q = as_real_array(c.pop("operating_point"), "controller.operating_point")
        if q.shape != (robot.n_joints,):
            raise ParameterError(
                f"`controller.operating_point` in '{exp.source}' needs n = {robot.n_joints} "
                f"joint positions [rad], got {q.size}"
            )
        c["operating_point"] = robot.equilibrium(q)
    if "design" in c:
        from fjr_pin.hinf.designio import load_design

        c["design"] = load_design(Path(exp.base_dir) / str(c["design"]), robot)
    cls = CONTROLLER_CLASSES[kind]
    if kind in ("hinf", "linear"):
        is_p2p = exp.config["reference"]["type"] == "p2p"
        c.update(progress=progress, horizon=_horizon(exp) if is_p2p else None,
                 control_period=exp.config["simulation"]["control_period"])
    return cast("TrackingController", cls(robot, reference, **c))


# ------------------------------------------------------------------ running
@dataclass(frozen=True)
class ExperimentRun:
    """What :func:`run_experiment` built and wrote."""

    experiment: Experiment
    robot: FlexibleJointRobot
    plant: FlexibleJointRobot
    controller: TrackingController
    result: SimulationResult
    out_dir: Path | None
    files: tuple[Path, ...] = field(default_factory=tuple)


def _x0(exp: Experiment, ctrl: TrackingController, nx: int) -> np.ndarray | None:
    off = exp.config["simulation"].get("x0_offset")
    if off is None:
        return None
    o = np.asarray(off, dtype=float)
    if o.shape != (nx,):
        raise ParameterError(
            f"`simulation.x0_offset` in '{exp.source}' needs 4n = {nx} values "
            f"([q, q̇, θ, θ̇]), got {o.size}"
        )
    x_star, _ = ctrl.desired(0.0)
    return cast(np.ndarray, np.asarray(x_star, dtype=float) + o)


def output_dir(exp: Experiment, *, allow_outside: bool = False) -> Path | None:
    """The folder ``[output] dir`` of ``exp`` names, or None if it names none.

    A relative ``dir`` is relative to the experiment file's folder
    (:attr:`Experiment.base_dir`), and the folder it names, symlinks resolved, must lie
    inside that folder: an experiment file is often someone else's, and must not write
    elsewhere on the reader's disk.  An absolute or escaping (``../x``) ``dir`` is a
    :class:`~fjr_pin.exceptions.ConfigError` unless ``allow_outside``.  The folder is also
    checked by :func:`fjr_pin._io.check_output_path`.
    """
    raw = exp.config["output"].get("dir")
    if raw is None:
        return None
    if not str(raw).strip():  # "" would mean the working directory
        check_output_path(raw, "output.dir")
    base = Path(exp.base_dir).resolve()
    p = Path(str(raw))
    full = p if p.is_absolute() else base / p
    if not allow_outside:
        resolved = full.resolve()
        if resolved == base or not resolved.is_relative_to(base):
            where = ("is an absolute path" if p.is_absolute() else
                     "is the experiment file's own folder" if resolved == base else
                     "leads outside the experiment file's folder")
            raise ConfigError(
                f"`output.dir` = {str(raw)!r} in '{exp.source}' {where} ('{base}'): an "
                f"experiment file writes only into a folder inside its own folder; use a "
                f"relative path such as \"out/run1\", give the folder on the command line "
                f"with --out DIR, or pass --allow-outside-output to write there anyway"
            )
    if not p.is_absolute() and base == Path.cwd().resolve():
        full = p  # the same folder, in the user's words
    return check_output_path(full, "output.dir")


def simulation_options(exp: Experiment) -> SimulationOptions:
    """The :class:`~fjr_pin.sim.options.SimulationOptions` of ``exp``'s [simulation] table."""
    from fjr_pin.sim.options import FIELDS, SimulationOptions

    sim = exp.config["simulation"]
    try:
        return SimulationOptions.from_mapping({k: v for k, v in sim.items() if k in FIELDS})
    except ParameterError as exc:
        raise ConfigError(f"[simulation] in '{exp.source}': {exc}") from None


def run_experiment(
    exp: Experiment,
    out_dir: str | os.PathLike[str] | None = None,
    *,
    write: bool = True,
    progress: bool | None = None,
    allow_outside_output: bool = False,
) -> ExperimentRun:
    """Build the robot, plant, reference and controller of ``exp``, simulate, write files.

    ``out_dir`` overrides ``[output] dir``; if both are missing, or ``write=False``,
    nothing is written.  The
    files are listed in the module docstring.  ``progress`` shows a bar of the stages on a
    terminal (``None``: only when stderr is one).  ``[output] dir`` is relative to the
    experiment file's folder and must stay inside it (:func:`output_dir`) unless
    ``allow_outside_output`` (the CLI's ``--allow-outside-output``).
    """
    from fjr_pin._progress import progress as _progress
    from fjr_pin.sim.simulate import simulate

    cfg = exp.config
    out: Path | None = None
    if write and out_dir is not None:
        out = check_output_path(out_dir, "out")
    elif write:
        out = output_dir(exp, allow_outside=allow_outside_output)
    steps = ["model", "controller", "simulate"]
    if out is not None:
        steps += ["files"]
    bar = iter(_progress(steps, label="fjr-pin run", enabled=progress))

    next(bar)
    robot = build_robot(exp)
    plant = build_plant(exp, robot)
    ref = build_reference(exp, robot.n_joints)
    next(bar)
    ctrl = build_controller(exp, robot, ref, progress=progress)
    sim = cfg["simulation"]
    opts = simulation_options(exp)
    sensors = build_sensors(exp)
    if sensors is not None:
        from fjr_pin.control.observers import ObserverBased

        ctrl = ObserverBased(ctrl, sensors, cfg["sensors"].get("observer", "auto"),
                             torque_limit=sim.get("torque_limit"),
                             control_period=float(sim["control_period"]))
    next(bar)
    result = simulate(plant, ctrl, float(sim["t_final"]), x0=_x0(exp, ctrl, robot.nx),
                      options=opts, sensors=sensors)
    run = ExperimentRun(exp, robot, plant, ctrl, result, out)
    if out is None:
        for _ in bar:
            pass
        return run
    next(bar)
    files = write_outputs(run, out)
    for _ in bar:
        pass
    return ExperimentRun(exp, robot, plant, ctrl, result, out, tuple(files))


def _value_fn(run: ExperimentRun) -> Callable[[float, np.ndarray], float] | None:
    """Return the value function V(x − x*(t)) for the value plot.

    V(x − x*(t)) for the value plot.  With one design (fixed schedule) V is evaluated
    once on the whole recorded run (a batch is far faster than one state at a time for a
    6-joint arm) and looked up by time; otherwise the controller's ``value``.
    """
    ctrl = run.controller
    designs = getattr(ctrl, "designs", None)
    value = getattr(ctrl, "value", None)
    if not callable(value):
        return None
    if not designs or len(designs) != 1:
        return value  # type: ignore[no-any-return]
    res = run.result
    t = np.asarray(res.t, dtype=float)
    dx = np.asarray(res.x) - np.asarray(res.x_star)
    finite = np.all(np.isfinite(dx), axis=1)
    v = np.full(t.size, np.nan)
    if np.any(finite):
        v[finite] = np.asarray(designs[0].value(dx[finite]), dtype=float)

    def lookup(tk: float, xk: np.ndarray) -> float:
        k = min(int(np.searchsorted(t, tk)), t.size - 1)
        return float(v[k]) if np.array_equal(xk, res.x[k]) else float(value(tk, xk))

    return lookup


def write_outputs(run: ExperimentRun, out: Path) -> list[Path]:
    """Write the result folder (:mod:`fjr_pin.sim.folder`) into ``out``; returns its files."""
    from fjr_pin.sim.folder import write_result_folder

    cfg = run.experiment.config
    notes = [
        f"plant error: ±{100 * cfg['plant']['relative_error']:g} % (seed "
        f"{cfg['plant']['seed']})",
        f"simulation: t_final = {cfg['simulation']['t_final']:g} s, control period "
        f"{cfg['simulation']['control_period']:g} s",
    ]
    if run.experiment.design_file:
        notes.append(f"design file: `{run.experiment.design_file}`")
    return write_result_folder(
        out, run.result, robot=run.robot, value_fn=_value_fn(run),
        experiment=run.experiment.to_dict(), design_file=run.experiment.design_file,
        notes=notes, plots=bool(cfg["output"]["plots"]),
        animation=bool(cfg["output"]["animation"]),
    )


# ------------------------------------------------------------------ reading runs
def load_run(result_dir: str | os.PathLike[str]) -> tuple[Experiment | None, SimpleNamespace]:
    """Read a result folder for ``fjr-pin view``.

    Read a result folder (:func:`fjr_pin.sim.folder.read_result_folder`: complete,
    no symlinks, files as recorded).

    Returns the experiment (None for a folder of :meth:`SimulationResult.save`) and a
    result-like object with ``t``, ``x``, ``u``, ``x_star``, ``u_star``, ``q_d`` and
    ``robot`` (the ``[robot]`` table), enough for :func:`fjr_pin.viz.serve`.
    """
    from fjr_pin.sim.folder import read_result_folder

    d = Path(result_dir)
    rec, arrays = read_result_folder(d)
    arrays.robot = rec["robot"]
    exp = None
    if isinstance(rec.get("experiment"), dict):
        exp = Experiment.from_dict(rec["experiment"], source=str(d / "run.json"), base_dir=d,
                                   design_file=rec.get("design_file"))
    return exp, arrays
