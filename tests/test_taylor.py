"""Tests of the Taylor expansions: robot.taylor (fjr_pin.taylor) and PolynomialSystem.

The oracle for the 2-DOF arm is a closed-form sympy model written here from the
Lagrangian of two point masses, without Pinocchio and without fjr_pin's polynomial
code.  Its Taylor coefficients along a line, (1/m!) d^m/dt^m f(x0 + t δx) at t = 0, are
computed exactly by sympy and compared with the homogeneous parts of the expansion.
Truncation orders are measured as log-log slopes against robot.dynamics.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp

URDF = Path(__file__).parents[1] / "urdf"

# Physical parameters of the shipped robots (urdf/*.toml and the URDF headers).
G = sp.Rational(98, 10)
K2, J2 = 100, sp.Rational(1, 10)  # yang_fu_2dof
K1, J1 = 100, 1  # spong_1dof

# Relative-error bound per homogeneous degree m: the coefficients are exact, so round-off.
BOUNDS = {1: 1e-11, 2: 1e-11, 3: 1e-11, 4: 1e-11, 5: 1e-11}


@pytest.fixture(scope="module")
def arm2() -> fp.FlexibleJointRobot:
    return fp.FlexibleJointRobot.from_urdf(URDF / "yang_fu_2dof.urdf")


@pytest.fixture(scope="module")
def arm1() -> fp.FlexibleJointRobot:
    return fp.FlexibleJointRobot.from_urdf(URDF / "spong_1dof.urdf")


# ------------------------------------------------------------ closed-form model


@cache
def two_dof_model():
    """Symbols and the sympy drift f(x, u) and M(q)⁻¹ of the 2-DOF flexible-joint arm.

    Point masses m1 = m2 = 1 at the link ends, l1 = l2 = 1, rotation about +y, so in the
    (x, z) plane p1 = (−sin q1, −cos q1), p2 = p1 + (−sin(q1+q2), −cos(q1+q2)); gravity
    −9.8 along z.  Euler–Lagrange gives M q̈ + c(q, q̇) + g(q) = τ with
    c = ∂(∂T/∂q̇)/∂q · q̇ − ∂T/∂q and g = ∂V/∂q.
    """
    q1, q2, v1, v2, t1, t2, o1, o2, u1, u2 = sp.symbols("q1 q2 v1 v2 th1 th2 om1 om2 u1 u2")
    q, v = sp.Matrix([q1, q2]), sp.Matrix([v1, v2])
    th, om, u = sp.Matrix([t1, t2]), sp.Matrix([o1, o2]), sp.Matrix([u1, u2])
    p1 = sp.Matrix([-sp.sin(q1), -sp.cos(q1)])
    p2 = p1 + sp.Matrix([-sp.sin(q1 + q2), -sp.cos(q1 + q2)])
    vel1, vel2 = p1.jacobian(q) * v, p2.jacobian(q) * v
    T = sp.trigsimp(sp.expand((vel1.dot(vel1) + vel2.dot(vel2)) / 2))
    V = G * (p1[1] + p2[1])
    M = sp.hessian(T, (v1, v2))
    dT_dv = sp.Matrix([T]).jacobian(v).T
    c = sp.trigsimp(dT_dv.jacobian(q) * v - sp.Matrix([T]).jacobian(q).T)
    g = sp.Matrix([V]).jacobian(q).T
    # M⁻¹ = adj(M) / det(M); the trigonometric simplification keeps sympy's derivatives
    # small (it changes the form, not the value, of the expressions)
    Minv = M.adjugate() / sp.trigsimp(M.det())
    qdd = Minv * (K2 * (th - q) - c - g)
    thdd = (u - K2 * (th - q)) / J2
    f = sp.Matrix([v, qdd, om, thdd])
    states = [q1, q2, v1, v2, t1, t2, o1, o2]
    return states, [u1, u2], f, Minv


def rational_vector(rng: np.random.Generator, low: float, high: float, size: int):
    """Random numbers rounded to 1e-3, as exact sympy rationals and as floats."""
    ints = np.round(rng.uniform(low, high, size) * 1000).astype(int)
    rats = [sp.Rational(int(i), 1000) for i in ints]
    return rats, ints / 1000.0


def line_coefficients(expr_vec, subs_line, t, degree):
    """[(1/m!) d^m/dt^m e(t) at t = 0 for m = 0..degree] for each entry, as floats."""
    out = np.zeros((degree + 1, len(expr_vec)))
    for i, e in enumerate(expr_vec):
        d = e.xreplace(subs_line)
        for m in range(degree + 1):
            if m:
                d = sp.diff(d, t)
            out[m, i] = float(sp.N(d.subs(t, 0), 30)) / math.factorial(m)
    return out


@cache
def sympy_line_data(seed: int):
    """Expansion point, direction and sympy line coefficients of f and M⁻¹ for one seed.

    x0 has non-zero link and motor velocities and θ ≠ q (not an equilibrium); u0 is
    arbitrary.
    """
    states, inputs, f, Minv = two_dof_model()
    rng = np.random.default_rng(seed)
    x0_r, x0 = rational_vector(rng, -1.2, 1.2, 8)
    dx_r, dx = rational_vector(rng, -1.0, 1.0, 8)
    u0_r, u0 = rational_vector(rng, -5.0, 5.0, 2)
    t = sp.Symbol("t")
    line = {s: a + t * b for s, a, b in zip(states, x0_r, dx_r, strict=True)}
    line.update(dict(zip(inputs, u0_r, strict=True)))
    fc = line_coefficients(list(f), line, t, 5)
    mc = line_coefficients(list(Minv), line, t, 4).reshape(5, 2, 2)
    f_at = sp.lambdify(states + inputs, f, "numpy")
    return x0, dx, u0, fc, mc, f_at


def homogeneous_value(p: fp.Polynomial, m: int, x: np.ndarray) -> np.ndarray:
    """Value at x of the homogeneous degree-m part of p (evaluated independently of p's
    own __call__: Σ_α c_α x^α with the exponents of the library's basis)."""
    from fjr_pin.hinf.polynomials import basis

    E = basis(p.n_vars).exponents(m).astype(int)
    mons = np.prod(x[None, :] ** E, axis=1)
    return np.tensordot(mons, p.homogeneous(m), axes=(0, 0))


SEEDS = [11, 23, 37]


@pytest.mark.parametrize("seed", SEEDS)
def test_sympy_model_agrees_with_robot_dynamics(arm2, seed):
    """Guard for the oracle: the closed-form f(x, u) equals robot.dynamics at random
    (non-equilibrium) states, so the Taylor comparisons below test the expansion and
    not a modelling mismatch."""
    x0, dx, u0, _, _, f_at = sympy_line_data(seed)
    for x in (x0, x0 + 0.5 * dx):
        want = np.asarray(f_at(*x, *u0), dtype=float).ravel()
        np.testing.assert_allclose(arm2.dynamics(x, u0), want, rtol=1e-11, atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_drift_homogeneous_parts_match_sympy_line_derivatives(arm2, seed):
    """For degree 5 at a non-equilibrium point, the degree-m part of the drift at δx equals
    (1/m!) d^m/dt^m [f(x0 + t δx, u0) − f(x0, u0)] at t = 0 (sympy), with relative error
    ≤ 1e-11 at every degree (round-off: the coefficients are exact)."""
    x0, dx, u0, fc, _, _ = sympy_line_data(seed)
    sys = arm2.taylor(x0, u0, 5)
    errs = {}
    for m in range(1, 6):
        got = homogeneous_value(sys.f, m, dx)
        errs[m] = float(np.linalg.norm(got - fc[m]) / np.linalg.norm(fc[m]))
    print(f"\n2-DOF drift, seed {seed}: relative errors by degree "
          + ", ".join(f"m={m}: {e:.2e}" for m, e in errs.items()))
    for m, e in errs.items():
        assert e <= BOUNDS[m], f"degree {m}: relative error {e:.3e} > {BOUNDS[m]:.0e}; all {errs}"


@pytest.mark.parametrize("seed", SEEDS)
def test_disturbance_matrix_minverse_block_matches_sympy(arm2, seed):
    """The M(q)⁻¹ block of G_w (rows q̈, columns w_l) of a degree-5 expansion matches the
    sympy line coefficients of M(q0 + t δq)⁻¹ through degree 4 (same bounds); the other
    blocks are 0 and J⁻¹ (constant)."""
    x0, dx, u0, _, mc, _ = sympy_line_data(seed)
    sys = arm2.taylor(x0, u0, 5)
    assert sys.g_w.degree == 4
    errs = {}
    for m in range(0, 5):
        gw = homogeneous_value(sys.g_w, m, dx)  # (8, 4)
        errs[m] = float(np.linalg.norm(gw[2:4, :2] - mc[m]) / np.linalg.norm(mc[m]))
        others = gw.copy()
        others[2:4, :2] = 0
        want = np.zeros((8, 4))
        if m == 0:
            want[6:8, 2:4] = np.eye(2) / float(J2)
        np.testing.assert_allclose(others, want, atol=1e-12)
    print(f"\n2-DOF G_w M⁻¹ block, seed {seed}: relative errors by degree "
          + ", ".join(f"m={m}: {e:.2e}" for m, e in errs.items()))
    for m, e in errs.items():
        bound = BOUNDS.get(m, 1e-11)
        assert e <= bound, f"degree {m}: relative error {e:.3e} > {bound:.0e}; all {errs}"


def log_log_slope(s: np.ndarray, err: np.ndarray) -> float:
    """Least-squares slope of log(err) against log(s)."""
    return float(np.polyfit(np.log(s), np.log(err), 1)[0])


S_VALUES = np.array([0.2, 0.1, 0.05, 0.025])


def truncation_errors(robot, sys, x0, u0, dx):
    """‖drift(s δx) − (f(x0 + s δx, u0) − f(x0, u0))‖ for s in S_VALUES."""
    f0 = robot.dynamics(x0, u0)
    return np.array(
        [np.linalg.norm(sys.drift(s * dx) - (robot.dynamics(x0 + s * dx, u0) - f0))
         for s in S_VALUES]
    )


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_truncation_error_falls_at_order_degree_plus_one(arm2, degree):
    """On the 2-DOF arm at a non-equilibrium point, the error of the degree-d drift along
    s δx falls like s^(d+1): log-log slope within 0.3 of d + 1."""
    rng = np.random.default_rng(100 + degree)
    x0 = rng.uniform(-1, 1, 8)
    u0 = rng.uniform(-3, 3, 2)
    dx = rng.uniform(-1, 1, 8)
    sys = arm2.taylor(x0, u0, degree)
    err = truncation_errors(arm2, sys, x0, u0, dx)
    slope = log_log_slope(S_VALUES, err)
    assert abs(slope - (degree + 1)) < 0.3, f"degree {degree}: slope {slope:.3f}, errors {err}"


def test_three_link_chain_truncation_slope(arm2):
    """A 3-link planar chain at a random point: the degree-3 expansion's error against
    robot.dynamics falls like s⁴."""
    robot = fp.FlexibleJointRobot.planar_chain(3, stiffness=80.0, motor_inertia=0.2)
    rng = np.random.default_rng(7)
    x0 = rng.uniform(-1, 1, 12)
    u0 = rng.uniform(-3, 3, 3)
    dx = rng.uniform(-1, 1, 12)
    sys = robot.taylor(x0, u0, 3)
    assert sys.n_states == 12 and sys.degree == 3
    err = truncation_errors(robot, sys, x0, u0, dx)
    slope = log_log_slope(S_VALUES, err)
    assert abs(slope - 4) < 0.3, f"slope {slope:.3f}, errors {err}"


# ------------------------------------------------------------- structure rules


@pytest.mark.parametrize("degree", [1, 2, 4])
def test_structure_and_degree_rules(arm2, degree):
    """drift(0) = 0; the drift has degree d and G_u, G_w degree d − 1; G_u is the constant
    [0; 0; 0; J⁻¹]; A is the Jacobian of f (central differences of robot.dynamics);
    B_w(0) = G_w(x0)."""
    rng = np.random.default_rng(200 + degree)
    x0 = rng.uniform(-1, 1, 8)
    u0 = rng.uniform(-3, 3, 2)
    sys = arm2.taylor(x0, u0, degree)
    assert sys.n_states == 8 and sys.degree == degree
    assert sys.f.degree == degree
    assert sys.g_u.degree == degree - 1 and sys.g_w.degree == degree - 1
    assert np.all(sys.drift(np.zeros(8)) == 0)
    Gu = np.zeros((8, 2))
    Gu[6:, :] = np.eye(2) / float(J2)
    for x in rng.uniform(-1, 1, (3, 8)):
        np.testing.assert_allclose(sys.input_matrix(x), Gu, rtol=1e-14, atol=0)
    for k in range(1, sys.g_u.degree + 1):
        assert np.all(sys.g_u.homogeneous(k) == 0)
    np.testing.assert_allclose(sys.B_u, Gu, rtol=1e-14)
    h = 1e-6
    A_fd = np.stack(
        [(arm2.dynamics(x0 + h * e, u0) - arm2.dynamics(x0 - h * e, u0)) / (2 * h)
         for e in np.eye(8)], axis=1,
    )
    np.testing.assert_allclose(sys.A, A_fd, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(sys.B_w, arm2.disturbance_matrix(x0), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("degree", [1, 3])
def test_expansion_at_an_equilibrium(arm2, degree):
    """At a static equilibrium (q̇ = θ̇ = 0, u = g(q)), f(x0, u0) = 0, the degree-1 part is
    robot.linearize's A and the truncation error still falls like s^(d+1)."""
    x0, u0 = arm2.equilibrium([0.4, -0.9])
    np.testing.assert_allclose(arm2.dynamics(x0, u0), 0, atol=1e-10)
    sys = arm2.taylor(x0, u0, degree)
    np.testing.assert_allclose(sys.A, arm2.linearize(x0, u0).A, rtol=1e-12, atol=1e-12)
    assert sys.g_w.degree == degree - 1
    dx = np.random.default_rng(300 + degree).uniform(-1, 1, 8)
    err = truncation_errors(arm2, sys, x0, u0, dx)
    slope = log_log_slope(S_VALUES, err)
    assert abs(slope - (degree + 1)) < 0.3, f"degree {degree}: slope {slope:.3f}, errors {err}"


def test_batch_evaluation_shapes(arm2):
    """drift, input_matrix and disturbance_matrix accept (N, n) and return (N, n),
    (N, n, m), (N, n, p), row by row equal to single evaluations."""
    rng = np.random.default_rng(5)
    sys = arm2.taylor(rng.uniform(-1, 1, 8), np.zeros(2), 3)
    X = rng.uniform(-0.3, 0.3, (4, 8))
    assert sys.drift(X).shape == (4, 8)
    assert sys.input_matrix(X).shape == (4, 8, 2)
    assert sys.disturbance_matrix(X).shape == (4, 8, 4)
    for i in range(4):
        np.testing.assert_allclose(sys.drift(X)[i], sys.drift(X[i]), rtol=1e-14)
        np.testing.assert_allclose(
            sys.disturbance_matrix(X)[i], sys.disturbance_matrix(X[i]), rtol=1e-14
        )


# ------------------------------------------------------------------ 1-DOF exact


def test_one_dof_matches_the_sine_series(arm1):
    """1-DOF (M = 1, g(q) = 9.8 sin q, k = 100, J = 1), degree 5 at a non-equilibrium
    point: the q̈ row is −(K + 9.8 cos q0) δq + K δθ − 9.8 Σ_{m≥2} sin^{(m)}(q0) δq^m / m!,
    the other rows are δq̇, δθ̇, K(δq − δθ)/J, and no other monomial appears."""
    from fjr_pin.hinf.polynomials import basis

    q0 = 0.7
    x0 = np.array([q0, 0.9, -0.4, -1.3])
    u0 = np.array([2.5])
    sys = arm1.taylor(x0, u0, 5)
    q = sp.Symbol("q")
    bas = basis(4)
    for m in range(1, 6):
        want = np.zeros((bas.size(m), 4))
        deriv = float(sp.diff(-G * sp.sin(q), q, m).subs(q, sp.Float(q0, 30)))
        want[bas.index_of([[m, 0, 0, 0]])[0], 1] += deriv / math.factorial(m)
        if m == 1:
            e = np.eye(4, dtype=int)
            want[bas.index_of(e[[1]])[0], 0] = 1.0
            want[bas.index_of(e[[0]])[0], 1] += -K1
            want[bas.index_of(e[[2]])[0], 1] = K1
            want[bas.index_of(e[[3]])[0], 2] = 1.0
            want[bas.index_of(e[[0]])[0], 3] = K1 / J1
            want[bas.index_of(e[[2]])[0], 3] = -K1 / J1
        scale = float(G) / math.factorial(m)
        err = np.max(np.abs(sys.f.homogeneous(m) - want)) / scale
        assert err <= BOUNDS[m], f"degree {m}: error {err:.3e} relative to 9.8/m!"
    # G_w = [0 0; 1 0; 0 0; 0 1/J] exactly, and no dependence on the state (M = 1)
    gw = np.zeros((4, 2))
    gw[1, 0] = 1.0
    gw[3, 1] = 1.0 / J1
    np.testing.assert_allclose(sys.g_w.homogeneous(0)[0], gw, atol=1e-12)
    for k in range(1, 5):
        np.testing.assert_allclose(sys.g_w.homogeneous(k), 0, atol=1e-8)


# ------------------------------------------------------- PolynomialSystem.from_sympy


def test_from_sympy_pendulum_equals_sympy_series():
    """PolynomialSystem.from_sympy of a damped pendulum with a state-dependent input
    gain equals sympy's series: the drift through degree d and G_u, G_w through d − 1,
    evaluated at random points."""
    x1, x2 = xs = sp.symbols("x1 x2")
    f = [x2, -sp.Rational(49, 5) * sp.sin(x1) - sp.Rational(1, 2) * x2 + x1 * x2**2]
    g_u = [[0], [sp.exp(-x1) / (1 + x2**2)]]
    g_w = [[0, 1], [sp.cos(x1), 0]]
    d = 5
    sys = fp.PolynomialSystem.from_sympy(f, g_u, g_w, xs, d)
    assert sys.n_states == 2 and sys.degree == d
    assert sys.g_u.degree == d - 1 and sys.g_w.degree == d - 1
    assert sys.state_names == ("x1", "x2")
    t = sp.Symbol("t")

    def series_at(e, pt, order):
        """Σ_{m<=order} (1/m!) d^m/dt^m e(t pt) at t = 0: the Taylor polynomial at pt."""
        line = {x1: t * sp.nsimplify(pt[0]), x2: t * sp.nsimplify(pt[1])}
        return float(line_coefficients([sp.sympify(e)], line, t, order).sum())

    rng = np.random.default_rng(3)
    for _ in range(2):
        pt = np.round(rng.uniform(-0.6, 0.6, 2), 3)
        np.testing.assert_allclose(
            sys.drift(pt), [series_at(e, pt, d) for e in f], rtol=1e-12, atol=1e-14
        )
        np.testing.assert_allclose(
            sys.input_matrix(pt), [[series_at(e, pt, d - 1) for e in row] for row in g_u],
            rtol=1e-12, atol=1e-14,
        )
        np.testing.assert_allclose(
            sys.disturbance_matrix(pt),
            [[series_at(e, pt, d - 1) for e in row] for row in g_w], rtol=1e-12, atol=1e-14,
        )
    np.testing.assert_allclose(sys.A, [[0, 1], [-9.8, -0.5]], rtol=1e-14)
    np.testing.assert_allclose(sys.B_u, [[0], [1]], rtol=1e-14)


def test_from_sympy_without_disturbance_has_a_zero_column():
    """g_w = None gives a single zero disturbance column."""
    x = sp.Symbol("x")
    sys = fp.PolynomialSystem.from_sympy([-x + x**3], [[1]], None, [x], 3)
    assert sys.n_disturbances == 1
    np.testing.assert_array_equal(sys.disturbance_matrix(np.array([0.4])), [[0.0]])
    assert sys.drift(np.array([0.5]))[0] == pytest.approx(-0.5 + 0.125, rel=1e-14)


# ------------------------------------------------------------------------ errors


@pytest.mark.parametrize(
    "x0, u0, degree, exception, match",
    [
        (np.zeros(8), np.zeros(2), 0, fp.DegreeError, "degree"),
        (np.zeros(8), np.zeros(2), 1.5, fp.DegreeError, "degree"),
        (np.zeros(8), np.zeros(2), -2, fp.DegreeError, "degree"),
        (np.zeros(7), np.zeros(2), 3, fp.DimensionError, "x0"),
        (np.zeros((2, 8)), np.zeros(2), 3, fp.DimensionError, "x0"),
        (np.zeros(8), np.zeros(3), 3, fp.DimensionError, "u0"),
        (np.r_[np.nan, np.zeros(7)], np.zeros(2), 3, fp.ParameterError, "x0"),
        (np.zeros(8), np.array([0.0, np.inf]), 3, fp.ParameterError, "u0"),
    ],
)
def test_taylor_rejects_bad_arguments(arm2, x0, u0, degree, exception, match):
    """Invalid degrees, shapes and non-finite values raise the library's typed errors."""
    with pytest.raises(exception, match=match):
        arm2.taylor(x0, u0, degree)


@pytest.mark.parametrize("degree", [0, 1.5])
def test_from_sympy_rejects_bad_degree(degree):
    """PolynomialSystem.from_sympy needs an integer degree >= 1."""
    x = sp.Symbol("x")
    with pytest.raises(fp.DegreeError, match="degree"):
        fp.PolynomialSystem.from_sympy([-x], [[1]], None, [x], degree)
