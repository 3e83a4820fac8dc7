"""Stages 1–2 and 4, the robot.

The Spong model on Pinocchio, its loaders, Taylor expansions, references and the
inverse-dynamics feedforward.
"""

from fjr_pin.robot.catalog import available_robots, load_robot
from fjr_pin.robot.feedforward import InverseDynamics
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import (
    CallableReference,
    Constant,
    PointToPoint,
    Reference,
    Sinusoid,
    Superposition,
)

__all__ = [
    "CallableReference",
    "Constant",
    "FlexibleJointRobot",
    "InverseDynamics",
    "PointToPoint",
    "Reference",
    "Sinusoid",
    "Superposition",
    "available_robots",
    "load_robot",
]
