r"""Multivariate polynomials in a symmetric (monomial) basis, vectorised for the HJI solver.

Representation
==============
A polynomial map :math:`p:\mathbb R^n\to\mathbb R^{s}` (``s`` any output shape: ``()`` for
a value function, ``(n,)`` for a drift, ``(n, m)`` for an input matrix) is stored as one
dense coefficient array per homogeneous degree ``k``::

    coeffs[k].shape == (N_k, *s),     N_k = C(n + k - 1, k)

The monomials of degree ``k`` are indexed by *sorted multisets* of variable indices
``0 <= i_1 <= ... <= i_k < n`` (``x_{i_1} ... x_{i_k}``), ranked in colexicographic order

.. math::  \operatorname{rank}(i_1,\dots,i_k) = \sum_{j=1}^{k} \binom{i_j + j - 1}{j}.

Why this basis and not the Kronecker one
----------------------------------------
* **Memory.**  The HJI unknowns of degree ``k`` are symmetric tensors; the monomial
  basis stores ``C(n+k-1, k)`` numbers instead of ``n^k`` (31 465 vs 614 656 at n = 28,
  k = 4; 1.1 M vs 4.8 × 10⁸ at k = 6).  Every array in the solver is a factor ``≈ k!``
  smaller, which is what lets degree 5 of a 7-joint arm fit in a few GB.
* **Products are matrix products.**  A bilinear contraction of two homogeneous parts,
  ``Σ_s P_s(x) Q_s(x)``, is one BLAS matrix product ``(N_a × s) @ (s × N_b)`` followed by a
  segmented sum over a cached index table ``α + β → γ`` (``np.add.reduceat``).
* **Evaluation is cheap.**  The degree-``k`` monomials at a point follow from the
  degree-``k-1`` ones by one multiplication each (every monomial has a *parent* and a
  *last variable*), so ``feedback(x)`` costs ``Σ_k N_k`` multiplications and one
  matrix-vector product.
* **Triangular structure survives.**  Under a change of variables to Schur coordinates
  the Lyapunov-type operator ``V ↦ ∇V · T y`` (T upper triangular) maps a monomial only to
  monomials of higher *level* ``Σ_j i_j`` (see :mod:`fjr_pin.hji`), so the degree-``k``
  HJI equation is solved by forward substitution over levels, the symmetric-basis
  equivalent of the N-way Bartels–Stewart recursion.
* **Prefix property.**  Colex order lists first all monomials in the first ``m``
  variables, so a polynomial in fewer variables embeds as a prefix.

Coefficients are stored exactly as the polynomial is written
(``p(x) = Σ_α c_α x^α``), not as symmetric-tensor entries.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import as_count
from fjr_pin.exceptions import ArgumentError, DimensionError, SolverError
from fjr_pin.hinf.monomials import IndexArray, MonomialBasis, basis, n_monomials
from fjr_pin.hinf.trikernels import large_kernel

#: evaluations at up to this many points avoid BLAS (see ``Polynomial.__call__``)
_FEW_POINTS = 8
#: Evaluation works on chunks of points holding at most this many monomial values
#: (8 MiB of float64): memory O(points × outputs), never O(points × monomials).
CHUNK_MONOMIALS = 1 << 20

__all__ = [
    "IndexArray",
    "MonomialBasis",
    "Polynomial",
    "basis",
    "n_monomials",
]


def hom_product(
    n: int, a: int, ca: NDArray[Any], b: int, cb: NDArray[Any]
) -> NDArray[Any]:
    r"""Contracted product of two homogeneous parts.

    ``ca`` has shape ``(N_a, r, s)`` and ``cb`` ``(N_b, s, t)``; the result, shape
    ``(N_{a+b}, r, t)``, holds the coefficients of :math:`\sum_s P_{rs}(x) Q_{st}(x)`.
    Cost: one ``(N_a r × s) @ (s × N_b t)`` matrix product and a segmented sum.
    """
    bas = basis(n)
    na, r, s = ca.shape
    nb, s2, t = cb.shape
    if s != s2:
        raise DimensionError(f"contracted axes differ: {s} vs {s2}")
    # (N_a, r, s) x (N_b, s, t) -> (N_a, N_b, r, t), or (N_b, N_a, r, t) when a < b: the
    # product table is stored (and contiguous) for the larger degree first, so a transposed
    # table is never copied (the copy of a 15 M-entry table at n = 96 was one pass per call)
    hi, lo = (b, a) if a < b else (a, b)
    if r == 1 and t == 1:
        # one output: the product in the table's order straight from the GEMM (no
        # transposed copy of the N_a·N_b products)
        first, second = (cb[:, :, 0], ca[:, 0, :]) if a < b else (ca[:, 0, :], cb[:, :, 0])
        prod = (first @ second.T).reshape(na * nb, 1)
    else:
        left = ca.reshape(na * r, s)
        right = cb.transpose(1, 0, 2).reshape(s, nb * t)
        prod4 = (left @ right).reshape(na, r, nb, t)
        perm = (2, 0, 1, 3) if a < b else (0, 2, 1, 3)
        prod = prod4.transpose(perm).reshape(na * nb, r * t)
    if lo == 0:
        # the table is a bijection
        table = bas.mul_table(hi, lo).ravel()
        out = np.empty((bas.size(a + b), r * t), dtype=prod.dtype)
        out[table] = prod
    elif r * t <= 4:
        # a few columns: bincount over the product table, no sorted copy (cheapest, measured)
        table = bas.mul_table(hi, lo).ravel()
        size = bas.size(a + b)
        cols = []
        for col in range(r * t):
            w = prod[:, col]
            if np.iscomplexobj(w):
                re, im = np.bincount(table, w.real, size), np.bincount(table, w.imag, size)
                cols.append(re + 1j * im)
            else:
                cols.append(np.bincount(table, w, size))
        out = cols[0][:, None] if len(cols) == 1 else np.stack(cols, axis=1)  # no copy of one
    else:
        out = bas.product_matrix(hi, lo) @ prod
    return out.reshape(-1, r, t)


#: A factor of :func:`hom_product_rows` is compressed when at most this fraction of its
#: monomials has a nonzero coefficient
SPARSE_ROWS = 0.5


def sparse_rows(c: NDArray[Any]) -> NDArray[np.intp] | None:
    """Monomials (rows) of ``c`` with a nonzero coefficient, or ``None`` if they are many.

    ``None`` when more than :data:`SPARSE_ROWS` of the rows are nonzero (then the dense
    product is cheaper).  The Taylor systems of robots are sparse this way: at n = 96 the
    drift's cubic part has 17 000 nonzero rows of 152 096.
    """
    nz = np.flatnonzero(np.any(c.reshape(c.shape[0], -1) != 0, axis=1))
    return nz if nz.size <= SPARSE_ROWS * c.shape[0] else None


def hom_product_rows(
    n: int, a: int, left: NDArray[Any], b: int, right: NDArray[Any], rows: NDArray[np.intp]
) -> NDArray[Any]:
    r""":func:`hom_product` with a factor given by its nonzero rows only.

    ``left`` ``(N_a, s)`` (all monomials of degree ``a``), ``right`` ``(R, s, t)`` the rows
    ``rows`` of a degree-``b`` part (the others zero); returns the ``(N_{a+b}, t)``
    coefficients of :math:`\sum_s L_s(x) R_{st}(x)`.  Work ``N_a·R·s`` instead of
    ``N_a·N_b·s``: the products of the zero rows are never formed (same sum otherwise).
    """
    bas = basis(n)
    na, s = left.shape
    nr, s2, t = right.shape
    if s != s2 or nr != rows.size:
        raise DimensionError(f"factor shapes do not match: {left.shape}, {right.shape}, "
                             f"{rows.size} rows")
    prod = (left @ right.transpose(1, 0, 2).reshape(s, nr * t)).reshape(na * nr, t)
    # the targets α + β for all α and the given β, in the order of `prod` (α-major)
    table = (bas.mul_table(a, b)[:, rows] if a >= b else bas.mul_table(b, a)[rows].T).ravel()
    size = bas.size(a + b)
    if t == 1:
        return np.bincount(table, prod[:, 0], size)[:, None]
    import scipy.sparse as sps

    summation = sps.csr_matrix((np.ones(table.size), (table, np.arange(table.size))),
                               shape=(size, table.size))
    return np.asarray(summation @ prod)


def hom_product_sparse(
    n: int, a: int, left: NDArray[Any], b: int, right: NDArray[Any], *, dense: bool = True
) -> NDArray[Any] | None:
    """Coefficients ``(N_{a+b}, t)`` of ``Σ_s L_s(x) R_st(x)`` (``L`` (N_a, s), ``R`` (N_b, s, t)).

    By :func:`hom_product_rows` when ``right`` has few nonzero monomials
    (:func:`sparse_rows`), else by :func:`hom_product` — or ``None`` if ``dense=False``
    (the caller then stacks the term with others into one dense product).
    """
    rows = sparse_rows(right) if a >= 1 and b >= 1 else None
    if rows is not None:
        return hom_product_rows(n, a, left, b, right[rows], rows)
    return hom_product(n, a, left[:, None, :], b, right)[:, 0, :] if dense else None


def mul_by_variables(n: int, k: int, g: NDArray[Any]) -> NDArray[Any]:
    r"""Coefficients of :math:`\sum_j x_j\, g_j(x)` for homogeneous ``g`` of degree ``k``.

    ``g`` has shape ``(N_k, r, n)`` (last axis: the index ``j``); the result has shape
    ``(N_{k+1}, r)``.  Cost ``N_k · n · r`` (a sparse summation, no matrix product).
    """
    nk, r, nj = g.shape
    if nj != n:
        raise DimensionError(f"last axis must have length {n}, has {nj}")
    flat = g.transpose(2, 0, 1).reshape(n * nk, r)
    if k == 0:
        return flat.copy()
    return _sum_times_variables(n, k, flat)


def substitute_homogeneous(n: int, k: int, c: NDArray[Any], u: NDArray[Any]) -> NDArray[Any]:
    r"""Coefficients of :math:`y \mapsto p(U y)` for a homogeneous ``p`` of degree ``k``.

    ``c`` has shape ``(N_k, f)`` (``f`` outputs), ``u`` shape ``(n, n')``; the result has
    shape ``(N'_k, f)`` in the ``n'`` variables ``y``.  A chain of partially symmetric
    mode products: with the symmetric tensor :math:`T[i_1..i_k] = c_\beta\,\beta!/k!` of
    ``p``, the arrays

    .. math:: S_d[a, b] = \sum_{i_1..i_d} U_{i_1a_1}\cdots U_{i_da_d}\,T[i_1..i_d, b]

    are symmetric in the ``d`` new indices ``a`` (rows: the degree-``d`` monomials in ``y``)
    and in the ``k − d`` old ones ``b`` (columns: degree ``k − d`` in ``x``), so each is
    stored once per pair of sorted multisets.  One step peels off the *smallest* new index
    ``c = min(a')``:

    .. math:: S_{d+1}[\{c\}\cup a, b'] = \sum_i U_{ic}\, S_d[a, b' + e_i],
              \qquad c \le \min a,

    and in colex order the rows ``{c} ∪ a``, ``c = 0..min a``, of one ``a`` are contiguous,
    in the order of the ``a``: a step is, for each group of rows ``a`` with the same
    ``min a``, one gather ``S_d[a, b' + e_i]`` (index ``varmul(k−d−1)ᵀ``; compiled for large
    degrees, :func:`fjr_pin.hinf.trikernels.take_last`) and one batched GEMM by
    :math:`U_{:, :\min a + 1}^T`.  The last step is a single GEMM ``S_{k−1} U`` whose
    entries ``c ≤ min a`` are, row by row, the result in colex order; finally
    :math:`c'_\alpha = S_k[\alpha]\,/\alpha!` (the ``k!`` cancels).  Work
    :math:`\sum_{d<k} n\,N'_{d+1} N_{k-d-1}` multiply-adds per output — every product
    computed once per pair of multisets, about half the work of differentiating
    :math:`p(Uy)` monomial by monomial — no sparse sums, storage
    :math:`\max_d N'_d N_{k-d}` plus one gather of at most :data:`SUBSTITUTE_CHUNK`
    entries; never an :math:`n^k` tensor.  Real ``c`` and ``U`` stay real.
    """
    n2 = u.shape[1]
    dtype = np.result_type(c.dtype, u.dtype)
    if k == 0:
        return c.astype(dtype)
    bx, by = basis(n), basis(n2)
    flat = c.shape[1]
    ut = np.ascontiguousarray(u.T.astype(dtype, copy=False))  # (n', n)
    s = (c * _factorials(bx, k)[:, None]).astype(dtype, copy=False)[None]  # (1, N_k, f)
    mins = np.array([n2 - 1])
    for d in range(k - 1):
        vm_t = bx.varmul_t(k - d - 1)  # (n, N_m): index of b' + e_i in degree m + 1
        nm = vm_t.shape[1]
        gather = (large_kernel("take_last", bx.size(k)) if flat == 1 and dtype == np.float64
                  else None)
        counts = mins + 1
        off = np.cumsum(counts) - counts
        new = np.empty((int(counts.sum()) if d else 0, nm, flat), dtype=dtype)
        order = np.argsort(mins, kind="stable")
        cuts = np.flatnonzero(np.diff(mins[order])) + 1
        step = max(1, SUBSTITUTE_CHUNK // (n * nm * flat))
        for grp in np.split(order, cuts):
            top = int(mins[grp[0]]) + 1
            for lo in range(0, grp.size, step):
                rows = grp[lo : lo + step]
                if gather is not None:
                    g = gather(s[rows, :, 0][:, None], vm_t, np.empty((rows.size, 1, n, nm)))
                else:
                    g = np.take(s[rows], vm_t, axis=1)  # (rows, n, N_m, f)
                g = g.reshape(rows.size, n, nm * flat)
                if d == 0:
                    new = np.matmul(ut[:top], g).reshape(top, nm, flat)
                elif nm * flat >= DIRECT_COLUMNS:
                    # long rows: each GEMM writes its rows {c} ∪ a, c ≤ min a, in place (they
                    # are contiguous in colex order), no product buffer and no scatter pass
                    for i, o in enumerate(off[rows].tolist()):
                        np.matmul(ut[:top], g[i], out=new[o : o + top].reshape(top, nm * flat))
                else:
                    res = np.matmul(ut[:top], g)
                    tgt = (off[rows][:, None] + np.arange(top)).ravel()
                    new[tgt] = res.reshape(-1, nm, flat)
        s = new
        mins = by.multisets(d + 1)[:, 0]
    # last step: S_k[{c} ∪ a] = Σ_i U_ic S_{k−1}[a, i] for c ≤ min a (row-major = colex)
    rows_f = s.transpose(0, 2, 1).reshape(-1, n)  # (N'_{k−1}·f, n), a view when f = 1
    full = (rows_f @ u.astype(dtype, copy=False)).reshape(s.shape[0], flat, n2).transpose(0, 2, 1)
    keep = np.arange(n2)[None, :] <= mins[:, None]
    out: NDArray[Any] = full[keep]
    out /= _factorials(by, k)[:, None]
    return out


#: Largest gather (entries) of one step of :func:`substitute_homogeneous` (32 MiB of float64).
SUBSTITUTE_CHUNK = 1 << 22
#: Rows of a step of :func:`substitute_homogeneous` at least this long are written by their
#: GEMM in place (one call per row); shorter ones are batched and scattered
DIRECT_COLUMNS = 2048


def _factorials(bas: MonomialBasis, k: int) -> NDArray[np.float64]:
    """``α!`` of the degree-``k`` monomials (:meth:`MonomialBasis.factorials`, cached)."""
    return cast(NDArray[np.float64], bas.cached(("factorials", k), lambda: bas.factorials(k)))


def _sum_times_variables(n: int, k: int, rows: NDArray[Any]) -> NDArray[Any]:
    """Multiply flattened rows by the variables and sum them.

    Like :func:`mul_by_variables` with the input already flattened to rows ``(j, γ)``:
    ``rows`` has shape ``(n · N_k, r)`` (row ``j·N_k + γ`` holds ``g_j``'s coefficient of
    monomial ``γ``; this ``j``-major order is what a GEMM by ``Uᵀ`` produces, so
    :func:`substitute_homogeneous` needs no transposed copy).  Uses a cached sparse
    summation matrix.
    """
    if k == 0:
        return rows
    bas = basis(n)

    def build() -> Any:
        import scipy.sparse as sps

        target = bas.varmul(k).T.ravel()  # row j·N_k + γ → γ + e_j
        return sps.csr_matrix(
            (np.ones(target.size), (target, np.arange(target.size))),
            shape=(bas.size(k + 1), target.size),
        )

    return cast(NDArray[Any], bas.cached(("sum_times_variables", k), build) @ rows)


@dataclass(frozen=True, eq=False)
class Polynomial:
    r"""A polynomial map :math:`p:\mathbb R^n\to\mathbb R^{shape}` in the monomial basis.

    Parameters
    ----------
    n_vars : int
        Number of variables ``n``.
    shape : tuple of int
        Output shape, ``()`` for a scalar polynomial.
    coeffs : sequence of arrays
        ``coeffs[k]`` has shape ``(N_k, *shape)`` with ``N_k = C(n+k-1, k)``; the list
        length minus one is the (stored) degree.

    Instances are immutable: the coefficient arrays are made read-only.
    """

    n_vars: int
    shape: tuple[int, ...]
    coeffs: tuple[NDArray[Any], ...] = field(repr=False)

    def __post_init__(self) -> None:
        self._check_and_freeze(copy=True)

    @classmethod
    def adopt(cls, n_vars: int, shape: tuple[int, ...],
              coeffs: Sequence[NDArray[Any]]) -> Polynomial:
        """A polynomial over arrays the caller hands over, not copied.

        Checked as the constructor checks them and made read-only, but not copied: for
        arrays built for it (e.g. by the solver); the caller must not write to them.
        """
        self = object.__new__(cls)
        object.__setattr__(self, "n_vars", n_vars)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "coeffs", tuple(coeffs))
        self._check_and_freeze(copy=False)
        return self

    def _check_and_freeze(self, copy: bool) -> None:
        object.__setattr__(self, "n_vars", as_count(self.n_vars, "n_vars"))
        try:
            shape = tuple(operator.index(v) for v in self.shape)
        except TypeError:
            shape = (-1,)
        if not all(v >= 0 for v in shape) or any(isinstance(v, bool) for v in self.shape):
            raise ArgumentError(f"`shape` must be a tuple of sizes >= 0, got {self.shape!r:.60}")
        object.__setattr__(self, "shape", shape)
        if not isinstance(self.coeffs, (tuple, list)):
            raise ArgumentError(f"`coeffs` must be a sequence of arrays (one per degree), got "
                                f"{type(self.coeffs).__name__}")
        bas = basis(self.n_vars)
        cs = []
        for k, c in enumerate(self.coeffs):
            arr = np.array(c, copy=True) if copy else np.asarray(c)
            if arr.dtype.kind not in "fcbiu":
                raise ArgumentError(f"`coeffs[{k}]` must be an array of numbers, got "
                                    f"{type(c).__name__}")
            if arr.dtype.kind not in "fc":
                arr = arr.astype(float)
            want = (bas.size(k), *self.shape)
            if arr.shape != want:
                raise DimensionError(
                    f"coefficients of degree {k} must have shape {want} but have {arr.shape}"
                )
            arr.setflags(write=False)
            cs.append(arr)
        if not cs:
            z = np.zeros((1, *self.shape))
            z.setflags(write=False)
            cs.append(z)
        object.__setattr__(self, "coeffs", tuple(cs))
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))

    # ---------------------------------------------------------- constructors
    @classmethod
    def zeros(
        cls, n_vars: int, shape: tuple[int, ...], degree: int, dtype: Any = float
    ) -> Polynomial:
        """The zero polynomial with coefficients stored through ``degree``."""
        bas = basis(n_vars)
        return cls(
            n_vars, shape, tuple(np.zeros((bas.size(k), *shape), dtype) for k in range(degree + 1))
        )

    @classmethod
    def linear(cls, matrix: ArrayLike) -> Polynomial:
        """The linear map ``x ↦ A x`` for ``A`` of shape ``(r, n)`` (output shape ``(r,)``)."""
        a = np.atleast_2d(np.asarray(matrix, dtype=float))
        r, n = a.shape
        return cls(n, (r,), (np.zeros((1, r)), a.T.copy()))

    @classmethod
    def constant(cls, n_vars: int, value: ArrayLike) -> Polynomial:
        """A constant map with the shape of ``value``."""
        v = np.asarray(value, dtype=float)
        return cls(n_vars, v.shape, (v[None, ...],))

    @classmethod
    def from_terms(
        cls,
        n_vars: int,
        shape: tuple[int, ...],
        terms: Sequence[tuple[Sequence[int], tuple[int, ...], float]],
        degree: int | None = None,
    ) -> Polynomial:
        """Build from ``(exponent vector, output index, coefficient)`` triples."""
        bas = basis(n_vars)
        dmax = max((int(sum(e)) for e, _, _ in terms), default=0)
        deg = dmax if degree is None else degree
        cs = [np.zeros((bas.size(k), *shape)) for k in range(deg + 1)]
        for e, idx, c in terms:
            k = int(sum(e))
            if k > deg:
                continue
            r = int(bas.index_of(np.asarray(e)[None, :])[0])
            cs[k][(r, *idx)] += c
        return cls(n_vars, shape, tuple(cs))

    # ------------------------------------------------------------ properties
    @property
    def degree(self) -> int:
        """Stored degree (highest ``k`` with a coefficient array, zero or not)."""
        return len(self.coeffs) - 1

    @property
    def dtype(self) -> np.dtype[Any]:
        """The common dtype of the coefficient arrays."""
        return np.result_type(*self.coeffs)

    def effective_degree(self, tol: float = 0.0) -> int:
        """Highest degree with a coefficient of magnitude > ``tol`` (-1 for zero)."""
        for k in range(self.degree, -1, -1):
            if np.any(np.abs(self.coeffs[k]) > tol):
                return k
        return -1

    def homogeneous(self, k: int) -> NDArray[Any]:
        """Coefficients of degree ``k`` (zeros if not stored), shape ``(N_k, *shape)``."""
        if 0 <= k <= self.degree:
            return self.coeffs[k]
        return np.zeros((basis(self.n_vars).size(k), *self.shape), dtype=self.dtype)

    # -------------------------------------------------------------- algebra
    def truncate(self, degree: int) -> Polynomial:
        """Drop every term of degree > ``degree`` (pads with zeros if needed)."""
        return Polynomial(
            self.n_vars, self.shape, tuple(self.homogeneous(k) for k in range(degree + 1))
        )

    def drop_below(self, degree: int) -> Polynomial:
        """Zero every term of degree < ``degree``."""
        cs = [
            c if k >= degree else np.zeros_like(c) for k, c in enumerate(self.coeffs)
        ]
        return Polynomial(self.n_vars, self.shape, tuple(cs))

    def _binary(self, other: Polynomial, op: Callable[[Any, Any], Any]) -> Polynomial:
        if not isinstance(other, Polynomial):
            return NotImplemented
        if other.n_vars != self.n_vars or other.shape != self.shape:
            raise DimensionError(
                f"cannot combine polynomials in {self.n_vars} vars with shape {self.shape} "
                f"and {other.n_vars} vars with shape {other.shape}"
            )
        d = max(self.degree, other.degree)
        return Polynomial(
            self.n_vars,
            self.shape,
            tuple(op(self.homogeneous(k), other.homogeneous(k)) for k in range(d + 1)),
        )

    def __add__(self, other: Polynomial) -> Polynomial:
        return self._binary(other, np.add)

    def __sub__(self, other: Polynomial) -> Polynomial:
        return self._binary(other, np.subtract)

    def __neg__(self) -> Polynomial:
        return self.scale(-1.0)

    def scale(self, factor: complex) -> Polynomial:
        """Multiply every coefficient by a scalar."""
        return Polynomial(self.n_vars, self.shape, tuple(factor * c for c in self.coeffs))

    def __mul__(self, factor: float) -> Polynomial:
        return self.scale(factor)

    __rmul__ = __mul__

    def map_output(self, fn: Callable[[NDArray[Any]], NDArray[Any]]) -> Polynomial:
        """Apply a linear map ``fn`` to the output axes of every coefficient.

        ``fn`` receives an array of shape ``(N_k, *shape)`` and returns ``(N_k, *new_shape)``.
        """
        cs = tuple(fn(c) for c in self.coeffs)
        return Polynomial(self.n_vars, cs[0].shape[1:], cs)

    def left_matmul(self, matrix: ArrayLike) -> Polynomial:
        """``x ↦ M p(x)`` for a constant matrix ``M`` acting on the first output axis."""
        m = np.asarray(matrix)
        return self.map_output(lambda c: np.einsum("ij,kj...->ki...", m, c))

    def transpose_output(self) -> Polynomial:
        """Swap the two output axes of a matrix-valued polynomial."""
        return self.map_output(lambda c: c.transpose(0, 2, 1))

    def contract(self, other: Polynomial, degree: int | None = None) -> Polynomial:
        r"""Pointwise product :math:`(P Q)(x) = P(x) Q(x)` over one axis, truncated at ``degree``.

        ``P`` has shape ``(r, s)`` or ``(s,)`` and ``Q`` has shape ``(s, t)`` or ``(s,)``;
        a vector operand contributes no output axis, so two vectors give the scalar
        :math:`P\cdot Q`.  For a scalar factor use :meth:`times`.
        """
        if other.n_vars != self.n_vars:
            raise DimensionError("polynomials in different numbers of variables")
        ps, qs = self.shape, other.shape
        if len(ps) not in (1, 2) or len(qs) not in (1, 2) or ps[-1] != qs[0]:
            raise DimensionError(
                f"cannot contract a polynomial of shape {ps} with one of shape {qs}"
            )
        pa = (1, ps[0]) if len(ps) == 1 else ps
        qa = (qs[0], 1) if len(qs) == 1 else qs
        out_shape = ps[:-1] + qs[1:]
        return self._pair_products(other, pa, qa, out_shape, degree)

    def times(self, other: Polynomial, degree: int | None = None) -> Polynomial:
        """``x ↦ s(x) p(x)`` for a scalar polynomial ``other`` (or ``self`` scalar)."""
        s, q = (other, self) if other.shape == () else (self, other)
        if s.shape != ():
            raise DimensionError("times() needs one scalar polynomial")
        flat = int(np.prod(q.shape))
        return s._pair_products(q, (1, 1), (1, flat), q.shape, degree, flatten_right=True)

    def _pair_products(
        self,
        other: Polynomial,
        pa: tuple[int, ...],
        qa: tuple[int, ...],
        out_shape: tuple[int, ...],
        degree: int | None,
        flatten_right: bool = False,
    ) -> Polynomial:
        n = self.n_vars
        bas = basis(n)
        dmax = self.degree + other.degree if degree is None else degree
        dtype = np.result_type(self.dtype, other.dtype)
        out = [np.zeros((bas.size(k), pa[0], qa[1]), dtype) for k in range(dmax + 1)]
        for a, ca in enumerate(self.coeffs):
            if a > dmax or not np.any(ca):
                continue
            for b, cb in enumerate(other.coeffs):
                if a + b > dmax or not np.any(cb):
                    continue
                out[a + b] += hom_product(n, a, ca.reshape(-1, *pa), b, cb.reshape(-1, *qa))
        return Polynomial(n, out_shape, tuple(o.reshape(-1, *out_shape) for o in out))

    def jacobian(self) -> Polynomial:
        """Derivative ``∂p/∂x``; output shape ``(*shape, n)``, degree one lower."""
        n = self.n_vars
        bas = basis(n)
        cs = []
        for k in range(self.degree):
            c = self.coeffs[k + 1]  # degree k+1
            vm = bas.varmul(k)  # (N_k, n) -> index in degree k+1
            factor = bas.exponents(k).astype(float) + 1.0  # exponent of x_i in x^β x_i
            g = c[vm]  # (N_k, n, *shape)
            g = g * factor.reshape(factor.shape + (1,) * len(self.shape))
            cs.append(np.moveaxis(g, 1, -1))
        if not cs:
            cs.append(np.zeros((1, *self.shape, n), dtype=self.dtype))
        return Polynomial(n, (*self.shape, n), tuple(cs))

    gradient = jacobian

    # ----------------------------------------------------------- evaluation
    def __call__(self, x: ArrayLike) -> NDArray[Any]:
        """Evaluate at ``x`` of shape ``(n,)`` → ``shape`` or ``(N, n)`` → ``(N, *shape)``."""
        arr = np.asarray(x)
        single = arr.ndim == 1
        pts = arr[None, :] if single else arr
        if pts.ndim != 2 or pts.shape[1] != self.n_vars:
            raise DimensionError(
                f"`x` must have shape ({self.n_vars},) or (N, {self.n_vars}) "
                f"but has shape {arr.shape}"
            )
        chunk = self.chunk_size()
        if pts.shape[0] > chunk:
            dtype = np.result_type(pts.dtype, *(c.dtype for c in self.coeffs))
            res = np.empty((pts.shape[0], *self.shape), dtype=dtype)
            for s in range(0, pts.shape[0], chunk):
                res[s : s + chunk] = self._evaluate(pts[s : s + chunk])
        else:
            res = self._evaluate(pts)
        return res[0] if single else res

    evaluate = __call__

    def chunk_size(self) -> int:
        """Points per evaluation chunk: ``CHUNK_MONOMIALS`` / (monomials through the degree)."""
        total = sum(n_monomials(self.n_vars, k) for k in range(self.degree + 1))
        return max(1, CHUNK_MONOMIALS // max(total, 1))

    def _evaluate(self, pts: NDArray[Any]) -> NDArray[Any]:
        mons = basis(self.n_vars).monomials(pts, self.degree)
        flat = int(np.prod(self.shape))
        if pts.shape[0] <= _FEW_POINTS:
            # a few points: matrix-vector work, where a multithreaded BLAS can be slower
            # than a plain loop by orders of magnitude on a busy machine (measured)
            out = sum(
                np.einsum("nk,kf->nf", m, c.reshape(c.shape[0], flat))
                for m, c in zip(mons, self.coeffs, strict=True)
            )
        else:
            out = sum(
                m @ c.reshape(c.shape[0], flat) for m, c in zip(mons, self.coeffs, strict=True)
            )
        return np.asarray(out).reshape(pts.shape[0], *self.shape)

    # --------------------------------------------------------- conversions
    def substitute_linear(self, matrix: ArrayLike) -> Polynomial:
        r"""The polynomial :math:`y \mapsto p(U y)` for a matrix ``U`` of shape ``(n, n')``.

        Works degree by degree, each a chain of partially symmetric mode products
        (:func:`substitute_homogeneous`); peak storage ``max_d N'_d N_{k-d}`` rather than
        ``n^k``.
        """
        u = np.asarray(matrix)
        if u.ndim != 2 or u.shape[0] != self.n_vars:
            raise DimensionError(
                f"`matrix` must have {self.n_vars} rows (one per variable), has shape {u.shape}"
            )
        flat = int(np.prod(self.shape))
        out = [
            substitute_homogeneous(self.n_vars, k, c.reshape(c.shape[0], flat), u)
            for k, c in enumerate(self.coeffs)
        ]
        return Polynomial(
            u.shape[1], self.shape, tuple(o.reshape(-1, *self.shape) for o in out)
        )

    def real(self, *, tol: float | None = None) -> Polynomial:
        """Real part; with ``tol`` checks that the imaginary part is below it."""
        if tol is not None:
            worst = max(float(np.max(np.abs(c.imag), initial=0.0)) for c in self.coeffs)
            scale = max(float(np.max(np.abs(c), initial=0.0)) for c in self.coeffs)
            if worst > tol * max(scale, 1.0):
                raise SolverError(f"imaginary part {worst:.3g} exceeds tolerance")
        return Polynomial(self.n_vars, self.shape, tuple(np.real(c).copy() for c in self.coeffs))

    def to_sympy(self, symbols: Sequence[Any]) -> Any:
        """Return a sympy expression (scalar) or ``sympy.Array`` of the polynomial."""
        import sympy as sp

        bas = basis(self.n_vars)
        flat = int(np.prod(self.shape))
        exprs = [sp.Integer(0)] * flat
        for k, c in enumerate(self.coeffs):
            e = bas.exponents(k)
            c2 = c.reshape(c.shape[0], flat)
            for r in np.flatnonzero(np.any(c2 != 0, axis=1)):
                mon = sp.Mul(*[s**int(p) for s, p in zip(symbols, e[r], strict=True) if p])
                for j in range(flat):
                    if c2[r, j] != 0:
                        exprs[j] += c2[r, j] * mon
        if self.shape == ():
            return exprs[0]
        return sp.Array(exprs).reshape(*self.shape)

    @classmethod
    def from_sympy(
        cls,
        exprs: Any,
        symbols: Sequence[Any],
        degree: int,
        *,
        point: Sequence[float] | None = None,
    ) -> Polynomial:
        """Build the exact Taylor polynomial of sympy expressions.

        Exact Taylor polynomial through ``degree`` at ``point`` (default 0) of sympy
        expressions (scalar, list, or matrix) in ``symbols``.
        """
        import sympy as sp

        from fjr_pin.hinf.polyparse import parse_polynomial, terms_to_sympy

        syms = list(symbols)
        n = len(syms)
        names = [str(s) for s in syms]

        def parsed(text: str, what: str) -> Any:  # never sympify: text is data
            terms = parse_polynomial(text, names, max_degree=int(degree), what=what,
                                     truncate=True)
            return terms_to_sympy(terms, syms)

        def convert(e: Any, where: str) -> Any:
            if isinstance(e, str):
                return parsed(e, f"the expression{where}")
            if isinstance(e, (list, tuple)):
                return [convert(v, f"{where}[{i}]") for i, v in enumerate(e)]
            return e

        exprs = convert(exprs, "")
        arr = sp.Array(exprs) if not isinstance(exprs, sp.Expr) else None
        shape: tuple[int, ...] = () if arr is None else tuple(arr.shape)
        # convert() has replaced every string by a parsed expression; no text is left
        one = sp.sympify(exprs, strict=True) if arr is None else None  # safe: no text here
        flat_exprs = [one] if arr is None else list(sp.flatten(arr))
        bas = basis(n)
        cs = [np.zeros((bas.size(k), max(len(flat_exprs), 1))) for k in range(degree + 1)]
        t = sp.Symbol("_fjr_t")
        shift = {s: s + p for s, p in zip(syms, point or [0.0] * n, strict=True)}
        for j, e in enumerate(flat_exprs):
            e = sp.sympify(e, strict=True)  # safe: e is a sympy object or number, not text
            if point is not None:
                e = e.xreplace(shift)
            poly = _as_poly(e, syms)
            if poly is None:
                scaled = e.xreplace({s: t * s for s in syms})
                ser = sp.series(scaled, t, 0, degree + 1).removeO()
                poly = sp.Poly(sp.expand(ser.subs(t, 1)), *syms)
            for mon, coeff in poly.terms():
                k = sum(mon)
                if k <= degree:
                    r = int(bas.index_of(np.asarray(mon)[None, :])[0])
                    cs[k][r, j] += float(coeff)
        return cls(n, shape, tuple(c.reshape(-1, *shape) for c in cs))

    def nbytes(self) -> int:
        """Memory held by the coefficients, in bytes."""
        return int(sum(c.nbytes for c in self.coeffs))


def _as_poly(expr: Any, syms: Sequence[Any]) -> Any:
    import sympy as sp

    try:
        p = sp.Poly(sp.expand(expr), *syms)
    except sp.PolynomialError:
        return None
    if any(not c.is_number for c in p.coeffs()):
        return None
    return p
