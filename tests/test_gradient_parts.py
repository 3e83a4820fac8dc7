"""The solver's gradient parts and the polynomials that adopt their arrays: checked against
finite differences and against the copying constructor."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin.exceptions import DimensionError
from fjr_pin.hinf.hamiltonian import gradient_part
from fjr_pin.hinf.polynomials import Polynomial, basis


def _homogeneous_values(n: int, k: int, c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Σ_α c_α x^α at the rows of x, from the monomials' exponents (no product tables)."""
    ex = basis(n).exponents(k).astype(float)
    return np.prod(x[:, None, :] ** ex[None], axis=2) @ c


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_gradient_part_is_the_derivative(k: int) -> None:
    n = 5
    rng = np.random.default_rng(k)
    c = rng.standard_normal(basis(n).size(k))
    g = gradient_part(n, k, c)
    assert g.shape == (basis(n).size(k - 1), n)
    x = rng.standard_normal((4, n))
    h = 1e-6
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        fd = (_homogeneous_values(n, k, c, x + e) - _homogeneous_values(n, k, c, x - e)) / (2 * h)
        np.testing.assert_allclose(_homogeneous_values(n, k - 1, g[:, i], x), fd, rtol=1e-7,
                                   atol=1e-7)


def test_adopted_arrays_are_not_copied_but_frozen_and_checked() -> None:
    c = [np.zeros(1), np.arange(3.0), np.ones(6)]
    p = Polynomial.adopt(3, (), c)
    assert all(a is b for a, b in zip(p.coeffs, c, strict=True))
    assert not c[2].flags.writeable
    q = Polynomial(3, (), [np.zeros(1), np.arange(3.0), np.ones(6)])
    x = np.array([[0.3, -1.0, 2.0]])
    np.testing.assert_array_equal(p(x), q(x))
    with pytest.raises(DimensionError, match="degree 1 must have shape"):
        Polynomial.adopt(3, (), [np.zeros(1), np.zeros(4)])


def test_continued_products_equal_the_products_summed_afresh() -> None:
    """The solver's cache of Gᵀ∇V sums: asked degree after degree, with one more part of V
    each time, the continued sums are the fresh sums to the last bit."""
    from fjr_pin.hinf.hamiltonian import ProductCache, matrix_times_gradient

    n = 4
    rng = np.random.default_rng(3)
    bas = basis(n)
    G = Polynomial(n, (n, 2), [rng.standard_normal((bas.size(k), n, 2)) for k in range(3)])
    grads = {j: gradient_part(n, j, rng.standard_normal(bas.size(j))) for j in (2, 3, 4)}
    cache: ProductCache = {}
    for jmax in (2, 3, 4):
        for a in range(1, 4):
            fresh = matrix_times_gradient(G, grads, a, n, jmax)
            continued = matrix_times_gradient(G, grads, a, n, jmax, cache, "u")
            np.testing.assert_array_equal(continued, fresh)
    # a shorter sum than the one kept is computed afresh, not taken from the cache
    np.testing.assert_array_equal(matrix_times_gradient(G, grads, 3, n, 2, cache, "u"),
                                  matrix_times_gradient(G, grads, 3, n, 2))
    assert not np.array_equal(matrix_times_gradient(G, grads, 3, n, 2),
                              matrix_times_gradient(G, grads, 3, n, 4))
