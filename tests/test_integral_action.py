"""Integral action under saturation: no NaN, a bounded integrator, the bound's cause.

The failure this guards against: with back-calculation alone, a saturated design drives
ξ until its integral torque F_ξξ cancels the excess of the whole input; on a 7-joint arm
with harmonic drives that took ξ far outside the range where the degree-3 feedback is
linear in ξ, its cubic terms in ξ then grew faster than the back-calculation pulled back,
and ξ overflowed (NaN torques after 0.93 s).  The polynomial now sees ξ only where its integral
torque is within the actuator limits, |F_ξξ|_j ≤ τ̄_j, and the feedback is continued
linearly in ξ beyond.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin.robot.random_arms import random_arm

REF_2DOF = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])


def _integral_torque(c: fp.HinfTrackingController) -> np.ndarray:
    """v = F_ξξ, F_ξ read from the design's linear part (not from the controller's maps)."""
    n = c.n_joints
    F = np.asarray(c.designs[0].u_poly.homogeneous(1).T, dtype=float)
    return F[:, 4 * n:] @ c.integral


@pytest.mark.slow
def test_held_saturating_error_settles_the_integrator(yang_fu: fp.FlexibleJointRobot
                                                      ) -> None:
    """A 0.5 rad link error from a set-point held for 3 s against a 30 N·m limit: u stays
    finite and within the limit, and ξ settles where the back-calculation balances the error,
    δq = F_ξ⁻¹(u − sat u)/T_t (its change over the last second is < 1e-9 of its size),
    instead of growing by h·δq every sample (1.5 rad·s after 3 s)."""
    lim = 30.0
    c = fp.HinfTrackingController(yang_fu, fp.Constant([1.0, 1.2]), degree=3,
                                  integral_action=True, torque_limit=lim, progress=False)
    h = 1e-3
    xis = []
    for k in range(3000):
        t = k * h
        x = c.desired(t)[0].copy()
        x[:2] += 0.5
        u = c.sampled(t, x, h)
        assert np.all(np.isfinite(u))
        assert np.all(np.abs(u) <= lim)
        xis.append(c.integral)
    xi = np.array(xis)
    assert np.max(np.abs(xi[-1] - xi[-1000])) < 1e-9 * np.max(np.abs(xi[-1]))
    assert np.max(np.abs(xi[-1])) < 0.5


@pytest.mark.slow
def test_feedback_is_linear_in_the_integral_beyond_the_range(
        yang_fu: fp.FlexibleJointRobot) -> None:
    """Beyond |F_ξξ| ≤ τ̄ the input's slope in ξ is F_ξ (read from the design's linear part):
    u(ξ + Δ) − u(ξ) = F_ξΔ when both lie beyond the range on the same side; inside the
    range the cubic terms make it differ."""
    lim = 30.0
    c = fp.HinfTrackingController(yang_fu, REF_2DOF, degree=3, integral_action=True,
                                  torque_limit=lim, progress=False)
    n = 2
    F = np.asarray(c.designs[0].u_poly.homogeneous(1).T, dtype=float)[:, 4 * n:]
    xs = c.desired(0.0)[0]
    x = xs.copy()
    x[:2] += 0.05
    far = np.linalg.solve(F, np.array([5.0, 4.0]) * lim)
    step = np.linalg.solve(F, np.array([1.0, 0.5]) * lim)
    c._xi = far
    u0 = c.feedback(0.0, x, xs)
    c._xi = far + step
    u1 = c.feedback(0.0, x, xs)
    np.testing.assert_allclose(u1 - u0, F @ step, rtol=1e-10)


@pytest.mark.slow
def test_integral_bound_is_a_no_op_inside_the_limits(yang_fu: fp.FlexibleJointRobot
                                                     ) -> None:
    """Small errors never touch the clamp: ξ is the plain rectangle-rule integral."""
    c = fp.HinfTrackingController(yang_fu, REF_2DOF, degree=1, integral_action=True,
                                  torque_limit=1e3, progress=False)
    h, e = 1e-3, np.array([1e-3, -2e-3])
    for k in range(101):
        t = k * h
        x = c.desired(t)[0].copy()
        x[:2] += e
        c.sampled(t, x, h)
    np.testing.assert_allclose(c.integral, 100 * h * e, rtol=1e-12)


def _harmonic_drive_arm() -> tuple[fp.FlexibleJointRobot, fp.Reference, np.ndarray]:
    """Random arm 22 (7 joints) with drives k ∈ [5e3, 1.5e4] N·m/rad, J ∈ [0.1, 0.5]
    kg·m², its two-frequency sine and limits 2·max(feedforward peak, gravity) + 1 N·m."""
    a = random_arm(22)
    n = a.n_joints
    rng = np.random.default_rng(22)
    k, J = rng.uniform(5e3, 1.5e4, n), rng.uniform(0.1, 0.5, n)
    robot = fp.FlexibleJointRobot.from_model(pin.buildModelFromXML(a.urdf), k, J,
                                             motor_damping=a.motor_damping,
                                             link_damping=np.zeros(n))
    qc = np.array([0.0] + [0.3 * (-1) ** j for j in range(n - 1)])
    ref = fp.Sinusoid(np.full(n, 0.2), 1.0, offset=qc) + fp.Sinusoid(np.full(n, 0.1), 3.1,
                                                                    phase=0.5)
    _, us = fp.InverseDynamics(robot).feedforward(ref, np.linspace(0.0, 10.0, 401))
    poses = np.random.default_rng(0).uniform(-np.pi, np.pi, (64, n))
    grav = np.max([np.abs(robot.gravity_torque(q)) for q in poses], axis=0)
    limit = 2.0 * np.maximum(np.max(np.abs(us), axis=0), grav) + 1.0
    return robot, ref, limit


@pytest.mark.slow
def test_no_nan_on_a_saturating_seven_joint_arm() -> None:
    """The reported case: integral action on a 7-joint harmonic-drive arm that saturates
    from a 0.05 rad start.  Before the bound ξ reached 1e129 rad·s and the torque was NaN at
    t = 0.93 s on the nominal plant; now every torque is finite, the 1.2 s run succeeds on
    the nominal and a ±10 % plant."""
    robot, ref, limit = _harmonic_drive_arm()
    c = fp.HinfTrackingController(robot, ref, degree=3, integral_action=True,
                                  torque_limit=limit, progress=False)
    n = robot.n_joints
    for plant in (robot, robot.perturbed(0.1, seed=1)):
        x0 = c.desired(0.0)[0].copy()
        x0[:n] += 0.05
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = fp.simulate(plant, c, 1.2, x0=x0, options=fp.SimulationOptions(
                control_period=1e-3, torque_limit=limit, rtol=1e-6))
        assert r.success
        assert np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.x))
