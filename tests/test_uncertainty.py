"""The feedforward error of a relative parameter error, and how the design uses it.

Checked against independent closed forms:
- on one joint with a distributed link, the bound w̄(t) equals ε Σ|∂w/∂δ| computed by
  sympy from the textbook pendulum dynamics (mass, inertia, centre of mass, spring, rotor);
- on random ±10 % plants of the 2-DOF arm the actual equivalent disturbance stays within
  the bound (it is first order; the centres of mass add an ε² term);
- the design's disturbance matrix is G_w diag(W), and γ* scales with W;
- γ is proportional to ε (the bound is linear in ε, the design invariant to a common scale).
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.control.hinf_design import scaled_disturbance
from fjr_pin.control.uncertainty import equivalent_disturbance, feedforward_error
from fjr_pin.exceptions import ParameterError

M, C, I_C, G, K, J, DM, DL = 2.0, 0.4, 0.05, 9.81, 300.0, 0.2, 0.1, 0.2
PENDULUM = f"""<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0 0 -{C}"/><mass value="{M}"/>
      <inertia ixx="{I_C}" ixy="0" ixz="0" iyy="{I_C}" iyz="0" izz="{I_C}"/></inertial>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="1000" velocity="100"/></joint>
</robot>"""


def _pendulum() -> fp.FlexibleJointRobot:
    model = pin.buildModelFromXML(PENDULUM)
    model.gravity.linear[:] = [0.0, 0.0, -G]
    return fp.FlexibleJointRobot.from_model(model, K, J, motor_damping=DM, link_damping=DL)


@pytest.mark.slow
def test_bound_matches_the_pendulum_closed_form() -> None:
    """w̄_l, w̄_m of q_d = 0.3 + 0.5 sin 2t against sympy's ε Σ|∂w/∂δ| (rtol 1e-8)."""
    t, dm, di, dc, dk, dj = sp.symbols("t dm di dc dk dj")
    q = sp.Rational(3, 10) + sp.Rational(1, 2) * sp.sin(2 * t)
    qd, qdd = sp.diff(q, t), sp.diff(q, t, 2)

    def rigid(m: sp.Expr, c: sp.Expr, i_c: sp.Expr) -> sp.Expr:
        return (i_c + m * c**2) * qdd + m * G * c * sp.sin(q) + DL * qd

    tau = rigid(sp.Float(M), sp.Float(C), sp.Float(I_C))
    theta = q + tau / K
    th_d, th_dd = sp.diff(theta, t), sp.diff(theta, t, 2)
    u = J * th_dd + DM * th_d + tau
    w_l = rigid(M * (1 + dm), C * (1 + dc), I_C * (1 + di)) + K * (1 + dk) * (q - theta)
    w_m = J * (1 + dj) * th_dd + DM * th_d + K * (1 + dk) * (theta - q) - u
    deltas = (dm, di, dc, dk, dj)
    zero = dict.fromkeys(deltas, 0)
    eps = 0.1
    bounds = [eps * sum(sp.Abs(sp.diff(w, d).subs(zero)) for d in deltas)
              for w in (w_l, w_m)]
    ts = np.linspace(0.0, 3.0, 13)
    ref = fp.Sinusoid(0.5, 2.0, offset=0.3)
    fe = feedforward_error(_pendulum(), ref, ts, eps)
    for bound, got in zip(bounds, (fe.link[:, 0], fe.motor[:, 0]), strict=True):
        f = sp.lambdify(t, bound, "numpy")
        np.testing.assert_allclose(got, [float(f(x)) for x in ts], rtol=1e-8, atol=1e-10)
    assert fe.peak.shape == (2,)


def test_perturbed_plants_stay_within_the_bound(yang_fu: fp.FlexibleJointRobot) -> None:
    """|w(t)| of 5 random ±10 % plants ≤ w̄(t)(1 + ε) (the ε² of the centres of mass), and
    the nominal plant needs none (< 1e-9 N·m)."""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    ts = np.linspace(0.0, 6.0, 40)
    fe = feedforward_error(yang_fu, ref, ts, 0.1)
    X, U = fp.InverseDynamics(yang_fu).feedforward(ref, ts)
    n = 2
    accel = np.asarray(ref.derivatives(ts)[2])
    tau = yang_fu.stiffness * (X[:, 2 * n:3 * n] - X[:, :n])
    motor_accel = (U - yang_fu.motor_damping * X[:, 3 * n:] - tau) / yang_fu.motor_inertia
    bound = np.hstack([fe.link, fe.motor])
    assert np.max(np.abs(equivalent_disturbance(yang_fu, yang_fu, X, U, accel,
                                                motor_accel))) < 1e-9
    for seed in range(5):
        w = equivalent_disturbance(yang_fu.perturbed(0.1, seed=seed), yang_fu, X, U, accel,
                                   motor_accel)
        assert np.all(np.abs(w) <= 1.1 * bound + 1e-9)
    # random signs reach a part of the worst case (measured 22 %), not a vanishing one
    assert np.max(np.abs(w)) > 0.15 * np.max(bound)


def test_scaled_disturbance_channels(yang_fu: fp.FlexibleJointRobot) -> None:
    """G_w(x) ← G_w(x)diag(W) at random states, and γ*(cW) = c·γ*(W)."""
    x0, u0 = yang_fu.equilibrium([0.4, 0.2])
    sys_ = yang_fu.taylor(x0, u0, 3)
    W = np.array([2.0, 0.5, 3.0, 0.25])
    scaled = scaled_disturbance(sys_, W)
    X = np.random.default_rng(0).normal(scale=0.1, size=(5, 8))
    np.testing.assert_allclose(scaled.disturbance_matrix(X), sys_.disturbance_matrix(X) * W,
                               rtol=1e-13)
    g1 = fp.optimal_gamma(scaled.truncate(1))
    g3 = fp.optimal_gamma(scaled_disturbance(sys_, 3.0 * W).truncate(1))
    assert g3 == pytest.approx(3.0 * g1, rel=1e-5)


@pytest.mark.slow
def test_gamma_reads_the_uncertainty(yang_fu: fp.FlexibleJointRobot) -> None:
    """The design's gains do not depend on ε (γ = 2γ* scales with W ∝ ε), γ does: γ(0.02) =
    γ(0.1)/5, and a small enough error is reachable (γ ≤ 1) where ±10 % is not."""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = fp.HinfTrackingController(yang_fu, ref, degree=1, uncertainty=0.1)
        b = fp.HinfTrackingController(yang_fu, ref, degree=1, uncertainty=0.02)
        tiny = fp.HinfTrackingController(yang_fu, ref, degree=1, uncertainty=1e-3)
    assert b.gamma == pytest.approx(a.gamma / 5.0, rel=1e-6)
    Fa = np.asarray(a.designs[0].u_poly.homogeneous(1))
    Fb = np.asarray(b.designs[0].u_poly.homogeneous(1))
    np.testing.assert_allclose(Fa, Fb, rtol=1e-6, atol=1e-9 * np.max(np.abs(Fa)))
    assert a.specification is not None and not a.specification["reachable"]
    assert tiny.specification is not None and tiny.specification["reachable"]


def test_uncertainty_argument_errors(yang_fu: fp.FlexibleJointRobot) -> None:
    """Out of (0, 1) or an unknown word: the message names the parameter and the range."""
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    with pytest.raises(ParameterError, match=r"`uncertainty` must be a relative parameter "
                                             r"error in \(0, 1\)"):
        fp.HinfTrackingController(yang_fu, ref, degree=1, uncertainty=1.5)
    with pytest.raises(ParameterError, match="`uncertainty` must be"):
        fp.HinfTrackingController(yang_fu, ref, degree=1, uncertainty="big")
    paper = fp.HinfTrackingController(yang_fu, ref, degree=1, penalty="paper")
    assert paper.specification is None  # the paper's design keeps unit torque channels
