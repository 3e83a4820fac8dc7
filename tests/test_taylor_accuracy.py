"""Taylor expansions that estimate their own error and refuse (or cap) inaccurate degrees.

Oracle: the 1-DOF arm (M = 1, g(q) = 9.8 sin q, k = 100, J = 1, no damping) has the exact
link acceleration q̈ = K(θ − q) − 9.8 sin q, so the δq^m coefficient of the q̈ row is
−9.8 sin^{(m)}(q0)/m!, computed here with sympy in 30-digit arithmetic.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.hinf.polynomials import basis
from fjr_pin.robot.taylor import MAX_RELATIVE_ERROR, TaylorAccuracyWarning, robot_taylor


def true_rel_errors(sys_, q0, degree):
    """|computed − exact| / |exact| of the δq^m coefficient of q̈, m = 2..degree."""
    q = sp.Symbol("q")
    bas = basis(4)
    out = {}
    for m in range(2, degree + 1):
        exact = float(sp.diff(-9.8 * sp.sin(q), q, m).subs(q, sp.Float(q0, 30))) / math.factorial(m)
        got = sys_.f.homogeneous(m)[bas.index_of([[m, 0, 0, 0]])[0], 1]
        out[m] = abs(got - exact) / abs(exact)
    return out


@pytest.mark.parametrize("q0", [0.7, 2.0])
def test_error_estimate_bounds_the_true_error(spong, q0):
    """Up to degree 9 (estimates computed without refusing), the estimated relative error
    of every degree is at least the true one and at most 100× it wherever the true error
    is above round-off (1e-12): an honest, not vacuous, bound."""
    x0 = np.array([q0, 0.0, q0, 0.0])
    sys_ = robot_taylor(spong, x0, np.zeros(1), 9, max_relative_error=math.inf)
    est = sys_.metadata["relative_error"]
    true = true_rel_errors(sys_, q0, 9)
    for m, t in true.items():
        assert est[m] >= t, f"degree {m}: estimate {est[m]:.2e} < true {t:.2e}"
        if t > 1e-12:
            assert est[m] <= 100 * t, f"degree {m}: estimate {est[m]:.2e} ≫ true {t:.2e}"


def test_degree_12_at_q2_is_refused_with_the_reason(spong):
    """Degree 12 on the 1-DOF arm at q = 2 (true errors reach 1e6 relative) is refused with
    DegreeError naming the degree, the tolerance, the estimates and the achievable degree."""
    x0 = np.array([2.0, 0.0, 2.0, 0.0])
    with pytest.raises(fp.DegreeError) as info:
        spong.taylor(x0, np.zeros(1), 12)
    msg = str(info.value)
    assert "degree-12" in msg and "max_relative_error = 0.001" in msg
    assert "highest degree within tolerance is" in msg and "on_inaccurate='cap'" in msg


def test_capped_expansion_keeps_its_promise(spong):
    """on_inaccurate='cap' warns and returns the highest degree whose estimate is ≤ 1e-3;
    every returned degree is truly within 1e-3 of the closed form."""
    x0 = np.array([2.0, 0.0, 2.0, 0.0])
    with pytest.warns(TaylorAccuracyWarning, match="returning degree"):
        sys_ = robot_taylor(spong, x0, np.zeros(1), 12, on_inaccurate="cap")
    d = sys_.degree
    assert 4 <= d < 12 and sys_.metadata["requested_degree"] == 12
    assert sys_.g_w.degree == d - 1
    assert all(sys_.metadata["relative_error"][k] <= MAX_RELATIVE_ERROR for k in range(1, d + 1))
    assert max(true_rel_errors(sys_, 2.0, d).values()) <= MAX_RELATIVE_ERROR


def test_accurate_degree_passes_silently(yang_fu):
    """The 2-DOF arm at degree 5 (the documented working range) raises nothing and records
    estimates below 1e-4."""
    x0, u0 = yang_fu.equilibrium([0.3, -0.4])
    with warnings.catch_warnings():
        warnings.simplefilter("error", TaylorAccuracyWarning)
        sys_ = yang_fu.taylor(x0, u0, 5)
    est = sys_.metadata["relative_error"]
    assert set(est) == {1, 2, 3, 4, 5} and max(est.values()) < 1e-4
    assert sys_.metadata["achievable_degree"] == 5


@pytest.mark.parametrize("kw,match", [({"on_inaccurate": "ignore"}, "on_inaccurate"),
                                      ({"max_relative_error": 0.0}, "max_relative_error")])
def test_bad_policy_arguments(spong, kw, match):
    with pytest.raises(fp.ParameterError, match=match):
        robot_taylor(spong, np.zeros(4), np.zeros(1), 3, **kw)


def test_zero_odd_degree_below_the_first_resolved_one_is_judged_against_the_constant():
    """M⁻¹(q) of a planar chain at q = 0: its degree-1 part is zero by symmetry (size at
    round-off), degree 2 is resolved.  The degree-1 error is judged against the resolved
    constant term, not against its own round-off-sized coefficient."""
    from fjr_pin.robot.taylor import relative_errors

    sizes = [5.82, 3.4e-13, 25.5]
    errors = [8.7e-9, 2.0e-7, 1.6e-5]
    rel = relative_errors(sizes, errors)
    assert rel[1] == pytest.approx(2.0e-7 / 5.82)
    assert rel[2] == pytest.approx(1.6e-5 / 25.5)
    # without a resolved constant there is no base: the unresolved degree stays refused
    assert relative_errors([1e-20, 3.4e-13, 25.5], [1e-18, 2.0e-7, 1.6e-5])[1] > 1e3


def test_planar_chain_degree_3_design_at_the_symmetric_point():
    """The 7-joint planar chain at q = 0 (odd terms of M⁻¹ zero by symmetry) expands to
    degree 3 within the default tolerance."""
    chain = fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    sys_ = robot_taylor(chain, np.zeros(28), np.zeros(7), 3)
    assert sys_.degree == 3
