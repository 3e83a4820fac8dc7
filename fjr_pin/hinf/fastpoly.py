r"""Fast evaluation of a polynomial map at one point (the controller's ``feedback(x)``).

A polynomial :math:`u(x) = \sum_{k\le d} C_k\, m_k(x)` (``m_k`` the ``N_k`` monomials of
degree ``k`` in colex order, :mod:`fjr_pin.hinf.monomials`) is evaluated in one pass:

* **Monomials by contiguous blocks.**  In colex order the degree-``k`` monomials whose last
  variable is ``x_l`` are ``x_l`` times the *prefix* ``m_{k-1}[:C(l+k-1, k-1)]`` (prefix
  property), so all monomials of degree ``k`` follow from those of degree ``k − 1`` by
  ``n`` scaled copies of contiguous ranges — no index array is read.
* **One product per output.**  ``u_f = Σ_r C[f, r] m[r]`` over all ``Σ_k N_k`` monomials,
  one long contiguous dot product per output ``f``: each coefficient is read once (for
  stacked states, :func:`_kernel_rows`, once per block of four rows and two outputs).

Compiled with numba (``cache=True``: the first call after an install compiles, about
0.3 s CPU; later processes load the cached machine code,
about 0.5 s CPU plus 0.5 s for importing numba), the whole evaluation is one
call with no Python or numpy overhead per step.  Without numba (or for small
polynomials, :data:`KERNEL_MIN_COEFFICIENTS`) the evaluation is numpy,
:func:`evaluate_numpy`, one parent gather per degree — also the reference the tests compare
the kernel with.  Work: :math:`\sum_{k\ge2} N_k` multiplications and :math:`m\sum_k N_k`
multiply-adds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.hinf.monomials import basis

#: per degree k ≥ 2: (parent positions, counts of each last variable, start in the buffer)
Steps = list[tuple[NDArray[np.intp], NDArray[np.int64], int]]

__all__ = [
    "KERNEL_MIN_COEFFICIENTS", "FastEvaluator", "compiled_kernel", "evaluate_numpy",
    "evaluate_rows", "jit", "monomial_rows",
]


def _monomials(x: FloatArray, blocks: NDArray[np.int64],
               buf: FloatArray) -> None:  # pragma: no cover - compiled
    """Fill ``buf`` with all monomials at ``x``.

    ``blocks[b] = (dst, length, src, l)``: ``buf[dst : dst+length] = x[l] ·
    buf[src : src+length]``, in increasing degree.  Plain loops over views (numba
    vectorises them; an index offset inside the loop would not be).  x is copied by a
    loop: a slice assignment ``buf[1 : 1 + n] = x`` would compile numba's shape-mismatch
    error message (its string formatting), seconds of a first run.
    """
    n = x.shape[0]
    buf[0] = 1.0
    for i in range(n):
        buf[1 + i] = x[i]
    for b in range(blocks.shape[0]):
        d0 = blocks[b, 0]
        ln = blocks[b, 1]
        s0 = blocks[b, 2]
        dst = buf[d0 : d0 + ln]
        src = buf[s0 : s0 + ln]
        xl = x[blocks[b, 3]]
        for r in range(ln):
            dst[r] = xl * src[r]


def _kernel(x: FloatArray, blocks: NDArray[np.int64], coef_t: FloatArray,
            buf: FloatArray, out: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """Fill ``buf`` with all monomials at ``x`` (:func:`_monomials`); ``out = coef_t @ buf``."""
    _fill(x, blocks, buf)
    total = buf.shape[0]
    for f in range(coef_t.shape[0]):
        row = coef_t[f]
        s = 0.0
        for r in range(total):
            s += row[r] * buf[r]
        out[f] = s
    return out


#: numba's fast-math flags for the kernels: reassociation and contraction only (no
#: "no NaN / no inf" assumptions, so non-finite inputs still propagate)
FASTMATH = frozenset({"reassoc", "contract", "nsz"})
_ErrorModel = Literal["python", "numpy"]
_COMPILED: dict[tuple[Callable[..., Any], bool, _ErrorModel, bool],
                Callable[..., Any] | None] = {}


def jit(fn: Callable[..., Any], *, fastmath: bool = True,
        error_model: _ErrorModel = "python", inline: bool = False
        ) -> Callable[..., Any] | None:
    """``fn`` compiled by numba (``cache=True``, ``nogil``), once per process, or ``None``.

    The cache falls back to a private folder, or to none, with one warning, when numba's
    cache cannot be written or read (:func:`fjr_pin._jitcache.njit_cached`).

    ``fastmath`` selects :data:`FASTMATH` (else strict IEEE order); ``error_model`` is
    numba's (``"numpy"``: a division by zero gives inf/nan instead of raising); ``inline``
    inlines ``fn`` into the compiled functions that call it (numba's ``inline="always"``: one
    compilation less per caller chain).  ``None`` when numba is not installed; the callers
    then run their numpy path.  numba is imported only here, on first use, so ``import
    fjr_pin`` does not pay for it.  The one loader of
    the package's compiled kernels (:mod:`fjr_pin.hinf.trikernels`,
    :mod:`fjr_pin.sim.engine.interval`).
    """
    key = (fn, fastmath, error_model, inline)
    if key not in _COMPILED:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            _COMPILED[key] = None
        else:
            # a cache that cannot fail a run; a first compile said aloud on a terminal
            from fjr_pin._jitcache import njit_cached, watch_compiles

            watch_compiles()
            _COMPILED[key] = njit_cached(numba, fn, nogil=True, error_model=error_model,
                                         fastmath=set(FASTMATH) if fastmath else False,
                                         inline="always" if inline else "never")
    return _COMPILED[key]


def _kernel_rows(X: FloatArray, blocks: NDArray[np.int64], coef_t: FloatArray,
                 buf: FloatArray, out: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """:func:`_kernel` at every row of ``X`` (N, n) into ``out`` (N, m); ``buf`` (4, total).

    Four rows at a time: their monomials by :func:`_monomials` (zero past the last row),
    then the products in blocks of four rows and two outputs: each coefficient read
    feeds eight sums (an odd last output is summed twice), so the coefficients are read
    ⌈N/4⌉·⌈m/2⌉ times instead of N·m.
    """
    N = X.shape[0]
    m, total = coef_t.shape
    m0, m1, m2, m3 = buf[0], buf[1], buf[2], buf[3]
    for b in range(0, N, 4):
        k = min(4, N - b)
        for j in range(k):
            _fill(X[b + j], blocks, buf[j])
        buf[k:] = 0.0
        for f in range(0, m, 2):
            g = min(f + 1, m - 1)
            c0, c1 = coef_t[f], coef_t[g]
            s0 = s1 = s2 = s3 = t0 = t1 = t2 = t3 = 0.0
            for r in range(total):
                a0, a1, a2, a3 = m0[r], m1[r], m2[r], m3[r]
                e, d = c0[r], c1[r]
                s0 += e * a0
                s1 += e * a1
                s2 += e * a2
                s3 += e * a3
                t0 += d * a0
                t1 += d * a1
                t2 += d * a2
                t3 += d * a3
            s = (s0, s1, s2, s3)
            t = (t0, t1, t2, t3)
            for j in range(k):
                out[b + j, f] = s[j]
                out[b + j, g] = t[j]
    return out


#: what :func:`_kernel` and :func:`_kernel_rows` call: :func:`_monomials`, or (once
#: compiled) the compiled one, inlined
_fill: Any = _monomials


def compiled_rows_kernel() -> Callable[..., FloatArray] | None:
    """The compiled :func:`_kernel_rows` (the stacked states of a batch), or ``None``.

    Looked up once per process (a batch calls it at every sample).
    """
    if not _ROWS:
        _ROWS.append(None if compiled_kernel() is None else jit(_kernel_rows))
    return _ROWS[0]


#: the compiled :func:`_kernel_rows` once looked up (empty: not yet)
_ROWS: list[Callable[..., FloatArray] | None] = []


def compiled_kernel() -> Callable[..., FloatArray] | None:
    """The compiled :func:`_kernel` (:func:`jit`), or ``None`` without numba.

    Fast math lets the dot products be reassociated (summation order differs from numpy's
    at rounding level, about 1e-16 relative).
    """
    global _fill
    fill = jit(_monomials, inline=True)
    if fill is None:  # pragma: no cover - numba is a dependency
        return None
    _fill = fill
    return jit(_kernel)


def evaluate_numpy(x: FloatArray, steps: Steps, coef_t: FloatArray, total: int) -> FloatArray:
    """The same evaluation by numpy, one gather per degree (the reference of the kernel).

    ``steps[k−2] = (parent, counts, start)``: the degree-``k`` monomials at ``start`` are
    ``buf[parent] · x[last]``, and since ``last`` is non-decreasing in colex order,
    ``x[last]`` is ``x.repeat(counts)``.
    """
    buf = np.empty(total)
    n = x.shape[0]
    buf[0] = 1.0
    buf[1 : 1 + n] = x
    for parent, counts, start in steps:
        np.multiply(buf[parent], x.repeat(counts), out=buf[start : start + parent.size])
    return np.asarray(coef_t @ buf)


def monomial_rows(X: FloatArray, steps: Steps, total: int) -> FloatArray:
    """The ``total`` monomials of degree ≤ d at the N rows of ``X`` (N, n), shape (total, N).

    Column b holds the monomials of row b in colex order, degree by degree (degree k from
    degree k − 1: ``buf[parent] · Xᵀ[last]``).  By the prefix property the first
    ``Σ_{j≤d'} N_j`` rows are the monomials of degree ≤ d' < d.
    """
    XT = X.T
    buf = np.empty((total, X.shape[0]))
    buf[0] = 1.0
    buf[1 : 1 + XT.shape[0]] = XT
    for parent, counts, start in steps:
        np.multiply(buf[parent], XT.repeat(counts, axis=0), out=buf[start : start + parent.size])
    return buf


def evaluate_rows(X: FloatArray, steps: Steps, coef_t: FloatArray, total: int) -> FloatArray:
    """:func:`evaluate_numpy` at the N rows of ``X`` (N, n) at once, shape (N, m).

    The monomials of every row are the columns of one (total, N) buffer
    (:func:`monomial_rows`), then one matrix product; O(N · total) memory.
    """
    return np.asarray((coef_t @ monomial_rows(X, steps, total)).T)


#: Polynomials with fewer coefficients than this are evaluated by numpy (a handful of
#: numpy calls, a few µs): the compiled kernel's one-off cost (numba import and cache
#: load, ≈ 1 s CPU per process; ≈ 0.3 s to compile once) is not worth it for them.
KERNEL_MIN_COEFFICIENTS = 4096


@dataclass(frozen=True)
class FastEvaluator:
    """Evaluates a polynomial map with ``coeffs[k]`` of shape ``(N_k, m)`` at one point.

    ``blocks`` are the scaled copies that build the monomials (module docstring) for the
    compiled kernel, ``steps`` the per-degree gathers of :func:`evaluate_numpy`,
    ``coef_t`` the coefficients as one row-major ``(m, Σ_k N_k)`` array.
    """

    n: int
    blocks: NDArray[np.int64]
    steps: Steps
    coef_t: FloatArray
    total: int
    compiled: bool

    @classmethod
    def build(cls, n: int, coeffs: tuple[NDArray[Any], ...]) -> FastEvaluator:
        """Index tables and stacked coefficients for ``coeffs`` (degrees 0..d, ``(N_k, m)``)."""
        bas = basis(n)
        degree = len(coeffs) - 1
        starts = np.cumsum([0] + [bas.size(k) for k in range(degree + 1)]).tolist()
        rows = []
        steps = []
        for k in range(2, degree + 1):
            table = bas._binom_table(n + k, k)
            for last in range(n):
                lo, hi = int(table[last + k - 1, k]), int(table[last + k, k])
                rows.append((starts[k] + lo, hi - lo, starts[k - 1], last))
            parent, last_var = bas.parent_and_last(k)
            steps.append(((parent + starts[k - 1]).astype(np.intp),
                          np.bincount(last_var, minlength=n), int(starts[k])))
        blocks = np.array(rows, dtype=np.int64).reshape(-1, 4)
        coef_t = np.ascontiguousarray(
            np.concatenate([np.asarray(c, dtype=np.float64).reshape(c.shape[0], -1)
                            for c in coeffs], axis=0).T
        )
        return cls(n, blocks, steps, coef_t, int(starts[-1]),
                   coef_t.size >= KERNEL_MIN_COEFFICIENTS)

    def rows(self, X: FloatArray) -> FloatArray:
        """``u(x)`` at the N rows of ``X`` (N, n) (float64, C-contiguous), shape (N, m).

        The compiled kernel four rows at a time (O(total) memory), or :func:`evaluate_rows`.
        """
        kernel = compiled_rows_kernel() if self.compiled else None
        if kernel is None:
            return evaluate_rows(X, self.steps, self.coef_t, self.total)
        return kernel(X, self.blocks, self.coef_t, np.empty((4, self.total)),
                      np.empty((X.shape[0], self.coef_t.shape[0])))

    def __call__(self, x: FloatArray) -> FloatArray:
        """``u(x)`` for one state ``x`` of shape ``(n,)`` (float64, C-contiguous)."""
        kernel = compiled_kernel() if self.compiled else None
        if kernel is None:
            return evaluate_numpy(x, self.steps, self.coef_t, self.total)
        return kernel(x, self.blocks, self.coef_t, np.empty(self.total),
                      np.empty(self.coef_t.shape[0]))
