"""The robots fjr_pin knows by name: its ``urdf/`` models and example-robot-data arms.

:func:`available_robots` lists them without building any Pinocchio model (it only
reads the URDF text to count joints), and :func:`resolve_robot` turns what a user
types on the command line (a name, a URDF path, or the TOML beside a URDF) into a
:class:`RobotInfo`.  :func:`load_robot` goes one step further and builds the
:class:`~fjr_pin.model.FlexibleJointRobot`.
"""

from __future__ import annotations

import difflib
import importlib.resources
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fjr_pin._io import missing_file
from fjr_pin.exceptions import ArgumentError, ModelError, URDFNotFoundError
from fjr_pin.robot.loading import ERD_ARMS, erd_urdf_path, read_text
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.parameters import read_parameters_file

__all__ = ["RobotInfo", "available_robots", "resolve_robot", "load_robot"]


@dataclass(frozen=True)
class RobotInfo:
    """A robot that can be loaded.

    Attributes
    ----------
    name : str
        Short name (``"spong_1dof"``, ``"ur5"``) or the file stem for a path.
    source : str
        ``"fjr_pin"`` (shipped in ``urdf/``), ``"example-robot-data"`` or ``"file"``.
    n_joints : int
        Number of actuated (flexible) joints with the default joint selection.
    path : str
        The URDF file.
    joints : tuple of str or None
        Default joint selection (``None``: every movable joint).
    parameters_file : str or None
        The TOML with spring/motor parameters beside the URDF, if any.
    """

    name: str
    source: str
    n_joints: int
    path: str
    joints: tuple[str, ...] | None = None
    parameters_file: str | None = None


def _movable_joints(urdf_text: str) -> list[str]:
    """Names of the non-fixed joints of a URDF text, in file order."""
    root = ET.fromstring(urdf_text)
    return [
        j.get("name", "")
        for j in root.iter("joint")
        if j.get("type") not in (None, "fixed") and j.find("mimic") is None
    ]


def _shipped_dir() -> Path:
    return Path(str(importlib.resources.files("fjr_pin._urdf")))


def _shipped() -> dict[str, Path]:
    d = _shipped_dir()
    return {p.stem: p for p in sorted(d.glob("*.urdf"))}


def _info_for_file(path: Path, name: str, source: str, joints: tuple[str, ...] | None) -> RobotInfo:
    toml = path.with_suffix(".toml")
    if joints is None and toml.is_file():
        tj = read_parameters_file(toml).get("joints")
        if tj is not None:
            joints = tuple(tj)
    if joints is not None:
        n = len(joints)
    else:
        try:
            n = len(_movable_joints(read_text(path, "URDF")))
        except ET.ParseError as exc:
            raise ModelError(f"URDF '{path.name}' is not valid XML: {exc}") from exc
    return RobotInfo(
        name=name,
        source=source,
        n_joints=n,
        path=str(path),
        joints=joints,
        parameters_file=str(toml) if toml.is_file() else None,
    )


def available_robots() -> list[RobotInfo]:
    """List the robots loadable by name: shipped ``urdf/`` first, then example-robot-data arms.

    No Pinocchio model is built; the joint count comes from the URDF text and the
    default joint selection.
    """
    out = [_info_for_file(p, stem, "fjr_pin", None) for stem, p in _shipped().items()]
    for name, (_, joints) in ERD_ARMS.items():
        try:
            path = erd_urdf_path(name)
        except (OSError, AttributeError, ImportError):  # pragma: no cover - partial installs
            continue
        out.append(_info_for_file(path, name, "example-robot-data", joints))
    return out


def robot_names() -> list[str]:
    """Names accepted by :func:`resolve_robot` (shipped first, then example-robot-data)."""
    return list(_shipped()) + list(ERD_ARMS)


def resolve_robot(name_or_path: str | os.PathLike[str]) -> RobotInfo:
    """Find the robot a user means.

    Parameters
    ----------
    name_or_path : str or path
        One of: a path to a URDF file; a path to a TOML file with the same stem as
        a URDF beside it; a name from ``urdf/`` (``"spong_1dof"``); an
        example-robot-data arm (``"ur5"``, ``"panda"``, ...).

    Raises
    ------
    URDFNotFoundError
        If nothing matches; the message lists the valid names with a suggestion.
    """
    if not isinstance(name_or_path, (str, os.PathLike)) or isinstance(
            os.fspath(name_or_path), bytes):
        raise ArgumentError(
            f"`name_or_path` must be a robot name or a path (text), got "
            f"{type(name_or_path).__name__}; see `fjr-pin robots` for the names")
    text = os.fspath(name_or_path)
    p = Path(text)
    if p.suffix.lower() in (".urdf", ".toml") or os.sep in text or "/" in text:
        if p.suffix.lower() == ".toml":
            urdf = p.with_suffix(".urdf")
            if not p.is_file():
                raise URDFNotFoundError(missing_file(text, "parameter file") + ".")
            if not urdf.is_file():
                raise URDFNotFoundError(
                    f"parameter file '{text}' has no URDF beside it: expected '{urdf.name}' "
                    f"in the same folder."
                )
            p = urdf
        if not p.is_file():
            raise URDFNotFoundError(
                missing_file(text, "URDF file") + "; check the path, or pass a robot name "
                "(see `fjr-pin robots`)."
            )
        return _info_for_file(p, p.stem, "file", None)
    shipped = _shipped()
    if text in shipped:
        return _info_for_file(shipped[text], text, "fjr_pin", None)
    if text in ERD_ARMS:
        return _info_for_file(erd_urdf_path(text), text, "example-robot-data", ERD_ARMS[text][1])
    names = robot_names()
    close = difflib.get_close_matches(text, names, n=1)
    hint = f" Did you mean '{close[0]}'?" if close else ""
    raise URDFNotFoundError(
        f"unknown robot '{text}'.{hint} Valid names: {', '.join(names)}; "
        f"or pass a path to a .urdf file."
    )


def load_robot(name_or_path: str | os.PathLike[str], **kwargs: Any) -> FlexibleJointRobot:
    """Resolve ``name_or_path`` (see :func:`resolve_robot`) and build the flexible-joint robot.

    Keyword arguments go to :meth:`FlexibleJointRobot.from_urdf` (``stiffness``,
    ``motor_inertia``, ``motor_damping``, ``link_damping``, ``gravity``, ``joints``)
    and override the TOML beside the URDF.
    """
    info = resolve_robot(name_or_path)
    if info.joints is not None and kwargs.get("joints") is None:
        kwargs["joints"] = list(info.joints)
    if info.source == "example-robot-data":
        kwargs.setdefault("name", info.name)
    return FlexibleJointRobot.from_urdf(info.path, **kwargs)
