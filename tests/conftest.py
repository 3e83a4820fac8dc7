"""Shared fixtures: the shipped robots, a damped flexible-joint UR5, a fast experiment."""

from __future__ import annotations

import importlib.resources
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from fjr_pin.robot.model import FlexibleJointRobot

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))


@pytest.fixture(scope="module")
def spong() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")


@pytest.fixture(scope="module")
def yang_fu() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")


@pytest.fixture(scope="module")
def ur5() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=[800, 800, 500, 200, 200, 100], motor_inertia=0.5,
        motor_damping=0.3, link_damping=0.1,
    )


#: A fast experiment file: motor PD on the 1-DOF arm for 0.02 s, no plots, no animation.
FAST_EXPERIMENT = """
[robot]
name = "spong_1dof"
[controller]
type = "motor-pd"
[reference]
type = "sin"
amplitude = 0.5
omega = 2.0
[simulation]
t_final = 0.02
{simulation}
{extra}
[output]
dir = {out}
animation = false
plots = false
"""


@pytest.fixture
def experiment_file() -> Callable[..., Path]:
    """``write(folder, out="out", simulation="", extra="")``: the fast experiment as
    ``folder/e.toml`` (``simulation``: more [simulation] lines, ``extra``: more tables)."""
    def write(folder: Path, out: str = "out", simulation: str = "", extra: str = "") -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "e.toml"
        path.write_text(FAST_EXPERIMENT.format(out=json.dumps(out), simulation=simulation,
                                               extra=extra), encoding="utf-8")
        return path

    return write
