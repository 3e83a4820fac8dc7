"""Tests of fjr_pin.polynomials: the monomial basis and the Polynomial algebra.

Oracles are independent of the library's index tables: monomials enumerated with
itertools and sorted in colex order by hand, sympy expressions and their derivatives,
pointwise numeric products and central finite differences.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fjr_pin.exceptions import DegreeError, DimensionError
from fjr_pin.hinf.polynomials import (
    Polynomial,
    basis,
    hom_product,
    mul_by_variables,
    n_monomials,
)
from fjr_pin.hinf.schur import solve_triangular_operator, substitute_pairs

# ------------------------------------------------------------------------ helpers


def colex_array(n: int, k: int) -> np.ndarray:
    """colex_multisets(n, k) as an int64 array of shape (N_k, k)."""
    rows = colex_multisets(n, k)
    return np.array(rows, dtype=np.int64).reshape(len(rows), k)


def colex_multisets(n: int, k: int) -> list[tuple[int, ...]]:
    """Sorted multisets of size k from range(n), in colex order (compare the last entry
    first), enumerated without the library."""
    return sorted(itertools.combinations_with_replacement(range(n), k), key=lambda s: s[::-1])


def random_poly(
    rng: np.random.Generator,
    n: int,
    shape: tuple[int, ...],
    degree: int,
    complex_: bool = False,
) -> Polynomial:
    """A polynomial with standard-normal coefficients in every degree 0..degree."""
    cs = []
    for k in range(degree + 1):
        size = (math.comb(n + k - 1, k), *shape)
        c = rng.standard_normal(size)
        if complex_:
            c = c + 1j * rng.standard_normal(size)
        cs.append(c)
    return Polynomial(n, shape, tuple(cs))


def direct_eval(p: Polynomial, x: np.ndarray) -> np.ndarray:
    """Σ_k Σ_r c_k[r] Π_j x_{i_j}, with the rank r taken from the hand-written colex
    enumeration rather than from the library's tables."""
    out = np.zeros(p.shape, dtype=np.result_type(p.dtype, x.dtype))
    for k, c in enumerate(p.coeffs):
        for r, ms in enumerate(colex_multisets(p.n_vars, k)):
            out = out + c[r] * np.prod([x[i] for i in ms])
    return out


def central_jacobian(fun, x: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """Central finite-difference Jacobian, output shape (*fun(x).shape, n)."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def homogeneous_only(p: Polynomial, k: int) -> Polynomial:
    """The degree-k homogeneous part of p as a Polynomial."""
    cs = [np.zeros_like(p.homogeneous(j)) for j in range(k)] + [p.homogeneous(k)]
    return Polynomial(p.n_vars, p.shape, tuple(cs))


# -------------------------------------------------------------------- the basis


@pytest.mark.parametrize("n, k", [(1, 0), (1, 5), (2, 3), (3, 4), (4, 2), (5, 3), (8, 4)])
def test_rank_is_a_bijection_onto_range(n, k):
    """The colex rank maps the C(n+k-1, k) sorted multisets one-to-one onto range(N_k)."""
    ms = colex_array(n, k)
    assert ms.shape[0] == math.comb(n + k - 1, k) == n_monomials(n, k) == basis(n).size(k)
    ranks = basis(n).rank(ms)
    assert sorted(ranks.tolist()) == list(range(ms.shape[0]))


@pytest.mark.parametrize("n, k", [(1, 4), (2, 3), (3, 4), (4, 3), (6, 2)])
def test_multisets_are_in_colex_order(n, k):
    """Row r of multisets(k) is the r-th sorted multiset in colex order, and rank()
    returns r for it."""
    bas = basis(n)
    want = colex_array(n, k)
    np.testing.assert_array_equal(bas.multisets(k), want)
    np.testing.assert_array_equal(bas.rank(want), np.arange(want.shape[0]))


@pytest.mark.parametrize("n, k", [(2, 3), (3, 4), (5, 2)])
def test_exponents_and_index_of_agree_with_multisets(n, k):
    """exponents(k)[r] counts the occurrences of each variable in multiset r, and
    index_of inverts it."""
    bas = basis(n)
    want = np.array(
        [[ms.count(i) for i in range(n)] for ms in colex_multisets(n, k)], dtype=np.int64
    )
    np.testing.assert_array_equal(bas.exponents(k), want)
    np.testing.assert_array_equal(bas.index_of(want), np.arange(want.shape[0]))


def test_index_of_rejects_mixed_degrees():
    """index_of needs exponent vectors of one total degree."""
    with pytest.raises(DegreeError):
        basis(3).index_of([[1, 0, 0], [1, 1, 0]])


@pytest.mark.parametrize("n, a, b", [(2, 0, 3), (3, 1, 2), (3, 2, 2), (4, 3, 1), (2, 3, 3)])
def test_mul_table_and_varmul_are_products_of_monomials(n, a, b):
    """mul_table(a, b)[α, β] is the index of the monomial x^α x^β (exponents add), and
    varmul(a)[α, i] that of x^α x_i."""
    bas = basis(n)
    ea, eb, ec = bas.exponents(a), bas.exponents(b), bas.exponents(a + b)
    table = bas.mul_table(a, b)
    for i in range(ea.shape[0]):
        for j in range(eb.shape[0]):
            np.testing.assert_array_equal(ec[table[i, j]], ea[i] + eb[j])
    vm = bas.varmul(a)
    e1 = bas.exponents(a + 1)
    for i in range(ea.shape[0]):
        for v in range(n):
            np.testing.assert_array_equal(e1[vm[i, v]], ea[i] + np.eye(n, dtype=int)[v])


@pytest.mark.parametrize("n", [1, 2, 9])
def test_varmul_blocks_match_exponents(n):
    """varmul(k) (built block by block of the last variable) adds e_i to the exponents,
    for every degree k = 0..4 at once."""
    bas = basis(n)
    eye = np.eye(n, dtype=np.int64)
    for k in range(5):
        got = bas.exponents(k + 1)[bas.varmul(k)]  # (N_k, n, n)
        np.testing.assert_array_equal(got, bas.exponents(k)[:, None, :] + eye[None])


def test_monomials_are_products_of_coordinates():
    """monomials(X, d)[k][:, r] = Π_j X[:, i_j] for the r-th colex multiset of size k."""
    rng = np.random.default_rng(1)
    n, d = 3, 4
    X = rng.standard_normal((5, n))
    mons = basis(n).monomials(X, d)
    for k in range(d + 1):
        want = np.stack(
            [np.prod(X[:, list(ms)], axis=1) for ms in colex_multisets(n, k)], axis=1
        )
        np.testing.assert_allclose(mons[k], want, rtol=1e-13, atol=1e-14)


# ---------------------------------------------------------------- evaluation


@pytest.mark.parametrize("n, shape, degree", [(1, (), 5), (2, (3,), 4), (3, (2, 2), 3)])
def test_evaluation_matches_direct_monomial_sum(n, shape, degree):
    """p(x) equals Σ c_α x^α summed term by term over the hand-enumerated monomials,
    for one point (n,) and a batch (N, n)."""
    rng = np.random.default_rng(2)
    p = random_poly(rng, n, shape, degree)
    X = rng.uniform(-1.5, 1.5, size=(4, n))
    batch = p(X)
    assert batch.shape == (4, *shape)
    for i in range(4):
        want = direct_eval(p, X[i])
        np.testing.assert_allclose(p(X[i]), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch[i], want, rtol=1e-12, atol=1e-12)


def test_evaluation_matches_to_sympy():
    """to_sympy(p) substituted at a point gives p(x)."""
    rng = np.random.default_rng(3)
    syms = sp.symbols("a b c")
    p = random_poly(rng, 3, (2,), 4)
    expr = p.to_sympy(syms)
    x = rng.uniform(-1, 1, 3)
    want = np.array([float(e.subs(dict(zip(syms, x, strict=True)))) for e in expr])
    np.testing.assert_allclose(p(x), want, rtol=1e-12)


def test_from_sympy_coefficients_and_values_are_exact_on_a_polynomial():
    """from_sympy of a polynomial stores exactly its coefficients (at the rank of each
    exponent), and evaluating it reproduces the sympy expression."""
    x, y, z = syms = sp.symbols("x y z")
    expr = 3 - 2 * x + sp.Rational(1, 2) * x * y**2 - 7 * z**3 + x**2 * y * z + 5 * y**4
    p = Polynomial.from_sympy(expr, syms, 4)
    assert p.shape == () and p.degree == 4
    bas = basis(3)
    seen = np.zeros(sum(bas.size(k) for k in range(5)), dtype=bool)
    for mon, coeff in sp.Poly(expr, *syms).terms():
        k = sum(mon)
        r = int(bas.index_of(np.array(mon)[None, :])[0])
        assert p.coeffs[k][r] == float(coeff)
        seen[sum(bas.size(j) for j in range(k)) + r] = True
    flat = np.concatenate([c.ravel() for c in p.coeffs])
    assert np.all(flat[~seen] == 0)
    rng = np.random.default_rng(4)
    pt = rng.uniform(-1, 1, 3)
    assert p(pt) == pytest.approx(float(expr.subs(dict(zip(syms, pt, strict=True)))), rel=1e-13)


def test_from_sympy_truncates_a_polynomial():
    """from_sympy(e, degree=d) keeps only the terms of total degree <= d."""
    x, y = syms = sp.symbols("x y")
    expr = 1 + x + x * y + x**2 * y**2 + y**5
    p = Polynomial.from_sympy(expr, syms, 3)
    rng = np.random.default_rng(5)
    pt = rng.uniform(-1, 1, 2)
    want = float((1 + x + x * y).subs({x: pt[0], y: pt[1]}))
    assert p(pt) == pytest.approx(want, rel=1e-13)


def sympy_taylor_value(expr, syms, point, y, degree):
    """Σ_{m<=degree} (1/m!) d^m/dt^m expr(point + t y) at t = 0, by sympy."""
    t = sp.Symbol("t")
    sub = {s: sp.nsimplify(p) + t * sp.nsimplify(v) for s, p, v in zip(syms, point, y, strict=True)}
    series = sp.series(expr.xreplace(sub), t, 0, degree + 1).removeO()
    return float(sp.N(series.subs(t, 1), 30))


@pytest.mark.parametrize("point", [None, (0.3, -0.7)])
def test_from_sympy_of_analytic_function_equals_sympy_series(point):
    """from_sympy(sin(x + 2y) exp(y) + cos(x) y, degree 6) at 0 and at a shifted point
    evaluates like sympy's univariate series of t ↦ e(p + t y) at t = 1 (the exact
    Taylor polynomial)."""
    x, y = syms = sp.symbols("x y")
    expr = sp.sin(x + 2 * y) * sp.exp(y) + sp.cos(x) * y
    p = Polynomial.from_sympy(expr, syms, 6, point=point)
    rng = np.random.default_rng(6)
    p0 = (0.0, 0.0) if point is None else point
    for _ in range(3):
        d = np.round(rng.uniform(-0.8, 0.8, 2), 3)
        want = sympy_taylor_value(expr, syms, p0, d, 6)
        assert p(d) == pytest.approx(want, rel=1e-12, abs=1e-13)


def test_from_sympy_matrix_shape_and_entries():
    """from_sympy of a 2×2 matrix of expressions gives shape (2, 2), entry by entry."""
    x, y = syms = sp.symbols("x y")
    mat = [[sp.exp(x), x * y], [sp.sin(y), 1 + x**2]]
    p = Polynomial.from_sympy(mat, syms, 5)
    assert p.shape == (2, 2)
    rng = np.random.default_rng(7)
    d = np.round(rng.uniform(-0.5, 0.5, 2), 3)
    for i in range(2):
        for j in range(2):
            want = sympy_taylor_value(sp.sympify(mat[i][j]), syms, (0, 0), d, 5)
            assert p(d)[i, j] == pytest.approx(want, rel=1e-12, abs=1e-14)


def test_from_sympy_round_trip_through_to_sympy():
    """from_sympy(to_sympy(p)) recovers the coefficients of p."""
    rng = np.random.default_rng(8)
    syms = sp.symbols("a b c")
    p = random_poly(rng, 3, (), 3)
    q = Polynomial.from_sympy(p.to_sympy(syms), syms, 3)
    for k in range(4):
        np.testing.assert_allclose(q.coeffs[k], p.coeffs[k], rtol=1e-14)


def test_evaluation_rejects_wrong_dimension():
    """Evaluating a polynomial in 3 variables at a point of length 2 raises DimensionError."""
    p = Polynomial.zeros(3, (), 2)
    with pytest.raises(DimensionError, match="shape"):
        p(np.zeros(2))
    with pytest.raises(DimensionError):
        p(np.zeros((4, 2)))


def test_constructor_rejects_wrong_coefficient_shape():
    """coeffs[k] must have shape (N_k, *shape)."""
    with pytest.raises(DimensionError, match="degree 1"):
        Polynomial(3, (2,), (np.zeros((1, 2)), np.zeros((2, 2))))


# --------------------------------------------------------------- constructors


def test_linear_constant_zeros_from_terms():
    """linear(A)(x) = A x, constant(c)(x) = c, zeros(x) = 0, and from_terms places each
    coefficient on its monomial."""
    rng = np.random.default_rng(9)
    A = rng.standard_normal((2, 3))
    c = rng.standard_normal((2, 2))
    x = rng.standard_normal(3)
    np.testing.assert_allclose(Polynomial.linear(A)(x), A @ x, rtol=1e-14)
    np.testing.assert_allclose(Polynomial.constant(3, c)(x), c, rtol=0)
    np.testing.assert_array_equal(Polynomial.zeros(3, (2,), 3)(x), np.zeros(2))
    p = Polynomial.from_terms(3, (2,), [((2, 0, 1), (0,), 1.5), ((0, 1, 0), (1,), -2.0),
                                       ((0, 0, 0), (1,), 0.25)])
    want = np.array([1.5 * x[0] ** 2 * x[2], -2.0 * x[1] + 0.25])
    np.testing.assert_allclose(p(x), want, rtol=1e-14)


# -------------------------------------------------------------------- algebra


def test_linear_operations_are_pointwise():
    """(p + q)(x) = p(x) + q(x), (p - q)(x) = p(x) - q(x), (a p)(x) = a p(x) and -p,
    including operands of different stored degree."""
    rng = np.random.default_rng(10)
    p = random_poly(rng, 3, (2,), 4)
    q = random_poly(rng, 3, (2,), 2)
    x = rng.standard_normal(3)
    np.testing.assert_allclose((p + q)(x), p(x) + q(x), rtol=1e-12)
    np.testing.assert_allclose((p - q)(x), p(x) - q(x), rtol=1e-12)
    np.testing.assert_allclose((2.5 * p)(x), 2.5 * p(x), rtol=1e-12)
    np.testing.assert_allclose((p * -0.5)(x), -0.5 * p(x), rtol=1e-12)
    np.testing.assert_allclose((-p)(x), -p(x), rtol=1e-12)


def test_binary_operations_reject_mismatched_shapes():
    """Adding polynomials of different output shapes raises DimensionError."""
    with pytest.raises(DimensionError):
        Polynomial.zeros(2, (2,), 1) + Polynomial.zeros(2, (3,), 1)


def test_truncate_and_homogeneous_split_the_polynomial():
    """p = Σ_k homogeneous part k; truncate(d) keeps the parts k <= d; homogeneous parts
    scale like t^k: p_k(t x) = t^k p_k(x)."""
    rng = np.random.default_rng(11)
    p = random_poly(rng, 2, (3,), 5)
    x = rng.standard_normal(2)
    parts = [homogeneous_only(p, k)(x) for k in range(6)]
    np.testing.assert_allclose(sum(parts), p(x), rtol=1e-12)
    np.testing.assert_allclose(p.truncate(2)(x), sum(parts[:3]), rtol=1e-12)
    assert p.truncate(7).degree == 7
    np.testing.assert_allclose(p.truncate(7)(x), p(x), rtol=1e-12)
    assert np.all(p.homogeneous(9) == 0) and p.homogeneous(9).shape == (10, 3)
    for k in range(6):
        np.testing.assert_allclose(
            homogeneous_only(p, k)(1.7 * x), 1.7**k * parts[k], rtol=1e-12
        )


def test_map_output_and_left_matmul():
    """left_matmul(M)(x) = M p(x); map_output applies a linear map to every coefficient."""
    rng = np.random.default_rng(12)
    p = random_poly(rng, 3, (3, 2), 3)
    Mm = rng.standard_normal((4, 3))
    x = rng.standard_normal(3)
    np.testing.assert_allclose(p.left_matmul(Mm)(x), Mm @ p(x), rtol=1e-12)
    tr = p.map_output(lambda c: np.swapaxes(c, 1, 2))
    np.testing.assert_allclose(tr(x), p(x).T, rtol=1e-12)


@pytest.mark.parametrize(
    "ps, qs",
    [((2, 3), (3, 4)), ((3,), (3,)), ((3,), (3, 2)), ((2, 3), (3,)), ((1, 1), (1, 1))],
)
def test_contract_is_the_pointwise_matrix_product(ps, qs):
    """(P·Q)(x) = P(x) Q(x) over the shared axis: (r,s)·(s,t), (s,)·(s,) → scalar,
    (s,)·(s,t) → (t,), (r,s)·(s,) → (r,)."""
    rng = np.random.default_rng(13)
    P = random_poly(rng, 3, ps, 3)
    Q = random_poly(rng, 3, qs, 2)
    R = P.contract(Q)
    assert R.shape == ps[:-1] + qs[1:]
    assert R.degree == 5
    X = rng.uniform(-1, 1, (5, 3))
    for x in X:
        np.testing.assert_allclose(R(x), P(x) @ Q(x), rtol=1e-11, atol=1e-12)


def test_contract_with_degree_truncates_the_product():
    """contract(Q, degree=d) equals contract(Q).truncate(d)."""
    rng = np.random.default_rng(14)
    P = random_poly(rng, 2, (2, 2), 3)
    Q = random_poly(rng, 2, (2,), 3)
    x = rng.standard_normal(2)
    np.testing.assert_allclose(
        P.contract(Q, degree=3)(x), P.contract(Q).truncate(3)(x), rtol=1e-12
    )


def test_contract_rejects_mismatched_axes():
    """Contracting (2, 3) with (2,) raises DimensionError."""
    with pytest.raises(DimensionError):
        Polynomial.zeros(2, (2, 3), 1).contract(Polynomial.zeros(2, (2,), 1))


def test_times_is_the_pointwise_scalar_product():
    """(s·p)(x) = s(x) p(x) for a scalar s and a matrix p, in either argument order."""
    rng = np.random.default_rng(15)
    s = random_poly(rng, 3, (), 2)
    p = random_poly(rng, 3, (2, 3), 3)
    x = rng.standard_normal(3)
    np.testing.assert_allclose(s.times(p)(x), s(x) * p(x), rtol=1e-12)
    np.testing.assert_allclose(p.times(s)(x), s(x) * p(x), rtol=1e-12)
    with pytest.raises(DimensionError):
        p.times(p)


def test_hom_product_and_mul_by_variables():
    """hom_product(n, a, P_a, b, Q_b) holds the coefficients of P_a(x) Q_b(x), and
    mul_by_variables(n, k, g) those of Σ_j x_j g_j(x)."""
    rng = np.random.default_rng(16)
    n = 3
    for a, b in [(0, 2), (2, 0), (1, 1), (2, 3)]:
        ca = rng.standard_normal((math.comb(n + a - 1, a), 2, 3))
        cb = rng.standard_normal((math.comb(n + b - 1, b), 3, 2))
        out = hom_product(n, a, ca, b, cb)
        P = homogeneous_only(Polynomial(n, (2, 3), tuple(
            [np.zeros((math.comb(n + j - 1, j), 2, 3)) for j in range(a)] + [ca])), a)
        Q = Polynomial(n, (3, 2), tuple(
            [np.zeros((math.comb(n + j - 1, j), 3, 2)) for j in range(b)] + [cb]))
        R = Polynomial(n, (2, 2), tuple(
            [np.zeros((math.comb(n + j - 1, j), 2, 2)) for j in range(a + b)] + [out]))
        x = rng.standard_normal(n)
        np.testing.assert_allclose(R(x), P(x) @ Q(x), rtol=1e-11)
    for k in [0, 1, 3]:
        g = rng.standard_normal((math.comb(n + k - 1, k), 2, n))
        out = mul_by_variables(n, k, g)
        G = Polynomial(n, (2, n), tuple(
            [np.zeros((math.comb(n + j - 1, j), 2, n)) for j in range(k)] + [g]))
        S = Polynomial(n, (2,), tuple(
            [np.zeros((math.comb(n + j - 1, j), 2)) for j in range(k + 1)] + [out]))
        x = rng.standard_normal(n)
        np.testing.assert_allclose(S(x), G(x) @ x, rtol=1e-11)


# ------------------------------------------------------------------- jacobian


@pytest.mark.parametrize("n, shape, degree", [(1, (), 5), (3, (), 4), (2, (3,), 3), (3, (2, 2), 3)])
def test_jacobian_matches_central_differences(n, shape, degree):
    """jacobian(p)(x) has shape (*shape, n) and equals the central finite-difference
    Jacobian (error O(h²))."""
    rng = np.random.default_rng(17)
    p = random_poly(rng, n, shape, degree)
    Jp = p.jacobian()
    assert Jp.shape == (*shape, n)
    assert Jp.degree == degree - 1
    for x in rng.uniform(-1, 1, (3, n)):
        np.testing.assert_allclose(Jp(x), central_jacobian(p, x), rtol=1e-7, atol=1e-7)


def test_jacobian_matches_sympy_differentiation():
    """∂p/∂x_j from jacobian() equals sympy's diff of the same polynomial."""
    x, y, z = syms = sp.symbols("x y z")
    exprs = [x**3 * y - 2 * y * z**2 + 4 * x + 1, z**4 - x * y * z + sp.Rational(3, 7) * y**2]
    p = Polynomial.from_sympy(exprs, syms, 4)
    Jp = p.jacobian()
    rng = np.random.default_rng(18)
    pt = rng.uniform(-1, 1, 3)
    sub = dict(zip(syms, pt, strict=True))
    want = np.array([[float(sp.diff(e, s).subs(sub)) for s in syms] for e in exprs])
    np.testing.assert_allclose(Jp(pt), want, rtol=1e-13, atol=1e-14)


def test_jacobian_of_a_constant_is_zero():
    """A constant has zero Jacobian of shape (*shape, n)."""
    p = Polynomial.constant(3, np.ones(2))
    Jp = p.jacobian()
    assert Jp.shape == (2, 3)
    np.testing.assert_array_equal(Jp(np.array([0.3, 1.0, -2.0])), np.zeros((2, 3)))


# ---------------------------------------------------------- substitute_linear


@pytest.mark.parametrize(
    "n, n2, complex_u, shape",
    [(3, 3, False, ()), (3, 2, False, (2,)), (2, 4, False, (2, 2)), (3, 3, True, (2,)),
     (4, 2, True, ()), (2, 3, True, (2, 2))],
)
def test_substitute_linear_equals_evaluation_at_U_y(n, n2, complex_u, shape):
    """substitute_linear(U) is the polynomial y ↦ p(U y) for square and rectangular,
    real and complex U (checked at real and complex y)."""
    rng = np.random.default_rng(19)
    p = random_poly(rng, n, shape, 4)
    U = rng.standard_normal((n, n2))
    if complex_u:
        U = U + 1j * rng.standard_normal((n, n2))
    q = p.substitute_linear(U)
    assert q.n_vars == n2 and q.shape == p.shape and q.degree == p.degree
    for _ in range(3):
        y = rng.uniform(-1, 1, n2) + (1j * rng.uniform(-1, 1, n2) if complex_u else 0)
        np.testing.assert_allclose(q(y), p(U @ y), rtol=1e-10, atol=1e-10)


def test_substitute_linear_of_complex_polynomial_and_inverse():
    """Substituting U and then U⁻¹ gives back p (composition of linear substitutions)."""
    rng = np.random.default_rng(20)
    p = random_poly(rng, 3, (2,), 3, complex_=True)
    U = rng.standard_normal((3, 3)) + 1j * rng.standard_normal((3, 3))
    back = p.substitute_linear(U).substitute_linear(np.linalg.inv(U))
    for k in range(4):
        np.testing.assert_allclose(back.coeffs[k], p.coeffs[k], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n, k, firsts", [(5, 3, (0, 3)), (6, 4, (1, 3)), (7, 5, (0, 2, 5)),
                                          (4, 1, (0, 2)), (3, 2, (1,)), (4, 3, ())])
def test_substitute_pairs_equals_evaluation_at_Q_z(n, k, firsts):
    """substitute_pairs is z ↦ p(Q z) for Q block-diagonal with complex 2 × 2 blocks on the
    pairs (a, a+1), a ∈ firsts (checked by evaluation at complex points)."""
    rng = np.random.default_rng(31)
    c = rng.standard_normal((n_monomials(n, k), 2))
    nb = len(firsts)
    blocks = rng.standard_normal((nb, 2, 2)) + 1j * rng.standard_normal((nb, 2, 2))
    Q = np.eye(n, dtype=complex)
    for q, a in enumerate(firsts):
        Q[a:a + 2, a:a + 2] = blocks[q]
    got = substitute_pairs(n, k, c, firsts, blocks)
    zeros = [np.zeros((n_monomials(n, j), 2)) for j in range(k)]
    p = Polynomial(n, (2,), tuple(zeros + [c]))
    q = Polynomial(n, (2,), tuple([z.astype(complex) for z in zeros] + [got]))
    for _ in range(3):
        z = rng.uniform(-1, 1, n) + 1j * rng.uniform(-1, 1, n)
        np.testing.assert_allclose(q(z), p(Q @ z), rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("n, k", [(1, 3), (3, 1), (4, 3), (6, 4), (5, 5)])
def test_solve_triangular_operator_solves_the_operator(n, k):
    """v = solve_triangular_operator(T, r) satisfies ∇v·T y = r (T upper triangular, complex),
    the operator applied through jacobian() and contract(), not through the solver's tables."""
    rng = np.random.default_rng(32)
    T = np.triu(rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))) - 2 * np.eye(n)
    r = rng.standard_normal(n_monomials(n, k)) + 1j * rng.standard_normal(n_monomials(n, k))
    v = solve_triangular_operator(n, k, T, r)
    zeros = [np.zeros(n_monomials(n, j), dtype=complex) for j in range(k)]
    V = Polynomial(n, (), tuple(zeros + [v]))
    lin = Polynomial(n, (n,), (np.zeros((1, n), dtype=complex), T.T.astype(complex)))
    np.testing.assert_allclose(V.jacobian().contract(lin).homogeneous(k), r, rtol=1e-11,
                               atol=1e-11 * np.max(np.abs(r)))


@pytest.mark.parametrize("n, k", [(1, 4), (3, 3), (5, 4)])
def test_factorials_are_products_of_exponent_factorials(n, k):
    """factorials(k) = Π_i α_i! from the exponent vectors."""
    bas = basis(n)
    want = [math.prod(math.factorial(int(e)) for e in row) for row in bas.exponents(k)]
    np.testing.assert_array_equal(bas.factorials(k), want)


def test_substitute_linear_rejects_wrong_rows():
    """U must have n_vars rows."""
    with pytest.raises(DimensionError):
        Polynomial.zeros(3, (), 2).substitute_linear(np.eye(2))


# ----------------------------------------------------------- property tests

small_n = st.integers(min_value=1, max_value=3)
small_deg = st.integers(min_value=0, max_value=3)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


@settings(max_examples=25, deadline=None)
@given(n=small_n, dp=small_deg, dq=small_deg, seed=seeds)
def test_product_rule_scalar(n, dp, dq, seed):
    """Product rule holds for scalar polynomials: ∂(p q) = ∂p·q + p·∂q, both as
    polynomials (coefficient-wise) and pointwise against products of values."""
    rng = np.random.default_rng(seed)
    p = random_poly(rng, n, (), dp)
    q = random_poly(rng, n, (), dq)
    lhs = p.times(q).jacobian()
    rhs = p.jacobian().times(q) + q.jacobian().times(p)
    x = rng.uniform(-1, 1, n)
    np.testing.assert_allclose(lhs(x), rhs(x), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        lhs(x), p.jacobian()(x) * q(x) + p(x) * q.jacobian()(x), rtol=1e-10, atol=1e-10
    )
    for k in range(lhs.degree + 1):
        np.testing.assert_allclose(lhs.homogeneous(k), rhs.homogeneous(k), rtol=1e-10,
                                   atol=1e-10)


@settings(max_examples=25, deadline=None)
@given(n=small_n, s=st.integers(1, 3), dp=small_deg, dq=small_deg, seed=seeds)
def test_product_rule_contract(n, s, dp, dq, seed):
    """Product rule for the dot product of vector polynomials:
    ∂(pᵀq) = (∂p)ᵀ q + (∂q)ᵀ p, evaluated at a random point."""
    rng = np.random.default_rng(seed)
    p = random_poly(rng, n, (s,), dp)
    q = random_poly(rng, n, (s,), dq)
    lhs = p.contract(q).jacobian()
    x = rng.uniform(-1, 1, n)
    want = p.jacobian()(x).T @ q(x) + q.jacobian()(x).T @ p(x)
    np.testing.assert_allclose(lhs(x), want, rtol=1e-10, atol=1e-10)


@settings(max_examples=25, deadline=None)
@given(n=small_n, da=small_deg, db=small_deg, dc=small_deg, seed=seeds)
def test_times_is_commutative_and_associative(n, da, db, dc, seed):
    """For scalar polynomials a·b = b·a and (a·b)·c = a·(b·c), coefficient by coefficient."""
    rng = np.random.default_rng(seed)
    a = random_poly(rng, n, (), da)
    b = random_poly(rng, n, (), db)
    c = random_poly(rng, n, (), dc)
    ab, ba = a.times(b), b.times(a)
    left, right = ab.times(c), a.times(b.times(c))
    assert ab.degree == ba.degree == da + db
    for k in range(ab.degree + 1):
        np.testing.assert_allclose(ab.homogeneous(k), ba.homogeneous(k), rtol=1e-12,
                                   atol=1e-12)
    for k in range(da + db + dc + 1):
        np.testing.assert_allclose(left.homogeneous(k), right.homogeneous(k), rtol=1e-10,
                                   atol=1e-10)
    x = rng.uniform(-1, 1, n)
    np.testing.assert_allclose(left(x), a(x) * b(x) * c(x), rtol=1e-10, atol=1e-10)
