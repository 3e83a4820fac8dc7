"""Tests of fjr_pin.control.baselines: the laws, their ZOH/integral behaviour, closed loops.

Closed loops run on the nominal 1-DOF arm of the paper (m = I = J = L = 1, k = 100) with
the library's simulator when it is importable, else with a local fixed-step RK4 loop
(1 kHz zero-order hold, 4 RK4 substeps per hold interval) on ``robot.dynamics``.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla

import fjr_pin as fp
from fjr_pin.control.baselines import (
    CompositeHinf,
    CompositePID,
    LinearHinf,
    MotorPD,
    tomei_margin,
)
from fjr_pin.control.hinf import HinfTrackingController
from fjr_pin.control.tuning import tune_gain_scale

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
G = 9.8
H = 1e-3  # control period [s]

try:  # prefer the library's simulator
    from fjr_pin.sim.simulate import simulate as _simulate
except ImportError:  # pragma: no cover - only before fjr_pin.sim exists
    _simulate = None


def closed_loop(
    plant: fp.FlexibleJointRobot,
    ctrl: Any,
    t_final: float,
    x0: np.ndarray | None = None,
    w: Callable[[float], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) of the sampled closed loop (1 kHz ZOH) on [0, t_final]."""
    if _simulate is not None:
        res = _simulate(plant, ctrl, t_final, x0=x0, disturbance=w,
                        options=fp.SimulationOptions(control_period=H, rtol=1e-7, atol=1e-9))
        assert res.success, res.message
        return np.asarray(res.t), np.asarray(res.x)
    n_int = int(round(t_final / H))
    ts = np.arange(n_int + 1) * H
    ctrl.prepare(ts[:-1], H)
    x = np.array(ctrl.desired(0.0)[0] if x0 is None else x0, dtype=float)
    xs = [x.copy()]
    dt = H / 4
    for k in range(n_int):
        u = ctrl.sampled(float(ts[k]), x, H)
        for j in range(4):
            s = ts[k] + j * dt

            def f(tt: float, xx: np.ndarray, u: np.ndarray = u) -> np.ndarray:
                return plant.dynamics(xx, u, None if w is None else w(tt))

            k1 = f(s, x)
            k2 = f(s + dt / 2, x + dt / 2 * k1)
            k3 = f(s + dt / 2, x + dt / 2 * k2)
            k4 = f(s + dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x.copy())
    return ts, np.array(xs)


# ----------------------------------------------------------------------- the laws
def test_composite_pid_law_1dof(spong: fp.FlexibleJointRobot) -> None:
    """u = (m L² + J)(q̈_d − K_d ė − K_p e − K_i∫e) + mgL sin q − K_v(θ̇ − q̇) at random states,
    with ∫e advancing by the left-rectangle rule between calls."""
    rng = np.random.default_rng(1)
    a, om = 0.5, 2.0
    ref = fp.Sinusoid(a, om)
    kp, kd, ki, kv = 30.0, 7.0, 11.0, 13.0
    ctrl = CompositePID(spong, ref, proportional_gain=kp, derivative_gain=kd,
                        integral_gain=ki, fast_damping=kv)
    integral = 0.0
    e_prev = None
    t_prev = 0.0
    for t in np.sort(rng.uniform(0.0, 3.0, 6)):
        x = rng.normal(size=4)
        if e_prev is not None:
            integral += e_prev * (t - t_prev)
        qd, vd, ad = a * math.sin(om * t), a * om * math.cos(om * t), -a * om**2 * math.sin(om * t)
        e, edot = x[0] - qd, x[1] - vd
        expected = (1.0 + 1.0) * (ad - kd * edot - kp * e - ki * integral) + G * math.sin(x[0]) \
            - kv * (x[3] - x[1])
        np.testing.assert_allclose(ctrl(t, x), [expected], rtol=1e-12, atol=1e-12)
        e_prev, t_prev = e, t


def test_composite_pid_law_2dof_desired_twist(yang_fu: fp.FlexibleJointRobot) -> None:
    """2-DOF: u = (M(q) + J)(q̈_d − K_d ė − K_p e) + RNEA(q, q̇, 0) − K_v(θ̇ − q̇ − (θ̇* − q̇_d))
    with per-joint gains, and feedback() = u − u*."""
    rng = np.random.default_rng(2)
    ref = fp.Sinusoid([0.5, 0.4], [1.0, 1.0], offset=[1.0, 1.2])
    kp, kd, kv = np.array([20.0, 30.0]), np.array([6.0, 8.0]), np.array([3.0, 5.0])
    ctrl = CompositePID(yang_fu, ref, proportional_gain=kp, derivative_gain=kd,
                        integral_gain=0.0, fast_damping=kv, twist_reference="desired")
    inv = fp.InverseDynamics(yang_fu)
    J = yang_fu.motor_inertia
    for t in rng.uniform(0.0, 5.0, 4):
        x = rng.normal(size=8)
        q, v, thd = x[:2], x[2:4], x[6:]
        xs, us = inv(ref, t)
        d = ref.derivatives(t)
        e, edot = q - d[0], v - d[1]
        expected = (yang_fu.mass_matrix(q) + np.diag(J)) @ (d[2] - kd * edot - kp * e) \
            + yang_fu.rnea(q, v, np.zeros(2)) - kv * ((thd - v) - (xs[6:] - xs[2:4]))
        np.testing.assert_allclose(ctrl(t, x), expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.feedback(t, x, xs), expected - us, rtol=1e-9,
                                   atol=1e-9)


def test_composite_pid_integral_advances_by_period(spong: fp.FlexibleJointRobot) -> None:
    """Under sampled(), ∫e grows by h·e_k per sample; a repeated sample time adds nothing;
    reset() and prepare() clear it."""
    ref = fp.Sinusoid(0.5, 2.0)
    ctrl = CompositePID(spong, ref)
    x = np.array([0.3, 0.0, 0.3, 0.0])
    t0 = 0.25
    errs = [x[0] - float(ref(t0 + k * H)[0]) for k in range(3)]
    for k in range(3):
        ctrl.sampled(t0 + k * H, x, H)
    ctrl.sampled(t0 + 2 * H, x, H)  # repeated time
    np.testing.assert_allclose(ctrl.integral, [H * (errs[0] + errs[1])], rtol=1e-12)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.integral, [0.0])
    ctrl.sampled(0.0, x, H)
    ctrl.sampled(H, x, H)
    assert ctrl.integral[0] != 0.0
    ctrl.prepare(np.arange(3) * H, H)
    np.testing.assert_array_equal(ctrl.integral, [0.0])


def test_composite_pid_sampled_averages_feedforward(spong: fp.FlexibleJointRobot) -> None:
    """sampled() = law at x_k with q̈_d replaced by its Simpson average over the hold interval
    (hold="average") and by q̈_d(t_k) (hold="start")."""
    a, om = 0.5, 8.0
    ref = fp.Sinusoid(a, om)
    x = np.array([0.1, 0.2, 0.12, 0.25])
    t = 0.3

    def acc(s: float) -> float:
        return -a * om**2 * math.sin(om * s)

    for hold, acc_ff in [
        ("average", (acc(t) + 4 * acc(t + H / 2) + acc(t + H)) / 6),
        ("start", acc(t)),
    ]:
        ctrl = CompositePID(spong, ref, hold=hold, integral_gain=0.0)
        e, edot = x[0] - a * math.sin(om * t), x[1] - a * om * math.cos(om * t)
        kp, kd, kv = ctrl.proportional_gain[0], ctrl.derivative_gain[0], ctrl.fast_damping[0]
        expected = 2.0 * (acc_ff - kd * edot - kp * e) + G * math.sin(x[0]) - kv * (x[3] - x[1])
        np.testing.assert_allclose(ctrl.sampled(t, x, H), [expected], rtol=1e-12)


def test_composite_hinf_gain_solves_riccati(spong: fp.FlexibleJointRobot) -> None:
    """F = R⁻¹BᵀP with P the ARE solution of the rigid slow model at q̄ = 0 (ẍ: 2ë = −mgL e + τ),
    where B_w = B_u turns the game equation into an LQR one with R_eff⁻¹ = R⁻¹ − γ⁻²."""
    ref = fp.Sinusoid(0.5, 2.0)
    Q, R, gamma = np.diag([40.0, 3.0]), 2.0, 5.0
    ctrl = CompositeHinf(spong, ref, gamma=gamma, state_weight=[40.0, 3.0], input_weight=R)
    A = np.array([[0.0, 1.0], [-G / 2.0, 0.0]])
    B = np.array([[0.0], [0.5]])
    r_eff = 1.0 / (1.0 / R - 1.0 / gamma**2)
    P = sla.solve_continuous_are(A, B, Q, np.array([[r_eff]]))
    np.testing.assert_allclose(ctrl.gain, (B.T @ P) / R, rtol=1e-8)
    # γ* for B_w = B_u is √R
    auto = CompositeHinf(spong, ref, input_weight=R)
    assert auto.gamma_star == pytest.approx(math.sqrt(R), rel=1e-5)
    assert auto.gamma == pytest.approx(2 * auto.gamma_star)


def test_composite_hinf_law(spong: fp.FlexibleJointRobot) -> None:
    """u = 2 q̈_d + mgL sin q_d − F[e; ė] − K_v(θ̇ − q̇) at random states (1-DOF, τ_r closed form)."""
    rng = np.random.default_rng(3)
    a, om = 0.5, 2.0
    ref = fp.Sinusoid(a, om)
    ctrl = CompositeHinf(spong, ref, fast_damping=7.0)
    F = ctrl.gain[0]
    for t in rng.uniform(0.0, 3.0, 5):
        x = rng.normal(size=4)
        qd, vd, ad = a * math.sin(om * t), a * om * math.cos(om * t), -a * om**2 * math.sin(om * t)
        expected = 2.0 * ad + G * math.sin(qd) - F[0] * (x[0] - qd) - F[1] * (x[1] - vd) \
            - 7.0 * (x[3] - x[1])
        np.testing.assert_allclose(ctrl(t, x), [expected], rtol=1e-11, atol=1e-11)


def test_motor_pd_law(yang_fu: fp.FlexibleJointRobot) -> None:
    """u = u*(t) + K_p(θ* − θ) + K_d(θ̇* − θ̇) at random states (2-DOF, per-joint gains)."""
    rng = np.random.default_rng(4)
    ref = fp.Sinusoid([0.5, 0.4], 1.0, offset=[1.0, 1.2])
    kp, kd = np.array([50.0, 80.0]), np.array([9.0, 12.0])
    ctrl = MotorPD(yang_fu, ref, proportional_gain=kp, derivative_gain=kd)
    inv = fp.InverseDynamics(yang_fu)
    for t in rng.uniform(0.0, 5.0, 4):
        x = rng.normal(size=8)
        xs, us = inv(ref, t)
        expected = us + kp * (xs[4:6] - x[4:6]) + kd * (xs[6:] - x[6:])
        np.testing.assert_allclose(ctrl(t, x), expected, rtol=1e-10, atol=1e-10)


def test_motor_pd_constant_reference_is_tomei(spong: fp.FlexibleJointRobot) -> None:
    """With q_d constant: u = K_p(θ_d − θ) − K_d θ̇ + mgL sin q_d, θ_d = q_d + mgL sin q_d / k."""
    rng = np.random.default_rng(5)
    qd = 0.7
    ctrl = MotorPD(spong, fp.Constant(qd), proportional_gain=60.0, derivative_gain=11.0)
    th_d = qd + G * math.sin(qd) / 100.0
    for _ in range(4):
        x = rng.normal(size=4)
        expected = 60.0 * (th_d - x[2]) - 11.0 * x[3] + G * math.sin(qd)
        np.testing.assert_allclose(ctrl(rng.uniform(0, 9), x), [expected], rtol=1e-10)


def test_tomei_margin_1dof(spong: fp.FlexibleJointRobot) -> None:
    """λ_min([[k, −k], [−k, k + K_p]]) > α ⇔ K_p > k²/(k − α) − (k − α) (k = 100, α = 9.8)."""
    k, alpha = 100.0, G
    bound = k**2 / (k - alpha) - (k - alpha)
    assert tomei_margin(spong, bound * 0.98, gravity_bound=alpha) < 0
    assert tomei_margin(spong, bound * 1.02, gravity_bound=alpha) > 0
    # the sampled estimate of sup|∂g/∂q| = mgL approaches it from below
    assert tomei_margin(spong, 100.0) >= tomei_margin(spong, 100.0, gravity_bound=alpha)


def test_linear_hinf_is_degree_one(spong: fp.FlexibleJointRobot) -> None:
    """LinearHinf = HinfTrackingController(degree=1): same u, and u − u* is linear in x − x*."""
    rng = np.random.default_rng(6)
    ref = fp.Sinusoid(0.5, 2.0)
    lin = LinearHinf(spong, ref)
    ref_ctrl = HinfTrackingController(spong, ref, degree=1)
    assert lin.degree == 1
    t = 0.4
    xs, us = lin.desired(t)
    d = rng.normal(size=4) * 0.1
    np.testing.assert_allclose(lin(t, xs + d), ref_ctrl(t, xs + d), rtol=1e-12)
    np.testing.assert_allclose(lin(t, xs + 2 * d) - us, 2 * (lin(t, xs + d) - us), rtol=1e-9)
    with pytest.raises(TypeError, match="degree"):
        LinearHinf(spong, ref, degree=3)


# ----------------------------------------------------------------------- closed loops
OFFSET = 0.05  # initial link and motor position error [rad]
AMPLITUDE = 0.5


@pytest.mark.parametrize(
    ("make", "tail_bound"),
    [
        # exact feedforward: the nominal error system is exponentially stable and unforced,
        # so the initial error must have decayed (to < 1/5 of it) after 2 s
        (lambda r, ref: MotorPD(r, ref), OFFSET / 5),
        (lambda r, ref: LinearHinf(r, ref), OFFSET / 2),
        # composite laws: the rigid feedforward neglects the spring twist K⁻¹τ (≈ 0.027 rad
        # peak for this motion), so a steady error of that order remains; "tracks" means
        # within 20 % of the motion's amplitude (an untracked motion errs by ~ the amplitude)
        (lambda r, ref: CompositePID(r, ref), 0.2 * AMPLITUDE),
        (lambda r, ref: CompositePID(r, ref, twist_reference="desired"), 0.2 * AMPLITUDE),
        (lambda r, ref: CompositePID(r, ref, integral_gain=0.0), 0.2 * AMPLITUDE),
        (lambda r, ref: CompositeHinf(r, ref), 0.2 * AMPLITUDE),
    ],
    ids=["motor_pd", "linear_hinf", "composite_pid", "composite_pid_desired",
         "composite_pd", "composite_hinf"],
)
def test_tracks_sinusoid(spong: fp.FlexibleJointRobot, make: Any, tail_bound: float) -> None:
    """Each baseline tracks q_d = 0.5 sin 2t on the nominal 1-DOF arm from an initial error:
    the error never exceeds the initial error plus the steady bound, and in 2 s < t ≤ 3 s it
    stays within the bound."""
    ref = fp.Sinusoid(AMPLITUDE, 2.0)
    ctrl = make(spong, ref)
    x0 = np.array(ctrl.desired(0.0)[0], dtype=float)
    x0[0] += OFFSET
    x0[2] += OFFSET
    t, x = closed_loop(spong, ctrl, 3.0, x0=x0)
    e = x[:, 0] - ref(t)[:, 0]
    assert np.all(np.isfinite(e))
    assert np.max(np.abs(e)) <= OFFSET + tail_bound
    assert np.max(np.abs(e[t > 2.0])) <= tail_bound


def test_motor_pd_regulates_to_equilibrium(spong: fp.FlexibleJointRobot) -> None:
    """Tomei's regulator (K_p above the bound) brings the arm from rest at q = 0 to q = q_d with
    θ = q + K⁻¹g(q), the static equilibrium, and zero velocities."""
    qd = 0.6
    ctrl = MotorPD(spong, fp.Constant(qd))
    _, x = closed_loop(spong, ctrl, 3.0, x0=np.zeros(4))
    q, v, th, thd = x[-1]
    assert q == pytest.approx(qd, abs=1e-4)
    assert th - q == pytest.approx(G * math.sin(q) / 100.0, abs=1e-4)
    assert abs(v) < 1e-3 and abs(thd) < 1e-3


def test_integral_removes_constant_disturbance_offset(spong: fp.FlexibleJointRobot) -> None:
    """A constant link torque w_l leaves composite PD with the offset e ≈ w_l / ((m + J) K_p);
    composite PID (K_i > 0) drives it to ~0."""
    wl = 2.0
    qd = 0.3
    kp = 27.0
    offset = wl / (2.0 * kp)  # slow-model steady state of the PD: (m + J) K_p e = w_l

    def w(t: float) -> np.ndarray:
        return np.array([wl, 0.0])

    ref = fp.Constant(qd)
    x0 = spong.equilibrium([qd])[0]
    pd = CompositePID(spong, ref, proportional_gain=kp, integral_gain=0.0)
    pid = CompositePID(spong, ref, proportional_gain=kp)
    _, x_pd = closed_loop(spong, pd, 4.0, x0=x0, w=w)
    _, x_pid = closed_loop(spong, pid, 4.0, x0=x0, w=w)
    e_pd, e_pid = x_pd[-1, 0] - qd, x_pid[-1, 0] - qd
    assert e_pd == pytest.approx(offset, rel=0.1)
    assert abs(e_pid) < 0.05 * offset


# ----------------------------------------------------------------------- fair tuning
def test_tune_gain_scale_picks_best_within_budget() -> None:
    """The best e_l2 among scales with du_linf ≤ budget wins; failed runs are excluded;
    no admissible scale raises ParameterError."""
    def make(s: float) -> float:
        return s

    def evaluate(s: Any) -> dict[str, float]:
        # error falls and effort grows with the gain; scale 2 "diverges"
        return {"e_l2": 1.0 / s, "du_linf": 10.0 * s, "success": s != 2.0}

    res = tune_gain_scale(make, evaluate, budget=25.0, scales=[0.5, 1.0, 2.0, 3.0])
    assert res.scale == 1.0
    assert res.controller == 1.0
    assert [ok for _, _, ok in res.table] == [True, True, False, False]
    res = tune_gain_scale(make, evaluate, budget=35.0, scales=[0.5, 1.0, 2.0, 3.0])
    assert res.scale == 3.0
    with pytest.raises(fp.ParameterError, match="budget"):
        tune_gain_scale(make, evaluate, budget=1.0, scales=[0.5, 1.0])
    with pytest.raises(fp.ParameterError, match="scales"):
        tune_gain_scale(make, evaluate, budget=1.0, scales=[])


# ----------------------------------------------------------------------- bad gains
@pytest.mark.parametrize(
    ("cls", "kwargs", "exc", "match"),
    [
        (CompositePID, {"proportional_gain": -1.0}, fp.ParameterError, "proportional_gain"),
        (CompositePID, {"derivative_gain": float("nan")}, fp.ParameterError, "derivative_gain"),
        (CompositePID, {"integral_gain": [1.0, 2.0]}, fp.DimensionError, "integral_gain"),
        (CompositePID, {"fast_damping": -3.0}, fp.ParameterError, "fast_damping"),
        (CompositePID, {"fast_damping": "fast"}, fp.ParameterError, "fast_damping"),
        (CompositePID, {"twist_reference": "none"}, fp.ParameterError, "twist_reference"),
        (CompositeHinf, {"gamma": 0.5}, fp.GammaError, "γ"),
        (CompositeHinf, {"gamma": -1.0}, fp.ParameterError, "gamma"),
        (CompositeHinf, {"gamma": "big"}, fp.ParameterError, "gamma"),
        (CompositeHinf, {"state_weight": [1.0, 2.0, 3.0]}, fp.DimensionError, "state_weight"),
        (CompositeHinf, {"state_weight": [1.0, -2.0]}, fp.ParameterError, "state_weight"),
        (CompositeHinf, {"input_weight": 0.0}, fp.ParameterError, "input_weight"),
        (CompositeHinf, {"fast_damping": float("inf")}, fp.ParameterError, "fast_damping"),
        (CompositeHinf, {"gamma_factor": 1.0}, fp.ParameterError, "gamma_factor"),
        (MotorPD, {"proportional_gain": -5.0}, fp.ParameterError, "proportional_gain"),
        (MotorPD, {"derivative_gain": [1.0, 1.0, 1.0]}, fp.DimensionError, "derivative_gain"),
        (MotorPD, {"derivative_gain": float("nan")}, fp.ParameterError, "derivative_gain"),
    ],
)
def test_bad_gains_raise(spong: fp.FlexibleJointRobot, cls: Any, kwargs: dict[str, Any],
                         exc: type[Exception], match: str) -> None:
    """Invalid gains raise the library's error naming the parameter."""
    with pytest.raises(exc, match=match):
        cls(spong, fp.Sinusoid(0.5, 2.0), **kwargs)


def test_unknown_keyword_raises(spong: fp.FlexibleJointRobot) -> None:
    """Options are keyword-only and unknown ones raise TypeError."""
    with pytest.raises(TypeError):
        CompositePID(spong, fp.Sinusoid(0.5, 2.0), kp=3.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        MotorPD(spong, fp.Sinusoid(0.5, 2.0), 3.0)  # type: ignore[misc]


def test_describe_lists_gains(spong: fp.FlexibleJointRobot) -> None:
    """describe() reports the gains it uses."""
    d = CompositePID(spong, fp.Sinusoid(0.5, 2.0), proportional_gain=12.0).describe()
    assert d["proportional_gain"] == [12.0] and d["name"] == "composite PID"
    d = CompositeHinf(spong, fp.Sinusoid(0.5, 2.0)).describe()
    assert {"gamma", "gain", "fast_damping", "state_weight"} <= set(d)
    assert MotorPD(spong, fp.Sinusoid(0.5, 2.0)).describe()["derivative_gain"] == [20.0]
