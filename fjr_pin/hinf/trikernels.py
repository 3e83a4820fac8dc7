r"""Compiled kernels of the degree-``k`` HJI solve in triangular coordinates (numba).

Used by :func:`fjr_pin.hinf.schur.solve_triangular_operator` and
:func:`fjr_pin.hinf.schur.substitute_pairs` for large degrees (at least
:data:`KERNEL_MIN_UNKNOWNS` monomials); their numpy implementations remain the path without
numba and the reference the tests compare these kernels with.

* :func:`level_solve` — the forward substitution over levels :math:`\sum_j j\beta_j`
  of :func:`~fjr_pin.hinf.schur.solve_triangular_operator` in one compiled loop.  Level
  ``ℓ`` needs :math:`G[\gamma, :j]\cdot T_{:j,j}` for the rows ``γ`` of the degree-(k−1)
  levels ``ℓ−j``, ``j = 1..n−1``, of the gradient array :math:`G[\gamma, i] = (\gamma_i+1)
  v_{\gamma+e_i}` (rows in level order: a contiguous window read in sequence), each added
  to its target :math:`\beta = \gamma + e_j` of level ``ℓ`` (a small, cache-resident
  block).  After the level is solved, the same window of rows receives
  :math:`G[\gamma, j] = (\gamma_j+1) v_{\gamma+e_j}` (one column per source level, rows
  in sequence).  No pair buffers and no scatter tables.  ``G`` is stored transposed and
  the levels are solved in blocks of :data:`LEVEL_BLOCK` (:func:`level_solve`), so
  each column segment of ``G`` is read once per block, not once per level.  Work
  :math:`\approx N_k\,k\,n/2` complex multiply-adds; ``G`` is stored as separate real and
  imaginary parts (the loops over rows vectorise).
* :func:`pair_transform` — the change of variables :math:`z\mapsto p(Qz)` for a
  block-diagonal ``Q`` of 2 × 2 blocks on the pairs ``(a, a+1)``: for each pair (in turn:
  the per-pair maps commute only as a whole), every group of monomials that differ only in
  how the pair's degree ``p`` is split, :math:`y^\rho y_a^s y_{a+1}^{p-s}`, is multiplied
  by the ``(p+1) × (p+1)`` binomial matrix of the block.  A group is found from its
  representative (``s = p``, the pair's variables all ``a``); lowering the top entries of
  the block from ``a+1`` to ``a`` at multiset position ``t`` changes the colex rank by
  :math:`\binom{a+t}{t}`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin.hinf.fastpoly import jit

__all__ = [
    "KERNEL_MIN_UNKNOWNS", "LEVEL_BLOCK", "compiled", "large_kernel", "level_solve",
    "pair_groups",
    "pair_transform", "take_last",
]

#: Degrees with fewer monomials than this use the numpy paths.  The kernels' gain is mostly
#: the index tables of the numpy paths they do not need (3–5 s at n = 96, k = 4), against a
#: one-off ≈ 1 s CPU per process for importing numba and loading the cached kernels.  At
#: n = 64, k = 4 (814 320 monomials; HJB degree 3, ``benchmarks/hji_scaling.py``) the kernel
#: path took 2.98–3.18 s CPU for the whole solve in a fresh process against 3.13–3.92 s for
#: numpy, and 1.80–2.08 s against 2.74–3.73 s once numba is loaded: the break-even is near
#: 5e5 monomials.
KERNEL_MIN_UNKNOWNS = 500_000


#: Target levels per block of :func:`level_solve` (8: 2.7 s instead of 4.4 s unblocked at
#: n = 96, k = 4, measured; 4 and 16 within 10 %)
LEVEL_BLOCK = 8


def level_solve(lam_g: NDArray[np.complex128], starts_b: NDArray[np.int64],
                starts_g: NDArray[np.int64], beta_pos: NDArray[np.int32],
                mult: NDArray[np.int16], t_re: NDArray[np.float64],
                t_im: NDArray[np.float64], lam: NDArray[np.complex128],
                rhs: NDArray[np.complex128], g_re: NDArray[np.float64],
                g_im: NDArray[np.float64], v: NDArray[np.complex128],
                block: int) -> None:  # pragma: no cover - compiled
    r"""Solve ``∇Ṽ·Ty = r̃`` in degree ``k`` (module docstring), everything in level order.

    ``rhs`` and the result ``v`` of degree ``k`` and ``starts_b`` its level starts;
    ``starts_g`` the level starts of degree ``k − 1`` and ``lam_g`` its eigenvalue sums
    ``γ·λ`` (the diagonal of degree ``k`` follows as ``β·λ = γ·λ + λ_j``);
    ``beta_pos[γ, j]`` the position of ``γ + e_j`` and ``mult[γ, j] = γ_j`` (``γ`` of
    degree ``k − 1``); ``t_re + i·t_im`` the transpose of ``T``, ``lam`` its diagonal;
    ``g_re``/``g_im`` zeroed ``(n, N_{k−1})`` work arrays: the gradient array *transposed*,
    so that the rows ``γ`` of one source level are contiguous in every column ``i`` (the
    innermost loops run over them and vectorise).

    The target levels are taken ``block`` at a time, ``[L, L + block)``.  For a source
    level ``s`` the sums :math:`\sum_{i<j} G[\gamma, i]\,T_{ij}` of all ``j`` aiming into
    the block split into the *far* terms ``i < L − s`` — entries filled before the block,
    accumulated for all the block's ``j`` in one pass over the columns ``i`` (each column
    segment read once per block instead of once per level) — and the *near* terms
    ``L − s ≤ i < j``, at most ``block`` per sum, added level by level as the block is
    solved.  Same sums as the unblocked recursion, in another order.
    """
    n = t_re.shape[0]
    n_lev_b = starts_b.shape[0] - 1
    n_lev_g = starts_g.shape[0] - 1
    width = 0
    for lev in range(0, n_lev_b, block):
        width = max(width, starts_b[min(lev + block, n_lev_b)] - starts_b[lev])
    wg = 0
    for lev in range(n_lev_g):
        wg = max(wg, starts_g[lev + 1] - starts_g[lev])
    acc_re = np.zeros(width)
    acc_im = np.zeros(width)
    diag = np.empty(width, dtype=np.complex128)
    fb_re = np.empty((block, wg))
    fb_im = np.empty((block, wg))
    for L in range(0, n_lev_b, block):
        L1 = min(L + block, n_lev_b)
        a0 = starts_b[L]
        # far terms: i < L − s (entries of G filled before this block), all j of the block
        for s_lev in range(max(0, L - n + 1), min(L, n_lev_g)):
            j_lo = L - s_lev
            j_hi = min(n - 1, L1 - 1 - s_lev)
            if j_hi < j_lo:
                continue
            nb = j_hi - j_lo + 1
            r0 = starts_g[s_lev]
            r1 = starts_g[s_lev + 1]
            m = r1 - r0
            fr = fb_re[:nb, :m]
            fi = fb_im[:nb, :m]
            fr[:, :] = 0.0
            fi[:, :] = 0.0
            for i in range(j_lo):
                gr = g_re[i, r0:r1]
                gi = g_im[i, r0:r1]
                for jj in range(nb):
                    cr = t_re[j_lo + jj, i]
                    ci = t_im[j_lo + jj, i]
                    br = fr[jj]
                    bi = fi[jj]
                    for q in range(m):
                        br[q] += cr * gr[q] - ci * gi[q]
                        bi[q] += cr * gi[q] + ci * gr[q]
            for jj in range(nb):
                j = j_lo + jj
                br = fr[jj]
                bi = fi[jj]
                for q in range(m):
                    tgt = beta_pos[r0 + q, j] - a0
                    acc_re[tgt] += br[q]
                    acc_im[tgt] += bi[q]
        for lev in range(L, L1):
            # near terms L − s ≤ i < j of the sources of this level
            for s_lev in range(max(0, lev - n + 1), min(lev - 1, n_lev_g - 1) + 1):
                j = lev - s_lev
                i0 = max(0, L - s_lev)
                if i0 >= j:
                    continue
                r0 = starts_g[s_lev]
                r1 = starts_g[s_lev + 1]
                m = r1 - r0
                br = fb_re[0, :m]
                bi = fb_im[0, :m]
                br[:] = 0.0
                bi[:] = 0.0
                for i in range(i0, j):
                    cr = t_re[j, i]
                    ci = t_im[j, i]
                    gr = g_re[i, r0:r1]
                    gi = g_im[i, r0:r1]
                    for q in range(m):
                        br[q] += cr * gr[q] - ci * gi[q]
                        bi[q] += cr * gi[q] + ci * gr[q]
                for q in range(m):
                    tgt = beta_pos[r0 + q, j] - a0
                    acc_re[tgt] += br[q]
                    acc_im[tgt] += bi[q]
            b0 = starts_b[lev]
            for s_lev in range(max(0, lev - n + 1), min(lev, n_lev_g - 1) + 1):
                j = lev - s_lev
                for row in range(starts_g[s_lev], starts_g[s_lev + 1]):
                    diag[beta_pos[row, j] - b0] = lam_g[row] + lam[j]
            for p in range(b0, starts_b[lev + 1]):
                v[p] = (rhs[p] - complex(acc_re[p - a0], acc_im[p - a0])) / diag[p - b0]
                acc_re[p - a0] = 0.0
                acc_im[p - a0] = 0.0
            # G[γ, j] = (γ_j + 1) v[γ + e_j] for the pairs aiming at this level (also j = 0)
            for s_lev in range(max(0, lev - n + 1), min(lev, n_lev_g - 1) + 1):
                j = lev - s_lev
                gr = g_re[j]
                gi = g_im[j]
                for row in range(starts_g[s_lev], starts_g[s_lev + 1]):
                    val = v[beta_pos[row, j]]
                    c = float(mult[row, j] + 1)
                    gr[row] = c * val.real
                    gi[row] = c * val.imag


def pair_groups(ms: NDArray[np.int64], pair_of: NDArray[np.int64], firsts: NDArray[np.int64],
                binom: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Return the groups of :func:`pair_transform`: ``(starts, members)`` (module docstring).

    ``pair_of[a]`` is the pair of variable ``a`` (−1: none), ``firsts[q]`` the lower
    variable of pair ``q``.  ``members[g, :p+1]`` are the ranks of group ``g`` (column ``s``:
    the pair's split ``y_a^s y_{a+1}^{p−s}``), ``members[g, k+1] = p``; the groups of pair
    ``q`` are ``starts[q]:starts[q+1]`` (a counting sort by pair).
    """  # pragma: no cover - compiled
    n_mono, k = ms.shape
    n_pairs = firsts.shape[0]
    count = np.zeros(n_pairs + 1, dtype=np.int64)
    for sweep in range(2):
        if sweep == 1:
            starts = np.cumsum(count)
            fill = starts[:-1].copy()
            members = np.empty((starts[-1], k + 2), dtype=np.int64)
        for r in range(n_mono):
            m = ms[r]
            for t in range(k):
                a = m[t]
                q = pair_of[a]
                if q < 0 or firsts[q] != a or (t > 0 and m[t - 1] == a):
                    continue
                e = t
                while e < k and m[e] == a:
                    e += 1
                if e < k and m[e] == a + 1:
                    continue  # a representative has the pair's variables all `a`
                if sweep == 0:
                    count[q + 1] += 1
                    continue
                g = fill[q]
                fill[q] += 1
                p = e - t
                members[g, p] = r
                for s in range(p - 1, -1, -1):
                    members[g, s] = members[g, s + 1] + binom[a + t + s, t + s]
                members[g, k + 1] = p
    return starts, members


def pair_transform(starts: NDArray[np.int64], members: NDArray[np.int64],
                   mats: NDArray[np.complex128], c: NDArray[np.complex128]) -> None:
    """Apply ``z ↦ p(Qz)`` to the coefficients ``c`` (N_k, f) in place (module docstring).

    ``starts``/``members`` from :func:`pair_groups`; ``mats[q, p, :p+1, :p+1]`` the
    degree-``p`` matrix of block ``q`` (:func:`fjr_pin.hinf.schur._pair_power_matrix`).
    Per pair: one gather of all its groups (independent loads), the small products, one
    scatter.
    """  # pragma: no cover - compiled
    k = members.shape[1] - 2
    f = c.shape[1]
    widest = 0
    for q in range(starts.shape[0] - 1):
        widest = max(widest, starts[q + 1] - starts[q])
    buf = np.empty((widest, k + 1, f), dtype=np.complex128)
    for q in range(starts.shape[0] - 1):
        g0 = starts[q]
        g1 = starts[q + 1]
        for g in range(g0, g1):
            p = members[g, k + 1]
            for s in range(p + 1):
                for col in range(f):
                    buf[g - g0, s, col] = c[members[g, s], col]
        for g in range(g0, g1):
            p = members[g, k + 1]
            mat = mats[q, p]
            old = buf[g - g0]
            for t2 in range(p + 1):
                for col in range(f):
                    acc = 0j
                    for s in range(p + 1):
                        acc += mat[t2, s] * old[s, col]
                    c[members[g, t2], col] = acc


def take_last(w: NDArray[np.float64], index: NDArray[np.int64],
              out: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[y, f, r, i] = w[y, f, index[r, i]]``: ``np.take(w, index, axis=2)`` compiled.

    The gather of :func:`fjr_pin.hinf.polynomials.substitute_homogeneous`, 3–4× faster than
    ``np.take`` (which copies one element per inner step), measured at n = 28.
    """  # pragma: no cover - compiled
    for a in range(w.shape[0]):
        for b in range(w.shape[1]):
            src = w[a, b]
            dst = out[a, b]
            for r in range(index.shape[0]):
                row = index[r]
                d = dst[r]
                for i in range(index.shape[1]):
                    d[i] = src[row[i]]
    return out


def compiled(name: str) -> Callable[..., Any] | None:
    """The compiled kernel ``name`` of this module, or ``None`` (no numba)."""
    kernels: dict[str, Callable[..., Any]] = {
        "level_solve": level_solve, "pair_groups": pair_groups,
        "pair_transform": pair_transform, "take_last": take_last,
    }
    return jit(kernels[name])


def large_kernel(name: str, size: int) -> Callable[..., Any] | None:
    """The compiled kernel ``name`` for a degree of ``size`` monomials, or ``None``.

    ``None`` below :data:`KERNEL_MIN_UNKNOWNS` (the numpy path is used; it is read here at
    each call, so the one threshold governs every caller) and without numba.
    """
    return compiled(name) if size >= KERNEL_MIN_UNKNOWNS else None
