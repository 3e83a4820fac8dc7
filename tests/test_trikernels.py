"""The compiled kernels of the HJI solve (fjr_pin.hinf.trikernels) against the numpy paths.

The numpy paths are themselves checked against dense Kronecker solves in test_hji.py; here
the size threshold is lowered so that small problems run through the kernels, and every
compiled result must equal the numpy one to rounding.  Plus the sparse-rows product of the
Hamiltonian against the dense product.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin.hinf import polynomials, schur, trikernels
from fjr_pin.hinf.hji import HinfProblem, optimal_gamma, solve_hji
from fjr_pin.hinf.polynomials import basis, hom_product, hom_product_rows, sparse_rows
from fjr_pin.hinf.schur import SchurCoordinates, solve_triangular_operator, substitute_pairs
from fjr_pin.hinf.systems import PolynomialSystem


def with_complex_pairs(n: int, seed: int) -> np.ndarray:
    """A stable n × n matrix with ⌊n/2⌋ complex pairs, in random orthogonal coordinates."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    for a in range(0, n - 1, 2):
        A[a : a + 2, a : a + 2] = [[-1.0 - a, 2.0 + a], [-(2.0 + a), -1.0 - a]]
    if n % 2:
        A[-1, -1] = -0.5
    A += np.triu(0.3 * rng.normal(size=(n, n)), 2)
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return Q @ A @ Q.T


def kernels(monkeypatch: pytest.MonkeyPatch, on: bool) -> None:
    limit = 0 if on else 10**18
    monkeypatch.setattr(trikernels, "KERNEL_MIN_UNKNOWNS", limit)


@pytest.mark.parametrize(("n", "k"), [(7, 3), (6, 4), (5, 5)])
def test_schur_steps_compiled_equal_numpy(monkeypatch, n, k):
    assert trikernels.compiled("level_solve") is not None  # numba is a dependency
    S = SchurCoordinates(with_complex_pairs(n, seed=n + k))
    assert len(S.firsts) == n // 2
    r = np.random.default_rng(k).normal(size=basis(n).size(k))
    results = {}
    for on in (False, True):
        kernels(monkeypatch, on)
        rz = S.to_schur(k, r)
        v = solve_triangular_operator(n, k, S.T, rz)
        vx, imag = S.from_schur(k, v)
        back = substitute_pairs(n, k, rz[:, None], S.firsts, S.blocks_h)[:, 0]
        results[on] = (rz, v, vx, back)
        assert imag < 1e-12
    for name, a, b in zip(("to_schur", "solve", "from_schur", "pairs back"),
                          results[False], results[True], strict=True):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.max(np.abs(a)), err_msg=name)
    # Q then Qᴴ on the pairs is the identity: back to the real Schur coordinates y = Zᵀx
    r_y = polynomials.substitute_homogeneous(n, k, r[:, None], S.Z)[:, 0]
    np.testing.assert_allclose(results[True][3], r_y, rtol=0, atol=1e-12 * np.max(np.abs(r)))


def test_level_solve_is_the_operator_inverse(monkeypatch):
    """The compiled solve inverts ∇Ṽ·Ty: applied to its own solution it gives back r."""
    kernels(monkeypatch, True)
    n, k = 6, 4
    S = SchurCoordinates(with_complex_pairs(n, seed=3))
    bas = basis(n)
    r = np.random.default_rng(0).normal(size=bas.size(k)) + 0j
    v = solve_triangular_operator(n, k, S.T, r)
    # ∇Ṽ·Ty in coefficients: Σ_{i,j} T_ij y_j ∂_i Ṽ, with ∂_i of x^α = α_i x^(α − e_i)
    exps = bas.exponents(k).astype(int)
    index = {tuple(e): i for i, e in enumerate(exps)}
    out = np.zeros_like(r)
    for a, e in enumerate(exps):
        for i in range(n):
            if e[i] == 0:
                continue
            for j in range(n):
                if S.T[i, j] != 0:
                    f = e.copy()
                    f[i] -= 1
                    f[j] += 1
                    out[index[tuple(f)]] += e[i] * S.T[i, j] * v[a]
    np.testing.assert_allclose(out, r, rtol=0, atol=1e-12 * np.max(np.abs(r)))


def test_design_with_kernels_equals_numpy_design(monkeypatch):
    rng = np.random.default_rng(11)
    n = 4
    from fjr_pin.hinf.polynomials import Polynomial

    f = Polynomial(n, (n,), (np.zeros((1, n)), with_complex_pairs(n, 2).T.copy(),
                             0.3 * rng.normal(size=(10, n)), 0.1 * rng.normal(size=(20, n)),
                             0.05 * rng.normal(size=(35, n))))
    g_w1 = np.zeros((n, n, 2))
    g_w1[1, 2, 0] = 0.4  # a state-dependent disturbance input with one nonzero monomial
    sys_ = PolynomialSystem(f, Polynomial.constant(n, rng.normal(size=(n, 1))),
                            Polynomial(n, (n, 2), (rng.normal(size=(1, n, 2)), g_w1)))
    designs = {}
    for on in (False, True):
        kernels(monkeypatch, on)
        designs[on] = solve_hji(HinfProblem(sys_, 2.0 * optimal_gamma(sys_)), degree=4)
    for k in range(2, 6):
        a, b = designs[False].V.coeffs[k], designs[True].V.coeffs[k]
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-11 * np.max(np.abs(a)), err_msg=f"V_{k}")
    res = designs[True].coefficient_residuals()
    assert max(res.values()) < 1e-11, res


@pytest.mark.parametrize("t", [1, 3])
@pytest.mark.parametrize(("a", "b"), [(1, 3), (2, 2), (3, 1)])
def test_sparse_rows_product_equals_dense(a, b, t):
    n, s = 5, 4
    bas = basis(n)
    rng = np.random.default_rng(a * 10 + b + t)
    left = rng.normal(size=(bas.size(a), s))
    right = np.zeros((bas.size(b), s, t))
    rows = np.sort(rng.choice(bas.size(b), size=max(1, bas.size(b) // 4), replace=False))
    right[rows] = rng.normal(size=(rows.size, s, t))
    assert np.array_equal(sparse_rows(right), rows)
    dense = hom_product(n, a, left[:, None, :], b, right)[:, 0, :]
    got = hom_product_rows(n, a, left, b, right[rows], rows)
    np.testing.assert_allclose(got, dense, rtol=0, atol=1e-13 * np.max(np.abs(dense)))
    assert sparse_rows(np.ones((bas.size(b), s))) is None  # dense: no compression


@pytest.mark.parametrize(("n", "n2", "k", "chunk"), [(6, 6, 4, 1 << 22), (5, 7, 5, 64),
                                                    (8, 3, 3, 1), (4, 4, 1, 1), (3, 3, 0, 1)])
def test_substitute_homogeneous_gathers_and_chunks_agree(monkeypatch, n, n2, k, chunk):
    """The mode-product chain of substitute_homogeneous, with the compiled gather and with
    numpy's, whole and in chunks of rows, is the polynomial y ↦ p(Uy) (evaluated at points)."""
    rng = np.random.default_rng(n + 10 * k)
    bas = basis(n)
    c = rng.normal(size=(bas.size(k), 1))
    U = rng.normal(size=(n, n2))
    results = []
    for on in (False, True):
        kernels(monkeypatch, on)
        monkeypatch.setattr(polynomials, "SUBSTITUTE_CHUNK", chunk)
        results.append(polynomials.substitute_homogeneous(n, k, c, U)[:, 0])
    np.testing.assert_allclose(results[1], results[0], rtol=0,
                               atol=1e-13 * np.max(np.abs(results[0])))
    y = rng.uniform(-1, 1, size=(5, n2))
    mono_y = basis(n2).monomials(y, k)[k]
    mono_x = bas.monomials(y @ U.T, k)[k]
    np.testing.assert_allclose(mono_y @ results[1], mono_x @ c[:, 0], rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(mono_x @ c[:, 0])))


def test_level_solve_blocks_agree_with_numpy(monkeypatch):
    """The blocked compiled level solve (far/near split of the sums) equals the numpy
    level-by-level solve for blocks of 1, 3, 8 and more levels than there are."""
    n, k = 7, 4
    S = SchurCoordinates(with_complex_pairs(n, seed=5))
    r = np.random.default_rng(2).normal(size=basis(n).size(k)) + 0j
    kernels(monkeypatch, False)
    ref = solve_triangular_operator(n, k, S.T, r)
    kernels(monkeypatch, True)
    for block in (1, 3, 8, 100):
        monkeypatch.setattr(schur, "LEVEL_BLOCK", block)
        got = solve_triangular_operator(n, k, S.T, r)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)),
                                   err_msg=f"block {block}")


@pytest.mark.parametrize("n", [1, 4, 9])
def test_eigenvalue_sums_are_sums_over_the_multisets(n):
    """eigenvalue_sums (built from contiguous colex prefixes) is Σ_t λ[i_t] of each multiset."""
    rng = np.random.default_rng(n)
    lam = rng.normal(size=n) + 1j * rng.normal(size=n)
    bas = basis(n)
    for k in range(6):
        want = lam[bas.multisets(k)].sum(axis=1)
        np.testing.assert_allclose(schur.eigenvalue_sums(bas, k, lam), want, rtol=1e-14,
                                   atol=1e-14)
