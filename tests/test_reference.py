"""Tests of fjr_pin.reference and fjr_pin.feedforward (inverse-dynamics feedforward)."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import pytest

from fjr_pin.exceptions import DimensionError, ParameterError
from fjr_pin.robot.feedforward import InverseDynamics
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import CallableReference, Constant, PointToPoint, Sinusoid

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
G = 9.8

# 8th-order central difference weights for a first derivative (offsets 1..4)
C8 = (4 / 5, -1 / 5, 4 / 105, -1 / 280)


def d_dt(f, t, h):
    """8th-order central difference of f at t."""
    return sum(c * (f(t + (k + 1) * h) - f(t - (k + 1) * h)) for k, c in enumerate(C8)) / h


# ----------------------------------------------------------------- references


def test_sinusoid_values_and_derivatives_are_consistent():
    """q_d = offset + A sin(ωt + φ), and each derivative is the time derivative of the previous."""
    ref = Sinusoid([0.5, 0.4], [1.0, 3.0], offset=[1.0, 1.2], phase=[0.0, 0.3])
    t = 0.77
    np.testing.assert_allclose(
        ref(t), [1.0 + 0.5 * np.sin(t), 1.2 + 0.4 * np.sin(3 * t + 0.3)], rtol=1e-15
    )
    D = ref.derivatives(t)
    assert D.shape == (5, 2)
    for k in range(1, 5):
        np.testing.assert_allclose(
            D[k], d_dt(lambda s, k=k: ref.derivatives(s)[k - 1], t, 1e-2), rtol=1e-9, atol=1e-9
        )


def test_vectorised_derivatives_match_scalar_calls():
    """derivatives over an array of N times has shape (5, N, n) and equals scalar calls."""
    ref = PointToPoint([0.0, 1.0], [1.0, -1.0], duration=2.0, t_start=0.5)
    ts = np.linspace(0.0, 3.0, 7)
    D = ref.derivatives(ts)
    assert D.shape == (5, 7, 2)
    for i, t in enumerate(ts):
        np.testing.assert_array_equal(D[:, i, :], ref.derivatives(t))


def test_scalar_references_broadcast_to_any_robot():
    """Scalar-defined references size themselves for n joints; fixed sizes must match."""
    assert Sinusoid(1.0, 5.0).for_joints(3).n_joints == 3
    np.testing.assert_array_equal(Constant(0.3).for_joints(2)(1.0), [0.3, 0.3])
    assert PointToPoint(0.0, 1.0, 1.0).for_joints(4).n_joints == 4
    with pytest.raises(DimensionError, match="2 joint"):
        Sinusoid([1.0, 2.0], 5.0).for_joints(3)


def test_point_to_point_is_c4_rest_to_rest():
    """PointToPoint starts and ends at rest with derivatives 1–4 zero and reaches the goal."""
    q0, q1, T, t0 = np.array([0.2, -1.0]), np.array([1.5, 0.5]), 1.7, 0.3
    ref = PointToPoint(q0, q1, T, t_start=t0)
    for t in (t0 - 1.0, t0, t0 + T, t0 + T + 2.0):
        D = ref.derivatives(t)
        np.testing.assert_allclose(D[1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref(t0), q0, atol=1e-15)
    np.testing.assert_allclose(ref(t0 + T), q1, atol=1e-14)
    np.testing.assert_allclose(ref(t0 + T + 5.0), q1, atol=1e-14)
    # continuity of all five rows across both ends, and inside, derivatives are consistent
    eps = 1e-9  # q⁽⁴⁾ grows like 15120·Δq·(t − t0)/T⁵ from the ends: about 2e-6 at eps
    for te in (t0, t0 + T):
        np.testing.assert_allclose(
            ref.derivatives(te - eps), ref.derivatives(te + eps), atol=1e-5
        )
    for t in (t0 + 0.2, t0 + 0.9, t0 + 1.5):
        for k in range(1, 5):
            np.testing.assert_allclose(
                ref.derivatives(t)[k],
                d_dt(lambda s, k=k: ref.derivatives(s)[k - 1], t, 1e-3),
                rtol=1e-7, atol=1e-7,
            )
    # the motion is monotone (p(s) increasing on (0, 1))
    s = ref(np.linspace(t0, t0 + T, 200))
    assert np.all(np.diff(s[:, 0]) >= 0) and np.all(np.diff(s[:, 1]) >= 0)


@pytest.mark.parametrize(
    ("build", "exception", "match"),
    [
        (lambda: PointToPoint(0.0, 1.0, duration=0.0), ParameterError,
         r"`duration` must be a finite number > 0 \[s\], got 0\.0"),
        (lambda: Sinusoid([1.0, 2.0], [1.0, 2.0, 3.0]), DimensionError, "different lengths"),
        (lambda: Sinusoid(np.nan, 1.0), ParameterError, "`amplitude` must be finite"),
        (lambda: Sinusoid(1.0, 1.0).derivatives(np.ones((2, 2))), DimensionError, "`t`"),
        (lambda: CallableReference(lambda t: np.zeros((4, 1)), 1).derivatives(0.0),
         DimensionError, r"returned shape \(4, 1\)"),
        (lambda: InverseDynamics(_spong())(Sinusoid([1.0, 1.0], 1.0), 0.0),
         DimensionError, "2 joint"),
        (lambda: InverseDynamics(_spong())(lambda t: t, 0.0), ParameterError, "Reference"),
    ],
)
def test_reference_errors(build, exception, match):
    """Bad references raise the documented error naming the parameter."""
    with pytest.raises(exception, match=match):
        build()


def _spong() -> FlexibleJointRobot:
    return FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")


# ----------------------------------------------------------------- inverse dynamics


def test_spong_initial_state_of_sin_5t(spong):
    """For q_d = sin 5t on the paper's link, x*(0) = [0, 5, 0, 4.24] (paper's x0)."""
    x0, u0 = InverseDynamics(spong)(Sinusoid(1.0, 5.0), 0.0)
    np.testing.assert_allclose(x0, [0.0, 5.0, 0.0, 4.24], atol=1e-12)


def test_spong_feedforward_closed_form(spong):
    """θ* = q + (q̈ + 9.8 sin q)/k and u* = J θ̈* + k(θ* − q), derived by hand, at random times."""
    ref = Sinusoid(1.0, 5.0)
    ff = InverseDynamics(spong)
    k, J = 100.0, 1.0
    for t in np.random.default_rng(0).uniform(0, 10, 25):
        w = 5.0
        q, v, a = np.sin(w * t), w * np.cos(w * t), -(w**2) * np.sin(w * t)
        j, s = -(w**3) * np.cos(w * t), w**4 * np.sin(w * t)
        th = q + (a + G * np.sin(q)) / k
        thd = v + (j + G * np.cos(q) * v) / k
        thdd = a + (s + G * (np.cos(q) * a - np.sin(q) * v**2)) / k
        u = J * thdd + k * (th - q)
        x_star, u_star = ff(ref, t)
        np.testing.assert_allclose(x_star, [q, v, th, thd], rtol=1e-13, atol=1e-13)
        assert u_star[0] == pytest.approx(u, rel=1e-12, abs=1e-10)


def _check_flatness(robot, ref, times, h, rtol):
    """Central difference in time of x*(t) equals f(x*, u*)."""
    ff = InverseDynamics(robot)
    for t in times:
        x_star, u_star = ff(ref, t)
        xdot_fd = d_dt(lambda s: ff(ref, s)[0], t, h)
        xdot = robot.dynamics(x_star, u_star)
        scale = np.abs(xdot).max()
        np.testing.assert_allclose(xdot, xdot_fd, rtol=0, atol=rtol * scale)


def test_two_dof_feedforward_satisfies_the_dynamics(yang_fu):
    """For q_d1 = 1 − 0.5 sin t, q_d2 = 1.2 − 0.4 sin t: d x*/dt = f(x*, u*) to 1e-6 relative."""
    ref = Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    _check_flatness(yang_fu, ref, np.random.default_rng(1).uniform(0, 10, 6), 1e-2, 1e-6)


def test_ur5_damped_feedforward_satisfies_the_dynamics(ur5):
    """With link and motor damping on the UR5, d x*/dt = f(x*, u*) (to 1e-8 relative)."""
    rng = np.random.default_rng(2)
    ref = Sinusoid(rng.uniform(0.3, 1, 6), rng.uniform(1, 3, 6), rng.uniform(-1, 1, 6))
    _check_flatness(ur5, ref, rng.uniform(0, 5, 3), 1e-3, 1e-8)


def test_tau_ddot_accuracy_on_ur5(ur5):
    """τ̈ matches an 8th-order time difference of the analytic τ̇ to 1e-10 relative (doc claim)."""
    rng = np.random.default_rng(3)
    ref = Sinusoid(rng.uniform(0.3, 1, 6), rng.uniform(1, 4, 6), rng.uniform(-1, 1, 6))
    ff = InverseDynamics(ur5)
    for t in rng.uniform(0, 10, 5):
        fd = d_dt(lambda s: ff.torque_derivatives(ref, s).tau_dot, t, 2e-3)
        got = ff.torque_derivatives(ref, t).tau_ddot
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-10 * np.abs(fd).max())


def test_point_to_point_ends_at_the_static_equilibrium(ur5):
    """At the ends of a rest-to-rest motion x*, u* are the static equilibrium of the goal/start."""
    q0, q1 = np.zeros(6), np.array([0.5, -1.0, 1.2, 0.3, -0.4, 0.8])
    ref = PointToPoint(q0, q1, duration=2.0)
    ff = InverseDynamics(ur5)
    for t, q in ((0.0, q0), (2.0, q1), (3.0, q1)):
        x_star, u_star = ff(ref, t)
        x_eq, u_eq = ur5.equilibrium(q)
        np.testing.assert_allclose(x_star, x_eq, atol=1e-12)
        np.testing.assert_allclose(u_star, u_eq, atol=1e-10)
    # and the flatness identity holds inside the motion
    _check_flatness(ur5, ref, [0.4, 1.3], 1e-3, 1e-8)


def test_vectorised_feedforward_matches_scalar_calls(yang_fu):
    """feedforward over N times gives (N, 4n), (N, n) equal to N scalar calls."""
    ref = Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    ff = InverseDynamics(yang_fu)
    ts = np.linspace(0, 3, 4)
    X, U = ff.feedforward(ref, ts)
    assert X.shape == (4, 8) and U.shape == (4, 2)
    for i, t in enumerate(ts):
        x, u = ff(ref, t)
        np.testing.assert_array_equal(X[i], x)
        np.testing.assert_array_equal(U[i], u)


def test_callable_reference_reproduces_sinusoid(spong):
    """A CallableReference returning the sin 5t stack gives the same feedforward as Sinusoid."""
    def fn(t):
        return np.array([[5.0**k * np.sin(5 * t + k * np.pi / 2)] for k in range(5)])

    ff = InverseDynamics(spong)
    xa, ua = ff(CallableReference(fn, 1), 0.4)
    xb, ub = ff(Sinusoid(1.0, 5.0), 0.4)
    np.testing.assert_allclose(xa, xb, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ua, ub, rtol=1e-12)


# ----------------------------------------------------------------- several frequencies
@pytest.mark.parametrize(
    ("omega", "period"),
    [([1.0, 2.0], 2 * np.pi), ([2.0, 3.0], 2 * np.pi), ([0.5, 0.75], 8 * np.pi),
     ([5.0, 5.0], 2 * np.pi / 5), ([1.0, np.sqrt(2.0)], None)],
)
def test_common_period_of_several_frequencies(omega, period):
    """q_d(t + T) = q_d(t) at the common period (and no shorter T of the form T/k works);
    irrational ratios have none."""
    ref = Sinusoid([0.3, -0.2], omega, offset=[0.1, 0.2], phase=[0.0, 0.7])
    T = ref.common_period()
    if period is None:
        assert T is None
        return
    assert T == pytest.approx(period, rel=1e-12)
    ts = np.linspace(0.0, 3.0, 7)
    np.testing.assert_allclose(ref(ts + T), ref(ts), atol=1e-12)
    for k in (2, 3):
        assert np.max(np.abs(ref(ts + T / k) - ref(ts))) > 1e-3


def test_mean_position_is_the_offset_whatever_the_frequencies():
    """The time average of offset + A sin(ωt + φ) over a long window tends to the
    offset (to O(1/T)); a joint with ω = 0 stays at offset + A sin φ."""
    ref = Sinusoid([0.3, -0.2, 0.5], [1.0, np.sqrt(2.0), 0.0], offset=[0.1, 0.2, 0.3],
                   phase=[0.0, 0.7, 0.4])
    ts = np.linspace(0.0, 2000.0, 400_001)
    np.testing.assert_allclose(ref(ts).mean(axis=0), ref.mean_position(), atol=2e-3)
    assert ref.mean_position()[2] == pytest.approx(0.3 + 0.5 * np.sin(0.4))


def test_fixed_schedule_needs_no_horizon_with_two_frequencies(yang_fu):
    """The paper's fixed schedule designs at the mean position, which a two-frequency
    sinusoid has without any horizon; the reference schedule uses the common period."""
    from fjr_pin.control import HinfTrackingController

    ref = Sinusoid([-0.5, -0.4], [1.0, 1.5], offset=[1.0, 1.2])
    fixed = HinfTrackingController(yang_fu, ref, degree=1)
    x0_expected, _ = yang_fu.equilibrium(np.array([1.0, 1.2]))
    np.testing.assert_allclose(fixed.designs[0].metadata["x0"], x0_expected, atol=1e-12)
    sched = HinfTrackingController(yang_fu, ref, degree=1, schedule="reference", n_points=4)
    assert sched.period == pytest.approx(4 * np.pi)
    irrational = Sinusoid([-0.5, -0.4], [1.0, np.sqrt(2.0)], offset=[1.0, 1.2])
    with pytest.raises(ParameterError, match="horizon="):
        HinfTrackingController(yang_fu, irrational, degree=1, schedule="reference")
