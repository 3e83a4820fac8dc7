"""Process-global caches are bounded (or owned by an object the user holds)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import fjr_pin as fp
from fjr_pin.hinf.monomials import BASES_KEPT, basis

PKG = Path(fp.__file__).parent


def test_no_unbounded_functools_cache_in_the_package():
    """No ``@cache``, ``@functools.cache`` or ``lru_cache(maxsize=None)`` anywhere."""
    found = []
    for p in sorted(PKG.rglob("*.py")):
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(r"\s*@(functools\.)?cache\b", line) or re.search(
                    r"lru_cache\(\s*(maxsize\s*=\s*)?None", line) or re.match(
                    r"\s*@(functools\.)?lru_cache\s*$", line):
                found.append(f"{p.relative_to(PKG)}:{i}")
    assert found == []


def test_the_shared_monomial_bases_are_bounded_and_rebuilt_equal():
    """Bases of 2 + BASES_KEPT variable counts: at most BASES_KEPT are kept, the oldest
    is dropped, and a rebuilt one gives the same tables (the order is canonical)."""
    first = basis(3).multisets(3).copy()
    for n in range(4, 6 + BASES_KEPT):
        basis(n).multisets(2)
    assert basis.cache_info().currsize == BASES_KEPT
    assert basis.cache_info().maxsize == BASES_KEPT
    again = basis(3)
    np.testing.assert_array_equal(again.multisets(3), first)
    assert again.multisets(3).shape == (10, 3)  # C(3 + 3 - 1, 3) multisets
