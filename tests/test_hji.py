"""Tests of the Taylor-series HJI solver (fjr_pin.hji).

Convention (docs, model and conventions): V_x f + ½ V_x(γ⁻² G_w G_wᵀ − G_u R⁻¹ G_uᵀ)V_xᵀ + ½hᵀh = 0,
u* = −R⁻¹G_uᵀV_xᵀ, w* = γ⁻²G_wᵀV_xᵀ; a design of degree d has u of degree d and V of
degree d + 1.

Oracles: closed-form value functions (sympy), published Al'brekht values for the controlled
Lorenz system, an independent dense degree-by-degree solve of the HJI in sympy, and
log-log slopes of the truncation error.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from spectra import assert_same_spectrum
from sympy.polys.rings import ring

from fjr_pin.exceptions import DegreeError, DesignMismatchError, MemoryBudgetError
from fjr_pin.hinf.hji import (
    FORMAT_VERSION,
    HinfDesign,
    HinfProblem,
    optimal_gamma,
    solve_hji,
)
from fjr_pin.hinf.polynomials import Polynomial
from fjr_pin.hinf.schur import SchurCoordinates, solve_triangular_operator
from fjr_pin.hinf.systems import PolynomialSystem
from fjr_pin.robot.model import FlexibleJointRobot

URDF = Path(__file__).parents[1] / "urdf"
S = np.array([0.08, 0.04, 0.02, 0.01])
EPS = np.finfo(float).eps


# ----------------------------------------------------------------- fixtures
def robot_system(robot, q, degree):
    x0, u0 = robot.equilibrium(q)
    return robot.taylor(x0, u0, degree)


def monomials(xs, k):
    return [sp.Mul(*c) for c in itertools.combinations_with_replacement(xs, k)]


def random_system(seed, degree=5):
    """A seeded 3-state system: stable-ish A, random quadratic and cubic drift, G_u and G_w
    with linear (G_u also quadratic) state dependence.  Returns (sys, f, g_u, g_w, xs)."""
    rng = np.random.default_rng(seed)
    xs = sp.symbols("x1 x2 x3")
    n = 3

    def r(scale=1.0):
        return sp.Float(round(float(scale * rng.normal()), 3))

    A = 0.7 * rng.normal(size=(n, n)) - 2.0 * np.eye(n)
    f = [
        sum(sp.Float(round(A[i, j], 3)) * xs[j] for j in range(n))
        + sum(r(0.4) * m for m in monomials(xs, 2))
        + sum(r(0.2) * m for m in monomials(xs, 3))
        for i in range(n)
    ]
    g_u = [[r() + sum(r(0.3) * m for m in xs) + sum(r(0.1) * m for m in monomials(xs, 2))]
           for _ in range(n)]
    g_w = [[r(0.5) + sum(r(0.2) * m for m in xs) for _ in range(2)] for _ in range(n)]
    return PolynomialSystem.from_sympy(f, g_u, g_w, xs, degree), f, g_u, g_w, xs


@pytest.fixture(scope="module")
def random_design():
    sys_, f, g_u, g_w, xs = random_system(7)
    gamma = 2.0 * optimal_gamma(sys_)
    design = solve_hji(HinfProblem(sys_, gamma), degree=5)
    return design, f, g_u, g_w, xs


def slope(s, values):
    return float(np.polyfit(np.log(s), np.log(np.abs(values)), 1)[0])


# ------------------------------------------------- Sakamoto–van der Schaft 1-D
def test_sakamoto_closed_form_value_function():
    """ẋ = x − x³ + u, cost ½∫x² + u²: the degree-9 design reproduces every coefficient of the
    exact V (from V_x = x − x³ + x√((1−x²)² + 1)) through x¹⁰ to 1e-9; odd ones vanish."""
    x = sp.Symbol("x")
    Vx = x - x**3 + x * sp.sqrt((1 - x**2) ** 2 + 1)
    # the closed form solves the scalar HJB V_x f − ½V_x² + ½x² = 0
    assert sp.simplify(sp.expand(Vx * (x - x**3) - Vx**2 / 2 + x**2 / 2)) == 0
    V = sp.integrate(sp.series(Vx, x, 0, 11).removeO(), x)
    exact = [float(sp.Poly(V, x).coeff_monomial(x**k)) for k in range(11)]
    published = {2: 1.20710678119, 4: -0.426776695297, 6: 0.0294627825494,
                 8: 0.0110485434560, 10: 0.00331456303681}
    for k, v in published.items():
        assert exact[k] == pytest.approx(v, abs=1e-11)

    sys_ = PolynomialSystem.from_sympy([x - x**3], [[1]], None, [x], 9)
    design = solve_hji(HinfProblem(sys_, math.inf), degree=9)
    got = [float(design.V.coeffs[k][0]) if k >= 2 else 0.0 for k in range(11)]
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-9)


# ---------------------------------------------------------- Lorenz, γ = ∞
def test_lorenz_partial_sums_match_published_values():
    """Controlled Lorenz (Q = I, R = 1): 2·Σ_{k≤K} V_k(1,1,1) matches the published
    Al'brekht partial sums for K = 2..6 (unscaled cost ∫xᵀx + u²) to 1e-7."""
    x1, x2, x3 = xs = sp.symbols("x1 x2 x3")
    f = [-10 * x1 + 10 * x2, 28 * x1 - x2 - x1 * x3, -sp.Rational(8, 3) * x3 + x1 * x2]
    sys_ = PolynomialSystem.from_sympy(f, [[1], [0], [0]], None, xs, 5)
    design = solve_hji(HinfProblem(sys_, math.inf), degree=5)
    published = [75.33490761, 74.86356331, 74.85306742, 74.85273820, 74.85272761]
    # every monomial equals 1 at (1, 1, 1): V_k(1,1,1) is the sum of its coefficients
    partial = np.cumsum([float(np.sum(design.V.coeffs[k])) if k >= 2 else 0.0
                         for k in range(7)])
    np.testing.assert_allclose(2 * partial[2:], published, rtol=0, atol=1e-7)
    assert 2 * design.value(np.ones(3)) == pytest.approx(published[-1], abs=1e-7)


# --------------------------------------------------------- residual order
RESIDUAL_CASES = [
    # robot, equilibrium q, design degree, base scale of s (so roundoff does not dominate)
    ("spong", [1.0], 1, 1.0),
    ("spong", [1.0], 2, 1.0),
    ("spong", [1.0], 3, 2.0),
    ("spong", [1.0], 4, 2.0),
    ("yang_fu", [0.3, -0.2], 1, 1.0),
    ("yang_fu", [0.3, -0.2], 2, 1.0),
    ("yang_fu", [0.3, -0.2], 3, 1.0),
]


def residual_floor(design, X):
    """Roundoff scale of the HJI sum at X: eps times the sum of the magnitudes of its terms."""
    sys_ = design.system
    Vx = design.gradient(X)
    gu = np.einsum("ni,nij->nj", Vx, sys_.input_matrix(X))
    gw = np.einsum("ni,nij->nj", Vx, sys_.disturbance_matrix(X))
    hh = design.h(X)
    terms = (np.abs(np.einsum("ni,ni->n", Vx, sys_.drift(X))) + np.sum(gu**2, axis=1)
             + np.sum(gw**2, axis=1) + np.sum(hh**2, axis=1))
    return EPS * terms


@pytest.mark.parametrize("robot_name,q,degree,base", RESIDUAL_CASES)
def test_hji_residual_order_on_robots(robot_name, q, degree, base, request):
    """hji_residual(s·x) of a degree-d design falls like s^(d+2) (log-log slope within
    0.35), measured well above roundoff.  The plant is expanded beyond d (to d + 1 and at
    least 4) so that the residual sees the truncation; q ≠ 0 breaks the odd symmetry of
    the 1-DOF gravity term (at q = 0 even orders vanish and the slope jumps)."""
    robot = request.getfixturevalue(robot_name)
    sys_ = robot_system(robot, q, max(degree + 1, 4))
    design = solve_hji(HinfProblem(sys_, 2.0 * optimal_gamma(sys_)), degree=degree)
    rng = np.random.default_rng(104)
    x = rng.normal(size=sys_.n_states)
    X = base * S[:, None] * (x / np.linalg.norm(x))
    res = design.hji_residual(X)
    assert np.min(np.abs(res)) > 1e-13
    assert np.all(np.abs(res) > 1e3 * residual_floor(design, X))
    assert slope(S, res) == pytest.approx(degree + 2, abs=0.35)


# ------------------------------------------------- dense sympy cross-check
def dense_hji_solution(P, f, g_u, g_w, xs, gamma, kmax):
    """V_3..V_kmax from the HJI written in sympy with unknown coefficients for V_k, solved
    degree by degree from the degree-k coefficient equations (dense linear solve)."""
    n = len(xs)
    V = sp.Rational(1, 2) * (sp.Matrix(xs).T * sp.Matrix(P) * sp.Matrix(xs))[0]
    out = {}
    for k in range(3, kmax + 1):
        mons = monomials(xs, k)
        cs = sp.symbols(f"c{k}_0:{len(mons)}")
        Rg, *gens = ring(list(xs) + list(cs), sp.RR)

        def conv(e, Rg=Rg):
            return Rg.from_expr(sp.expand(e))

        def trunc(p, deg, Rg=Rg):  # keep total degree ≤ deg in the states
            return Rg({m: c for m, c in p.items() if sum(m[:n]) <= deg})

        Vt = conv(V + sum(c * m for c, m in zip(cs, mons, strict=True)))
        Vx = [trunc(Vt.diff(g), k - 1) for g in gens[:n]]
        F = [conv(e) for e in f]
        GU = [[conv(e) for e in row] for row in g_u]
        GW = [[conv(e) for e in row] for row in g_w]
        zero = Rg(0)
        a = [trunc(sum((Vx[i] * GU[i][j] for i in range(n)), zero), k - 1)
             for j in range(len(g_u[0]))]
        b = [trunc(sum((Vx[i] * GW[i][j] for i in range(n)), zero), k - 1)
             for j in range(len(g_w[0]))]
        H = (sum((Vx[i] * F[i] for i in range(n)), zero)
             + sum((bb * bb for bb in b), zero) * (0.5 / gamma**2)
             - sum((aa * aa for aa in a), zero) * 0.5
             + conv(sum(x**2 for x in xs) / 2))
        Hx = sp.Poly(trunc(H, k).as_expr(), *xs)
        eqs = [Hx.coeff_monomial(m) for m in mons]
        M, rhs = sp.linear_eq_to_matrix(eqs, cs)
        c = np.linalg.solve(np.array(M, dtype=float), np.array(rhs, dtype=float).ravel())
        V = V + sum(sp.Float(float(ci), 17) * m for ci, m in zip(c, mons, strict=True))
        out[k] = dict(zip(mons, c, strict=True))
    return out


def test_dense_sympy_cross_check(random_design):
    """For a random 3-state system with state-dependent G_u, G_w and finite γ = 2γ*, the
    design's V_3..V_6 equal a dense sympy solve of the degree-k HJI equations (rtol 1e-8)."""
    design, f, g_u, g_w, xs = random_design
    assert math.isfinite(design.gamma)
    dense = dense_hji_solution(np.asarray(design.P), f, g_u, g_w, xs, design.gamma, 6)
    Vd = sp.Poly(design.V.to_sympy(xs), *xs)
    assert Vd.total_degree() == 6
    for k, coeffs in dense.items():
        ref = np.array(list(coeffs.values()))
        got = np.array([float(Vd.coeff_monomial(m)) for m in coeffs])
        assert np.max(np.abs(ref)) > 1e-4  # the degree is really exercised
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8 * np.max(np.abs(ref)),
                                   err_msg=f"V_{k}")


# ------------------------------------------------- feedback and disturbance
def test_feedback_and_worst_disturbance_from_gradient(random_design):
    """u* = −R⁻¹G_uᵀ∇V and w* = γ⁻²G_wᵀ∇V (from design.gradient and the system's own
    matrices) agree with design.feedback / worst_disturbance up to truncation: the
    difference falls like s^(d+1)."""
    design, *_ = random_design
    sys_ = design.system
    d = design.degree
    rng = np.random.default_rng(3)
    x = rng.normal(size=3)
    X = 2.0 * S[:, None] * x / np.linalg.norm(x)
    grad = design.gradient(X)
    u_ref = -np.einsum("nij,ni->nj", sys_.input_matrix(X), grad) @ np.linalg.inv(design.R).T
    w_ref = np.einsum("nij,ni->nj", sys_.disturbance_matrix(X), grad) / design.gamma**2
    for ref, got in ((u_ref, design.feedback(X)), (w_ref, design.worst_disturbance(X))):
        diff = np.linalg.norm(ref - got, axis=1)
        assert np.all(diff < 1e-3 * np.linalg.norm(ref, axis=1))
        assert np.all(diff > 1e3 * EPS * np.linalg.norm(ref, axis=1))
        assert slope(S, diff) == pytest.approx(d + 1, abs=0.35)
    # one-state fast path equals the batch path
    np.testing.assert_allclose(design.feedback(X[0]), design.feedback(X)[0], rtol=1e-13)


# ------------------------------------------------------ nonlinear output h
def test_nonlinear_output_paper_weights(spong):
    """The paper's z1 = 5000x1 + 12000x1² + 15000x1³ with 100·x2..x4 as `output` on the 1-DOF
    robot: h is that polynomial, a degree-3 design solves and its residual falls like s⁵."""
    sys_ = robot_system(spong, [0.0], 3)
    q1, dq1, th1, dth1 = syms = sp.symbols(list(sys_.state_names))
    assert [str(s) for s in syms] == ["q1", "dq1", "th1", "dth1"]
    output = [5000 * q1 + 12000 * q1**2 + 15000 * q1**3, 100 * dq1, 100 * th1, 100 * dth1]
    gamma = 2.0 * optimal_gamma(sys_, output=output)
    prob = HinfProblem(sys_, gamma, output=output)
    np.testing.assert_allclose(prob.Q, np.diag([5000.0**2, 1e4, 1e4, 1e4]), rtol=1e-12)
    design = solve_hji(prob, degree=3)
    rng = np.random.default_rng(5)
    Xr = 0.1 * rng.normal(size=(5, 4))
    h_ref = np.array([[float(e.subs(dict(zip(syms, row, strict=True)))) for e in output]
                      for row in Xr])
    np.testing.assert_allclose(design.h(Xr), h_ref, rtol=1e-12)
    x = rng.normal(size=4)
    X = 0.1 * S[:, None] * x / np.linalg.norm(x)
    res = design.hji_residual(X)
    assert np.all(np.abs(res) > 50 * residual_floor(design, X))
    assert slope(S, res) == pytest.approx(5, abs=0.35)


# ------------------------------------------------------------- save / load
def design_arrays(design):
    out = {"P": design.P, "R": design.R, "eig": design.closed_loop_eigenvalues}
    for name, poly in (("V", design.V), ("u", design.u_poly), ("w", design.w_poly),
                       ("h", design.h), ("f", design.system.f), ("gu", design.system.g_u),
                       ("gw", design.system.g_w)):
        for k, c in enumerate(poly.coeffs):
            out[f"{name}{k}"] = np.asarray(c)
    return out


def test_save_load_round_trip_exact(random_design, tmp_path):
    """save → load reproduces every array bit for bit, γ and the degree, and the same
    feedback."""
    design, *_ = random_design
    path = design.save(tmp_path / "design.npz")
    loaded = HinfDesign.load(path)
    assert loaded.gamma == design.gamma and loaded.degree == design.degree
    assert loaded.system.state_names == design.system.state_names
    a, b = design_arrays(design), design_arrays(loaded)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    X = np.random.default_rng(9).normal(size=(6, 3)) * 0.3
    np.testing.assert_array_equal(loaded.feedback(X), design.feedback(X))
    np.testing.assert_array_equal(loaded.feedback(X[0]), design.feedback(X[0]))
    np.testing.assert_array_equal(loaded.hji_residual(X), design.hji_residual(X))


@pytest.mark.parametrize("version", [FORMAT_VERSION + 1, "2", None],
                         ids=["newer", "string", "null"])
def test_load_refuses_tampered_format_version(random_design, tmp_path, version):
    """A design file whose format version is newer or not an integer is refused with
    DesignMismatchError."""
    design, *_ = random_design
    path = design.save(tmp_path / "design.npz")
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"]))
    header["format_version"] = version
    arrays["header"] = np.asarray(json.dumps(header))
    bad = tmp_path / "tampered.npz"
    np.savez(bad, **arrays)
    with pytest.raises(DesignMismatchError):
        HinfDesign.load(bad)


# ---------------------------------------------------------------- closed loop
@pytest.mark.parametrize("case", ["spong", "yang_fu", "random"])
def test_closed_loop_linearisation_hurwitz(case, request, random_design):
    """design.closed_loop_eigenvalues are the eigenvalues of A − B_uR⁻¹B_uᵀP, all Re < 0."""
    if case == "random":
        design = random_design[0]
    else:
        robot = request.getfixturevalue(case)
        q = [0.5] if case == "spong" else [0.3, -0.2]
        sys_ = robot_system(robot, q, 3)
        design = solve_hji(HinfProblem(sys_, 1.5 * optimal_gamma(sys_)), degree=3)
    sys_ = design.system
    A_cl = sys_.A - sys_.B_u @ np.linalg.solve(design.R, sys_.B_u.T) @ design.P
    ev = np.linalg.eigvals(A_cl)
    assert np.max(ev.real) < 0
    assert_same_spectrum(design.closed_loop_eigenvalues, ev, rtol=1e-8, atol=1e-10)
    # the linear part of the feedback is −R⁻¹B_uᵀP
    K = -np.linalg.solve(design.R, sys_.B_u.T) @ design.P
    np.testing.assert_allclose(design.u_poly.coeffs[1].T, K, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------- errors
def _scalar_problem(sys_degree):
    x = sp.Symbol("x")
    sys_ = PolynomialSystem.from_sympy([-x + x**2 - x**3], [[1 + x]], [[1]], [x], sys_degree)
    return HinfProblem(sys_, 5.0)


@pytest.mark.parametrize(
    "sys_degree,kwargs,exception,match",
    [
        (3, {"degree": 0}, DegreeError, "degree"),
        (3, {"degree": -1}, DegreeError, "degree"),
        (3, {"degree": 1.5}, DegreeError, "degree"),
        (3, {"degree": 4}, DegreeError, "degree >= 4"),
        (2, {"degree": 3}, DegreeError, "degree >= 3"),
        (3, {"degree": 3, "memory_limit": 1000}, MemoryBudgetError, "memory_limit"),
    ],
)
def test_solve_hji_errors(sys_degree, kwargs, exception, match):
    """Invalid degrees and a too-small memory budget are refused before solving."""
    with pytest.raises(exception, match=match):
        solve_hji(_scalar_problem(sys_degree), **kwargs)


def test_memory_error_carries_numbers():
    """MemoryBudgetError reports the estimate and the budget it exceeded."""
    prob = _scalar_problem(3)
    with pytest.raises(MemoryBudgetError) as info:
        solve_hji(prob, degree=3, memory_limit=1000)
    assert info.value.available_bytes == 1000
    assert info.value.required_bytes == prob.memory_estimate(3) > 1000


# --------------------------------------- change of variables (real Schur + 2 × 2 blocks)
def dense_operator(A, k):
    """Matrix of V ↦ ∇V·A x on the degree-k monomials, column by column (reference)."""
    n = A.shape[0]
    N = [math.comb(n + j - 1, j) for j in range(k + 1)]
    lin = Polynomial.linear(A)  # x ↦ A x, shape (n,)
    cols = []
    for a in range(N[k]):
        c = np.zeros(N[k])
        c[a] = 1.0
        p = Polynomial(n, (), tuple([np.zeros(N[j]) for j in range(k)] + [c]))
        grad = p.jacobian()  # shape (n,)
        cols.append(grad.contract(lin).homogeneous(k))
    return np.array(cols).T


def test_schur_change_of_variables_equals_dense_solve():
    """The real-Schur + 2 × 2-block change of variables and the triangular level solve give
    the same degree-k solution of ∇V_k·A x = r as a dense solve of the operator matrix, for
    A with two complex pairs and a real eigenvalue (also with no complex pair)."""
    rng = np.random.default_rng(11)
    n = 5
    base = np.diag([-1.0, -0.5, -0.5, -2.0, -2.0])
    base[1, 2], base[2, 1] = 3.0, -3.0  # -0.5 ± 3i
    base[3, 4], base[4, 3] = 0.7, -1.4  # -2 ± 0.99i (non-normal block)
    X = rng.normal(size=(n, n)) + 3 * np.eye(n)
    for A in (X @ base @ np.linalg.inv(X), np.triu(rng.normal(size=(n, n)), 1) - np.eye(n)):
        schur = SchurCoordinates(A)
        assert_same_spectrum(schur.eigenvalues, np.linalg.eigvals(A), atol=1e-10)
        for k in (2, 3, 4):
            r = rng.normal(size=math.comb(n + k - 1, k))
            v, imag = schur.from_schur(k, solve_triangular_operator(n, k, schur.T,
                                                                    schur.to_schur(k, r)))
            ref = np.linalg.solve(dense_operator(A, k), r)
            assert imag < 1e-12
            np.testing.assert_allclose(v, ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))
    assert len(SchurCoordinates(X @ base @ np.linalg.inv(X)).firsts) == 2


def test_solve_hji_equals_dense_degree_by_degree_reference():
    """solve_hji on a random 4-state system whose game closed loop has complex eigenvalues
    equals a degree-by-degree dense solve (the same right-hand sides, the operator matrix
    solved by LU) to rtol 1e-9 for V_3 … V_5."""
    from fjr_pin.hinf.hamiltonian import hamiltonian_part

    rng = np.random.default_rng(5)
    n = 4
    A = np.array([[0, 1, 0, 0], [-4, -0.3, 1, 0], [0, 0, 0, 1], [1, 0, -9, -0.2]], float)
    bas_sizes = [math.comb(n + j - 1, j) for j in range(6)]
    f = Polynomial(n, (n,), tuple(
        [np.zeros((1, n)), A.T.copy()]
        + [0.3 * rng.normal(size=(bas_sizes[j], n)) for j in (2, 3, 4)]))
    gu = Polynomial(n, (n, 1), (np.array([[[0.0], [1.0], [0.0], [0.5]]]),))
    gw = Polynomial(n, (n, 1), (np.array([[[0.0], [0.3], [0.0], [0.2]]]),))
    sys_ = PolynomialSystem(f, gu, gw, tuple(f"x{i}" for i in range(n)), {})
    problem = HinfProblem(sys_, 2.0 * optimal_gamma(sys_))
    design = solve_hji(problem, degree=4)
    ric = problem.riccati()
    assert np.sum(np.abs(np.linalg.eigvals(ric.A_cl).imag) > 1e-3) >= 2
    P = ric.P
    ms2 = [(i, j) for j in range(n) for i in range(j + 1)]  # colex order of degree 2
    V = {2: np.array([0.5 * P[i, j] if i == j else P[i, j] for i, j in ms2])}
    np.testing.assert_allclose(design.V.coeffs[2], V[2], rtol=1e-12)
    w, vr = np.linalg.eigh(problem.R)
    Rinv_half = (vr / np.sqrt(w)) @ vr.T
    for k in (3, 4, 5):
        rhs = -hamiltonian_part(k, V, sys_, problem.h, Rinv_half, problem.gamma**-2)
        V[k] = np.linalg.solve(dense_operator(ric.A_cl, k), rhs)
        assert np.max(np.abs(V[k])) > 1e-4
        np.testing.assert_allclose(design.V.coeffs[k], V[k], rtol=0,
                                   atol=1e-9 * np.max(np.abs(V[k])), err_msg=f"V_{k}")


def test_one_state_feedback_equals_plain_evaluation():
    """The single-state fast path of feedback() equals u_poly evaluated the plain way (batch
    matrix product) at random states of several sizes."""
    design, *_ = (lambda s: (solve_hji(HinfProblem(s, 2.0 * optimal_gamma(s)), degree=3),))(
        random_system(3)[0])
    rng = np.random.default_rng(8)
    X = rng.normal(size=(40, 3)) * np.logspace(-3, 0, 40)[:, None]
    batch = design.u_poly(X)
    for x, ref in zip(X, batch, strict=True):
        np.testing.assert_allclose(design.feedback(x), ref, rtol=1e-12, atol=1e-15)


def test_stacked_feedback_chains_equal_plain_evaluation():
    """feedback() of stacked states (the monomial chains as columns, then one product) equals
    u_poly evaluated the plain way (one batch matrix product per degree), for degrees 1, 3
    and 5, at states of very different sizes; a single row and a huge batch take u_poly."""
    sys_ = random_system(3)[0]
    rng = np.random.default_rng(9)
    X = rng.normal(size=(60, 3)) * np.logspace(-3, 0.5, 60)[:, None]
    for degree in (1, 3, 5):
        design = solve_hji(HinfProblem(sys_, 2.0 * optimal_gamma(sys_)), degree=degree)
        plain = design.u_poly(X)
        assert np.max(np.abs(plain)) > 0
        np.testing.assert_allclose(design.feedback(X), plain, rtol=1e-12,
                                   atol=1e-14 * np.max(np.abs(plain)))
        np.testing.assert_allclose(design.feedback(X[:1]), plain[:1], rtol=1e-12, atol=1e-15)


def _random_game(seed: int = 5) -> HinfProblem:
    """A random 4-state system with a complex-eigenvalue game closed loop, degree 4."""
    rng = np.random.default_rng(seed)
    n = 4
    A = np.array([[0, 1, 0, 0], [-4, -0.3, 1, 0], [0, 0, 0, 1], [1, 0, -9, -0.2]], float)
    sizes = [math.comb(n + j - 1, j) for j in range(5)]
    f = Polynomial(n, (n,), tuple([np.zeros((1, n)), A.T.copy()]
                                  + [0.3 * rng.normal(size=(sizes[j], n)) for j in (2, 3, 4)]))
    gu = Polynomial(n, (n, 1), (np.array([[[0.0], [1.0], [0.0], [0.5]]]),))
    gw = Polynomial(n, (n, 1), (np.array([[[0.0], [0.3], [0.0], [0.2]]]),))
    sys_ = PolynomialSystem(f, gu, gw, tuple(f"x{i}" for i in range(n)), {})
    return HinfProblem(sys_, 2.0 * optimal_gamma(sys_))


def test_degree_residual_equals_the_dense_operator_residual():
    """degree_residual(v, H) = max |L_k v + H| with L_k the dense Kronecker-sum operator
    (independent construction), for the solution (≈ 0) and for a perturbed v."""
    from fjr_pin.hinf.hamiltonian import degree_residual

    problem = _random_game()
    ric = problem.riccati()
    n, k = 4, 3
    L = dense_operator(ric.A_cl, k)
    rng = np.random.default_rng(1)
    h = rng.normal(size=L.shape[0])
    v = np.linalg.solve(L, -h)
    err, size = degree_residual(n, k, v, h, ric.A_cl)
    assert err <= 1e-12 * size and size == pytest.approx(max(np.abs(h).max(), np.abs(L @ v).max()))
    dv = 1e-3 * rng.normal(size=v.size)
    err, _ = degree_residual(n, k, v + dv, h, ric.A_cl)
    assert err == pytest.approx(np.max(np.abs(L @ (v + dv) + h)), rel=1e-9)


def test_a_degree_is_judged_by_its_own_residual(monkeypatch):
    """A degree is accepted by the residual of its own equation, whatever the imaginary
    part the change of variables reports: an exact real part is kept as it is (the same V);
    a Schur solve with a relative error of 1e-6 is repaired by iterative refinement; one
    that does not converge falls back to the dense solve; with neither, SolverError."""
    import fjr_pin.hinf.hji as H
    from fjr_pin.exceptions import SolverError

    problem = _random_game()
    clean = solve_hji(problem, degree=3)
    orig = SchurCoordinates.from_schur

    def noisy(bump: float):
        def from_schur(self, k, v):
            vx, _ = orig(self, k, v)
            return vx * (1.0 + bump * np.cos(np.arange(vx.size))), 10 * H.IMAG_CHECK
        return from_schur

    monkeypatch.setattr(SchurCoordinates, "from_schur", noisy(0.0))
    kept = solve_hji(problem, degree=3)
    for k in (3, 4):
        np.testing.assert_array_equal(kept.V.coeffs[k], clean.V.coeffs[k])
    assert kept.metadata["hji_solves"] == {3: "schur", 4: "schur"}
    monkeypatch.setattr(SchurCoordinates, "from_schur", noisy(1e-6))
    refined = solve_hji(problem, degree=3)
    assert set(refined.metadata["hji_solves"].values()) == {"refined"}
    assert max(refined.metadata["hji_residuals"].values()) <= H.SOLVE_TOLERANCE
    for k in (3, 4):
        np.testing.assert_allclose(refined.V.coeffs[k], clean.V.coeffs[k], rtol=1e-8,
                                   atol=1e-10 * np.abs(clean.V.coeffs[k]).max())
    monkeypatch.setattr(SchurCoordinates, "from_schur", noisy(1.5))
    dense = solve_hji(problem, degree=3)
    assert set(dense.metadata["hji_solves"].values()) == {"dense"}
    assert max(dense.metadata["hji_residuals"].values()) <= H.SOLVE_TOLERANCE
    monkeypatch.setattr(H, "DENSE_UNKNOWNS", 0)
    with pytest.raises(SolverError, match=r"degree 3: the HJI equation of this degree is "
                       r"solved only to a relative residual of .* > 1e-09"):
        solve_hji(problem, degree=3)


def test_default_design_of_the_seven_joint_chain_solves_its_equations():
    """The 7-joint planar chain's default degree-3 design (``benchmarks/sim_speed.py``'s
    case; its degree-4 change of variables leaves an imaginary part of about 2e-6) is
    accepted and its V₃, V₄, u and w solve their equations to 1e-9."""
    from fjr_pin.control import HinfTrackingController
    from fjr_pin.robot.reference import Sinusoid

    chain = FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    ctrl = HinfTrackingController(chain, Sinusoid(0.3, 2.0), degree=3, progress=False,
                                  schedule="fixed")
    res = ctrl.designs[0].coefficient_residuals()
    assert set(res) >= {"V_3", "V_4", "u_3", "w_3"}
    assert max(res.values()) <= 1e-9
