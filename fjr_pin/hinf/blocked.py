r"""Cache-blocked sums of pairwise products of two homogeneous parts (one output).

:func:`~fjr_pin.hinf.polynomials.hom_product` sums the products :math:`L_\alpha R_\beta`
(one GEMM) onto the monomials :math:`\alpha + \beta` through the table
``mul_table(a, b)``.  Summed in one pass over all pairs, the targets are spread over the
whole degree-``a + b`` array: once it no longer fits in the cache (n = 128, degree 4:
94 MB), every addition is a cache miss.  In colex order the degree-``d`` monomials whose
largest variable is ``v`` are one contiguous block, and the largest variable of
:math:`\alpha + \beta` is the larger of those of α and β.  So the pairs are taken ``v`` by
``v`` — α in block ``v`` with β up to block ``v``, and α before block ``v`` with β in block
``v`` — two GEMMs whose products all land in the block ``v`` of the result, a range of at
most :math:`N_{a+b-1}` entries that stays in the cache.  The same products and sums as the
one-pass version, in another order (rounding-level differences); the table's rows are read
in sequence, a block at a time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin.hinf.monomials import MonomialBasis

__all__ = ["BLOCKED_MIN_TARGETS", "blocked_product_sum"]

#: Results with at least this many monomials (16 MiB) are summed block by block (below, the
#: one-pass sum's targets fit in the cache and it is cheaper)
BLOCKED_MIN_TARGETS = 1 << 21

def _first(n_vars: int, d: int, v: int) -> int:
    """Colex rank of the first degree-``d`` monomial whose largest variable is ``v``."""
    return math.comb(v + d - 1, d) if d > 0 else 0


def _blocks(n: int, a: int, b: int) -> list[tuple[int, int, int, int, int, int]]:
    """Per largest variable ``v``: the row, column and target ranges (module docstring)."""
    out = []
    for v in range(n):
        out.append((_first(n, a, v), _first(n, a, v + 1), _first(n, b, v), _first(n, b, v + 1),
                    _first(n, a + b, v), _first(n, a + b, v + 1)))
    return out


def blocked_product_sum(bas: MonomialBasis, a: int, left: NDArray[Any], b: int,
                        right: NDArray[Any]) -> NDArray[Any]:
    r"""Coefficients ``(N_{a+b},)`` of :math:`\sum_s L_s(x) R_s(x)` (module docstring).

    ``left`` ``(N_a, s)`` and ``right`` ``(N_b, s)`` real, ``a, b ≥ 1``.
    """
    out = np.empty(bas.size(a + b), dtype=np.result_type(left.dtype, right.dtype))
    table = bas.mul_table(a, b)
    for a0, a1, b0, b1, c0, c1 in _blocks(bas.n, a, b):
        size = c1 - c0
        t1 = table[a0:a1, :b1] - c0  # a contiguous local copy (its entries: 0 … size − 1)
        acc = np.bincount(t1.ravel(), (left[a0:a1] @ right[:b1].T).ravel(), size)
        if a0 > 0 and b1 > b0:
            t2 = table[:a0, b0:b1] - c0
            acc += np.bincount(t2.ravel(), (left[:a0] @ right[b0:b1].T).ravel(), size)
        out[c0:c1] = acc
    return out
