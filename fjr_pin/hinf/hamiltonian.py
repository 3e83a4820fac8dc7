r"""The degree-k parts of the HJI Hamiltonian, the saddle point, and residuals.

With :math:`V = \sum_{k\ge2} V_k` and the system :math:`\dot x = f(x) + G_u(x)u +
G_w(x)w` (coefficient arrays of :class:`~fjr_pin.hinf.systems.PolynomialSystem`), the
solver of :mod:`fjr_pin.hinf.hji` needs, degree by degree,

* :func:`hamiltonian_part`: :math:`[\mathcal H(V_2 + \dots + V_{k-1})]_k`, the right-hand
  side of the degree-k equation :math:`\nabla V_k A_{cl} x = -[\mathcal H(\dots)]_k`;
* :func:`saddle_point`: :math:`u^* = -R^{-1}G_u^T V_x^T`, :math:`w^* = \gamma^{-2}G_w^T
  V_x^T` degree by degree;
* :func:`degree_residual` and :func:`coefficient_residuals`: how well stored coefficients
  solve those equations (no Schur form, no triangular solve).
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.hinf.polynomials import Polynomial, basis, hom_product, hom_product_sparse
from fjr_pin.hinf.systems import PolynomialSystem

__all__ = ["coefficient_residuals", "degree_operator", "degree_residual", "field_product",
           "grad_parts", "gradient_part", "hamiltonian_part", "inverse_sqrt",
           "matrix_times_gradient", "ProductCache", "saddle_point"]


def inverse_sqrt(R: FloatArray) -> FloatArray:
    """R^{-1/2} of a symmetric positive definite R (by its eigendecomposition)."""
    w, v = np.linalg.eigh(R)
    return cast(FloatArray, (v / np.sqrt(w)) @ v.T)


def gradient_part(n: int, k: int, c: NDArray[Any]) -> NDArray[Any]:
    r"""Coefficients ``(N_{k-1}, n)`` of :math:`\nabla V_k` for a homogeneous part ``c`` ``(N_k,)``.

    :math:`\partial_i V_k` has the coefficient :math:`(\gamma_i + 1)\, c_{\gamma + e_i}` at
    :math:`x^\gamma`: one gather through the table ``varmul(k − 1)`` and one in-place scaling
    (two passes over the ``N_{k−1}·n`` entries, no intermediate copies).
    """
    bas = basis(n)
    if k <= 0:
        return np.zeros((1, n), dtype=np.asarray(c).dtype)
    out = np.take(np.asarray(c), bas.varmul(k - 1))
    np.multiply(out, bas.exponents(k - 1) + np.int16(1), out=out)
    return out


def grad_parts(V: dict[int, NDArray[Any]], n: int) -> dict[int, NDArray[Any]]:
    """∇V_j for each stored homogeneous part: ``(N_{j-1}, n)`` coefficient arrays."""
    return {j: gradient_part(n, j, c) for j, c in V.items()}


#: Partial sums of :func:`matrix_times_gradient` kept between calls: ``(name, a)`` →
#: ``(the degrees j summed, their sum)``
ProductCache = dict[tuple[str, int], tuple[tuple[int, ...], NDArray[Any]]]


def matrix_times_gradient(
    G: Polynomial, grads: dict[int, NDArray[Any]], a: int, n: int, jmax: int,
    cache: ProductCache | None = None, name: str = "",
) -> NDArray[Any]:
    """Degree-``a`` part of ``G(x)ᵀ ∇V(x)ᵀ`` using ``V_j`` for ``j ≤ jmax``: ``(N_a, cols)``.

    The products of the parts ``j`` are added in the order of ``grads``.  With a ``cache``
    (and a ``name`` for ``G``), a sum over the same first degrees is continued instead of
    recomputed: the solver asks for the degree ``a`` at every later degree of ``V`` and
    again for the saddle point, each time with one more part (the same additions in the
    same order, so the same result to the last bit).
    """
    cols = G.shape[1]
    used = tuple(j for j in grads if j <= jmax and 0 <= a - (j - 1) <= G.degree)
    done: tuple[int, ...] = ()
    out = np.zeros((basis(n).size(a), cols))
    if cache is not None and (name, a) in cache:
        done, partial = cache[(name, a)]
        if used[: len(done)] == done:
            out = partial
        else:
            done = ()
    for j in used[len(done):]:
        gm = G.coeffs[a - (j - 1)]
        if not np.any(gm):
            continue
        out = out + cast(NDArray[Any], hom_product_sparse(n, j - 1, grads[j], a - (j - 1), gm))
    if cache is not None:
        cache[(name, a)] = (used, out)
    return out


def saddle_point(
    sys_: PolynomialSystem, V: dict[int, NDArray[Any]], R: FloatArray, ig2: float,
    degree: int, grads: dict[int, NDArray[Any]] | None = None,
    cache: ProductCache | None = None,
) -> tuple[list[NDArray[Any]], list[NDArray[Any]]]:
    r"""The saddle point's coefficients, degrees 0..``degree``.

    :math:`u^* = -R^{-1}G_u^T V_x^T` and :math:`w^* = \gamma^{-2} G_w^T V_x^T`, from the
    parts of ``V`` through ``degree + 1``; ``grads`` (optional) their gradients
    (:func:`grad_parts`) if the caller has them, ``cache`` the partial sums of
    :func:`matrix_times_gradient` the caller keeps.
    """
    n = sys_.n_states
    grads = grad_parts(V, n) if grads is None else grads
    Rinv = np.linalg.inv(R)
    u_coeffs = [np.zeros((1, sys_.n_inputs))]
    w_coeffs = [np.zeros((1, sys_.n_disturbances))]
    for a in range(1, degree + 1):
        u_coeffs.append(-matrix_times_gradient(sys_.g_u, grads, a, n, degree + 1, cache, "u")
                        @ Rinv.T)
        w_coeffs.append(ig2 * matrix_times_gradient(sys_.g_w, grads, a, n, degree + 1, cache,
                                                    "w"))
    return u_coeffs, w_coeffs


def degree_operator(n: int, k: int, v_k: NDArray[Any], A_cl: FloatArray) -> NDArray[Any]:
    r"""Coefficients ``(N_k,)`` of :math:`\nabla V_k(x)\,A_{cl}x` (the degree-k HJI operator)."""
    return field_product(n, k, gradient_part(n, k, v_k), A_cl)


def field_product(n: int, k: int, grad_k: NDArray[Any], A_cl: FloatArray) -> NDArray[Any]:
    r""":func:`degree_operator` from the gradient ``(N_{k-1}, n)`` of :math:`V_k`.

    ``grad_k`` as :func:`gradient_part` returns it.

    One GEMM :math:`(N_{k-1}\times n)\,(n\times n)` and one segmented sum over the table
    ``varmul(k − 1)``.
    """
    out: NDArray[Any] = hom_product(n, k - 1, grad_k.reshape(-1, 1, n), 1,
                                    A_cl.T[:, :, None])[:, 0, 0]
    return out


def degree_residual(n: int, k: int, v_k: NDArray[Any], h_k: NDArray[Any],
                    A_cl: FloatArray) -> tuple[float, float]:
    r"""Residual of the degree-k HJI equation :math:`\nabla V_k A_{cl}x + H_k = 0`.

    ``v_k`` and ``h_k`` are the ``(N_k,)`` coefficients of :math:`V_k` and of
    :math:`H_k = [\mathcal H(V_2+\dots+V_{k-1})]_k` (:func:`hamiltonian_part`); ``A_cl`` is
    the game closed loop (n, n).  Returns ``(max |∇V_k A_cl x + H_k|, max(max |H_k|,
    max |∇V_k A_cl x|))`` over the coefficients: their ratio is the relative residual.
    Costs one product of the (k−1)-degree gradient with the linear field, about
    :math:`N_k\,n\,k` multiply-adds.
    """
    lin = degree_operator(n, k, v_k, A_cl)
    return (float(np.max(np.abs(lin + h_k), initial=0.0)),
            max(float(np.max(np.abs(h_k), initial=0.0)), float(np.max(np.abs(lin), initial=0.0))))


def coefficient_residuals(
    sys_: PolynomialSystem, h: Polynomial, R: FloatArray, gamma: float, P: FloatArray,
    V: Polynomial, u: Polynomial, w: Polynomial,
) -> dict[str, float]:
    r"""Relative residuals of the equations a design's higher-degree coefficients solve.

    For a design of degree ``d`` (``u`` of degree d, ``V`` of degree d + 1) and
    :math:`A_{cl} = A + (\gamma^{-2}B_wB_w^T - B_uR^{-1}B_u^T)P`:

    * ``"V_k"``, k = 3..d+1: the degree-k HJI equation
      :math:`\nabla V_k A_{cl}x + [\mathcal H(V_2+\dots+V_{k-1})]_k = 0` (the one
      :func:`solve_hji` solves), its largest coefficient over the largest of the two terms;
    * ``"u_a"`` / ``"w_a"``, a = 1..d: the stored saddle point against
      :math:`-R^{-1}[G_u^T V_x^T]_a` / :math:`\gamma^{-2}[G_w^T V_x^T]_a` recomputed from V.

    A part that is zero in exact arithmetic is judged against 1e-8 times the largest part
    of its kind (so round-off there never counts).  Costs about one right-hand side of the
    solve per degree (no Schur form, no triangular solve): a fraction of :func:`solve_hji`.
    """
    n = sys_.n_states
    d = u.degree
    ig2 = 0.0 if math.isinf(gamma) else gamma**-2
    Rinv_half = inverse_sqrt(R)
    Vd = {k: np.asarray(V.coeffs[k]) for k in range(2, d + 2)}
    W = ig2 * sys_.B_w @ sys_.B_w.T - sys_.B_u @ np.linalg.solve(R, sys_.B_u.T)
    field = sys_.A + W @ P  # A_cl
    err: dict[str, float] = {}
    size: dict[str, float] = {}
    for k in range(3, d + 2):
        err[f"V_{k}"], size[f"V_{k}"] = degree_residual(
            n, k, Vd[k], hamiltonian_part(k, Vd, sys_, h, Rinv_half, ig2), field)
    u_ref, w_ref = saddle_point(sys_, Vd, R, ig2, d)
    for name, stored, ref in (("u", u, u_ref), ("w", w, w_ref)):
        for a in range(1, d + 1):
            got = np.asarray(stored.coeffs[a])
            err[f"{name}_{a}"] = float(np.max(np.abs(got - ref[a]), initial=0.0))
            size[f"{name}_{a}"] = max(float(np.max(np.abs(got), initial=0.0)),
                                      float(np.max(np.abs(ref[a]), initial=0.0)))
    out = {}
    for key, e in err.items():
        kind = key.split("_")[0]
        top = max(v for k2, v in size.items() if k2.split("_")[0] == kind)
        out[key] = e / max(size[key], 1e-8 * top, 1e-300)
    return out


def hamiltonian_part(
    k: int,
    V: dict[int, NDArray[Any]],
    sys_: PolynomialSystem,
    h: Polynomial,
    Rinv_half: FloatArray,
    ig2: float,
    grads: dict[int, NDArray[Any]] | None = None,
    cache: ProductCache | None = None,
) -> NDArray[Any]:
    r"""Degree-``k`` part of :math:`\mathcal H(\sum_{j<k} V_j)`, coefficient array ``(N_k,)``.

    ``grads`` (optional): the gradients of the parts of ``V`` (:func:`grad_parts`), if the
    caller keeps them; only the degrees ``j < k`` are used.  ``cache``: the partial sums of
    :func:`matrix_times_gradient`, kept by the caller from one degree to the next.
    """
    n = sys_.n_states
    grads = {j: (grad_parts({j: c}, n)[j] if grads is None or j not in grads else grads[j])
             for j, c in V.items() if j < k}
    # every term is a contraction Σ_s L_s(x) R_s(x) of homogeneous parts of degrees
    # (a, b), a + b = k; the terms of one (a, b) are stacked along s and done as one
    # product (one GEMM and one segmented sum instead of one per term: at n = 96 each
    # (2, 2) sum runs over 2·10⁷ pairwise products)
    terms: dict[tuple[int, int], list[tuple[NDArray[Any], NDArray[Any]]]] = {}

    def add(a: int, left: NDArray[Any], b: int, right: NDArray[Any]) -> None:
        key, pair = ((a, b), (left, right)) if a <= b else ((b, a), (right, left))
        terms.setdefault(key, []).append(pair)

    # V_x f; a sparse part of f (few nonzero monomials) is a product of its nonzero rows
    out = np.zeros(basis(n).size(k))
    for j, gv in grads.items():
        m = k - j + 1
        if 2 <= m <= sys_.f.degree:
            fm = np.asarray(sys_.f.coeffs[m])
            part = hom_product_sparse(n, j - 1, gv, m, fm[:, :, None], dense=False)
            if part is None:
                add(j - 1, gv, m, fm)
            else:
                out += part[:, 0]

    def quad(parts: dict[int, NDArray[Any]], weights: FloatArray) -> None:
        """Degree-k part of Σ_c weights_c · P_c(x)², P = Σ_a parts[a] (homogeneous)."""
        for a in range(1, k):
            b = k - a
            if a > b or a not in parts or b not in parts:
                continue
            add(a, parts[a] * (weights if a == b else 2.0 * weights), b, parts[b])

    # −½|R^{-1/2} G_uᵀ∇V|² + ½γ⁻²|G_wᵀ∇V|² as one weighted sum of squares
    m, p = sys_.n_inputs, sys_.n_disturbances
    weights = np.concatenate([np.full(m, -0.5), np.full(p if ig2 != 0.0 else 0, 0.5 * ig2)])
    parts = {}
    for a in range(1, k):
        pu = matrix_times_gradient(sys_.g_u, grads, a, n, k - 1, cache, "u") @ Rinv_half
        if ig2 != 0.0:
            pu = np.concatenate([pu, matrix_times_gradient(sys_.g_w, grads, a, n, k - 1, cache,
                                                           "w")], axis=1)
        parts[a] = pu
    quad(parts, weights)
    h_parts = {a: np.asarray(h.coeffs[a]) for a in range(1, min(h.degree, k - 1) + 1)}
    if h_parts:
        quad(h_parts, np.full(next(iter(h_parts.values())).shape[1], 0.5))
    for (a, b), pairs in terms.items():
        left = np.concatenate([lt for lt, _ in pairs], axis=1)
        right = np.concatenate([rt for _, rt in pairs], axis=1)
        out += hom_product(n, a, left[:, None, :], b, right[:, :, None])[:, 0, 0]
    return out
