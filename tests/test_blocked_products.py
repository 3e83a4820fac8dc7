"""The solver's product sums by blocks of the largest variable, the gradient parts and
polynomials that adopt their arrays: checked against values at points and the one-pass sums."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin.exceptions import DimensionError
from fjr_pin.hinf import blocked, polynomials
from fjr_pin.hinf.hamiltonian import gradient_part
from fjr_pin.hinf.polynomials import Polynomial, basis, hom_product


def _homogeneous_values(n: int, k: int, c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Σ_α c_α x^α at the rows of x, from the monomials' exponents (no product tables)."""
    ex = basis(n).exponents(k).astype(float)
    return np.prod(x[:, None, :] ** ex[None], axis=2) @ c


@pytest.mark.parametrize(("n", "a", "b"), [(5, 2, 2), (6, 3, 2), (4, 2, 3), (7, 1, 3)])
def test_blocked_sum_is_the_product_of_the_parts_at_points(n: int, a: int, b: int) -> None:
    rng = np.random.default_rng(n + 10 * a + b)
    bas = basis(n)
    left = rng.standard_normal((bas.size(a), 3))
    right = rng.standard_normal((bas.size(b), 3))
    out = blocked.blocked_product_sum(bas, a, left, b, right)
    x = rng.standard_normal((9, n))
    want = np.sum(_homogeneous_values(n, a, left, x) * _homogeneous_values(n, b, right, x),
                  axis=1)
    np.testing.assert_allclose(_homogeneous_values(n, a + b, out, x), want, rtol=1e-12,
                               atol=1e-12)


def test_hom_product_takes_the_blocked_sum_beyond_the_threshold(
        monkeypatch: pytest.MonkeyPatch) -> None:
    n = 6
    rng = np.random.default_rng(1)
    left = rng.standard_normal((basis(n).size(2), 1, 4))
    right = rng.standard_normal((basis(n).size(2), 4, 1))
    one_pass = hom_product(n, 2, left, 2, right)
    calls = []
    real = polynomials.blocked_product_sum

    def spy(*args: object) -> np.ndarray:
        calls.append(1)
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(polynomials, "BLOCKED_MIN_TARGETS", 1)
    monkeypatch.setattr(polynomials, "blocked_product_sum", spy)
    by_blocks = hom_product(n, 2, left, 2, right)
    assert calls == [1]
    assert by_blocks.shape == one_pass.shape == (basis(n).size(4), 1, 1)
    np.testing.assert_allclose(by_blocks, one_pass, rtol=1e-13, atol=1e-13)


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
