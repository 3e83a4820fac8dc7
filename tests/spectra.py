"""Comparison of unordered complex values (spectra) without depending on rounding order.

Sorting eigenvalues puts a conjugate pair, or two values whose real parts differ by
round-off, in an order decided by the last bit, so two correct spectra can disagree
element by element.  Every test that compares spectra goes through
:func:`assert_same_spectrum`, which matches the two sets by a minimum-cost assignment on
their distances (scipy's Hungarian algorithm) and then compares the matched pairs.
``tests/test_spectra.py`` checks this helper, and a rule in that file fails the suite if a
test sorts complex values itself (``sort_complex``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linear_sum_assignment


def match_spectra(actual: ArrayLike, desired: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The two spectra reordered so that ``actual[i]`` is matched to ``desired[i]``.

    The matching minimises the sum of |actual_i − desired_j| over all one-to-one pairings
    (a linear assignment), so it does not depend on the order either array comes in.
    """
    a = np.asarray(actual, dtype=complex).ravel()
    d = np.asarray(desired, dtype=complex).ravel()
    if a.shape != d.shape:
        raise AssertionError(f"spectra of different sizes: {a.size} and {d.size} values")
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - d[None, :]))
    return a[rows], d[cols]


def assert_same_spectrum(actual: ArrayLike, desired: ArrayLike, *, rtol: float = 1e-7,
                         atol: float = 0.0) -> None:
    """Assert that two unordered sets of complex values agree, pair by matched pair.

    Each matched pair must satisfy |a − d| <= atol + rtol·|d| (numpy's ``assert_allclose``
    rule, applied to the complex difference).
    """
    a, d = match_spectra(actual, desired)
    np.testing.assert_allclose(a, d, rtol=rtol, atol=atol)
