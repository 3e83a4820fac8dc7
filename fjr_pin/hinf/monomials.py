r"""Index tables of the monomials in ``n`` variables (the symmetric basis of :mod:`.polynomials`).

The monomials of degree ``k`` are the sorted multisets ``0 <= i_1 <= ... <= i_k < n`` of
variable indices, ranked in colexicographic order
:math:`\operatorname{rank}(i_1,\dots,i_k) = \sum_j \binom{i_j + j - 1}{j}`; every table
(multisets, exponents, products by a variable or by a monomial, levels) is built lazily
and cached on the shared :func:`basis` instance.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin.exceptions import DegreeError, DimensionError

IndexArray = NDArray[np.int64]

__all__ = ["IndexArray", "MonomialBasis", "basis", "n_monomials"]


def n_monomials(n: int, k: int) -> int:
    """Number of monomials of degree exactly ``k`` in ``n`` variables, ``C(n+k-1, k)``."""
    if k < 0:
        return 0
    if n == 0:
        return 1 if k == 0 else 0
    return math.comb(n + k - 1, k)


class MonomialBasis:
    """Index tables of the monomials in ``n`` variables, built lazily per degree.

    All tables are cached on the instance; use :func:`basis` to share one instance
    per ``n``.  Indices are ``int64`` arrays; ``-1`` marks "no such monomial".
    """

    def __init__(self, n: int) -> None:
        if n < 1:
            raise DimensionError(f"a polynomial needs at least one variable, got n = {n}")
        self.n = int(n)
        self._multisets: dict[int, IndexArray] = {}
        self._exponents: dict[int, NDArray[np.int16]] = {}
        self._varmul: dict[int, IndexArray] = {}
        self._mul: dict[tuple[int, int], IndexArray] = {}
        self._mul_sorted: dict[Any, Any] = {}
        self._levels: dict[int, tuple[IndexArray, IndexArray]] = {}

    # ------------------------------------------------------------------ sizes
    def size(self, k: int) -> int:
        """``N_k``, the number of monomials of degree ``k``."""
        return n_monomials(self.n, k)

    # --------------------------------------------------------------- multisets
    def multisets(self, k: int) -> IndexArray:
        """Sorted variable-index multisets of all degree-``k`` monomials, shape ``(N_k, k)``.

        Row ``r`` is the monomial of rank ``r``.
        """
        if k in self._multisets:
            return self._multisets[k]
        if k == 0:
            out = np.zeros((1, 0), dtype=np.int64)
        else:
            # colex order is by last variable l, then by the rank of the rest, which is a
            # degree-(k−1) monomial in x_0..x_l: a prefix of length C(l+k−1, k−1) of the
            # previous table (prefix property) — rows in rank order, no ranking or scatter
            prev = self.multisets(k - 1)
            counts = self._binom_table(self.n + k, k)[np.arange(self.n) + k - 1, k - 1]
            starts = np.cumsum(counts) - counts
            parent = np.arange(int(counts.sum())) - np.repeat(starts, counts)
            out = np.empty((parent.size, k), dtype=np.int64)
            out[:, : k - 1] = prev[parent]
            out[:, k - 1] = np.repeat(np.arange(self.n), counts)
        self._multisets[k] = out
        return out

    @staticmethod
    @lru_cache(maxsize=64)
    def _binom_table(top: int, kmax: int) -> IndexArray:
        t = np.zeros((top + 1, kmax + 1), dtype=np.int64)
        for a in range(top + 1):
            for b in range(min(a, kmax) + 1):
                t[a, b] = math.comb(a, b)
        return t

    def rank(self, multisets: ArrayLike) -> IndexArray:
        """Colex rank of sorted multisets given as rows, shape ``(M, k)`` → ``(M,)``."""
        s = np.asarray(multisets, dtype=np.int64)
        k = s.shape[1]
        if k == 0:
            return np.zeros(s.shape[0], dtype=np.int64)
        table = self._binom_table(self.n + k, k)
        j = np.arange(k)
        ranks: IndexArray = table[s + j, j + 1].sum(axis=1)
        return ranks

    def exponents(self, k: int) -> NDArray[np.int16]:
        """Exponent vectors of the degree-``k`` monomials, shape ``(N_k, n)``."""
        if k not in self._exponents:
            ms = self.multisets(k)
            flat = (np.arange(ms.shape[0])[:, None] * self.n + ms).ravel()
            counts = np.bincount(flat, minlength=ms.shape[0] * self.n)
            self._exponents[k] = counts.astype(np.int16).reshape(ms.shape[0], self.n)
        return self._exponents[k]

    def factorials(self, k: int) -> NDArray[np.float64]:
        """``α!`` (the product of the exponents' factorials) of the degree-``k`` monomials."""
        ms = self.multisets(k)
        out = np.ones(ms.shape[0])
        run = np.ones(ms.shape[0])
        for t in range(1, k):
            # run = multiplicity of ms[:, t] among ms[:, :t+1] (the multiset is sorted)
            run = np.where(ms[:, t] == ms[:, t - 1], run + 1.0, 1.0)
            out *= run
        return out

    def index_of(self, exponents: ArrayLike) -> IndexArray:
        """Ranks of monomials given by exponent vectors, shape ``(M, n)`` (one degree)."""
        e = np.atleast_2d(np.asarray(exponents, dtype=np.int64))
        k = int(e[0].sum()) if e.shape[0] else 0
        if np.any(e.sum(axis=1) != k) or np.any(e < 0):
            raise DegreeError("index_of needs non-negative exponents of one total degree")
        ms = np.repeat(np.tile(np.arange(self.n), (e.shape[0], 1)).ravel(), e.ravel())
        return self.rank(ms.reshape(e.shape[0], k))

    # ------------------------------------------------------------- structure
    def parent_and_last(self, k: int) -> tuple[IndexArray, IndexArray]:
        """For degree ``k ≥ 1``: index of ``x^α / x_last`` (degree k-1) and ``last``."""
        ms = self.multisets(k)
        last = ms[:, -1]
        table = self._binom_table(self.n + k, k)
        parent = np.arange(ms.shape[0]) - table[last + k - 1, k]
        return parent, last

    def varmul(self, k: int) -> IndexArray:
        r"""Table ``T[β, i]`` = index of ``x^β · x_i`` in degree ``k+1``; shape ``(N_k, n)``.

        Built block by block of the last variable ``l`` of ``β`` (colex: the rows of one
        ``l`` are contiguous, their parents ``β − e_l`` the prefix of degree ``k − 1``):
        for ``i ≥ l`` the product's last variable is ``i`` and its rank
        :math:`\binom{i+k}{k+1} + \operatorname{rank}\beta`; for ``i < l`` it is
        :math:`\operatorname{varmul}_{k-1}[\beta - e_l, i] + \binom{l+k}{k+1}`.  Two
        slice assignments per ``l``: O(N_k n), no per-entry search.
        """
        if k not in self._varmul:
            n = self.n
            if k == 0:
                out = np.arange(n, dtype=np.int64)[None, :]
            else:
                prev = self.varmul(k - 1)
                table = self._binom_table(n + k + 1, k + 1)
                top = table[np.arange(n) + k, k + 1]  # C(i + k, k + 1)
                out = np.empty((self.size(k), n), dtype=np.int64)
                lo = 0
                for last in range(n):
                    hi = lo + int(table[last + k - 1, k - 1])  # C(l + k − 1, k − 1) end in l
                    out[lo:hi, :last] = prev[: hi - lo, :last] + top[last]
                    out[lo:hi, last:] = top[last:] + np.arange(lo, hi)[:, None]
                    lo = hi
            self._varmul[k] = out
        return self._varmul[k]

    def varmul_t(self, k: int) -> IndexArray:
        """``varmul(k)ᵀ``, contiguous ``(n, N_k)`` (cached): row ``i`` indexes ``β + e_i``."""
        return cast(IndexArray, self.cached(("varmul_t", k),
                                            lambda: np.ascontiguousarray(self.varmul(k).T)))

    def mul_table(self, a: int, b: int) -> IndexArray:
        """Table ``T[α, β]`` = index of ``x^α x^β`` in degree ``a+b``; shape ``(N_a, N_b)``."""
        if (a, b) in self._mul:
            return self._mul[(a, b)]
        if a < b:
            t = self.mul_table(b, a).T
        elif b == 0:
            t = np.arange(self.size(a), dtype=np.int64)[:, None]
        elif b == 1:
            t = self.varmul(a)
        else:
            # the degree-b monomials with last variable l are x_l times the degree-(b−1)
            # monomials in x_0..x_l: a contiguous block whose parents are the prefix
            # [0, C(l+b−1, b−1)) (colex), so each block is one gather from the single
            # column l of varmul (cache-resident), not from the whole table (measured 6×)
            prev = self.mul_table(a, b - 1)  # (N_a, N_{b-1})
            vm_t = self.varmul_t(a + b - 1)
            table = self._binom_table(self.n + b, b)
            t = np.empty((self.size(a), self.size(b)), dtype=np.int64)
            if a == b:
                # the table is symmetric: fill it by rows β (contiguous writes, 2.6× faster)
                prev_t = np.ascontiguousarray(prev.T)
                for last in range(self.n):
                    lo, hi = int(table[last + b - 1, b]), int(table[last + b, b])
                    vm_t[last].take(prev_t[: hi - lo], out=t[lo:hi])
            else:
                for last in range(self.n):
                    lo, hi = int(table[last + b - 1, b]), int(table[last + b, b])
                    vm_t[last].take(prev[:, : hi - lo], out=t[:, lo:hi])
        self._mul[(a, b)] = t
        return t

    def product_matrix(self, a: int, b: int) -> Any:
        """Return the sparse summation matrix of products of degrees ``a`` and ``b``.

        Sparse 0/1 matrix ``S`` (``N_{a+b} × N_a·N_b``, CSR) with ``S[α+β, (α, β)] = 1``,
        so that ``S @ vals`` sums the pairwise products ``vals[(α, β)]`` by target.
        """
        key = (a, b, "csr")
        if key not in self._mul_sorted:
            import scipy.sparse as sps

            flat = self.mul_table(a, b).ravel()
            mat = sps.csr_matrix(
                (np.ones(flat.size), (flat, np.arange(flat.size))),
                shape=(self.size(a + b), flat.size),
            )
            self._mul_sorted[key] = mat
        return self._mul_sorted[key]

    def cached(self, key: Any, build: Callable[[], Any]) -> Any:
        """The table ``build()`` stored under ``key`` (built on first use), for other modules."""
        if key not in self._mul_sorted:
            self._mul_sorted[key] = build()
        return self._mul_sorted[key]

    def levels(self, k: int) -> tuple[IndexArray, IndexArray]:
        """Monomials of degree ``k`` ordered by level ``Σ_j i_j``: (order, level starts)."""
        if k not in self._levels:
            lev = self.multisets(k).sum(axis=1)
            small = lev.astype(np.uint16) if k * self.n < 2**16 else lev
            order = np.argsort(small, kind="stable")  # a radix sort for 16-bit keys
            counts = np.bincount(lev, minlength=k * (self.n - 1) + 1)
            starts = np.concatenate([[0], np.cumsum(counts)])
            self._levels[k] = (order, starts)
        return self._levels[k]

    # ------------------------------------------------------------ evaluation
    def monomials(self, x: NDArray[Any], degree: int) -> list[NDArray[Any]]:
        """Values of all monomials of degree ``0..degree`` at points ``x`` of shape ``(N, n)``.

        Returns a list whose entry ``k`` has shape ``(N, N_k)``.
        """
        out = [np.ones((x.shape[0], 1), dtype=x.dtype)]
        for k in range(1, degree + 1):
            parent, last = self.parent_and_last(k)
            out.append(out[k - 1][:, parent] * x[:, last])
        return out


#: How many bases of distinct variable counts :func:`basis` keeps (least recently used
#: first out): each holds the index tables of the degrees it was asked for.
BASES_KEPT = 8


@lru_cache(maxsize=BASES_KEPT)
def basis(n: int) -> MonomialBasis:
    """The shared :class:`MonomialBasis` of ``n`` variables.

    The process keeps the :data:`BASES_KEPT` most recently used bases (with their
    tables); an older one is rebuilt on demand.  ``basis.cache_clear()`` frees them all.
    """
    return MonomialBasis(n)
