"""The spectrum-comparison helper, and the rule that every spectral comparison uses it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from spectra import assert_same_spectrum, match_spectra

TESTS = Path(__file__).resolve().parent


def test_a_conjugate_pair_in_either_order_matches() -> None:
    """Two orders of the same values (a pair whose real parts differ by 1e-15, the case
    that sorting gets wrong) are one spectrum."""
    lam = np.array([-0.5 + 3j, -0.5 + 1e-15 - 3j, -1.0, -2.0 + 0.99j, -2.0 - 0.99j])
    rng = np.random.default_rng(0)
    for _ in range(10):
        assert_same_spectrum(rng.permutation(lam), lam.conj(), rtol=1e-12)


def test_a_different_spectrum_is_refused() -> None:
    """A moved eigenvalue, or a conjugate replaced by a copy, fails the assertion."""
    lam = np.array([-0.5 + 3j, -0.5 - 3j, -1.0])
    with pytest.raises(AssertionError):
        assert_same_spectrum(lam, [-0.5 + 3j, -0.5 - 3j, -1.001], rtol=1e-6)
    with pytest.raises(AssertionError):
        assert_same_spectrum(lam, [-0.5 + 3j, -0.5 + 3j, -1.0], rtol=1e-6)
    with pytest.raises(AssertionError, match="different sizes"):
        assert_same_spectrum(lam, lam[:2])


def test_matching_is_the_minimum_cost_assignment() -> None:
    """The matching pairs each value with its nearest partner when they are well apart."""
    a, d = match_spectra([3.0, 1j, -2.0], [-2.0 + 1e-9, 3.0 - 1e-9, 1j])
    np.testing.assert_allclose(a, d, atol=1e-8)


# No test sorts complex values itself: sort_complex, or a sort of anything named eig*,
# put near-equal values in an order decided by round-off.
FORBIDDEN = re.compile(r"sort_complex|(np\.sort|sorted|argsort)\([^)]*eig")


def test_no_test_sorts_spectra_itself() -> None:
    """Every test file compares spectra through tests/spectra.py (this rule and
    ``.ci/run``'s grep check catch a new one that sorts)."""
    offenders = []
    for path in sorted(TESTS.glob("*.py")):
        if path.name in ("spectra.py", "test_spectra.py"):
            continue
        for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if FORBIDDEN.search(line):
                offenders.append(f"tests/{path.name}:{no}: {line.strip()}")
    assert not offenders, (
        "compare unordered complex values with spectra.assert_same_spectrum, not by "
        "sorting:\n" + "\n".join(offenders))


def test_the_rule_sees_a_sort() -> None:
    """The rule matches the forms it is meant to catch (it is not vacuous)."""
    assert FORBIDDEN.search("got = np.sort_complex(ev)")
    assert FORBIDDEN.search("np.sort(np.linalg.eigvals(A).real)")
    assert not FORBIDDEN.search("for t in np.sort(rng.uniform(0.0, 3.0, 6)):")
