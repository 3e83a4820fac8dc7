"""The explicit RK steppers of the sampled simulation loop (fjr_pin.integrators)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from fjr_pin.exceptions import ParameterError
from fjr_pin.integrators import METHODS, get_tableau, integrate_hold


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

    r = integrate_hold(get_tableau("DOP853"), blow, 0.0, 1.0, np.ones(2), 1e6 * np.ones(2),
                       1e-3, rtol=1e-8, atol=1e-10, hmin=1e-15, threshold=1e3)
    assert r.status in ("diverged", "step_underflow")
    with pytest.raises(ParameterError, match="DOPRI5"):
        get_tableau("RK4")
    assert math.isclose(sum(get_tableau("DOP853").b), 1.0)
