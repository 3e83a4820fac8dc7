"""Saved designs that know their robot: :func:`save_design` / :func:`load_design`.

:meth:`HinfDesign.save` writes the polynomials, γ and the design's metadata (for
robot-derived designs ``model_hash``, ``robot``, ``x0``, ``u0`` from ``robot.taylor``).
This layer adds a versioned record of the robot's parameters,

    ``{"format_version", "model_hash", "name", "n", "joint_names", "stiffness",
    "motor_inertia", "motor_damping", "link_damping", "gravity", "link_mass"}``

under ``metadata["robot_record"]``, and on load compares it with the robot the design is
loaded against.  Every difference is listed in one
:class:`~fjr_pin.exceptions.DesignMismatchError` ("stiffness[joint1]: file 100, robot
110"); differences the parameters do not explain (link masses, geometry) show as the
model hash.  Files are written atomically (a temporary file, then :func:`os.replace`),
so an interrupted save leaves the previous file or none, never a partial one.

The files themselves (their format, the checks that make a file data one can trust) are
:mod:`fjr_pin.hinf.designfile`: :func:`read_design` and :func:`write_design` here are its
:func:`~fjr_pin.hinf.designfile.read_record` and
:func:`~fjr_pin.hinf.designfile.write_record` for an
:class:`~fjr_pin.hinf.hji.HinfDesign`.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fjr_pin.exceptions import DesignFileError, DesignMismatchError, ParameterError
from fjr_pin.hinf.designfile import MAX_DESIGN_BYTES, read_record, write_record
from fjr_pin.hinf.hji import HinfDesign

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = [
    "MAX_DESIGN_BYTES",
    "ROBOT_RECORD_VERSION",
    "check_design",
    "load_design",
    "read_design",
    "robot_record",
    "save_design",
    "write_design",
]

#: Version of the robot record written by :func:`save_design`.
ROBOT_RECORD_VERSION = 1

_ARRAYS = ("stiffness", "motor_inertia", "motor_damping", "link_damping")


def robot_record(robot: FlexibleJointRobot) -> dict[str, Any]:
    """The JSON-able record of ``robot`` that :func:`save_design` stores (see the module doc)."""
    return {
        "format_version": ROBOT_RECORD_VERSION,
        "model_hash": robot.model_hash(),
        "name": robot.name,
        "n": robot.n_joints,
        "joint_names": list(robot.joint_names),
        **{k: [float(v) for v in getattr(robot, k)] for k in _ARRAYS},
        "gravity": [float(v) for v in robot.gravity],
        "link_mass": [float(robot.model.inertias[j].mass) for j in range(1, robot.model.njoints)],
    }


def _differences(saved: dict[str, Any], robot: FlexibleJointRobot) -> list[str]:
    now = robot_record(robot)
    diffs: list[str] = []
    if saved.get("n") != now["n"]:
        diffs.append(f"n (joints): file {saved.get('n')}, robot {now['n']}")
    if list(saved.get("joint_names", [])) != now["joint_names"]:
        diffs.append(f"joint_names: file {saved.get('joint_names')}, robot {now['joint_names']}")
    names = now["joint_names"]
    for k in (*_ARRAYS, "link_mass"):
        a, b = saved.get(k), now[k]
        if a is None or len(a) != len(b):
            diffs.append(f"{k}: file {a}, robot {b}")
            continue
        for j, (va, vb) in enumerate(zip(a, b, strict=True)):
            if float(va) != float(vb):
                diffs.append(f"{k}[{names[j]}]: file {float(va):.17g}, robot {float(vb):.17g}")
    if [float(v) for v in saved.get("gravity", [])] != now["gravity"]:
        diffs.append(f"gravity: file {saved.get('gravity')}, robot {now['gravity']}")
    if saved.get("model_hash") != now["model_hash"]:
        extra = "" if diffs else " (link inertias, geometry or joint axes differ)"
        diffs.append(
            f"model_hash: file {str(saved.get('model_hash'))[:12]}…, robot "
            f"{now['model_hash'][:12]}…{extra}"
        )
    return diffs


def save_design(
    design: HinfDesign, path: str | os.PathLike[str], robot: FlexibleJointRobot, *,
    overwrite: bool = False,
) -> Path:
    """Write ``design`` with a record of ``robot`` to ``path`` (``.npz``, atomically).

    An existing file is replaced as by :func:`write_design` (only an fjr_pin design file,
    unless ``overwrite``).

    Raises
    ------
    DesignMismatchError
        If the design records a ``model_hash`` (it came from ``robot.taylor``) of another
        robot; nothing is written.
    """
    from fjr_pin.robot.model import FlexibleJointRobot

    if not isinstance(design, HinfDesign):
        raise ParameterError(f"`design` must be an HinfDesign, got {type(design).__name__}.")
    if not isinstance(robot, FlexibleJointRobot):
        raise ParameterError(f"`robot` must be a FlexibleJointRobot, got {type(robot).__name__}.")
    own = design.metadata.get("model_hash")
    if own is not None and own != robot.model_hash():
        raise DesignMismatchError(
            f"the design was computed for another robot (model_hash {str(own)[:12]}…, "
            f"`robot` has {robot.model_hash()[:12]}…); pass the robot it was designed on."
        )
    if design.n_states != robot.nx:
        raise DesignMismatchError(
            f"the design has {design.n_states} states but `robot` has 4n = {robot.nx}."
        )
    meta = dict(design.metadata)
    meta["robot_record"] = robot_record(robot)
    tagged = dataclasses.replace(design, metadata=meta)
    return write_design(tagged, path, overwrite=overwrite)


def load_design(path: str | os.PathLike[str], robot: FlexibleJointRobot) -> HinfDesign:
    """Read a design written by :func:`save_design` and check it belongs to ``robot``.

    Raises
    ------
    FileNotFoundError
        No such file.
    DesignMismatchError
        The file is not a design, is of a newer format, or was saved for a robot that
        differs from ``robot`` (:func:`check_design`); the message lists every difference.
    """
    design = read_design(path)
    check_design(design, robot, what=f"design '{Path(path).name}'", path=path)
    return design


#: Relative difference per degree allowed between a design's plant polynomials and the
#: robot's own expansion (on top of the expansions' recorded error estimates).
PLANT_TOLERANCE = 1e-6


def check_design(design: HinfDesign, robot: FlexibleJointRobot, *, what: str = "the design",
                 path: str | os.PathLike[str] | None = None) -> None:
    """Refuse ``design`` unless it was solved for ``robot``.

    Two checks, both naming what differs:

    * the robot record (:func:`robot_record`, written by :func:`save_design`) or, for an
      unsaved design, the ``model_hash`` that ``robot.taylor`` recorded, against
      ``robot``;
    * the design's plant polynomials f, G_u, G_w against ``robot``'s own Taylor expansion
      at the recorded operating point (with the integrators of an integral-action design):
      per degree k, ``‖c_k(file) − c_k(robot)‖ ≤ (PLANT_TOLERANCE + 10·ε_k)·max(1, ‖c_k‖)``
      with ε_k the expansions' recorded error estimates.  A record edited to name another
      robot therefore does not pass: the polynomials are the ones it was solved on.

    Raises
    ------
    DesignMismatchError
        The design records no robot, or another one (a :class:`DesignFileError` for a
        malformed record).
    """
    name = what
    rec = design.metadata.get("robot_record")
    if rec is None:
        own = design.metadata.get("model_hash")
        if own is None:
            raise DesignMismatchError(
                f"{name} records no robot (saved with HinfDesign.save from a user system?); "
                f"load it with `HinfDesign.load`, or re-save it with "
                f"`save_design(design, path, robot)`."
            )
        if own != robot.model_hash():
            raise DesignMismatchError(
                f"{name} does not belong to this robot: model_hash: file "
                f"{str(own)[:12]}…, robot {robot.model_hash()[:12]}… (the file has no "
                f"parameter record; re-save it with `save_design` to see what differs)."
            )
    else:
        _check_record(rec, robot, name, path)
    diffs = _plant_differences(design, robot)
    if diffs:
        raise DesignMismatchError(
            f"{name} was not solved for this robot: its plant polynomials differ from "
            f"'{robot.name}''s own expansion ({'; '.join(diffs)}); its header may have been "
            f"edited.  Solve a design for this robot (`fjr-pin design`, `solve_hji`)."
        )


def _check_record(rec: Any, robot: FlexibleJointRobot, name: str,
                  path: str | os.PathLike[str] | None) -> None:
    def malformed() -> DesignFileError:
        return DesignFileError(f"{name} has a malformed robot record; re-save it with "
                               f"`save_design(design, path, robot)`.",
                               path="" if path is None else str(path))

    version = rec.get("format_version") if isinstance(rec, dict) else None
    if not isinstance(rec, dict) or not isinstance(version, int) or isinstance(version, bool):
        raise malformed()
    if version > ROBOT_RECORD_VERSION:
        raise DesignMismatchError(
            f"{name} has a robot record of version {version}, newer than "
            f"this fjr_pin ({ROBOT_RECORD_VERSION}); upgrade fjr_pin."
        )
    try:
        diffs = _differences(rec, robot)
    except (TypeError, ValueError, AttributeError):
        raise malformed() from None
    if diffs:
        raise DesignMismatchError(
            f"{name} was saved for a different robot ('{rec.get('name')}'); "
            f"{len(diffs)} difference(s):\n  - " + "\n  - ".join(diffs)
        )


def _plant_differences(design: HinfDesign, robot: FlexibleJointRobot) -> list[str]:
    """What differs between ``design.system`` and ``robot``'s expansion (see check_design)."""
    meta = design.metadata
    sys_ = design.system
    n = robot.n_joints
    if "x0" not in meta or "u0" not in meta:
        return ["the design records no operating point (x0, u0)"]
    try:
        x0 = np.asarray(meta["x0"], dtype=float).reshape(robot.nx)
        u0 = np.asarray(meta["u0"], dtype=float).reshape(n)
    except (TypeError, ValueError):
        return [f"its operating point has not the shapes (4n,) = ({robot.nx},), (n,) = ({n},)"]
    extra = sys_.n_states - robot.nx
    if extra not in (0, n):
        return [f"{sys_.n_states} states, robot 4n = {robot.nx}"]
    own = robot.taylor(x0, u0, sys_.f.degree)
    if extra:
        own = own.with_integrators(range(n), sys_.state_names[robot.nx:])
    est = {int(k): float(v) for k, v in own.metadata.get("relative_error", {}).items()}
    saved = {int(k): float(v) for k, v in
             (sys_.metadata.get("relative_error") or {}).items()
             if isinstance(v, (int, float))}
    diffs: list[str] = []
    for label, a, b in (("f", sys_.f, own.f), ("G_u", sys_.g_u, own.g_u),
                        ("G_w", sys_.g_w, own.g_w)):
        if a.shape != b.shape or a.degree != b.degree:
            diffs.append(f"{label}: shape/degree {a.shape}/{a.degree}, robot "
                         f"{b.shape}/{b.degree}")
            continue
        for k, (ca, cb) in enumerate(zip(a.coeffs, b.coeffs, strict=True)):
            kk = k + (label != "f")  # G's degree-k terms are f's degree k + 1
            tol = PLANT_TOLERANCE + 10.0 * max(est.get(kk, 0.0), saved.get(kk, 0.0))
            scale = max(1.0, float(np.linalg.norm(cb)))
            rel = float(np.linalg.norm(np.asarray(ca) - np.asarray(cb))) / scale
            if not rel <= tol:
                diffs.append(f"{label} degree {k}: relative difference {rel:.3g} > {tol:.3g}")
    return diffs



def write_design(design: HinfDesign, path: str | os.PathLike[str], *,
                 overwrite: bool = False) -> Path:
    """Write ``design`` to an ``.npz`` file atomically and return its path.

    :func:`fjr_pin.hinf.designfile.write_record` (the round trip through
    :func:`read_design` is exact; an existing file is replaced only if it is an fjr_pin
    design file, or with ``overwrite=True``).
    """
    return write_record(design, path, overwrite=overwrite)


def read_design(
    path: str | os.PathLike[str],
    *,
    expect: dict[str, Any] | None = None,
    max_bytes: int = MAX_DESIGN_BYTES,
) -> HinfDesign:
    """Read and validate a design file as an :class:`~fjr_pin.hinf.hji.HinfDesign`.

    :func:`fjr_pin.hinf.designfile.read_record` (the one validated path: its checks,
    ``expect`` and ``max_bytes``, and the errors it raises), made an
    :class:`~fjr_pin.hinf.hji.HinfDesign`.
    """
    return HinfDesign.from_record(read_record(path, expect=expect, max_bytes=max_bytes))
