"""The default design's rules: designs along the reference's poses, and the degree rule.

- ``reference_poses``: one pose for a constant reference; along a straight move the first
  is the mean position, the next the farthest reference pose (an end), and every pose of
  the reference lies within the covering radius of the chosen ones;
- the pose blend: at a design pose its own design alone, in between a convex weight;
- ``nonlinear_demand`` of a linear design never exceeds the exact worst case of its gain
  over the design-error ellipsoid (``torque_demand``, Cauchy–Schwarz), and the degree rule
  falls back to degree 1 exactly when the degree-3 feedback's demand exceeds the headroom.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.control.auto_penalty import torque_demand
from fjr_pin.control.hinf import nonlinear_demand, reference_poses
from fjr_pin.robot.random_arms import random_arm


def test_constant_reference_has_one_pose() -> None:
    poses = reference_poses(fp.Constant([0.2, -0.1]), None, 8)
    np.testing.assert_allclose(poses, [[0.2, -0.1]], atol=1e-12)


def test_poses_cover_a_straight_move() -> None:
    """q from a to b (|b − a| = 0.9·√2 rad): 8 poses on the segment, the first its time
    mean, the second an end; every sampled reference pose within |b − a|/7 of a pose."""
    a, b = np.array([-0.45, 0.0]), np.array([0.45, 0.9])
    ref = fp.PointToPoint(a, b, 2.0, t_start=1.0)
    poses = reference_poses(ref, None, 8)
    assert poses.shape == (8, 2)
    qs = np.asarray(ref(np.linspace(0.0, 3.0, 257)))
    np.testing.assert_allclose(poses[0], qs.mean(axis=0), atol=5e-3)  # another grid
    assert min(np.linalg.norm(poses[1] - a), np.linalg.norm(poses[1] - b)) < 1e-12
    along = (poses - a) @ (b - a) / np.dot(b - a, b - a)
    np.testing.assert_allclose(a + np.outer(along, b - a), poses, atol=1e-12)  # on it
    gaps = np.min(np.linalg.norm(qs[:, None, :] - poses[None], axis=2), axis=1)
    assert np.max(gaps) <= np.linalg.norm(b - a) / 7


@pytest.mark.slow
def test_pose_blend_is_local_and_convex(yang_fu: fp.FlexibleJointRobot) -> None:
    """At a design pose's time the blend is that design (λ = 0); elsewhere λ ∈ [0, ½]."""
    ref = fp.PointToPoint([0.8, 1.0], [1.4, 1.5], 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fp.HinfTrackingController(yang_fu, ref, degree=1, schedule="pose", n_points=4,
                                      progress=False)
    assert len(c.designs) == 4
    i, _, lam = c._blend(2.0)  # the end pose, chosen second
    assert (i, lam) == (1, 0.0)
    for t in np.linspace(0.0, 2.0, 21):
        _, _, lam = c._blend(float(t))
        assert 0.0 <= lam <= 0.5


@pytest.mark.slow
def test_demand_of_a_linear_design_is_bounded_by_cauchy_schwarz(
        yang_fu: fp.FlexibleJointRobot) -> None:
    """Sampled demand ≤ the exact ellipsoid maximum of the gain's rows, and ≥ 0.9 of it
    (the sampled directions include the axes and 16 random ones)."""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    c = fp.HinfTrackingController(yang_fu, ref, degree=1, schedule="fixed", progress=False)
    assert c.auto is not None
    e0 = np.full(2, 0.05)
    K = np.asarray(c.designs[0].u_poly.homogeneous(1).T, dtype=float)
    exact = float(np.max(torque_demand(K, e0) / c.auto.headroom))
    got = nonlinear_demand(c.designs, e0, c.auto.headroom)
    assert got <= exact * (1 + 1e-12)
    assert got >= 0.9 * exact


def _arm4_move() -> tuple[fp.FlexibleJointRobot, fp.Reference, np.ndarray]:
    """Random arm 4 (3 joints, tune half), a 0.9 rad move and 2·max(peak, gravity) + 1."""
    robot = random_arm(4).robot()
    n = robot.n_joints
    qc = np.array([0.0] + [0.3 * (-1) ** j for j in range(n - 1)])
    ref = fp.PointToPoint(qc - 0.45, qc + 0.45, 2.0, t_start=1.0)
    _, us = fp.InverseDynamics(robot).feedforward(ref, np.linspace(0.0, 5.0, 401))
    poses = np.random.default_rng(0).uniform(-np.pi, np.pi, (64, n))
    grav = np.max([np.abs(robot.gravity_torque(q)) for q in poses], axis=0)
    own = 2.0 * np.maximum(np.max(np.abs(us), axis=0), grav) + 1.0
    return robot, ref, np.maximum.accumulate(own[::-1])[::-1]


@pytest.mark.slow
def test_degree_rule_falls_back_where_the_cubic_terms_saturate() -> None:
    """On arm 4's move the degree-3 feedback asks for more than the headroom at the design
    error (its demand is recomputed here from an explicit degree-3 design): the default
    falls back to degree 1; with ``degree=3`` given, it is kept."""
    robot, ref, limit = _arm4_move()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auto = fp.HinfTrackingController(robot, ref, schedule="fixed", torque_limit=limit,
                                         progress=False)
        three = fp.HinfTrackingController(robot, ref, schedule="fixed", degree=3,
                                          torque_limit=limit, progress=False)
    assert three.auto is not None
    demand = nonlinear_demand(three.designs, np.full(robot.n_joints, 0.05),
                              three.auto.headroom)
    assert demand > 1.0
    assert auto.nonlinear_demand == pytest.approx(demand, rel=1e-9)
    assert auto.degree == 1 and auto.designs[0].degree == 1
    assert three.degree == 3 and three.designs[0].degree == 3
    assert auto.name.startswith("linear H∞")


@pytest.mark.slow
def test_degree_rule_keeps_degree_three_where_it_fits(yang_fu: fp.FlexibleJointRobot
                                                      ) -> None:
    """The 2-DOF arm's degree-3 design keeps the design error within the headroom."""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    c = fp.HinfTrackingController(yang_fu, ref, schedule="fixed", progress=False)
    assert c.nonlinear_demand <= 1.0
    assert c.degree == 3


@pytest.mark.slow
def test_scheduled_controller_in_a_batch_matches_single_runs(spong: fp.FlexibleJointRobot
                                                             ) -> None:
    """One pose-scheduled controller driving 3 plants in one batch: each loop equals its
    single run (the compiled group kernel once read past its one-owner table here)."""
    from fjr_pin.sim import simulate_batch

    c = fp.HinfTrackingController(spong, fp.Sinusoid(1.0, 5.0), degree=1, progress=False)
    assert len(c.designs) > 1
    plants = [spong, spong.perturbed(0.1, seed=1), spong.perturbed(0.1, seed=2)]
    x0 = c.desired(0.0)[0] + np.array([0.3, 0.0, 0.1, 0.0])
    batch = simulate_batch(plants, c, 0.5, np.tile(x0, (3, 1)))
    for p, b in zip(plants, batch, strict=True):
        single = fp.simulate(p, c, 0.5, x0=x0)
        np.testing.assert_allclose(b.x, single.x, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("schedule", ["pose", "reference"])
def test_scheduled_law_is_the_controllers_blend(yang_fu: fp.FlexibleJointRobot,
                                                schedule: str) -> None:
    """The scheduled sampled law gives, at every sample and for one or several rows,
    clip(u*_k + blend of the two designs' feedback) as the controller's own row-by-row law
    computes it; the pose blends taken from x*(t_k) are those of the reference itself."""
    from fjr_pin.control.base import Controller

    ref = fp.PointToPoint([0.8, 1.0], [1.4, 1.5], 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = fp.HinfTrackingController(yang_fu, ref, degree=3, schedule=schedule, n_points=4,
                                      progress=False)
    assert len(c.designs) > 1
    times = np.arange(0, 1201) * 1e-3
    periods = np.full(times.shape, 1e-3)
    law = c.sampled_law(times, periods)
    rows = Controller.sampled_law(c, times, periods)
    rng = np.random.default_rng(0)
    blended = 0
    for k in range(0, times.size, 37):
        X = c.desired(float(times[k]))[0] + 0.05 * rng.standard_normal((3, 8))
        i, j, lam = c._blend(float(times[k]))
        blended += lam != 0.0 and i != j
        for B in (1, 3):
            got = np.atleast_2d(law(k, X[:B]))
            np.testing.assert_allclose(got, rows(k, X[:B]), rtol=1e-12, atol=1e-12)
    assert blended > 5  # the samples cross between designs
