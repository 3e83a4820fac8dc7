"""The one-state polynomial evaluator behind ``HinfDesign.feedback(x)`` (fjr_pin.hinf.fastpoly).

Oracle: the monomials computed from their exponent vectors (``Π x_i^{α_i}``, no parent
chain, no colex blocks) times the coefficients, and the batch ``Polynomial`` evaluation.
The compiled kernel (numba) builds the monomials by scaled contiguous copies, the numpy
reference by one parent gather per degree: three different constructions.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin.hinf import fastpoly
from fjr_pin.hinf.fastpoly import FastEvaluator, compiled_kernel, evaluate_numpy
from fjr_pin.hinf.hji import HinfProblem, optimal_gamma, solve_hji
from fjr_pin.hinf.monomials import basis
from fjr_pin.hinf.polynomials import Polynomial
from fjr_pin.hinf.systems import PolynomialSystem


def exponent_evaluation(coeffs: tuple[np.ndarray, ...], x: np.ndarray) -> np.ndarray:
    """Σ_k C_kᵀ m_k(x) with each monomial as Π_i x_i^{α_i} from its exponent vector."""
    bas = basis(x.size)
    out = np.zeros(coeffs[0].shape[1])
    for k, c in enumerate(coeffs):
        mons = np.prod(x[None, :] ** bas.exponents(k).astype(float), axis=1)
        out += mons @ c
    return out


def random_coeffs(n: int, degree: int, m: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    return tuple(rng.normal(size=(basis(n).size(k), m)) for k in range(degree + 1))


@pytest.mark.parametrize(("n", "degree", "m"), [(28, 3, 7), (5, 5, 2), (4, 1, 3), (1, 4, 1)])
def test_kernel_and_numpy_path_equal_exponent_evaluation(n, degree, m):
    kernel = compiled_kernel()
    assert kernel is not None  # numba is a dependency
    coeffs = random_coeffs(n, degree, m, seed=n + degree)
    ev = FastEvaluator.build(n, coeffs)
    assert ev.compiled == (ev.coef_t.size >= fastpoly.KERNEL_MIN_COEFFICIENTS)
    rng = np.random.default_rng(3)
    poly = Polynomial(n, (m,), coeffs)
    for scale in (1e-3, 0.3, 1.0):
        x = scale * rng.normal(size=n)
        ref = exponent_evaluation(coeffs, x)
        tol = 1e-13 * max(1.0, float(np.abs(ref).max()))
        got_kernel = kernel(x, ev.blocks, ev.coef_t, np.empty(ev.total), np.empty(m))
        got_numpy = evaluate_numpy(x, ev.steps, ev.coef_t, ev.total)
        np.testing.assert_allclose(got_kernel, ref, rtol=0, atol=tol)
        np.testing.assert_allclose(got_numpy, ref, rtol=0, atol=tol)
        np.testing.assert_allclose(ev(x), poly(x[None, :])[0], rtol=0, atol=tol)


def test_kernel_sees_every_coefficient():
    """Changing any single coefficient changes the kernel's output by exactly its monomial."""
    n, degree, m = 6, 3, 2
    coeffs = random_coeffs(n, degree, m, seed=1)
    x = np.random.default_rng(2).uniform(0.5, 1.5, size=n)  # no monomial vanishes
    base = FastEvaluator.build(n, coeffs)
    kernel = compiled_kernel()
    assert kernel is not None
    u0 = kernel(x, base.blocks, base.coef_t, np.empty(base.total), np.empty(m))
    bas = basis(n)
    for k in range(degree + 1):
        for r in range(bas.size(k)):
            bumped = [c.copy() for c in coeffs]
            bumped[k][r, 1] += 1.0
            ev = FastEvaluator.build(n, tuple(bumped))
            u1 = kernel(x, ev.blocks, ev.coef_t, np.empty(ev.total), np.empty(m))
            mono = float(np.prod(x ** bas.exponents(k)[r]))
            assert u1[0] == u0[0]
            assert u1[1] - u0[1] == pytest.approx(mono, rel=1e-12)


def test_design_feedback_uses_kernel_and_matches_batch(monkeypatch):
    """``HinfDesign.feedback(x)`` on the compiled path (threshold lowered) equals the batch
    evaluation, also for a strided or read-only ``x``."""
    monkeypatch.setattr(fastpoly, "KERNEL_MIN_COEFFICIENTS", 0)
    rng = np.random.default_rng(5)
    n = 3
    A = 0.5 * rng.normal(size=(n, n)) - 2.0 * np.eye(n)
    f = Polynomial(n, (n,), (np.zeros((1, n)), A.T.copy(), 0.3 * rng.normal(size=(6, n)),
                             0.1 * rng.normal(size=(10, n))))
    g_u = Polynomial.constant(n, rng.normal(size=(n, 1)))
    g_w = Polynomial.constant(n, rng.normal(size=(n, 2)))
    sys_ = PolynomialSystem(f, g_u, g_w)
    design = solve_hji(HinfProblem(sys_, 2.0 * optimal_gamma(sys_)), degree=3)
    assert design._fast.compiled  # type: ignore[attr-defined]
    X = rng.normal(size=(20, n)) * np.logspace(-3, 0, 20)[:, None]
    batch = design.feedback(X)
    for x, ref in zip(X, batch, strict=True):
        np.testing.assert_allclose(design.feedback(x), ref, rtol=1e-13, atol=1e-16)
    wide = np.zeros(2 * n)
    wide[::2] = X[-1]
    ro = X[-1].copy()
    ro.setflags(write=False)
    np.testing.assert_allclose(design.feedback(wide[::2]), batch[-1], rtol=1e-13)
    np.testing.assert_allclose(design.feedback(ro), batch[-1], rtol=1e-13)


@pytest.mark.parametrize(("n", "degree", "m"), [(24, 3, 6), (9, 5, 3), (20, 4, 1)])
def test_rows_kernel_equals_exponent_evaluation_at_each_row(n, degree, m):
    """The stacked-rows kernel (four rows and two outputs per block) at 1 … 9 rows: every
    row equals its exponent-vector evaluation, whatever the remainders of rows and outputs."""
    coeffs = random_coeffs(n, degree, m, seed=7 * n + m)
    ev = FastEvaluator.build(n, coeffs)
    assert ev.compiled
    rng = np.random.default_rng(5)
    for N in (1, 2, 3, 4, 5, 8, 9):
        X = 0.4 * rng.normal(size=(N, n))
        got = ev.rows(X)
        assert got.shape == (N, m)
        for b in range(N):
            ref = exponent_evaluation(coeffs, X[b])
            np.testing.assert_allclose(got[b], ref, rtol=0,
                                       atol=1e-13 * max(1.0, float(np.abs(ref).max())))
