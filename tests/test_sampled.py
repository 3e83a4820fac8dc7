"""Sampled-data checks of designs at their control period (fjr_pin.control.sampled)."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
import scipy.signal as sig

import fjr_pin as fp
from fjr_pin.control.sampled import (
    MARGIN_WARN,
    SamplingWarning,
    check_sampled_design,
    discretize_zoh,
)
from fjr_pin.exceptions import SamplingError


def test_zoh_matches_scipy_signal():
    """The block-expm ZOH discretisation equals scipy.signal.cont2discrete('zoh') on a stiff
    2-DOF linearisation (k/J = 1e8 s⁻²)."""
    robot = fp.FlexibleJointRobot.planar_chain(2, stiffness=1e5, motor_inertia=1e-3)
    lin = robot.linearize(*robot.equilibrium([0.3, -0.2]))
    A, B = np.asarray(lin.A), np.asarray(lin.B_u)
    Ad, Bd = discretize_zoh(A, B, 1e-3)
    Ad2, Bd2, *_ = sig.cont2discrete((A, B, np.eye(8), np.zeros((8, 2))), 1e-3, method="zoh")
    np.testing.assert_allclose(Ad, Ad2, atol=1e-10 * np.abs(Ad2).max())
    np.testing.assert_allclose(Bd, Bd2, atol=1e-10 * np.abs(Bd2).max())


@pytest.mark.parametrize("kh,outcome", [(0.1, "ok"), (1.5, "warn"), (2.5, "refuse")])
def test_integrator_closed_form(kh, outcome):
    """ẋ = u, u = −k x sampled at h: x_{k+1} = (1 − kh) x_k.  ρ = |1 − kh|; the decay ratio
    −ln ρ /(kh) is 1.05 at kh = 0.1 (fine), 0.46 at kh = 1.5 (< 0.5: warn), and ρ = 1.5 at
    kh = 2.5 (refused)."""
    h = 1e-3
    A, B, K = np.zeros((1, 1)), np.ones((1, 1)), np.array([[-kh / h]])
    if outcome == "refuse":
        with pytest.raises(SamplingError) as info:
            check_sampled_design(A, B, K, h)
        assert info.value.spectral_radius == pytest.approx(abs(1 - kh), rel=1e-12)
        return
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = check_sampled_design(A, B, K, h)
    assert res.spectral_radius == pytest.approx(abs(1 - kh), rel=1e-12)
    assert res.decay_ratio == pytest.approx(-math.log(abs(1 - kh)) / kh, rel=1e-9)
    warned = any(issubclass(w.category, SamplingWarning) for w in rec)
    assert warned == (outcome == "warn") == (res.decay_ratio < MARGIN_WARN)


@pytest.fixture(scope="module")
def stiff_ur5():
    return fp.FlexibleJointRobot.from_example_robot_data("ur5", stiffness=1e5, motor_inertia=1e-3)


def test_nyquist_case_refused(stiff_ur5):
    """UR5 with k = 1e5, J = 1e-3: motor modes at √(k/J) = 1e4 rad/s, above the 3142 rad/s
    Nyquist of a 1 kHz controller.  The design is refused, naming the period, the mode's
    frequency in rad/s and Hz, and the fix; at 10 kHz the same design is accepted."""
    ref = fp.Sinusoid(0.2, 2.0)
    with pytest.raises(SamplingError) as info:
        fp.HinfTrackingController(stiff_ur5, ref, degree=1)
    err = info.value
    msg = str(err)
    assert err.period == 1e-3 and "control_period = 0.001 s" in msg
    assert err.spectral_radius >= 1.0
    assert err.frequency > math.pi / 1e-3
    freqs = [float(x) for x in re.findall(r"([\d.e+]+) rad/s \(([\d.e+]+) Hz\)", msg)[0]]
    assert freqs[0] == pytest.approx(err.frequency, rel=1e-3)
    assert freqs[1] == pytest.approx(err.frequency / (2 * math.pi), rel=1e-3)
    assert "shorter control_period" in msg and "slower design" in msg
    ctrl = fp.HinfTrackingController(stiff_ur5, ref, degree=1, control_period=1e-4,
                                     schedule="fixed")
    (check,) = ctrl.sampled_checks
    assert check.spectral_radius < 1.0
    # the refusal is real: the sampled linear error dynamics at 1 ms grow
    d = ctrl.designs[0]
    K = np.asarray(d.u_poly.homogeneous(1)).T
    Ad, Bd = discretize_zoh(d.system.A, d.system.B_u, 1e-3)
    x = np.random.default_rng(0).normal(size=Ad.shape[0]) * 1e-6
    for _ in range(2000):
        x = (Ad + Bd @ K) @ x
    assert np.linalg.norm(x) > 1e-3


def test_soft_design_passes_silently(spong):
    """The paper's 1-DOF arm at 1 kHz: no warning, decay ratio ≈ 1."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", SamplingWarning)
        ctrl = fp.HinfTrackingController(spong, fp.Sinusoid(1.0, 5.0), degree=1,
                                         schedule="fixed")
    (check,) = ctrl.sampled_checks
    assert 0.9 < check.decay_ratio < 1.1


def test_discrete_lqr_stabilises_the_nyquist_case(stiff_ur5):
    """The discrete-time LQR of the ZOH model is stable at 1 kHz on the stiff UR5 where the
    continuous LQR, sampled, is not (ρ ≥ 1); on a soft chain its gain tends to the
    continuous one at first order in h (error ratio ≈ 10 per decade of h)."""
    import scipy.linalg as sla

    from fjr_pin.control.sampled import discrete_lqr_gain

    lin = stiff_ur5.linearize(*stiff_ur5.equilibrium(np.zeros(6)))
    A, B = np.asarray(lin.A), np.asarray(lin.B_u)
    Q, R = np.eye(24), np.eye(6)
    Kc = -np.linalg.solve(R, B.T @ sla.solve_continuous_are(A, B, Q, R, balanced=True))
    Ad, Bd = discretize_zoh(A, B, 1e-3)
    assert np.max(np.abs(np.linalg.eigvals(Ad + Bd @ Kc))) >= 1.0
    Kd = discrete_lqr_gain(A, B, Q, R, 1e-3)
    assert np.max(np.abs(np.linalg.eigvals(Ad + Bd @ Kd))) < 1.0
    soft = fp.FlexibleJointRobot.planar_chain(2, stiffness=100.0, motor_inertia=0.1)
    lin = soft.linearize(*soft.equilibrium(np.zeros(2)))
    A, B = np.asarray(lin.A), np.asarray(lin.B_u)
    Kc = -np.linalg.solve(np.eye(2), B.T @ sla.solve_continuous_are(A, B, np.eye(8), np.eye(2)))
    errs = [np.linalg.norm(discrete_lqr_gain(A, B, np.eye(8), np.eye(2), h) - Kc)
            for h in (1e-3, 1e-4)]
    assert 7.0 < errs[0] / errs[1] < 13.0, errs
