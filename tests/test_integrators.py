"""The explicit RK steppers of the sampled simulation loop (fjr_pin.integrators)."""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla

from fjr_pin.exceptions import ParameterError
from fjr_pin.sim.engine.reference import integrate_hold
from fjr_pin.sim.integrators import get_tableau


def oscillator(omega, zeta=0.0):
    A = np.array([[0.0, 1.0], [-(omega**2), -2 * zeta * omega]])

    def rhs(t, y, out):
        np.dot(A, y, out=out)

    return A, rhs


@pytest.mark.parametrize("method,order", [("DOPRI5", 5), ("RK4", 4), ("DOP853", 8)])
def test_order_of_convergence(method, order):
    """With fixed steps (tolerance never binding, hmax = h) the error at t = 2 of a harmonic
    oscillator falls with the declared order: log-log slope within 0.4 of 5 / 8."""
    A, rhs = oscillator(1.0)
    y0 = np.array([1.0, 0.0])
    exact = sla.expm(2.0 * A) @ y0
    hs = [0.5, 0.25, 0.125] if order == 8 else [0.25, 0.125, 0.0625]
    if order == 4:
        hs = [0.125, 0.0625, 0.03125]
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
    for method in ("DOPRI5", "DOP853"):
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
        get_tableau("RK23")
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
        for method in ("DOPRI5", "DOP853"):
            res[method] = fp.simulate(robot, ctrl, 0.05, x0=x0,
                                      options=fp.SimulationOptions(control_period=1e-3,
                                                                   method=method))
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
        fp.simulate(robot, lambda t, x: u0, 0.002, x0=x0,
                    options=fp.SimulationOptions(control_period=1e-5, method="RK23"))


def _order_conditions(c, A, b):
    """Residuals of the eight Runge–Kutta order conditions up to order 4 (exact fractions)."""
    c = [Fraction(x) for x in c]
    s = len(b)
    Ac = [sum(A[i][j] * c[j] for j in range(s)) for i in range(s)]
    Acc = [sum(A[i][j] * c[j] ** 2 for j in range(s)) for i in range(s)]
    AAc = [sum(A[i][j] * Ac[j] for j in range(s)) for i in range(s)]
    return {
        1: [sum(b) - 1],
        2: [sum(b[i] * c[i] for i in range(s)) - Fraction(1, 2)],
        3: [sum(b[i] * c[i] ** 2 for i in range(s)) - Fraction(1, 3),
            sum(b[i] * Ac[i] for i in range(s)) - Fraction(1, 6)],
        4: [sum(b[i] * c[i] ** 3 for i in range(s)) - Fraction(1, 4),
            sum(b[i] * c[i] * Ac[i] for i in range(s)) - Fraction(1, 8),
            sum(b[i] * Acc[i] for i in range(s)) - Fraction(1, 12),
            sum(b[i] * AAc[i] for i in range(s)) - Fraction(1, 24)],
    }


def test_rk4_pair_satisfies_its_order_conditions():
    """RK4's propagated weights meet every condition up to order 4 and its embedded weights
    (b - e, on the FSAL tableau whose last stage is y_{n+1}) every condition up to order 3
    but not all of order 4 (else the error estimate would vanish to 4th order)."""
    tab = get_tableau("RK4")
    frac = [Fraction(1, 6), Fraction(1, 3), Fraction(1, 3), Fraction(1, 6)]
    assert np.allclose(tab.b, [float(f) for f in frac], rtol=0, atol=1e-16)
    # the 5-stage FSAL tableau: stage 5 is y_{n+1} (weights b), node 1
    A = [[Fraction(0)] * 5 for _ in range(5)]
    for i, row in enumerate(tab.a):
        for j, v in enumerate(row):
            A[i + 1][j] = Fraction(v).limit_denominator(1000)
    A[4][:4] = frac
    c = [0, Fraction(1, 2), Fraction(1, 2), 1, 1]
    assert all(abs(float(sum(A[i])) - float(c[i])) < 1e-15 for i in range(5))
    b_main = frac + [Fraction(0)]
    e = [Fraction(v).limit_denominator(1000) for v in tab.e]
    assert np.allclose([float(x) for x in e], tab.e, rtol=0, atol=1e-16)
    b_emb = [bm - ei for bm, ei in zip(b_main, e, strict=True)]
    main, emb = _order_conditions(c, A, b_main), _order_conditions(c, A, b_emb)
    assert all(r == 0 for k in (1, 2, 3, 4) for r in main[k])
    assert all(r == 0 for k in (1, 2, 3) for r in emb[k])
    assert any(r != 0 for r in emb[4])


@pytest.mark.parametrize("method,order", [("DOPRI5", 5), ("RK4", 4)])
def test_simulate_fast_loop_converges_with_its_order(method, order):
    """simulate()'s inlined loop, one step per hold interval (tolerances never binding), on
    a 2-link chain with the input held at zero: the final-state error against a DOP853 run
    at rtol = 1e-13 falls like h^order (log-log slope within 0.5 of 5 / 4)."""
    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(2, stiffness=100.0, motor_inertia=0.1)
    x_eq, _ = robot.equilibrium([0.3, -0.2])
    x0 = x_eq + 0.05

    def zero(t, x):
        return np.zeros(2)

    tf = 0.24
    ref = fp.simulate(robot, zero, tf, x0=x0,
                      options=fp.SimulationOptions(control_period=tf / 8, method="DOP853",
                                                   rtol=1e-13, atol=1e-15)).x[-1]
    hs, errs = [0.04, 0.02, 0.01], []
    for h in hs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = fp.simulate(robot, zero, tf, x0=x0,
                            options=fp.SimulationOptions(control_period=h, method=method,
                                                         rtol=1e300, atol=1e300))
        assert r.success and r.n_steps == round(tf / h)
        errs.append(np.max(np.abs(r.x[-1] - ref)))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.5, (slope, errs)
