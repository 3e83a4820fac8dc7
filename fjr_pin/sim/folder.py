"""Result folders of simulation runs.

What ``fjr-pin simulate/run --out`` and :meth:`SimulationResult.save`
write, and what ``fjr-pin view`` opens.

==================  =====================================================================
``metrics.json``    the run's metrics (``e_l2``, ``e_linf``, ``du_l2``, ``du_linf``,
                    ``u_linf``, …) at the top level, plus ``per_joint``, ``success``,
                    ``status``, ``message``, ``wall_time``
``report.md``       a short human-readable summary
``*.png``           :func:`fjr_pin.viz.save_all_plots` (tracking error, effort, twist, V)
``animation.html``  :func:`fjr_pin.viz.save_html` (self-contained meshcat page)
``result.npz``      arrays ``t``, ``x``, ``u``, ``x_star``, ``u_star``, ``q_d`` (and ``y``,
                    ``x_hat`` of an output-feedback run)
``run.json``        ``{"format": "fjr_pin.run", "format_version": 1, "robot": {…},
                    "controller": {…}, "reference": {…}, "experiment": {…} or null,
                    "design_file", "status", "metrics"}``; ``robot`` is a ``[robot]``
                    table of the experiment schema (a name or URDF path, K, J, dampings,
                    joints), from which ``view`` rebuilds the robot; ``experiment`` is the
                    full configuration of a ``run``/``simulate``
``COMPLETE.json``   the completion marker, written last: every file with its size and
                    SHA-256 (:mod:`fjr_pin._io`)
==================  =====================================================================

The folder is written by :func:`fjr_pin._io.result_folder`: into a hidden staging
folder, whose files are moved into place before the marker is written, so a reader
refuses a folder whose writing was interrupted (Ctrl-C, a full disk).  The marker is also
the folder's ownership record: a later save replaces only the files it lists (while
unchanged), keeps every other file, and refuses to overwrite one it did not write.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from fjr_pin._io import array_text, atomic_path, atomic_write_text, check_result_folder
from fjr_pin._io import result_folder as _result_folder
from fjr_pin.exceptions import ConfigError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.sim.result import SimulationResult

__all__ = [
    "RUN_FORMAT_VERSION",
    "describe_controller",
    "describe_reference",
    "describe_robot",
    "metrics_record",
    "read_result_folder",
    "robot_from_table",
    "write_result_folder",
]

#: Version of ``run.json``.
RUN_FORMAT_VERSION = 1
_ARRAYS = ("stiffness", "motor_inertia", "motor_damping", "link_damping")


def _plain(value: Any) -> Any:
    """JSON-able copy: arrays and numpy scalars as Python lists and numbers."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return repr(value)


def describe_robot(robot: FlexibleJointRobot) -> dict[str, Any]:
    """A ``[robot]`` table that rebuilds ``robot`` (:func:`robot_from_table`).

    ``name`` when ``robot`` is a robot of the catalogue loaded from its own URDF,
    otherwise ``path`` (absolute); plus K, J, the dampings and the actuated joints.  A
    robot with no URDF file gets ``urdf_text`` instead (written beside the result as
    ``robot.urdf`` by :func:`write_result_folder`).
    """
    table: dict[str, Any] = {}
    path = robot.urdf_path
    if path is not None and _catalog_path(robot.name) == str(Path(path).resolve()):
        table["name"] = robot.name
    else:
        if path is not None and Path(path).is_file():
            table["path"] = str(Path(path).resolve())
        elif robot.urdf_text is not None:
            table["urdf_text"] = robot.urdf_text
    for key in _ARRAYS:
        table[key] = [float(v) for v in getattr(robot, key)]
    table["joints"] = list(robot.joint_names)
    return table


@functools.lru_cache(maxsize=64)
def _catalog_path(name: str) -> str | None:
    """The URDF the catalogue loads for ``name`` (None if it is not a catalogue name)."""
    from fjr_pin.robot.catalog import resolve_robot, robot_names

    if name not in robot_names():
        return None
    try:
        return str(Path(resolve_robot(name).path).resolve())
    except (OSError, ValueError):  # pragma: no cover - partial installs
        return None


def robot_from_table(table: Mapping[str, Any], base_dir: str | os.PathLike[str] = "."
                     ) -> FlexibleJointRobot:
    """Load the robot of a ``[robot]`` table.

    The robot of a ``[robot]`` table (``name`` or ``path`` relative to ``base_dir``,
    and the keyword parameters of :func:`fjr_pin.load_robot`).
    """
    from fjr_pin.robot.catalog import load_robot

    if "name" in table:
        source = str(table["name"])
    elif "path" in table:
        p = Path(str(table["path"])).expanduser()
        source = str(p if p.is_absolute() else (Path(base_dir) / p).resolve())
    else:
        raise ConfigError(
            "the robot record has neither `name` nor `path`: the robot cannot be rebuilt "
            "(it was made without a URDF file)"
        )
    keys = (*_ARRAYS, "joints")
    return load_robot(source, **{k: table[k] for k in keys if table.get(k) is not None})


def describe_reference(reference: Any) -> dict[str, Any] | None:
    """Return the ``[reference]`` table of a reference.

    A ``[reference]`` table of a :class:`Sinusoid` or :class:`PointToPoint` (per-joint
    lists), ``{"type": "other", "repr": ...}`` for another reference, None for none.
    """
    from fjr_pin.robot.reference import PointToPoint, Sinusoid

    if reference is None:
        return None
    if isinstance(reference, Sinusoid):
        keys = ("amplitude", "omega", "offset", "phase")
        return {"type": "sin", **{k: _plain(getattr(reference, k)) for k in keys}}
    if isinstance(reference, PointToPoint):
        return {"type": "p2p", "start": _plain(reference.q_start),
                "goal": _plain(reference.q_goal), "duration": float(reference.duration),
                "t_start": float(reference.t_start)}
    return {"type": "other", "repr": repr(reference)}


def describe_controller(controller: Any) -> dict[str, Any]:
    """``controller.describe()`` (name, gains, γ …) as plain data, NaNs dropped."""
    desc = controller.describe() if hasattr(controller, "describe") else {}
    desc = {"name": getattr(controller, "name", type(controller).__name__), **desc}
    return {k: _plain(v) for k, v in desc.items()
            if not (isinstance(v, float) and math.isnan(v))}


def metrics_record(result: SimulationResult) -> dict[str, Any]:
    """The content of ``metrics.json``: overall metrics at the top level, then details."""
    rec: dict[str, Any] = {k: float(v) for k, v in result.metrics.items()}
    rec["per_joint"] = {k: np.asarray(v).tolist() for k, v in result.metrics_per_joint.items()}
    rec.update(success=bool(result.success), status=result.status, message=result.message,
               t_fail=result.t_fail, wall_time=float(result.wall_time))
    return rec


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    if isinstance(v, list) and all(isinstance(x, (int, float)) for x in v):
        return array_text(np.asarray(v, dtype=float))
    return str(v)


def _report(result: SimulationResult, robot: Mapping[str, Any], controller: Mapping[str, Any],
            reference: Mapping[str, Any] | None, notes: Sequence[str],
            files: Sequence[str]) -> str:
    name = robot.get("name") or Path(str(robot.get("path", "robot"))).stem
    ctrl = ", ".join(f"{k} = {_fmt(v)}" for k, v in controller.items())
    ref = ", ".join(f"{k} = {_fmt(v)}" for k, v in (reference or {}).items()) or "none"
    lines = [
        f"# fjr_pin run: {controller.get('name', 'controller')} on {name}",
        "",
        f"- robot: `{name}` (n = {len(robot.get('joints', []))}, "
        f"K = {_fmt(robot.get('stiffness'))} N·m/rad, "
        f"J = {_fmt(robot.get('motor_inertia'))} kg·m²)",
        f"- controller: {ctrl}",
        f"- reference: {ref}",
        *[f"- {note}" for note in notes],
        "",
        f"Status: **{result.status}** — {result.message}" if result.message else
        f"Status: **{result.status}**",
        "",
        "| metric | value |",
        "|---|---|",
        *[f"| {k} | {v:.6g} |" for k, v in result.metrics.items()],
        "",
        "e = q − q_d [rad], Δu = u − u* [N·m]; ‖·‖₂ = (∫|·|²dt)^(1/2), ‖·‖∞ = max over t "
        "and joints.",
        "",
        "## Files",
        "",
        *[f"- `{f}`" for f in sorted(files)],
    ]
    return "\n".join(lines) + "\n"


def write_result_folder(
    out: str | os.PathLike[str],
    result: SimulationResult,
    *,
    robot: FlexibleJointRobot | None = None,
    value_fn: Callable[[float, np.ndarray], float] | None = None,
    experiment: Mapping[str, Any] | None = None,
    design_file: str | None = None,
    notes: Sequence[str] = (),
    plots: bool = True,
    animation: bool = True,
) -> list[Path]:
    """Write the result folder of the module docstring at ``out``; returns its files.

    ``robot`` draws the animation (default: rebuilt from ``result.robot``); ``value_fn``
    adds the V plot; ``experiment``, ``design_file`` and ``notes`` (report lines) come
    from the command line.  ``out`` must be new, empty, or an earlier result folder
    (:func:`fjr_pin._io.result_folder`: only the files of the earlier result are
    replaced, other files are kept, and a file that would be replaced but is not ours is
    a :class:`~fjr_pin.exceptions.ResultFolderError`).
    """
    from fjr_pin import __version__, viz

    table = dict(result.robot or (describe_robot(robot) if robot is not None else {}))
    if not table:
        raise ParameterError(
            "this result does not record its robot; pass `robot=` to save it"
        )
    target = Path(out)
    with _result_folder(out, "out") as tmp:  # not Path(out): Path("") is the cwd
        if "urdf_text" in table:
            atomic_write_text(tmp / "robot.urdf", str(table.pop("urdf_text")))
            table["path"] = "robot.urdf"
        atomic_write_text(tmp / "metrics.json",
                          json.dumps(metrics_record(result), indent=2) + "\n")
        estimates: dict[str, Any] = {}
        if getattr(result, "y", None) is not None and getattr(result, "x_hat", None) is not None:
            estimates = {"y": result.y, "x_hat": result.x_hat}  # output-feedback runs
        with atomic_path(tmp / "result.npz") as p:
            np.savez_compressed(p, t=result.t, x=result.x, u=result.u, x_star=result.x_star,
                                u_star=result.u_star, q_d=result.q_d, **estimates)
        controller = dict(result.controller or {})
        record = {
            "format": "fjr_pin.run",
            "format_version": RUN_FORMAT_VERSION,
            "fjr_pin_version": __version__,
            "robot": table,
            "controller": controller,
            "reference": result.reference,
            "simulation_options": getattr(result, "options", None),
            "experiment": _plain(experiment) if experiment is not None else None,
            "design_file": design_file,
            "status": result.status,
            "metrics": {k: float(v) for k, v in result.metrics.items()},
        }
        atomic_write_text(tmp / "run.json", json.dumps(record, indent=2) + "\n")
        if plots:
            viz.save_all_plots(result, tmp, value_fn=value_fn)
        if animation:
            drawn = robot if robot is not None else robot_from_table(table, tmp)
            viz.save_html(drawn, result, tmp / "animation.html")
        names = [*sorted(n for n in os.listdir(tmp) if not n.startswith(".")), "report.md"]
        atomic_write_text(tmp / "report.md", _report(result, table, controller,
                                                     result.reference, notes, names))
    return [target / n for n in names]


def read_result_folder(directory: str | os.PathLike[str]) -> tuple[dict[str, Any],
                                                                   SimpleNamespace]:
    """``(run record, arrays)`` of a complete result folder.

    The folder must pass :func:`fjr_pin._io.check_result_folder` (marker present, no
    symlink, every file as recorded); the arrays ``t``, ``x``, ``u``, ``x_star``,
    ``u_star``, ``q_d`` are what :func:`fjr_pin.viz.serve` needs.  A record without a
    ``robot`` table (older folders) takes it from its ``experiment``.
    """
    d = Path(directory)
    check_result_folder(d)
    rj, rn = d / "run.json", d / "result.npz"
    try:
        rec = json.loads(rj.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"'{rj}' is not a readable run record: {exc}") from None
    if not isinstance(rec, dict) or rec.get("format") != "fjr_pin.run":
        raise ConfigError(f"'{rj}' is not an fjr_pin run record")
    version = rec.get("format_version")
    if not isinstance(version, int) or version > RUN_FORMAT_VERSION:
        raise ConfigError(f"'{rj}' has format version {version!r}; this fjr_pin reads "
                          f"{RUN_FORMAT_VERSION}; upgrade fjr_pin")
    if not isinstance(rec.get("robot"), dict):
        exp = rec.get("experiment")
        if not isinstance(exp, dict) or not isinstance(exp.get("robot"), dict):
            raise ConfigError(f"'{rj}' records no robot")
        rec["robot"] = exp["robot"]
    try:
        with np.load(rn, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"'{rn}' is not a readable result: {exc}") from None
    return rec, SimpleNamespace(**arrays)
