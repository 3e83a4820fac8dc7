"""Tests of fjr_pin.sim: metrics, closed-loop tracking, integrator accuracy, failures."""

from __future__ import annotations

import importlib.resources
import math
import time
from pathlib import Path

import numpy as np
import pytest

from fjr_pin.control import Controller, HinfTrackingController
from fjr_pin.exceptions import DimensionError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Sinusoid
from fjr_pin.sim.options import FIELDS, SimulationOptions
from fjr_pin.sim.simulate import SimulationResult, _Plant, simulate, tracking_metrics

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
G = 9.8  # gravity torque amplitude of the shipped 1-DOF arm, g(q) = 9.8 sin q


@pytest.fixture(scope="module")
def hinf(spong: FlexibleJointRobot) -> HinfTrackingController:
    """The paper's design (degree 3, z = [x; u]) tracking q_d = sin 5t; shared so its
    feedforward cache is computed once."""
    return HinfTrackingController(spong, Sinusoid(1.0, 5.0), degree=3, penalty="paper",
                                  progress=False)


@pytest.fixture(scope="module")
def nominal(spong: FlexibleJointRobot, hinf: HinfTrackingController) -> SimulationResult:
    return simulate(spong, hinf, 5.0)


class PD(Controller):
    """u = g(q) − kp (q − q_ref) − kd q̇ on the 1-DOF arm: smooth, no reference."""

    def __init__(self, kp: float = 20.0, kd: float = 4.0, q_ref: float = 0.3) -> None:
        self.n_joints = 1
        self.kp, self.kd, self.q_ref = kp, kd, q_ref

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        q, v = x[:1], x[1:2]
        return G * np.sin(q) - self.kp * (q - self.q_ref) - self.kd * v


class PositiveFeedback(Controller):
    """An absurd law u = +1e4 θ that drives the motor away exponentially."""

    n_joints = 1

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return 1e4 * x[2:3]


class FailsLater(Controller):
    """Raises once t ≥ 0.1 s (a controller bug that appears mid-run)."""

    n_joints = 1

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        if t >= 0.1:
            raise RuntimeError("lookup table exhausted")
        return np.zeros(1)


X0 = np.array([0.0, 0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- metrics


def test_metrics_match_hand_computation() -> None:
    """e = sin t on [0, π]: ∫e² = π/2, max |e| = 1, tail max = sin(0.8π); constant Δu = c
    gives ‖Δu‖₂ = |c|√π; u = (3, −4) gives the Euclidean 5 overall and 3, 4 per joint."""
    t = np.linspace(0.0, math.pi, 1001)
    e = np.sin(t)[:, None]
    du = np.full((t.size, 1), -0.5)
    m = tracking_metrics(t, e, du, np.column_stack([np.full(t.size, 3.0)]))
    assert m.overall["e_l2"] == pytest.approx(math.sqrt(math.pi / 2), rel=1e-5)
    assert m.overall["e_linf"] == pytest.approx(1.0, abs=1e-12)
    assert m.overall["e_linf_tail"] == pytest.approx(math.sin(0.8 * math.pi), rel=1e-9)
    assert m.overall["e_rms"] == pytest.approx(math.sqrt(0.5), rel=1e-5)
    assert m.overall["du_l2"] == pytest.approx(0.5 * math.sqrt(math.pi), rel=1e-12)
    assert m.overall["du_linf"] == pytest.approx(0.5)
    u2 = np.column_stack([np.full(t.size, 3.0), np.full(t.size, -4.0)])
    m2 = tracking_metrics(t, np.zeros((t.size, 2)), u2, u2)
    assert m2.overall["du_l2"] == pytest.approx(5.0 * math.sqrt(math.pi), rel=1e-12)
    assert m2.overall["u_linf"] == pytest.approx(4.0)
    root_pi = math.sqrt(math.pi)
    np.testing.assert_allclose(m2.per_joint["du_l2"], [3 * root_pi, 4 * root_pi])
    np.testing.assert_allclose(m2.per_joint["u_linf"], [3.0, 4.0])


def test_metrics_reject_mismatched_shapes() -> None:
    """Arrays that do not match the time grid are a DimensionError naming the argument."""
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(DimensionError, match="`du`"):
        tracking_metrics(t, np.zeros((5, 1)), np.zeros((4, 1)), np.zeros((5, 1)))


# ------------------------------------------------------------------------- plant model


def test_fast_rhs_is_the_model_dynamics(spong: FlexibleJointRobot) -> None:
    """The simulator's direct-pinocchio right-hand side equals FlexibleJointRobot.dynamics
    (with damping, disturbance, on a perturbed 2-DOF plant and seeded random states)."""
    rng = np.random.default_rng(3)
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    plant = robot.with_parameters(motor_damping=0.3, link_damping=0.2).perturbed(0.1, seed=4)
    rhs = _Plant(plant).rhs
    out = np.empty(8)
    for _ in range(5):
        x, u, w = rng.normal(size=8), rng.normal(size=2), rng.normal(size=4)
        rhs(x, u, w, out)
        np.testing.assert_allclose(out, plant.dynamics(x, u, w), rtol=1e-13, atol=1e-12)
        rhs(x, u, None, out)
        np.testing.assert_allclose(out, plant.dynamics(x, u), rtol=1e-13, atol=1e-12)


# --------------------------------------------------------------------------- tracking


def test_nominal_tracking_after_transient(nominal: SimulationResult) -> None:
    """Nominal 1-DOF plant, degree-3 H∞, q_d = sin 5t, 1 kHz hold with the interval-average
    feedforward: after the transient (last 20 % of 5 s) |e| < 1e-4 rad (the issue's bound)."""
    assert nominal.success, nominal.message
    assert nominal.t[-1] == pytest.approx(5.0)
    assert nominal.x.shape == (5001, 4) and nominal.u.shape == (5001, 1)
    assert nominal.metrics["e_linf_tail"] < 1e-4
    tail = nominal.t >= 4.0
    assert np.max(np.abs(nominal.e[tail])) == pytest.approx(nominal.metrics["e_linf_tail"])


def test_naive_hold_is_clearly_worse(
    spong: FlexibleJointRobot, nominal: SimulationResult
) -> None:
    """Holding u*(t_k) (``hold="start"``) lags the feedforward by h/2 and leaves a tail error
    more than 5× the hold-aware default's (and still < 1e-2 rad: the loop is stable)."""
    naive = HinfTrackingController(spong, Sinusoid(1.0, 5.0), degree=3, hold="start")
    res = simulate(spong, naive, 5.0)
    assert res.success
    assert res.metrics["e_linf_tail"] > 5.0 * nominal.metrics["e_linf_tail"]
    assert res.metrics["e_linf_tail"] < 1e-2


def test_bounded_error_on_perturbed_plant(
    spong: FlexibleJointRobot, hinf: HinfTrackingController
) -> None:
    """±10 % mass/inertia/com/stiffness/motor-inertia errors: the loop stays stable, the
    error stays bounded and does not grow.  Bounds: such errors make the feedforward wrong
    by up to ≈ 10 % of |u*|∞ ≈ 3.7 N·m, about 40 % of the gravity torque amplitude, so an
    error of a sizeable fraction of the 1-rad amplitude is expected from the weak
    (Q = I, R = I) stabiliser; losing the reference means |e| ≥ half the amplitude
    (0.5 rad), and after the transient we demand < 0.2 rad.  No growth: the last second's
    max |e| is at most 1.5× the previous second's (a slowly unstable loop fails this)."""
    for seed in (0, 1):
        res = simulate(spong.perturbed(0.1, seed=seed), hinf, 5.0)
        assert res.success, res.message
        assert res.metrics["e_linf"] < 0.5
        assert res.metrics["e_linf_tail"] < 0.2
        last = np.max(np.abs(res.e[res.t >= 4.0]))
        before = np.max(np.abs(res.e[(res.t >= 3.0) & (res.t < 4.0)]))
        assert last <= 1.5 * before


# --------------------------------------------------------------------------- integrator


def test_error_shrinks_with_tolerance(spong: FlexibleJointRobot) -> None:
    """With a 50 ms hold (so the integrator, not the hold grid, sets the step), tightening
    rtol = atol from 1e-6 to 1e-8 to 1e-10 shrinks the final-state difference to a 1e-12 run,
    by at least 10× per two decades."""
    x0 = np.array([0.5, 0.0, 0.5, 0.0])

    def final(tol: float) -> np.ndarray:
        r = simulate(spong, PD(), 3.0, x0=x0,
                     options=SimulationOptions(control_period=0.05, rtol=tol, atol=tol))
        assert r.success
        return r.x[-1]

    ref = final(1e-12)
    d = [float(np.max(np.abs(final(tol) - ref))) for tol in (1e-6, 1e-8, 1e-10)]
    assert d[0] > 10 * d[1] > 100 * d[2]
    assert d[0] < 1e-3


def test_step_count_grows_when_tolerance_tightens(spong: FlexibleJointRobot) -> None:
    """The step-size controller takes more steps at tighter tolerances (it is adaptive), and
    never fewer steps than hold intervals (each interval is hit exactly)."""
    x0 = np.array([0.5, 0.0, 0.5, 0.0])
    loose = simulate(spong, PD(), 2.0, x0=x0,
                     options=SimulationOptions(control_period=0.05, rtol=1e-5, atol=1e-5))
    tight = simulate(spong, PD(), 2.0, x0=x0,
                     options=SimulationOptions(control_period=0.05, rtol=1e-11, atol=1e-11))
    assert 40 <= loose.n_steps < tight.n_steps
    np.testing.assert_allclose(tight.t, np.linspace(0.0, 2.0, 41), atol=1e-15)


def test_continuous_mode_agrees_with_sampled(spong: FlexibleJointRobot) -> None:
    """For a smooth controller a 1 kHz zero-order hold differs from continuous control by
    O(h): < 1e-3 rad, and ten times less with a 0.1 ms hold."""
    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    cont = simulate(spong, PD(), 1.0, x0=x0, options=SimulationOptions(control_period=None))
    s1 = simulate(spong, PD(), 1.0, x0=x0, options=SimulationOptions(control_period=1e-3))
    s2 = simulate(spong, PD(), 1.0, x0=x0,
                  options=SimulationOptions(control_period=1e-4, record_every=10))
    assert cont.success and s1.success and s2.success
    np.testing.assert_allclose(cont.t, s1.t, atol=1e-12)
    np.testing.assert_allclose(s2.t, s1.t, atol=1e-12)
    d1 = np.max(np.abs(cont.x[:, 0] - s1.x[:, 0]))
    d2 = np.max(np.abs(cont.x[:, 0] - s2.x[:, 0]))
    assert d1 < 1e-3
    assert d2 < 0.2 * d1


# ------------------------------------------------------------------------- disturbances


def test_disturbances(spong: FlexibleJointRobot, hinf: HinfTrackingController) -> None:
    """A disturbance function and the (sample-held) worst case both run; the worst case
    enlarges the error of a run started off the reference compared with no disturbance, and
    a link torque w_l = 0.5 sin 3t enlarges it too."""
    x0 = np.array(hinf.desired(0.0)[0]) + np.array([0.05, 0.0, 0.0, 0.0])
    base = simulate(spong, hinf, 2.0, x0=x0)
    worst = simulate(spong, hinf, 2.0, x0=x0, disturbance="worst_case")
    fn = simulate(
        spong, hinf, 2.0, x0=x0, disturbance=lambda t: np.array([0.5 * math.sin(3 * t), 0.0])
    )
    assert base.success and worst.success and fn.success
    assert worst.metrics["e_l2"] > 1.02 * base.metrics["e_l2"]
    assert fn.metrics["e_l2"] > base.metrics["e_l2"]
    assert np.any(worst.w != 0.0)
    np.testing.assert_allclose(fn.w[:, 0], 0.5 * np.sin(3 * fn.t), atol=1e-15)


def test_torque_limit_is_respected(spong: FlexibleJointRobot, hinf: HinfTrackingController) -> None:
    """|u| ≤ torque_limit everywhere, and the limit is active (q_d = sin 5t needs ≈ 37 N·m)."""
    res = simulate(spong, hinf, 1.0, options=SimulationOptions(torque_limit=20.0))
    assert np.max(np.abs(res.u)) <= 20.0
    assert np.max(np.abs(res.u)) == pytest.approx(20.0)


# ----------------------------------------------------------------------------- failures


def test_divergence_stops_cleanly(spong: FlexibleJointRobot) -> None:
    """Positive feedback u = +1e4 θ: success=False, status "diverged", t_fail < t_final,
    recorded states are finite and below the threshold, and the call returns in < 5 s."""
    t0 = time.perf_counter()
    res = simulate(spong, PositiveFeedback(), 10.0, x0=np.array([0.0, 0.0, 1e-3, 0.0]))
    assert time.perf_counter() - t0 < 5.0
    assert not res.success
    assert res.status == "diverged"
    assert res.t_fail is not None and 0.0 < res.t_fail < 10.0
    assert "diverged" in res.message and "t =" in res.message
    assert np.all(np.isfinite(res.x)) and np.max(np.abs(res.x)) <= 1e3


def test_divergence_in_continuous_mode(spong: FlexibleJointRobot) -> None:
    """The same blow-up under continuous control is also a "diverged" result."""
    res = simulate(
        spong, PositiveFeedback(), 10.0, x0=np.array([0.0, 0.0, 1e-3, 0.0]),
        options=SimulationOptions(control_period=None)
    )
    assert res.status == "diverged" and res.t_fail is not None and res.t_fail < 10.0


def test_controller_error_ends_the_run(spong: FlexibleJointRobot) -> None:
    """An exception from the controller after the start ends the run as "controller_error"
    at that time; the same exception at t = 0 propagates (a set-up error)."""
    res = simulate(spong, FailsLater(), 1.0, x0=X0)
    assert res.status == "controller_error"
    assert res.t_fail == pytest.approx(0.1)
    assert "lookup table exhausted" in res.message

    class FailsAtOnce(Controller):
        n_joints = 1

        def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
            raise RuntimeError("broken")

    with pytest.raises(RuntimeError, match="broken"):
        simulate(spong, FailsAtOnce(), 1.0, x0=X0)


class GoesNonFinite(PD):
    """The PD law, but u = bad from t ≥ 0.1 s on (a controller that returns nan or inf)."""

    def __init__(self, bad: float) -> None:
        super().__init__()
        self.bad = bad

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return np.full(1, self.bad) if t >= 0.1 - 1e-12 else super().__call__(t, x)


@pytest.mark.parametrize("method", ["DOPRI5", "RK4", "DOP853"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("every", [1, 3])
def test_non_finite_input_ends_the_run_at_its_sample(
    spong: FlexibleJointRobot, method: str, bad: float, every: int
) -> None:
    """A non-finite u at t = 0.1 s ends the run as "controller_error" at 0.1 s, whatever the
    integrator and the recording stride: the last record is the (finite) state at 0.1 s of
    the PD run with the previous input, never the bad one; nothing after it is recorded."""
    good = simulate(spong, PD(), 0.1, x0=X0, options=SimulationOptions(method=method))
    res = simulate(spong, GoesNonFinite(bad), 1.0, x0=X0,
                   options=SimulationOptions(method=method, record_every=every))
    assert res.status == "controller_error" and not res.success
    assert res.t_fail == pytest.approx(0.1)
    assert "non-finite" in res.message
    assert res.t[-1] == pytest.approx(0.1) and np.all(np.isfinite(res.u))
    np.testing.assert_allclose(res.x[-1], good.x[-1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.u[-1], good.u[-2])  # the input held on [0.099, 0.1)
    expected = np.vstack([good.x[:100:every], good.x[-1:]])  # the strided records, then 0.1 s
    np.testing.assert_allclose(res.x, expected, rtol=0, atol=1e-12)


def test_timeout_and_step_budget(spong: FlexibleJointRobot) -> None:
    """max_wall_time and max_steps stop a long run early with their status (the timed run
    rests at an equilibrium: it can neither diverge nor finish 10⁶ intervals in 0.2 s)."""
    t0 = time.perf_counter()
    res = simulate(spong, lambda t, x: np.zeros(1), 1000.0, x0=X0,
                   options=SimulationOptions(max_wall_time=0.2))
    assert res.status == "timeout" and time.perf_counter() - t0 < 3.0
    assert res.t[-1] < 1000.0
    res = simulate(spong, PD(), 1.0, x0=X0, options=SimulationOptions(max_steps=10))
    assert res.status == "max_steps" and not res.success


# ------------------------------------------------------------------------------ result


def test_result_is_read_only_and_exports(
    nominal: SimulationResult, tmp_path: Path
) -> None:
    """Arrays are read-only; save_csv writes t and x that read back unchanged; to_dict has
    the metrics; e = q − q_d and du = u − u*."""
    with pytest.raises(ValueError):
        nominal.x[0, 0] = 1.0
    np.testing.assert_array_equal(nominal.e, nominal.x[:, :1] - nominal.q_d)
    np.testing.assert_array_equal(nominal.du, nominal.u - nominal.u_star)
    path = nominal.save_csv(tmp_path / "run.csv")
    data = np.loadtxt(path, delimiter=",", skiprows=2)
    np.testing.assert_allclose(data[:, 0], nominal.t, rtol=1e-15)
    np.testing.assert_allclose(data[:, 1:5], nominal.x, rtol=1e-15, atol=1e-300)
    d = nominal.to_dict()
    assert d["status"] == "completed" and d["metrics"]["e_linf"] == nominal.metrics["e_linf"]
    assert "completed" in repr(nominal)


# ------------------------------------------------------------------------ bad arguments


@pytest.mark.parametrize(
    ("kwargs", "exception", "match"),
    [
        ({"t_final": -1.0}, ParameterError, "t_final"),
        ({"t_final": math.nan}, ParameterError, "t_final"),
        ({"control_period": 0.0}, ParameterError, "control_period"),
        ({"control_period": -1e-3}, ParameterError, "control_period"),
        ({"x0": np.zeros(3)}, DimensionError, "x0"),
        ({"x0": np.array([0.0, math.nan, 0.0, 0.0])}, ParameterError, "x0"),
        ({"disturbance": "bogus"}, ParameterError, "disturbance"),
        ({"disturbance": lambda t: np.zeros(3)}, DimensionError, "disturbance"),
        ({"torque_limit": -1.0}, ParameterError, "torque_limit"),
        ({"torque_limit": [1.0, 2.0]}, DimensionError, "torque_limit"),
        ({"rtol": 0.0}, ParameterError, "rtol"),
        ({"record_every": 0}, ParameterError, "record_every"),
        ({"control_period": None, "method": "Euler"}, ParameterError, "method"),
        ({"controll_period": 1e-3}, TypeError, "controll_period"),
    ],
)
def test_bad_arguments(
    spong: FlexibleJointRobot, hinf: HinfTrackingController, kwargs: dict, exception: type,
    match: str,
) -> None:
    """Invalid arguments raise the library's errors naming the parameter (the options'
    own, from SimulationOptions, or simulate()'s)."""
    args = {"t_final": 0.01, **kwargs}
    t_final = args.pop("t_final")
    fields = {k: args.pop(k) for k in FIELDS if k in args}
    with pytest.raises(exception, match=match):
        simulate(spong, hinf, t_final, options=SimulationOptions(**fields), **args)


def test_x0_required_without_reference(spong: FlexibleJointRobot) -> None:
    """A controller without a reference has no x*(0): x0 is required (ParameterError)."""
    with pytest.raises(ParameterError, match="x0"):
        simulate(spong, PD(), 1.0)
    with pytest.raises(ParameterError, match="worst-case"):
        simulate(spong, PD(), 1.0, x0=X0, disturbance="worst_case")


def test_mismatched_controller_is_rejected(hinf: HinfTrackingController) -> None:
    """A 1-joint controller on a 2-joint plant is a DimensionError."""
    robot2 = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    with pytest.raises(DimensionError, match="joint"):
        simulate(robot2, hinf, 1.0)
