"""Bounded memory: evaluations over trajectories work in chunks, O(points × outputs)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

import fjr_pin.hinf.polynomials as polys
from fjr_pin.hinf.polynomials import Polynomial, n_monomials


def _poly(n: int, degree: int, shape: tuple[int, ...] = (), seed: int = 0) -> Polynomial:
    rng = np.random.default_rng(seed)
    coeffs = tuple(rng.standard_normal((n_monomials(n, k), *shape)) * 0.1
                   for k in range(degree + 1))
    return Polynomial(n, shape, coeffs)


def test_chunked_evaluation_equals_one_block(monkeypatch):
    """With a tiny chunk budget the evaluation runs in many chunks and gives the values of
    the one-block evaluation (scalar V and a vector-valued map)."""
    for shape in ((), (3,)):
        p = _poly(6, 4, shape)
        X = np.random.default_rng(1).standard_normal((1000, 6))
        whole = p._evaluate(X)
        monkeypatch.setattr(polys, "CHUNK_MONOMIALS", 500)
        assert p.chunk_size() == 500 // sum(n_monomials(6, k) for k in range(5))
        chunked = p(X)
        monkeypatch.undo()
        np.testing.assert_allclose(chunked, whole, rtol=1e-13, atol=1e-13)


def _peak(p: Polynomial, X: np.ndarray) -> int:
    tracemalloc.start()
    out = p(X)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak - out.nbytes


@pytest.mark.parametrize("n_points", [600])
def test_peak_memory_is_flat_in_the_number_of_points(n_points):
    """V of degree 4 in n = 28 states (the 7-joint arm's value function, 35 960 monomials):
    the peak memory of evaluating it on a trajectory, beyond its output, is bounded by the
    chunk budget and does not grow with the trajectory's length — 600 vs 2400 points (the
    unchunked monomial table would be 173 MB and 690 MB; a 20 s run at 1 kHz, 5.8 GB)."""
    p = _poly(28, 4)
    rng = np.random.default_rng(2)
    budget = polys.CHUNK_MONOMIALS * 8
    short = _peak(p, rng.standard_normal((n_points, 28)) * 0.1)
    long = _peak(p, rng.standard_normal((4 * n_points, 28)) * 0.1)
    assert short <= 4 * budget and long <= 4 * budget
    assert long <= short + 2**20  # flat: at most 1 MiB more for 4× the points
