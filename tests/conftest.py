"""Shared fixtures: the shipped robots and a damped flexible-joint UR5."""

from __future__ import annotations

import importlib.resources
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
