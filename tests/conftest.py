"""Shared fixtures: the shipped robots, a damped flexible-joint UR5, the 1-DOF sine
reference and its default H∞ tracking design, a fast experiment file.

Every fixture is module-scoped or function-scoped: a test module gets its own copy, so
modules stay independent of each other and of the order pytest-xdist runs them in.
"""

from __future__ import annotations

import importlib.resources
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from fjr_pin.control import HinfTrackingController
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Sinusoid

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


@pytest.fixture(scope="module")
def ref() -> Sinusoid:
    """q_d = sin 5t [rad], the 1-DOF tracking reference of the batch and campaign tests."""
    return Sinusoid(1.0, 5.0)


@pytest.fixture(scope="module")
def spong_hinf(spong: FlexibleJointRobot, ref: Sinusoid) -> HinfTrackingController:
    """The default degree-3 H∞ tracking design of the 1-DOF arm for ``ref``."""
    return HinfTrackingController(spong, ref, degree=3, progress=False)


# ------------------------------------------------------------- the slow tier
SLOW_LIST = Path(__file__).resolve().parent / "slow_tests.txt"


def _slow_ids() -> frozenset[str]:
    """Node ids of ``tests/slow_tests.txt`` (written by ``tests/measure_slow.py``)."""
    lines = SLOW_LIST.read_text(encoding="utf-8").splitlines()
    return frozenset(s for s in (ln.strip() for ln in lines) if s and not s.startswith("#"))


#: The simulation keywords of earlier releases are an error in the tests: a test that means
#: to check their deprecation catches the warning (``pytest.warns``, ``deprecated_call``).
DEPRECATED_KEYWORDS = pytest.mark.filterwarnings(
    "error:.*is deprecated; pass options=:DeprecationWarning")
#: Test files that still call with the earlier keywords, without the error (none: every
#: test passes ``options=``, and those that check the deprecation catch the warning).
OLD_KEYWORD_FILES: tuple[str, ...] = ()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark ``slow`` every test listed in ``tests/slow_tests.txt`` (by its node id, or by
    its function's id for all its parametrisations); make the deprecated simulation
    keywords an error outside :data:`OLD_KEYWORD_FILES`."""
    slow = _slow_ids()
    for item in items:
        rel = item.nodeid
        if rel in slow or rel.split("[", 1)[0] in slow:
            item.add_marker(pytest.mark.slow)
        if not item.path.name.startswith(OLD_KEYWORD_FILES):
            item.add_marker(DEPRECATED_KEYWORDS)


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
