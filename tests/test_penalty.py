"""The robot-aware default penalty, integral action with anti-windup, and actuator limits.

Properties checked:
- the auto penalty's Q and R follow the documented formulas (recomputed here from the
  robot's mass matrix, springs, the feedforward and the limits, not read from the code);
- the torque shaping is tight: the design's own linear gain keeps the stated initial error
  within the headroom, and the same penalty with R/1.1 (recomputed with python-control's
  Riccati solver) does not;
- URDF effort limits are read, placeholders are not limits;
- the augmented system is the original one plus ξ̇ = δq;
- integral action: the closed loop is stable (eigenvalues of the linearisation), and on a
  constant reference with a ±10 % plant the steady link error is ≤ 1e-3 rad where the same
  design without it leaves more;
- anti-windup keeps the integrator bounded under saturation.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from spectra import assert_same_spectrum

import fjr_pin as fp
from fjr_pin.control import auto_penalty as pen
from fjr_pin.control.hinf import reference_mean_position
from fjr_pin.exceptions import DimensionError, ParameterError
from fjr_pin.robot.chains import planar_chain_urdf
from fjr_pin.robot.feedforward import InverseDynamics

REF_2DOF = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])


@pytest.fixture(scope="module")
def chain3() -> fp.FlexibleJointRobot:
    """A vertical 3-link chain with stiff springs (k = 400 N·m/rad, J = 0.05 kg·m²)."""
    return fp.FlexibleJointRobot.planar_chain(
        3, stiffness=400.0, motor_inertia=0.05, link_length=0.5, link_mass=1.0,
        motor_damping=0.05, link_damping=0.05,
    )


def _linear_gain(ctrl: fp.HinfTrackingController) -> np.ndarray:
    """F with α(y) = F y + O(|y|²), shape (n, nx)."""
    return np.asarray(ctrl.designs[0].u_poly.homogeneous(1).T, dtype=float)


def test_auto_penalty_follows_the_documented_formulas(yang_fu: fp.FlexibleJointRobot) -> None:
    """Q = diag(1/e², 1/v², 1/e_θ², 1/v_θ²) and R = ρ diag(1/Δτ²), recomputed from scratch."""
    lim, e, h = 50.0, pen.TRACKING_TOLERANCE, 1e-3
    c = fp.HinfTrackingController(yang_fu, REF_2DOF, degree=1, torque_limit=lim)
    assert c.penalty == "auto" and c.auto is not None
    # independent scales
    ts = np.linspace(0.0, 2 * math.pi, 513)
    _, us = InverseDynamics(yang_fu).feedforward(REF_2DOF, ts)
    peak = np.max(np.abs(us), axis=0)
    qbar = np.mean(REF_2DOF.derivatives(np.linspace(0, 2 * math.pi, 257)[:-1])[0], axis=0)
    m = np.diag(yang_fu.mass_matrix(qbar)) + yang_fu.motor_inertia
    k, J = yang_fu.stiffness, yang_fu.motor_inertia
    dtau = lim - peak
    omega = np.minimum.reduce([np.sqrt(dtau / (m * e)), np.sqrt(k * (1 / J + 1 / m)),
                               np.full(2, math.pi / (10 * h))])
    v = omega * e
    e_th = e + dtau / k
    v_th = omega * e_th
    Q = np.concatenate([1 / np.full(2, e) ** 2, 1 / v**2, 1 / e_th**2, 1 / v_th**2])
    np.testing.assert_allclose(c.auto.state_weight, Q, rtol=1e-6)
    np.testing.assert_allclose(c.auto.headroom, dtau, rtol=1e-6)
    rho = c.auto.input_scale
    assert rho > 1.0  # the unshaped weights saturate at e₀ = 0.05 rad on this arm
    np.testing.assert_allclose(c.auto.input_weight, rho / dtau**2, rtol=1e-12)
    # the shaping holds with the design's own gain ...
    F = _linear_gain(c)
    e0 = np.full(2, pen.DESIGN_ERROR)
    assert np.all(np.maximum(np.linalg.norm(F[:, :2] * e0, axis=1),
                             np.linalg.norm((F[:, :2] + F[:, 4:6]) * e0, axis=1))
                  <= dtau * (1 + 1e-9))
    # ... and is tight: R/1.1 at its own γ = 2γ* violates it (python-control's Riccati)
    import control as ct

    x0, u0 = yang_fu.equilibrium(qbar)
    lin = yang_fu.linearize(x0, u0)
    R = np.diag(rho / 1.1 / dtau**2)
    gs = fp.optimal_gamma(yang_fu.taylor(x0, u0, 1), state_weight=Q, input_weight=R)
    g = 2 * gs
    B = np.hstack([lin.B_u, lin.B_w])
    P, _, _ = ct.care(lin.A, B, np.diag(Q), sla.block_diag(R, -g**2 * np.eye(4)))
    K = np.linalg.solve(R, lin.B_u.T @ P)
    assert np.any(np.maximum(np.linalg.norm(K[:, :2] * e0, axis=1),
                             np.linalg.norm((K[:, :2] + K[:, 4:6]) * e0, axis=1)) > dtau)
    # γ rule: 2γ* of the shaped penalty
    assert c.gamma == pytest.approx(2 * c.gamma_star, rel=1e-12)


def test_torque_demand_is_the_worst_case_over_the_error_ellipsoid() -> None:
    """d_i = max over δq = diag(e₀)s, |s|₂ ≤ 1 (δθ = 0 or δθ = δq) of |K_i δx|, by sampling:
    no sampled error exceeds it, the extremal direction reaches it, and the box rule
    (worst signs, |δq_j| ≤ e₀,ⱼ) is larger by up to √n."""
    rng = np.random.default_rng(4)
    n = 3
    K = rng.normal(size=(n, 4 * n))
    e0 = np.array([0.05, 0.02, 0.1])
    d = pen.torque_demand(K, e0)
    s = rng.normal(size=(20000, n))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    dq = s * e0
    link = np.abs(dq @ K[:, :n].T)
    rigid = np.abs(dq @ (K[:, :n] + K[:, 2 * n:3 * n]).T)
    sampled = np.maximum(link.max(axis=0), rigid.max(axis=0))
    assert np.all(sampled <= d * (1 + 1e-12))
    np.testing.assert_allclose(sampled, d, rtol=2e-3)
    box = np.maximum(np.abs(K[:, :n]) @ e0, np.abs(K[:, :n] + K[:, 2 * n:3 * n]) @ e0)
    assert np.all(d <= box * (1 + 1e-12)) and np.all(box <= math.sqrt(n) * d * (1 + 1e-12))


def test_paper_and_explicit_penalties(spong: fp.FlexibleJointRobot) -> None:
    """penalty="paper" is z = [x; u]; explicit weights replace the penalty."""
    ref = fp.Sinusoid(1.0, 5.0)
    paper = fp.HinfTrackingController(spong, ref, degree=1, penalty="paper")
    unit = fp.HinfTrackingController(spong, ref, degree=1, state_weight=np.ones(4),
                                     input_weight=1.0)
    assert paper.penalty == "paper" and unit.penalty == "explicit" and paper.auto is None
    np.testing.assert_allclose(_linear_gain(paper), _linear_gain(unit), rtol=1e-10)
    auto = fp.HinfTrackingController(spong, ref, degree=1)
    assert np.linalg.norm(_linear_gain(auto)) > 10 * np.linalg.norm(_linear_gain(paper))


def test_effort_limits_from_urdf(tmp_path: object, ur5: fp.FlexibleJointRobot,
                                 yang_fu: fp.FlexibleJointRobot) -> None:
    """`<limit effort>` is read; the 1e6 placeholder of limit-less joints is no limit."""
    np.testing.assert_array_equal(pen.effort_limits(ur5), [150, 150, 150, 28, 28, 28])
    assert np.all(np.isinf(pen.effort_limits(yang_fu)))
    text = planar_chain_urdf(2).replace('effort="1e6"', 'effort="40"', 1)
    path = tmp_path / "chain.urdf"  # type: ignore[operator]
    path.write_text(text)
    robot = fp.FlexibleJointRobot.from_urdf(path, stiffness=100.0, motor_inertia=0.1)
    lim = pen.effort_limits(robot)
    assert lim[0] == 40.0 and math.isinf(lim[1])


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"penalty": "bryson"}, ParameterError, "penalty"),
        ({"antiwindup_time": 0.0}, ParameterError, "antiwindup_time"),
        ({"control_period": -1.0}, ParameterError, "control_period"),
        ({"torque_limit": 20.0}, ParameterError, "reference alone needs"),
        ({"tracking_tolerance": 0.0}, ParameterError, "tracking_tolerance"),
        ({"torque_limit": [50.0, 50.0, 50.0]}, DimensionError, "torque_limit"),
    ],
)
def test_bad_arguments(yang_fu: fp.FlexibleJointRobot, kwargs: dict[str, object],
                       exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        fp.HinfTrackingController(yang_fu, REF_2DOF, degree=1, **kwargs)  # type: ignore[arg-type]


def test_with_integrators_appends_xi_dot_equals_q() -> None:
    """[f(x); Sx], [G_u; 0], [G_w; 0] at random points, through degree 4."""
    import sympy as sp

    x, y = sp.symbols("x y")
    s = fp.PolynomialSystem.from_sympy([y, -sp.sin(x) - y + x**2 * y], [[0], [1 + x**2]],
                                       [[1], [x]], [x, y], degree=4)
    a = s.with_integrators([0])
    X = np.random.default_rng(0).normal(size=(7, 3))
    np.testing.assert_allclose(a.drift(X)[:, :2], s.drift(X[:, :2]), atol=1e-14)
    np.testing.assert_allclose(a.drift(X)[:, 2], X[:, 0], atol=1e-14)
    np.testing.assert_allclose(a.input_matrix(X)[:, :2], s.input_matrix(X[:, :2]), atol=1e-14)
    np.testing.assert_allclose(a.disturbance_matrix(X)[:, :2],
                               s.disturbance_matrix(X[:, :2]), atol=1e-14)
    assert np.all(a.input_matrix(X)[:, 2] == 0) and a.state_names[-1] == "int_x"
    with pytest.raises(DimensionError, match="indices"):
        s.with_integrators([5])


def _steady_error(robot: fp.FlexibleJointRobot, q_const: np.ndarray, integral: bool,
                  T: float) -> float:
    ref = fp.Sinusoid(0.0, 1.0, offset=q_const)
    c = fp.HinfTrackingController(robot, ref, degree=1, integral_action=integral)
    plant = robot.perturbed(0.1, seed=3)
    x0 = c.desired(0.0)[0].copy()
    x0[: robot.n_joints] += 0.05
    r = fp.simulate(plant, c, T, x0=x0)
    assert r.success
    tail = r.t >= T - 0.5
    return float(np.max(np.abs(r.x[tail, : robot.n_joints] - q_const)))


@pytest.mark.parametrize("which", ["yang_fu", "chain3"])
def test_integral_action_removes_the_steady_error(which: str, request: pytest.FixtureRequest
                                                  ) -> None:
    """Constant reference, ±10 % plant: |e| ≤ 1e-3 rad over the last 0.5 s of 4 s with ξ;
    without ξ the same design leaves more (so the bound is the integral action's doing)."""
    robot = request.getfixturevalue(which)
    q_const = np.array([1.0, 1.2]) if which == "yang_fu" else np.array([0.8, -0.4, 0.3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with_xi = _steady_error(robot, q_const, True, 4.0)
        without = _steady_error(robot, q_const, False, 4.0)
    assert with_xi <= 1e-3
    assert without > 1e-3


def test_integral_closed_loop_is_stable(yang_fu: fp.FlexibleJointRobot) -> None:
    """Eigenvalues of [A 0; S 0] + [B_u; 0]F of the augmented linearisation: Re < 0."""
    c = fp.HinfTrackingController(yang_fu, REF_2DOF, degree=3, integral_action=True,
                                  torque_limit=50.0)
    assert c.designs[0].n_states == 10
    x0, u0 = c.operating_points[0]
    lin = yang_fu.linearize(x0, u0)
    A = np.block([[lin.A, np.zeros((8, 2))], [np.eye(2, 8), np.zeros((2, 2))]])
    B = np.vstack([lin.B_u, np.zeros((2, 2))])
    eig = np.linalg.eigvals(A + B @ _linear_gain(c))
    assert np.max(eig.real) < -0.5
    assert_same_spectrum(eig, c.designs[0].closed_loop_eigenvalues, rtol=1e-6)


class _Recorder(fp.HinfTrackingController):
    """Records |ξ|∞ after every sample."""

    peak = 0.0

    def sampled(self, t, x, period):  # type: ignore[no-untyped-def]
        u = super().sampled(t, x, period)
        self.peak = max(self.peak, float(np.max(np.abs(self.integral))))
        return u


def test_antiwindup_bounds_the_integrator(yang_fu: fp.FlexibleJointRobot) -> None:
    """A 1 rad initial error against a 30 N·m limit (the reference needs 24.4) saturates the
    actuators: with back-calculation (T_t = 0.02 s) the integrator peaks at < 0.7× what it
    reaches with the anti-windup effectively off (T_t = 10⁶ s; measured 0.39 vs 0.61 rad·s),
    the actuators leave saturation in less than half the time, and ‖e‖₂ is smaller."""
    ref = fp.Sinusoid(0.0, 1.0, offset=[1.0, 1.2])
    lim = 30.0
    out = {}
    for tt in (0.02, 1e6):
        c = _Recorder(yang_fu, ref, degree=1, integral_action=True, torque_limit=lim,
                      antiwindup_time=tt)
        x0 = c.desired(0.0)[0].copy()
        x0[:2] += 1.0
        r = fp.simulate(yang_fu, c, 3.0, x0=x0, options=fp.SimulationOptions(torque_limit=lim))
        assert r.success
        t_sat = 3.0 * np.mean(np.any(np.abs(r.u) >= lim * (1 - 1e-9), axis=1))
        out[tt] = (c.peak, t_sat, r.metrics["e_l2"])
    assert out[0.02][1] > 0.1  # it does saturate
    assert out[0.02][0] < 0.7 * out[1e6][0]
    assert out[0.02][1] < 0.5 * out[1e6][1]
    assert out[0.02][2] < out[1e6][2]


def test_feedback_batch_with_integral(yang_fu: fp.FlexibleJointRobot) -> None:
    """feedback() on a batch equals row-by-row evaluation and uses the current ξ."""
    c = fp.HinfTrackingController(yang_fu, REF_2DOF, degree=3, integral_action=True)
    xs, _ = c.desired(0.3)
    X = xs + np.random.default_rng(1).normal(scale=0.02, size=(4, 8))
    c._xi = np.array([0.01, -0.02])
    batch = c.feedback(0.3, X, xs)
    rows = np.array([c.feedback(0.3, xx, xs) for xx in X])
    np.testing.assert_allclose(batch, rows, rtol=1e-12)
    mean = reference_mean_position(c.reference)
    assert mean.shape == (2,)


def test_time_saturated_metric(spong: fp.FlexibleJointRobot) -> None:
    """t_saturated = Σ (t_{k+1} − t_k) over held samples at the limit; 0 without a limit."""
    ref = fp.Sinusoid(1.0, 5.0)
    c = fp.HinfTrackingController(spong, ref, degree=1, penalty="paper")
    x0 = c.desired(0.0)[0] + np.array([0.3, 0.0, 0.0, 0.0])
    r = fp.simulate(spong, c, 0.3, x0=x0, options=fp.SimulationOptions(torque_limit=20.0))
    at = np.abs(r.u[:-1, 0]) >= 20.0 * (1 - 1e-9)
    expected = float(np.sum(np.diff(r.t)[at]))
    assert 0.0 < expected < 0.3
    assert r.metrics["t_saturated"] == pytest.approx(expected, rel=1e-12)
    free = fp.simulate(spong, c, 0.3, x0=x0)
    assert free.metrics["t_saturated"] == 0.0
