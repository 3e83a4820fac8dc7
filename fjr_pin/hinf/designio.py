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
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fjr_pin.exceptions import DesignMismatchError, ParameterError
from fjr_pin.hinf.hji import HinfDesign

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["ROBOT_RECORD_VERSION", "load_design", "robot_record", "save_design"]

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
    design: HinfDesign, path: str | os.PathLike[str], robot: FlexibleJointRobot
) -> Path:
    """Write ``design`` with a record of ``robot`` to ``path`` (``.npz``, atomically).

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
    return tagged.save(path)


def load_design(path: str | os.PathLike[str], robot: FlexibleJointRobot) -> HinfDesign:
    """Read a design written by :func:`save_design` and check it belongs to ``robot``.

    Raises
    ------
    FileNotFoundError
        No such file.
    DesignMismatchError
        The file is not a design, is of a newer format, or was saved for a robot that
        differs from ``robot``; the message lists every difference.
    """
    try:
        design = HinfDesign.load(path)
    except (DesignMismatchError, FileNotFoundError):
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        # numpy's message for a file that is not an .npz talks about pickles; say what it is
        raise DesignMismatchError(
            f"'{Path(path).name}' is not an fjr_pin design file (it cannot be read as the .npz "
            f"archive that `save_design` writes: {type(exc).__name__}); pass a file written by "
            f"`save_design` or `HinfDesign.save`."
        ) from exc
    rec = design.metadata.get("robot_record")
    if rec is None:
        own = design.metadata.get("model_hash")
        if own is None:
            raise DesignMismatchError(
                f"design '{Path(path).name}' records no robot (saved with HinfDesign.save "
                f"from a user system?); load it with `HinfDesign.load`, or re-save it with "
                f"`save_design(design, path, robot)`."
            )
        if own != robot.model_hash():
            raise DesignMismatchError(
                f"design '{Path(path).name}' does not belong to this robot: model_hash: file "
                f"{str(own)[:12]}…, robot {robot.model_hash()[:12]}… (the file has no "
                f"parameter record; re-save it with `save_design` to see what differs)."
            )
        return design
    if not isinstance(rec, dict):
        raise DesignMismatchError(f"design '{Path(path).name}' has a malformed robot record.")
    version = int(rec.get("format_version", 0))
    if version > ROBOT_RECORD_VERSION:
        raise DesignMismatchError(
            f"design '{Path(path).name}' has a robot record of version {version}, newer than "
            f"this fjr_pin ({ROBOT_RECORD_VERSION}); upgrade fjr_pin."
        )
    diffs = _differences(rec, robot)
    if diffs:
        raise DesignMismatchError(
            f"design '{Path(path).name}' was saved for a different robot "
            f"('{rec.get('name')}'); {len(diffs)} difference(s):\n  - " + "\n  - ".join(diffs)
        )
    if design.metadata.get("model_hash", rec["model_hash"]) != rec["model_hash"]:
        raise DesignMismatchError(  # pragma: no cover - save_design refuses such files
            f"design '{Path(path).name}' is inconsistent: its model_hash and robot record differ."
        )
    return design
