"""Tests of the degree-2 (game Riccati) layer: fjr_pin.riccati and HinfProblem.riccati().

Oracles: python-control's ``care`` with the indefinite weight blkdiag(R, −γ²I) (the
standard way of writing the H∞ game Riccati equation as an ordinary CARE), scipy's
``solve_continuous_are`` for γ = ∞, the Riccati residual, the scalar closed form of γ*
and an independent bisection on python-control's solvability.

Convention (docs, model and conventions):
AᵀP + PA + P(γ⁻²B_wB_wᵀ − B_uR⁻¹B_uᵀ)P + Q = 0, V_2 = ½xᵀPx.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fjr_pin.exceptions import GammaError, StabilizabilityError
from fjr_pin.hinf.hji import HinfProblem, optimal_gamma, solve_hji
from fjr_pin.hinf.riccati import game_riccati, gamma_star
from fjr_pin.hinf.systems import PolynomialSystem
from fjr_pin.robot.model import FlexibleJointRobot

URDF = Path(__file__).parents[1] / "urdf"


# ----------------------------------------------------------------- helpers
def care_game(A, B_u, B_w, Q, R, gamma):
    """P from python-control: CARE with B = [B_u B_w] and R_ext = blkdiag(R, −γ²I)."""
    p = B_w.shape[1]
    R_ext = sla.block_diag(R, -(gamma**2) * np.eye(p))
    X, _, _ = control.care(A, np.hstack([B_u, B_w]), Q, R_ext)
    return np.asarray(X)


def are_residual(A, B_u, B_w, Q, R, gamma, P):
    W = -B_u @ np.linalg.solve(R, B_u.T)
    if math.isfinite(gamma):
        W = W + B_w @ B_w.T / gamma**2
    res = A.T @ P + P @ A + P @ W @ P + Q
    return np.linalg.norm(res) / max(1.0, np.linalg.norm(Q), np.linalg.norm(P)), A + W @ P


def random_lti(seed, n, m, p):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B_u = rng.normal(size=(n, m))
    B_w = rng.normal(size=(n, p))
    C = rng.normal(size=(n, n))
    Q = C.T @ C / n + 0.1 * np.eye(n)
    R = np.diag(rng.uniform(0.5, 2.0, size=m))
    return A, B_u, B_w, Q, R


def floats_in(message):
    return [float(s) for s in re.findall(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", message)]


@pytest.fixture(scope="module")
def spong_sys():
    robot = FlexibleJointRobot.from_urdf(URDF / "spong_1dof.urdf")
    x0, u0 = robot.equilibrium([0.4])
    return robot.taylor(x0, u0, 1)


@pytest.fixture(scope="module")
def yang_fu_sys():
    robot = FlexibleJointRobot.from_urdf(URDF / "yang_fu_2dof.urdf")
    x0, u0 = robot.equilibrium([0.3, -0.2])
    return robot.taylor(x0, u0, 1)


# ------------------------------------------------- degree 2 = python-control
@pytest.mark.parametrize("seed,n,m,p", [(0, 2, 1, 1), (1, 3, 1, 2), (2, 4, 2, 2), (3, 6, 2, 3)])
@pytest.mark.parametrize("factor", [1.2, 3.0])
def test_game_riccati_equals_python_control(seed, n, m, p, factor):
    """The stabilising game-Riccati P equals python-control's indefinite-R CARE solution."""
    A, B_u, B_w, Q, R = random_lti(seed, n, m, p)
    gamma = factor * gamma_star(A, B_u, B_w, Q, R)
    sol = game_riccati(A, B_u, B_w, Q, R, gamma)
    X = care_game(A, B_u, B_w, Q, R, gamma)
    np.testing.assert_allclose(sol.P, X, rtol=1e-8, atol=1e-8 * np.max(np.abs(X)))


@pytest.mark.parametrize("seed,n,m", [(10, 2, 1), (11, 4, 2), (12, 7, 3)])
def test_lqr_limit_equals_scipy(seed, n, m):
    """γ = ∞ gives the LQR Riccati solution of scipy.linalg.solve_continuous_are."""
    A, B_u, B_w, Q, R = random_lti(seed, n, m, 1)
    sol = game_riccati(A, B_u, B_w, Q, R, math.inf)
    X = sla.solve_continuous_are(A, B_u, Q, R)
    np.testing.assert_allclose(sol.P, X, rtol=1e-8, atol=1e-8 * np.max(np.abs(X)))


@pytest.mark.parametrize("which", ["spong_sys", "yang_fu_sys"])
@pytest.mark.parametrize("factor", [1.1, 2.0, math.inf])
def test_robot_riccati_equals_python_control(which, factor, request):
    """On the 1-DOF and 2-DOF robot linearisations HinfProblem.riccati() equals python-control
    (and scipy for γ = ∞); its P is the V_2 of solve_hji."""
    sys_ = request.getfixturevalue(which)
    gamma = factor * optimal_gamma(sys_)
    prob = HinfProblem(sys_, gamma)
    A, B_u, B_w, Q, R = prob.A, prob.B_u, prob.B_w, prob.Q, prob.R
    np.testing.assert_allclose(Q, np.eye(sys_.n_states), atol=1e-14)
    P = prob.riccati().P
    if math.isinf(gamma):
        X = sla.solve_continuous_are(A, B_u, Q, R)
    else:
        X = care_game(A, B_u, B_w, Q, R, gamma)
    np.testing.assert_allclose(P, X, rtol=1e-8, atol=1e-8 * np.max(np.abs(X)))
    design = solve_hji(prob, degree=1)
    np.testing.assert_array_equal(design.P, P)


# ------------------------------------------------------ residual property
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4))
def test_riccati_residual_and_stability_random_polynomial_systems(seed, n):
    """For random stable polynomial systems the Riccati solution has relative residual
    ≤ 1e-10 (recomputed here), a Hurwitz game closed loop A + (γ⁻²B_wB_wᵀ − B_uR⁻¹B_uᵀ)P
    and P ⪰ 0."""
    rng = np.random.default_rng(seed)
    xs = sp.symbols(f"x0:{n}")
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 2.0)) * np.eye(n)
    f = [
        sum(float(A[i, j]) * xs[j] for j in range(n))
        + float(rng.normal()) * xs[i] * xs[(i + 1) % n]
        + float(rng.normal()) * xs[(i + 2) % n] ** 3
        for i in range(n)
    ]
    g_u = [[float(rng.normal()) + float(rng.normal()) * xs[i]] for i in range(n)]
    g_w = [[float(rng.normal()) for _ in range(2)] for _ in range(n)]
    sys_ = PolynomialSystem.from_sympy(f, g_u, g_w, xs, 3)
    gamma = float(rng.uniform(1.05, 3.0)) * optimal_gamma(sys_)
    prob = HinfProblem(sys_, gamma)
    sol = prob.riccati()
    res, A_cl = are_residual(prob.A, prob.B_u, prob.B_w, prob.Q, prob.R, gamma, sol.P)
    assert res <= 1e-10
    assert sol.residual <= 1e-10
    np.testing.assert_allclose(sol.A_cl, A_cl, atol=1e-10 * max(1.0, np.max(np.abs(A_cl))))
    assert np.max(np.linalg.eigvals(A_cl).real) < 0
    assert np.max(sol.closed_loop_eigenvalues.real) < 0
    assert np.min(np.linalg.eigvalsh(0.5 * (sol.P + sol.P.T))) >= -1e-10 * np.max(np.abs(sol.P))
    np.testing.assert_allclose(sol.P, sol.P.T, atol=1e-12 * np.max(np.abs(sol.P)))


# ---------------------------------------------------------------------- γ*
def scalar_gamma_star(a, b_u, b_w, c):
    r"""γ* of ẋ = a x + b_u u + b_w w, z = [c x; u].

    The scalar Riccati 2aP + sP² + c² = 0, s = b_w²/γ² − b_u², has the stabilising root
    P = (−a − √(a² − s c²))/s with a + sP = −√(a² − s c²).  It needs a² − s c² > 0 and
    P ≥ 0.  For a < 0: P > 0 whenever the root is real, so γ*² = b_w²/(b_u² + a²/c²).
    For a > 0: P ≥ 0 forces s < 0 (P → ∞ as s → 0⁻, P = −c²/2a < 0 at s = 0), so
    γ* = b_w/b_u.
    """
    if a < 0:
        return math.sqrt(b_w**2 / (b_u**2 + a**2 / c**2))
    return b_w / b_u


SCALAR_CASES = [
    (-1.0, 1.0, 1.0, 1.0),
    (-4.0, 3.0, 5.0, 1.0),
    (-2.0, 0.5, 1.5, 3.0),
    (-0.3, 2.0, 0.7, 0.2),
    (1.0, 1.0, 1.0, 1.0),
    (0.5, 2.0, 3.0, 1.0),
    (3.0, 0.7, 0.2, 2.0),
]


def scalar_system(a, b_u, b_w):
    x = sp.Symbol("x")
    return PolynomialSystem.from_sympy([a * x], [[b_u]], [[b_w]], [x], 1), x


def test_scalar_closed_form_is_the_solvability_boundary():
    """The closed form itself (checked, not assumed): just above γ* the scalar stabilising
    root is real, ⪰ 0 and stabilising; just below it is not."""
    for a, b_u, b_w, c in SCALAR_CASES:
        gs = scalar_gamma_star(a, b_u, b_w, c)

        def ok(g, a=a, b_u=b_u, b_w=b_w, c=c):
            s = b_w**2 / g**2 - b_u**2
            D = a**2 - s * c**2
            if D <= 0:
                return False
            P = (-a - math.sqrt(D)) / s if s != 0 else -(c**2) / (2 * a)
            return P >= 0 and a + s * P < 0

        assert ok(gs * (1 + 1e-6)) and not ok(gs * (1 - 1e-6))


@pytest.mark.parametrize("a,b_u,b_w,c", SCALAR_CASES)
def test_gamma_star_scalar_closed_form(a, b_u, b_w, c):
    """γ* of scalar systems equals the closed form to relative 1e-6 (optimal_gamma with an
    output c·x, with the equivalent weight Q = c², and riccati.gamma_star)."""
    expected = scalar_gamma_star(a, b_u, b_w, c)
    sys_, x = scalar_system(a, b_u, b_w)
    assert optimal_gamma(sys_, output=[c * x]) == pytest.approx(expected, rel=1e-6)
    assert optimal_gamma(sys_, state_weight=[c**2]) == pytest.approx(expected, rel=1e-6)
    got = gamma_star(np.array([[a]]), np.array([[b_u]]), np.array([[b_w]]),
                     np.array([[c**2]]), np.eye(1))
    assert got == pytest.approx(expected, rel=1e-6)


def python_control_solvable(A, B_u, B_w, Q, R, gamma):
    """Independent test: python-control's CARE returns a stabilising P ⪰ 0 with small residual."""
    try:
        P = care_game(A, B_u, B_w, Q, R, gamma)
    except (np.linalg.LinAlgError, ValueError, control.ControlArgument):
        return False
    if not np.all(np.isfinite(P)):
        return False
    res, A_cl = are_residual(A, B_u, B_w, Q, R, gamma, P)
    if res > 1e-6 or np.max(np.linalg.eigvals(A_cl).real) >= 0:
        return False
    return np.min(np.linalg.eigvalsh(0.5 * (P + P.T))) >= -1e-9 * max(1.0, np.max(np.abs(P)))


@pytest.mark.parametrize("seed,n,m,p,shift", [(20, 3, 1, 2, -1.0), (21, 4, 2, 2, -0.5),
                                              (22, 3, 1, 1, +0.5), (23, 5, 2, 3, 0.0)])
def test_gamma_star_multistate_against_python_control_bisection(seed, n, m, p, shift):
    """γ* of a multi-state system equals an independent geometric bisection on the
    solvability of python-control's CARE, to relative 1e-6 (stable and unstable A)."""
    A, B_u, B_w, Q, R = random_lti(seed, n, m, p)
    A = A - (np.max(np.linalg.eigvals(A).real) - shift) * np.eye(n)
    lo, hi = 1e-3, 1e3
    assert python_control_solvable(A, B_u, B_w, Q, R, hi)
    assert not python_control_solvable(A, B_u, B_w, Q, R, lo)
    while hi / lo - 1 > 1e-9:
        mid = math.sqrt(lo * hi)
        if python_control_solvable(A, B_u, B_w, Q, R, mid):
            hi = mid
        else:
            lo = mid
    assert gamma_star(A, B_u, B_w, Q, R) == pytest.approx(hi, rel=1e-6)


# ------------------------------------------------------------------ errors
GAMMA_ERROR_CASES = [
    # γ = γ* itself only where γ* = 1 is exact in binary (a rounded γ* may lie above γ*)
    (-4.0, 3.0, 5.0, 1.0, 1.0),
    (1.0, 1.0, 1.0, 1.0, 1.0),
    *[(*case, factor) for case in SCALAR_CASES[:2] + SCALAR_CASES[4:6] for factor in (0.999, 0.5)],
]


@pytest.mark.parametrize("a,b_u,b_w,c,factor", GAMMA_ERROR_CASES)
def test_gamma_at_or_below_gamma_star_raises(a, b_u, b_w, c, factor):
    """γ at or below γ* raises GammaError; the message and the error's attribute carry γ*."""
    gs = scalar_gamma_star(a, b_u, b_w, c)
    sys_, x = scalar_system(a, b_u, b_w)
    prob = HinfProblem(sys_, factor * gs, output=[c * x])
    with pytest.raises(GammaError) as info:
        prob.riccati()
    assert info.value.gamma_star == pytest.approx(gs, rel=1e-5)
    assert any(v == pytest.approx(gs, rel=1e-5) for v in floats_in(str(info.value)))
    with pytest.raises(GammaError):
        solve_hji(HinfProblem(sys_, factor * gs, output=[c * x]), degree=1)


@pytest.mark.parametrize("gamma", [-2.0, 0.0, float("nan"), -math.inf])
def test_invalid_gamma_problem(gamma):
    """A non-positive or NaN γ is refused when the problem is built."""
    sys_, _ = scalar_system(-1.0, 1.0, 1.0)
    with pytest.raises(GammaError):
        HinfProblem(sys_, gamma)


@pytest.mark.parametrize("factor", [-10.0, 0.0, float("nan")])
def test_invalid_gamma_game_riccati(factor):
    """game_riccati refuses γ ≤ 0 and NaN with GammaError (its docstring: γ ≤ γ* raises)
    rather than solving with γ² (γ = −10γ* is solvable as +10γ*) or falling back to LQR."""
    A, B_u, B_w, Q, R = random_lti(30, 3, 1, 1)
    gamma = factor * gamma_star(A, B_u, B_w, Q, R)
    assert game_riccati(A, B_u, B_w, Q, R, abs(10 * gamma_star(A, B_u, B_w, Q, R))).residual < 1e-10
    with pytest.raises(GammaError):
        game_riccati(A, B_u, B_w, Q, R, gamma)


def unstabilisable_system():
    """ẋ1 = 2 x1 (+ x1² ), ẋ2 = −x2 + u: the unstable mode λ = 2 is not reachable from B_u."""
    x1, x2 = sp.symbols("x1 x2")
    f = [2 * x1 + x1**2, -x2 + x1 * x2]
    return PolynomialSystem.from_sympy(f, [[0], [1]], [[1], [1]], [x1, x2], 3)


@pytest.mark.parametrize("gamma", [math.inf, 10.0])
def test_unstabilisable_raises_with_eigenvalue(gamma):
    """An unstable mode unreachable from B_u raises StabilizabilityError naming λ = 2,
    from riccati(), solve_hji and optimal_gamma."""
    sys_ = unstabilisable_system()
    with pytest.raises(StabilizabilityError) as info:
        HinfProblem(sys_, gamma).riccati()
    assert info.value.eigenvalue == pytest.approx(2.0)
    assert any(v == pytest.approx(2.0) for v in floats_in(str(info.value)))
    assert "x1" in str(info.value)
    with pytest.raises(StabilizabilityError):
        solve_hji(HinfProblem(sys_, gamma), degree=2)
    with pytest.raises(StabilizabilityError):
        optimal_gamma(sys_)
