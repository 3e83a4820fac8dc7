r"""Triangular coordinates for the degree-k HJI equations (used by :mod:`fjr_pin.hinf.hji`).

The degree-``k`` equation :math:`\nabla V_k\,A_{cl}x = R_k` is solved after the change of
variables :math:`x = ZQz` that makes :math:`A_{cl}` upper triangular:

* :class:`SchurCoordinates` — ``Z`` from the *real* Schur form (orthogonal, 2 × 2 blocks),
  ``Q`` block-diagonal unitary (the Schur vectors of each 2 × 2 block).  The dense step is
  real (:func:`fjr_pin.hinf.polynomials.substitute_homogeneous`); the complex step only mixes
  monomials within each pair (:func:`substitute_pairs`, work :math:`O(N_k k^2)`).
* :func:`solve_triangular_operator` — forward substitution over monomial levels in the
  triangular coordinates, with the gradient array stored in level order.

The index tables are cached on the shared :class:`~fjr_pin.hinf.polynomials.MonomialBasis`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import DegreeError, DimensionError, SolverError
from fjr_pin.hinf.polynomials import (
    IndexArray,
    MonomialBasis,
    basis,
    substitute_homogeneous,
)
from fjr_pin.hinf.trikernels import LEVEL_BLOCK, compiled, large_kernel

__all__ = ["SchurCoordinates", "eigenvalue_sums", "solve_triangular_operator", "substitute_pairs"]


LevelTables = tuple[NDArray[Any], NDArray[Any], NDArray[Any], FloatArray]
PairGroups = list[tuple[int, int, IndexArray]]


def level_tables(bas: MonomialBasis, k: int) -> LevelTables:
    """Return the index tables of the triangular solve in degree ``k``.

    Index tables of the triangular solve in degree ``k ≥ 1``
    (:func:`solve_triangular_operator`), everything in *level order*
    (:meth:`MonomialBasis.levels`).

    The pairs ``(β, j)`` with ``β_j ≥ 1`` are exactly ``β = γ + e_j`` for ``|γ| = k−1``
    and any ``j``, so they are the entries of the gradient array ``G`` ``(N_{k−1}, n)``.
    Returns ``(beta_pos, flat, flat_beta, mult)``: ``beta_pos[r, j]`` is the level-order
    position of ``γ_r + e_j`` (``γ_r`` the ``r``-th monomial of degree ``k−1`` in level
    order); ``flat`` lists the entries ``r·n + j`` sorted by the level of ``γ_r + e_j``
    (one 16-bit radix sort), ``flat_beta`` their ``beta_pos`` and ``mult = γ_j + 1``.
    """
    return cast(LevelTables, bas.cached(("level_tables", k), lambda: _level_tables(bas, k)))


def _level_tables(bas: MonomialBasis, k: int) -> LevelTables:
    n = bas.n
    order_g, starts_g = bas.levels(k - 1)
    beta_pos = _beta_positions(bas, k)  # (N_{k-1}, n)
    idx_t = beta_pos.dtype
    lev_g = np.repeat(np.arange(starts_g.size - 1), np.diff(starts_g))
    keys = (lev_g[:, None] + np.arange(n)[None, :]).ravel()
    small = keys.astype(np.uint16) if k * n < 2**16 else keys
    flat = np.argsort(small, kind="stable").astype(idx_t)
    mult = (bas.exponents(k - 1)[order_g].ravel()[flat] + 1).astype(np.float64)
    return beta_pos, flat, beta_pos.ravel()[flat], mult


def _beta_positions(bas: MonomialBasis, k: int) -> NDArray[Any]:
    """``[r, j]`` = level-order position of ``γ_r + e_j`` (``γ_r``: degree ``k−1``, level order)."""

    def build() -> NDArray[Any]:
        order_b, _ = bas.levels(k)
        order_g, _ = bas.levels(k - 1)
        small = bas.size(k) < 2**31 and bas.size(k - 1) * bas.n < 2**31
        # positions in the final integer type, so the gather writes it directly (3× faster)
        pos_b = np.empty(order_b.size, dtype=np.int32 if small else np.int64)
        pos_b[order_b] = np.arange(order_b.size, dtype=pos_b.dtype)
        return np.take(pos_b, bas.varmul(k - 1)[order_g])

    return cast(NDArray[Any], bas.cached(("beta_positions", k), build))


def pair_groups(bas: MonomialBasis, k: int, firsts: tuple[int, ...]) -> PairGroups:
    """Return the orbits of the degree-``k`` monomials under pairwise changes of variables.

    Orbits of the degree-``k`` monomials under a change of variables acting on the
    adjacent pairs ``(a, a+1)``, ``a ∈ firsts``, one pair at a time.

    For each pair (position ``q`` in ``firsts``) and each ``p ≥ 1``, the monomials
    ``y^ρ y_a^s y_{a+1}^{p−s}`` (``ρ`` free of the pair, ``s = 0..p``) of every ``ρ``
    form one row of an index array ``(R, p + 1)``, column ``s``.  Returns
    ``[(q, p, idx), ...]``.  In colex rank, lowering one ``a+1`` to ``a`` at multiset
    position ``t`` changes the rank by ``−C(a + t, t)``, which gives the rows without
    searching.
    """
    return cast(PairGroups, bas.cached(("pairs", k, firsts), lambda: _pair_groups(bas, k, firsts)))


def _pair_groups(bas: MonomialBasis, k: int, firsts: tuple[int, ...]) -> PairGroups:
    if not firsts or k == 0:
        return []
    ms = bas.multisets(k)
    n = bas.n
    pair_of = np.full(n, -1, dtype=np.int64)
    for q, a in enumerate(firsts):
        if not 0 <= a < n - 1 or pair_of[a] != -1 or pair_of[a + 1] != -1:
            raise DimensionError(f"pairs must be disjoint and inside 0..{n - 1}: {firsts}")
        pair_of[a] = q
        pair_of[a + 1] = q
    pid = pair_of[ms]  # (N_k, k)
    table = bas._binom_table(n + k, k)
    parts: dict[int, list[tuple[IndexArray, IndexArray]]] = {}
    # representatives: the pair's block in the multiset is all `a` (s = p)
    for pos in range(k):
        q_here = pid[:, pos]
        start = q_here >= 0
        if pos > 0:
            start &= pid[:, pos - 1] != q_here
        # only the lower variable at the block start, and the block is all `a`
        start &= ms[:, pos] == np.asarray(firsts, dtype=np.int64)[np.maximum(q_here, 0)]
        rows = np.flatnonzero(start)
        if rows.size == 0:
            continue
        a_var = ms[rows, pos]
        plen = np.ones(rows.size, dtype=np.int64)
        alive = np.ones(rows.size, dtype=bool)
        for t in range(pos + 1, k):
            alive &= ms[rows, t] == a_var
            plen += alive
        # the block must not continue with a+1 (then the row is not all-`a`)
        nxt = pos + plen
        has_next = nxt < k
        bad = np.zeros(rows.size, dtype=bool)
        bad[has_next] = ms[rows[has_next], nxt[has_next]] == a_var[has_next] + 1
        keep = ~bad
        rows, a_var, plen, qs = rows[keep], a_var[keep], plen[keep], q_here[rows[keep]]
        for p in np.unique(plen):
            sel = plen == p
            r, a, qq = rows[sel], a_var[sel], qs[sel]
            pi = int(p)
            # idx[:, s] = the rank with the top p − s entries of the block raised to a+1;
            # raising position t from a to a+1 adds C(a + t, t) to the colex rank
            idx = np.empty((r.size, pi + 1), dtype=np.int64)
            idx[:, pi] = r
            for s_ in range(pi - 1, -1, -1):
                idx[:, s_] = idx[:, s_ + 1] + table[a + pos + s_, pos + s_]
            parts.setdefault(pi, []).append((qq, idx))
    out: list[tuple[int, int, IndexArray]] = []
    for pi, chunks in parts.items():
        qq = np.concatenate([c[0] for c in chunks])
        idx = np.concatenate([c[1] for c in chunks])
        # a radix sort: the pair numbers are small (< n/2)
        keys = qq.astype(np.int16) if qq.size and int(qq.max()) < 2**15 else qq
        perm = np.argsort(keys, kind="stable")
        qq, idx = qq[perm], idx[perm]
        cut = np.flatnonzero(np.diff(qq)) + 1
        for lo, hi in zip(np.r_[0, cut], np.r_[cut, qq.size], strict=True):
            out.append((int(qq[lo]), pi, idx[lo:hi]))
    out.sort(key=lambda g: (g[0], g[1]))
    return out


def _compiled_pair_groups(bas: MonomialBasis, k: int, firsts: tuple[int, ...]
                          ) -> tuple[IndexArray, IndexArray]:
    """The groups of :func:`fjr_pin.hinf.trikernels.pair_groups` (compiled, cached)."""

    def build() -> tuple[IndexArray, IndexArray]:
        kernel = compiled("pair_groups")
        assert kernel is not None
        pair_of = np.full(bas.n, -1, dtype=np.int64)
        for q, a in enumerate(firsts):
            pair_of[a] = pair_of[a + 1] = q
        return cast(tuple[IndexArray, IndexArray],
                    kernel(bas.multisets(k), pair_of, np.asarray(firsts, dtype=np.int64),
                           bas._binom_table(bas.n + k, k)))

    return cast(tuple[IndexArray, IndexArray],
                bas.cached(("compiled_pairs", k, firsts), build))


def _pair_power_matrix(q: NDArray[Any], p: int) -> NDArray[Any]:
    r"""Return the action of ``y = q z`` on two-variable polynomials of degree ``p``.

    The action of ``y = q z`` (``q`` 2 × 2) on homogeneous degree-``p`` polynomials in
    two variables: ``M[t, s]`` is the coefficient of :math:`z_0^t z_1^{p-t}` in
    :math:`(q_{00}z_0 + q_{01}z_1)^s (q_{10}z_0 + q_{11}z_1)^{p-s}` (binomial expansion).
    """
    out = np.zeros((p + 1, p + 1), dtype=np.result_type(q.dtype, float))
    for s_ in range(p + 1):
        t = p - s_
        a = np.array([math.comb(s_, i) * q[0, 0] ** i * q[0, 1] ** (s_ - i) for i in range(s_ + 1)])
        b = np.array([math.comb(t, j) * q[1, 0] ** j * q[1, 1] ** (t - j) for j in range(t + 1)])
        out[:, s_] = np.convolve(a, b)
    return out


def substitute_pairs(
    n: int, k: int, c: NDArray[Any], firsts: Sequence[int], blocks: NDArray[Any]
) -> NDArray[Any]:
    r"""Return the coefficients of :math:`z \mapsto p(Q z)` for block-diagonal ``Q``.

    Coefficients of :math:`z \mapsto p(Q z)` for a homogeneous ``p`` of degree ``k`` and a
    block-diagonal ``Q`` acting on the adjacent pairs ``(a, a+1)``, ``a ∈ firsts``, as the
    2 × 2 matrices ``blocks[q]`` (identity elsewhere).

    ``c`` has shape ``(N_k, f)``.  Each pair mixes only the ``p + 1`` monomials that differ
    in how the pair's degree ``p`` is split (:func:`pair_groups`), so the
    work is :math:`O(N_k\,k^2)` — against :math:`O(N_k\,n\,k\,2^{k-1})` for a dense change
    of variables.  This is the cheap complex step that turns a real Schur form (2 × 2
    blocks) into a triangular one.
    """
    bas = basis(n)
    out = np.array(c, dtype=np.result_type(c.dtype, blocks.dtype), copy=True)
    kernel = large_kernel("pair_transform", bas.size(k))
    if kernel is not None and out.dtype == np.complex128 and out.ndim == 2 and len(firsts):
        starts, members = _compiled_pair_groups(bas, k, tuple(int(a) for a in firsts))
        mats = np.zeros((len(firsts), k + 1, k + 1, k + 1), dtype=np.complex128)
        for q in range(len(firsts)):
            for p in range(1, k + 1):
                mats[q, p, : p + 1, : p + 1] = _pair_power_matrix(np.asarray(blocks[q]), p)
        kernel(starts, members, mats, out)
        return out
    groups = pair_groups(bas, k, tuple(int(a) for a in firsts))
    cache: dict[tuple[int, int], NDArray[Any]] = {}
    for q, p, idx in groups:
        key = (q, p)
        if key not in cache:
            cache[key] = _pair_power_matrix(np.asarray(blocks[q]), p)
        out[idx] = np.einsum("ts,rsf->rtf", cache[key], out[idx])
    return out


def solve_triangular_operator(n: int, k: int, T: NDArray[Any], r: NDArray[Any]) -> NDArray[Any]:
    r"""Solve the triangular HJI operator equation in degree ``k``.

    Solve :math:`\nabla_y\tilde V\, T y = \tilde R` for homogeneous ``Ṽ`` of degree ``k``
    (``T`` upper triangular ``n × n``, ``r`` the ``N_k`` coefficients of ``R̃``).

    In coefficients, with the gradient array :math:`G[\gamma, i] = (\gamma_i + 1)
    v_{\gamma + e_i}` (``|γ| = k − 1``):

    .. math:: (\beta\cdot\lambda)\, v_\beta + \sum_{j:\,\beta_j\ge1}\ \sum_{i<j}
              G[\beta - e_j, i]\, T_{ij} = r_\beta .

    Every :math:`v_{\beta-e_j+e_i}`, ``i < j``, lies on a strictly lower *level*
    :math:`\sum_j j\,\beta_j`, so the levels are solved in order (forward substitution,
    the symmetric-basis form of the N-way Bartels–Stewart recursion).  The targets
    ``β = γ + e_j`` of level ``ℓ`` with a given ``j`` come from *all* ``γ`` of level
    ``ℓ − j``; with ``G`` stored in level order these are one contiguous block of rows, so
    each (level, j) step is a strided matrix–vector product ``G[rows, :j] · T[:j, j]`` with
    no gather, and ``G`` is filled by one scatter per level (:func:`level_tables`).
    Work :math:`\approx N_k\,k\,n/2` multiply-adds.
    """
    if k < 1:
        raise DegreeError(f"the triangular solve needs degree k >= 1, got k = {k}")
    bas = basis(n)
    kernel = large_kernel("level_solve", bas.size(k))
    if kernel is not None:
        Tt = np.asarray(T).T
        order_b, starts_b = bas.levels(k)
        order_g, starts_g = bas.levels(k - 1)
        v = np.empty(bas.size(k), dtype=np.complex128)
        lam_g = eigenvalue_sums(bas, k - 1, np.diag(T))[order_g].astype(np.complex128)
        mult = bas.cached(("level_exponents", k - 1), lambda: bas.exponents(k - 1)[order_g])
        kernel(lam_g, starts_b, starts_g, _beta_positions(bas, k),
               mult, np.ascontiguousarray(Tt.real),
               np.ascontiguousarray(Tt.imag), np.diag(T).astype(np.complex128),
               np.asarray(r, dtype=np.complex128)[order_b], np.zeros((n, bas.size(k - 1))),
               np.zeros((n, bas.size(k - 1))), v, LEVEL_BLOCK)
        out = np.empty_like(v)
        out[order_b] = v
        return out if np.iscomplexobj(T) or np.iscomplexobj(r) else out.real.copy()
    order_b, starts_b = bas.levels(k)
    _, starts_g = bas.levels(k - 1)
    beta_pos, flat, flat_beta, mult = level_tables(bas, k)
    pair_off, pair_target = _pair_targets(bas, k)
    lam = np.diag(T)
    dtype = np.result_type(T.dtype, r.dtype)
    D = eigenvalue_sums(bas, k, lam)[order_b]
    rhs = np.asarray(r)[order_b].astype(dtype)
    v = np.zeros(order_b.size, dtype=dtype)
    G = np.zeros(bas.size(k - 1) * n, dtype=dtype)  # level-ordered rows of (N_{k-1}, n)
    G_rows, cols = _real_rows(G, n)
    T_cols = _real_columns(T, cols)
    sg = starts_g.tolist()
    sb = starts_b.tolist()
    n_lev_g = len(sg) - 1
    pair_starts = _pair_starts(bas, k, flat, starts_b.size).tolist()
    widest = max((sg[min(lev - 1, n_lev_g - 1) + 1] - sg[max(0, lev - n + 1)]
                  for lev in range(1, len(sb) - 1)), default=0)
    buf = np.empty((max(widest, 1), cols))
    for lev in range(len(sb) - 1):
        b0, b1 = sb[lev], sb[lev + 1]
        lo, hi = max(0, lev - n + 1), min(lev - 1, n_lev_g - 1)
        if hi >= lo:
            # the pairs (γ, j) aiming at this level are the rows γ of levels lo..hi, one j
            # each; the products of each row block land contiguously in `buf`
            base = sg[lo]
            for s_ in range(lo, hi + 1):
                s0, s1 = sg[s_], sg[s_ + 1]
                if s1 > s0:
                    j = lev - s_
                    # a real GEMM (rows × c·j) @ (c·j × c), never a gemv: thousands of
                    # small gemv calls wake a multithreaded OpenBLAS each time, which
                    # stalls on a busy machine (measured 20×); einsum was 2× slower
                    np.matmul(G_rows[s0:s1, : cols * j], T_cols[j, : cols * j],
                              out=buf[s0 - base : s1 - base])
            h = buf[: sg[hi + 1] - base]
            tgt = pair_target[pair_off[lev] : pair_off[lev] + h.shape[0]]
            acc = np.bincount(tgt, h[:, 0], b1 - b0)
            if cols == 2:
                acc = acc + 1j * np.bincount(tgt, h[:, 1], b1 - b0)
            v[b0:b1] = (rhs[b0:b1] - acc) / D[b0:b1]
        else:
            v[b0:b1] = rhs[b0:b1] / D[b0:b1]
        p0, p1 = pair_starts[lev], pair_starts[lev + 1]
        G[flat[p0:p1]] = mult[p0:p1] * v[flat_beta[p0:p1]]
    out = np.empty_like(v)
    out[order_b] = v
    return out


def eigenvalue_sums(bas: MonomialBasis, k: int, lam: NDArray[Any]) -> NDArray[Any]:
    r"""``α·λ`` of the degree-``k`` monomials (colex order), degree by degree.

    In colex order the degree-``d`` monomials with last variable ``l`` are ``x_l`` times
    the first :math:`\binom{l+d-1}{d-1}` monomials of degree ``d − 1`` (prefix
    property), so each degree is ``n`` contiguous slices of the previous one plus
    ``λ_l``: no index table is read.
    """
    lam = np.asarray(lam)
    out = np.zeros(1, dtype=lam.dtype)
    table = bas._binom_table(bas.n + k, k)
    for d in range(1, k + 1):
        counts = table[np.arange(bas.n) + d - 1, d - 1]
        nxt = np.empty(bas.size(d), dtype=np.result_type(lam.dtype, out.dtype))
        lo = 0
        for last, c in enumerate(counts.tolist()):
            np.add(out[:c], lam[last], out=nxt[lo : lo + c])
            lo += c
        out = nxt
    return out


def _real_rows(G: NDArray[Any], n: int) -> tuple[FloatArray, int]:
    """Real view of the gradient rows: ``(N, c·n)`` with ``c = 2`` (re, im interleaved) or 1."""
    c = 2 if np.iscomplexobj(G) else 1
    return G.view(np.float64).reshape(-1, c * n), c


def _real_columns(T: NDArray[Any], c: int) -> FloatArray:
    r"""Real ``(n, c·n, c)`` array whose slice ``[j, :c·j]`` is the column :math:`T_{:j,\,j}`.

    It acts on interleaved rows: for complex rows ``g = a + ib`` stored as
    ``[a_0, b_0, a_1, b_1, …]`` the product ``g · t`` (``t = T[:j, j]``) is
    ``[a·Re t − b·Im t, a·Im t + b·Re t]``, i.e. the rows times the 2 × 2 blocks
    ``[[Re t_i, Im t_i], [−Im t_i, Re t_i]]`` stacked over ``i``; ``c = 1`` is the real case.
    The ``(rows, c)`` result viewed as the row dtype is the ``(rows, 1)`` product.
    """
    Tt = np.asarray(T).T  # Tt[j, i] = T[i, j]
    n = Tt.shape[0]
    if c == 1:
        return np.ascontiguousarray(Tt.real.reshape(n, n, 1))
    out = np.empty((n, n, 2, 2))
    out[:, :, 0, 0] = Tt.real
    out[:, :, 0, 1] = Tt.imag
    out[:, :, 1, 0] = -Tt.imag
    out[:, :, 1, 1] = Tt.real
    return out.reshape(n, 2 * n, 2)


def _pair_targets(bas: MonomialBasis, k: int) -> tuple[list[int], NDArray[np.intp]]:
    """Targets of the level solve's pair buffers (:func:`solve_triangular_operator`).

    For target level ``ℓ`` of degree ``k`` the pairs ``(γ, j)``, ``j ≥ 1``, with
    ``level(γ) + j = ℓ`` are the rows ``γ`` of the degree-``k−1`` levels ``ℓ−n+1 … ℓ−1``
    (a contiguous range in level order, ``j = ℓ − level(γ)``).  Returns the offsets of
    each level's pairs in one flat array and, there, the position of ``β = γ + e_j``
    within level ``ℓ`` (for ``bincount``).
    """

    def build() -> tuple[list[int], NDArray[np.intp]]:
        n = bas.n
        _, starts_b = bas.levels(k)
        _, starts_g = bas.levels(k - 1)
        beta_pos = level_tables(bas, k)[0]
        n_lev_g = starts_g.size - 1
        n_lev = starts_b.size - 1
        lev = np.arange(n_lev)
        lo = np.maximum(0, lev - n + 1)
        hi = np.minimum(lev - 1, n_lev_g - 1)
        sizes = np.where(hi >= lo, starts_g[np.maximum(hi, -1) + 1] - starts_g[lo], 0)
        off = np.concatenate([[0], np.cumsum(sizes)])
        lev_g = np.repeat(np.arange(n_lev_g), np.diff(starts_g))
        out = np.empty(int(off[-1]), dtype=np.intp)
        for j in range(1, n):  # column by column: O(N_{k-1}) memory at a time
            tl = lev_g + j  # target level of (γ, j)
            pos = off[tl] + np.arange(lev_g.size) - starts_g[np.maximum(0, tl - n + 1)]
            out[pos] = beta_pos[:, j] - starts_b[tl]
        return off.tolist(), out

    return cast(tuple[list[int], NDArray[np.intp]], bas.cached(("pair_targets", k), build))


def _pair_starts(bas: MonomialBasis, k: int, flat: NDArray[Any], n_starts: int) -> NDArray[Any]:
    """Boundaries in ``flat`` of the gradient entries that each level of degree ``k`` fills."""

    def build() -> NDArray[Any]:
        n = bas.n
        _, starts_g = bas.levels(k - 1)
        lev_g = np.repeat(np.arange(starts_g.size - 1), np.diff(starts_g))
        pair_lev = lev_g[flat // n] + flat % n
        return np.searchsorted(pair_lev, np.arange(n_starts))

    return cast(NDArray[Any], bas.cached(("pair_starts", k), build))


class SchurCoordinates:
    r"""The change of variables :math:`x = Z Q z` in which :math:`A_{cl}` is triangular.

    ``Z`` is the real Schur basis (:math:`Z^T A_{cl} Z` quasi-triangular, a 2 × 2 block per
    complex pair) and ``Q`` block-diagonal unitary: the complex Schur vectors of each 2 × 2
    block, so that :math:`T = Q^H Z^T A_{cl} Z Q` is upper triangular (``ZQ`` is a complex
    Schur basis).  The dense, expensive step ``Z`` is real — its GEMMs cost a quarter of
    complex ones and move half the bytes; the complex step ``Q`` only mixes the ``p + 1``
    monomials that split a pair's degree ``p`` differently
    (:func:`substitute_pairs`, work :math:`O(N_k k^2)`).
    """

    def __init__(self, A: FloatArray) -> None:
        Tr, Z = sla.schur(np.asarray(A, dtype=float), output="real")
        n = Tr.shape[0]
        firsts = [a for a in range(n - 1) if Tr[a + 1, a] != 0.0]
        blocks = np.zeros((len(firsts), 2, 2), dtype=np.complex128)
        Q = np.eye(n, dtype=np.complex128)
        for q, a in enumerate(firsts):
            _, qb = sla.schur(Tr[a : a + 2, a : a + 2], output="complex")
            blocks[q] = qb
            Q[a : a + 2, a : a + 2] = qb
        T = Q.conj().T @ Tr @ Q
        low = float(np.max(np.abs(np.tril(T, -1)), initial=0.0))
        if low > 1e-10 * max(1.0, float(np.max(np.abs(T)))):
            raise SolverError(
                f"the 2 × 2 blocks of the real Schur form of A_cl did not triangularise "
                f"(largest subdiagonal entry {low:.3g}); A_cl may contain NaN or inf"
            )
        self.n = n
        self.Z: FloatArray = Z
        self.T: NDArray[np.complex128] = np.triu(T)
        self.firsts = tuple(firsts)
        self.blocks = blocks
        self.blocks_h = np.ascontiguousarray(blocks.conj().transpose(0, 2, 1))
        self.eigenvalues: NDArray[np.complex128] = np.diag(self.T).copy()

    def to_schur(self, k: int, r: FloatArray) -> NDArray[np.complex128]:
        r"""Coefficients of :math:`z \mapsto r(Z Q z)` (``r`` real, homogeneous degree ``k``)."""
        r_y = substitute_homogeneous(self.n, k, r.reshape(-1, 1), self.Z)
        out = substitute_pairs(self.n, k, r_y, self.firsts, self.blocks)
        return cast(NDArray[np.complex128], out[:, 0])

    def from_schur(self, k: int, v: NDArray[np.complex128]) -> tuple[FloatArray, float]:
        r"""Transform coefficients back to the original variables.

        Coefficients of :math:`x \mapsto v(Q^H Z^T x)`, real, and the largest imaginary
        part dropped on the way (relative to the largest coefficient; rounding level for a
        real ``V``).
        """
        v_y = substitute_pairs(self.n, k, v.reshape(-1, 1), self.firsts, self.blocks_h)
        scale = max(1.0, float(np.max(np.abs(v_y), initial=0.0)))
        imag = float(np.max(np.abs(v_y.imag), initial=0.0)) / scale
        out = substitute_homogeneous(self.n, k, np.ascontiguousarray(v_y.real), self.Z.T)
        return cast(FloatArray, out[:, 0]), imag
