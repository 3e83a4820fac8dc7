"""The explicit RK steppers of the sampled simulation loop (fjr_pin.integrators)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from fjr_pin.exceptions import ParameterError
from fjr_pin.sim.integrators import METHODS, get_tableau, integrate_hold


def oscillator(omega, zeta=0.0):
    A = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])

    def rhs(t, y, out):
        np.dot(A, y, out=out)

    return A, rhs


@pytest.mark.parametrize("method,order", [("DOPRI5", 5), ("DOP853", 8)])
def test_order_of_convergence(method, order):
    """With fixed steps (tolerance never binding, hmax = h) the error at t = 2 of a harmonic
    oscillator falls with the declared order: log-log slope within 0.4 of 5 / 8."""
    A, rhs = oscillator(1.0)
    y0 = np.array([1.0, 0.0])
    exact = sla.expm(2.0 * A) @ y0
    hs = [0.5, 0.25, 0.125] if order == 8 else [0.25, 0.125, 0.0625]
    errs = []
    for h in hs:
        r = integrate_hold(get_tableau(method), rhs, 0.0, 2.0, y0, A @ y0, h,
                           rtol=1e300, atol=1e300, hmax=h)
        assert r.status == "ok" and r.t == 2.0 and r.steps == round(2.0 / h)
        errs.append(np.linalg.norm(r.y - exact))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.4, (slope, errs)


def test_stiff_spring_fewer_evaluations_same_accuracy():
    """A lightly damped 3000 rad/s spring (a harmonic-drive motor/link mode) over 100 hold
    intervals of 1 ms at rtol = 1e-8: both pairs stay within 1e-6 of the exact solution
    and DOP853 needs fewer right-hand-side evaluations than DOPRI5."""
    A, rhs = oscillator(3000.0, 0.01)
    y0 = np.array([1e-3, 0.0])
    exact = sla.expm(0.1 * A) @ y0
    counts = {}
    for method in METHODS:
        tab = get_tableau(method)
        y, f, h, n_eval = y0.copy(), A @ y0, 1e-3, 0
        for k in range(100):
            r = integrate_hold(tab, rhs, k * 1e-3, (k + 1) * 1e-3, y, f, h,
                               rtol=1e-8, atol=1e-12)
            assert r.status == "ok"
            y, f, h, n_eval = r.y, r.f, r.h_next, n_eval + r.evaluations
        assert np.linalg.norm(y - exact) <= 1e-6 * np.linalg.norm(exact), method
        counts[method] = n_eval
    print(f"\nstiff spring, 100 holds of 1 ms: evaluations {counts}")
    assert counts["DOP853"] < counts["DOPRI5"], counts


def test_divergence_and_underflow_are_statuses():
    """An exploding right-hand side stops with 'diverged'; a bad method name is refused."""
    A, rhs = oscillator(1.0)

    def blow(t, y, out):
        out[:] = 1e6 * y**3

    with np.errstate(all="ignore"):
        r = integrate_hold(get_tableau("DOP853"), blow, 0.0, 1.0, np.ones(2), 1e6 * np.ones(2),
                           1e-3, rtol=1e-8, atol=1e-10, hmin=1e-15, threshold=1e3)
    assert r.status in ("diverged", "step_underflow")
    with pytest.raises(ParameterError, match="DOPRI5"):
        get_tableau("RK4")
    assert math.isclose(sum(get_tableau("DOP853").b), 1.0)


def test_simulate_dop853_agrees_with_dopri5_and_needs_fewer_evaluations():
    """simulate(method="DOP853") on a stiff 2-link chain (k = 1e5, J = 0.01: modes of
    ~4e3 rad/s) under a PD-like feedback held for 1 ms: same trajectory as DOPRI5 to 1e-6 of the
    state's size, with fewer right-hand-side evaluations (steps × new stages per step)."""
    import warnings

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(2, stiffness=1e5, motor_inertia=0.01)
    x_eq, u_eq = robot.equilibrium([0.3, -0.2])
    x0 = x_eq + 1e-3

    def ctrl(t, x):
        return u_eq - 50.0 * (x[4:6] - x_eq[4:6]) - 5.0 * x[6:8]

    res = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for method in METHODS:
            res[method] = fp.simulate(robot, ctrl, 0.05, x0=x0, control_period=1e-3,
                                      method=method)
    a, b = res["DOPRI5"], res["DOP853"]
    assert a.success and b.success
    assert np.max(np.abs(a.x - b.x)) <= 1e-6 * np.max(np.abs(a.x))
    evals = {m: r.n_steps * get_tableau(m).evaluations_per_step + r.n_rejected
             * get_tableau(m).evaluations_per_step for m, r in res.items()}
    assert evals["DOP853"] < evals["DOPRI5"], evals


def test_simulate_warns_when_the_plant_is_undersampled():
    """A plant mode above half the Nyquist frequency of the hold (UR5, k = 1e5, J = 1e-3:
    √(k/J) = 1e4 rad/s at 1 kHz) gives a SamplingWarning naming the period; a bad method
    name is a ParameterError."""
    import fjr_pin as fp
    from fjr_pin.control.sampled import SamplingWarning

    robot = fp.FlexibleJointRobot.planar_chain(1, stiffness=1e5, motor_inertia=1e-3)
    x0, u0 = robot.equilibrium([0.1])
    with pytest.warns(SamplingWarning, match=r"control_period = 0.001 s"):
        fp.simulate(robot, lambda t, x: u0, 0.002, x0=x0)
    with pytest.raises(ParameterError, match="DOP853"):
        fp.simulate(robot, lambda t, x: u0, 0.002, x0=x0, control_period=1e-5, method="RK4")
