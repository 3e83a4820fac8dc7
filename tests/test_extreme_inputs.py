"""Extreme physical inputs get the library's own error, naming the parameter.

Before these checks, a stiffness of 1e-300 and a torque limit of 1e300 ended in numpy's
raw ``LinAlgError`` (a singular input weight in the Riccati step), and a stiffness of 1e300
in a misleading "not stabilisable" message.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.robot.catalog import load_robot

TAIL = ("a value this small or large overflows or vanishes in the floating-point model "
        "(singular matrices, lost modes); use a physical value within that range")


@pytest.mark.parametrize("key, value, text", [
    ("stiffness", 1e-300, "`stiffness` of joint 'joint1' is 1e-300 N·m/rad, outside "
                          "[1e-06, 1e+12] N·m/rad: "),
    ("stiffness", 1e300, "`stiffness` of joint 'joint1' is 1e+300 N·m/rad, outside "
                         "[1e-06, 1e+12] N·m/rad: "),
    ("motor_inertia", 1e-300, "`motor_inertia` of joint 'joint1' is 1e-300 kg·m², outside "
                              "[1e-12, 1e+06] kg·m²: "),
    ("motor_inertia", 1e300, "`motor_inertia` of joint 'joint1' is 1e+300 kg·m², outside "
                             "[1e-12, 1e+06] kg·m²: "),
])
def test_extreme_drive_parameters_are_refused_naming_them(key, value, text):
    with pytest.raises(fp.ParameterError, match="^" + re.escape(text + TAIL) + "$"):
        load_robot("spong_1dof", **{key: value})


@pytest.mark.parametrize("value", [1e300, 1e-300, 1e-12])
def test_extreme_torque_limits_are_refused_naming_them(spong, value):
    text = (f"`torque_limit` of joint 'joint1' is {value:g} N·m, outside [1e-09, 1e+12] N·m: "
            + TAIL + " (or inf for no limit)")
    with pytest.raises(fp.ParameterError, match="^" + re.escape(text) + "$"):
        fp.HinfTrackingController(spong, fp.Sinusoid(0.2, 1.0), degree=1, progress=False,
                                  torque_limit=value)


def test_a_small_torque_limit_in_range_is_judged_against_the_feedforward(spong):
    """1e-9 N·m is in range but below what the reference needs: that is the message."""
    with pytest.raises(fp.ParameterError, match=re.escape(
            "`torque_limit` of joint 'joint1' is 1e-09 N·m but the reference alone needs")):
        fp.HinfTrackingController(spong, fp.Sinusoid(0.2, 1.0), degree=1, progress=False,
                                  torque_limit=1e-9)


def test_the_range_edges_still_give_a_robot(spong):
    """The edges of the ranges are accepted (the model is built and linearised)."""
    for kw in ({"stiffness": 1e-6}, {"stiffness": 1e12}, {"motor_inertia": 1e-12},
               {"motor_inertia": 1e6}):
        robot = spong.with_parameters(**kw)
        A = robot.linearize(np.zeros(4), np.zeros(1)).A
        assert np.all(np.isfinite(A))
