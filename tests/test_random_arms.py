"""The random-arm population of the held-out benchmark, and the sum of references."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin.robot.random_arms import random_arm, random_arms


def test_population_is_reproducible_and_split_in_two_disjoint_halves() -> None:
    """Arm i is the same draw every time; even indices tune, odd ones report."""
    assert random_arm(5).urdf == random_arm(5).urdf
    tune, report = random_arms(30, "tune"), random_arms(30, "report")
    assert len(tune) == len(report) == 15
    assert {a.index for a in tune}.isdisjoint({a.index for a in report})
    assert all(a.index % 2 == 0 for a in tune) and all(a.index % 2 == 1 for a in report)


def test_draws_respect_the_documented_distribution() -> None:
    """Joints 2–7, axes z then y then x/y/z, l ∈ [0.15, 0.6] m, k ∈ [3e3, 3e4] N·m/rad,
    J ∈ [0.05, 1] kg·m², D_m ∈ [0, 1], payload ∈ [0.5, 2] kg, |d| ∈ [0.03, 0.15] m, over 60 arms."""
    arms = random_arms(60)
    assert {a.n_joints for a in arms} <= set(range(2, 8))
    assert len({a.n_joints for a in arms}) >= 5
    for a in arms:
        assert a.axes[:2] == ("z", "y") and set(a.axes) <= {"x", "y", "z"}
        assert np.all((a.link_length >= 0.15) & (a.link_length <= 0.6))
        assert np.all((a.stiffness >= 3e3) & (a.stiffness <= 3e4))
        assert np.all((a.motor_inertia >= 0.05) & (a.motor_inertia <= 1.0))
        assert np.all((a.motor_damping >= 0.0) & (a.motor_damping <= 1.0))
        assert 0.5 <= a.payload <= 2.0
        assert np.all((np.abs(a.link_offset) >= 0.03) & (np.abs(a.link_offset) <= 0.15))


@pytest.mark.parametrize("index", [0, 1, 2])
def test_the_robot_has_the_drawn_masses_and_a_positive_mass_matrix(index: int) -> None:
    """Pinocchio's total mass is Σ m_j + payload; M(q) is symmetric positive definite at a
    random pose; the drives are the drawn ones."""
    a = random_arm(index)
    robot = a.robot()
    assert robot.n_joints == a.n_joints
    total = pin.computeTotalMass(pin.buildModelFromXML(a.urdf))
    assert total == pytest.approx(float(np.sum(a.link_mass)) + a.payload, rel=1e-12)
    q = np.random.default_rng(index).uniform(-1, 1, a.n_joints)
    M = robot.mass_matrix(q)
    np.testing.assert_allclose(M, M.T, atol=1e-12)
    assert np.linalg.eigvalsh(M)[0] > 0
    np.testing.assert_allclose(robot.stiffness, a.stiffness)
    np.testing.assert_allclose(robot.motor_inertia, a.motor_inertia)


def test_bad_arguments_name_the_parameter() -> None:
    with pytest.raises(fp.ParameterError, match="`index`"):
        random_arm(-1)
    with pytest.raises(fp.ParameterError, match="`half`"):
        random_arms(4, "test")  # type: ignore[arg-type]


def test_a_sum_of_sines_has_the_summed_derivatives() -> None:
    """(a + b)⁽ᵏ⁾ = a⁽ᵏ⁾ + b⁽ᵏ⁾ for k = 0 … 4, by the closed form of each sine."""
    ref = fp.Sinusoid(0.2, 1.0, offset=0.3) + fp.Sinusoid(0.1, 3.1, phase=0.5)
    ref2 = ref.for_joints(2)
    t = np.array([0.0, 0.4, 2.7])
    d = ref2.derivatives(t)
    for k in range(5):
        want = (0.2 * 1.0**k * np.sin(1.0 * t + k * math.pi / 2)
                + 0.1 * 3.1**k * np.sin(3.1 * t + 0.5 + k * math.pi / 2)
                + (0.3 if k == 0 else 0.0))
        np.testing.assert_allclose(d[k], np.tile(want[:, None], (1, 2)), rtol=1e-13,
                                   atol=1e-14)
    assert ref.structure() == (None, ())  # two frequencies: no common period
    same = fp.Sinusoid(0.2, 2.0) + fp.Sinusoid(0.1, 2.0, phase=1.0)
    assert same.structure() == (pytest.approx(math.pi), ())
    move = fp.PointToPoint(0.0, 1.0, 2.0, t_start=1.0) + fp.Sinusoid(0.1, 2.0)
    assert move.structure() == (None, (1.0, 3.0))


def test_a_sum_of_different_sizes_is_refused() -> None:
    with pytest.raises(fp.DimensionError, match="different sizes"):
        fp.Sinusoid([0.1, 0.2], 1.0) + fp.Sinusoid([0.1, 0.2, 0.3], 1.0)


def test_the_feedforward_of_a_sum_tracks_on_a_random_arm() -> None:
    """x*(t), u*(t) of a two-frequency sine on a drawn 3-joint arm are finite, and the
    exact feedforward equals the sum's link reference."""
    a = next(arm for arm in random_arms(10) if arm.n_joints == 3)
    robot = a.robot()
    ref = fp.Sinusoid(np.full(3, 0.2), 1.0, offset=[0.0, 0.3, -0.3]) + fp.Sinusoid(
        np.full(3, 0.1), 3.1, phase=0.5)
    xs, us = fp.InverseDynamics(robot).feedforward(ref, np.array([0.0, 0.5, 1.0]))
    assert np.all(np.isfinite(xs)) and np.all(np.isfinite(us))
    np.testing.assert_allclose(xs[:, :3], ref(np.array([0.0, 0.5, 1.0])), atol=1e-14)
