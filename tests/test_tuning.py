"""Tests of fjr_pin.control.tuning: the fair-tuning search and the baseline gain spaces.

The search is checked on synthetic objectives whose minimiser is known in closed form
(a quadratic in log-gains), never against its own output.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pytest

from fjr_pin.control.baselines import CompositePID, MotorPD, auto_fast_damping
from fjr_pin.control.tuning import (
    BASELINE_SPACES,
    median_objective,
    tune_gains,
    tune_gains_together,
)
from fjr_pin.exceptions import ParameterError
from fjr_pin.robot.reference import Sinusoid


def bowl(centre: Mapping[str, float]):  # type: ignore[no-untyped-def]
    """J(g) = Σ log²(g_k / c_k): minimum 0 at g = c."""
    def J(g: Mapping[str, float]) -> float:
        return sum(math.log(g[k] / c) ** 2 for k, c in centre.items())
    return J


def test_interior_optimum_found() -> None:
    """A bowl centred inside the ranges: the optimum is found and reported interior."""
    centre = {"kp": 3.7, "kd": 0.23}
    res = tune_gains(bowl(centre), {"kp": (0.5, 50.0), "kd": (0.01, 1.0)}, points=5, rounds=4)
    for k, c in centre.items():
        assert abs(math.log(res.gains[k] / c)) < math.log(1.15), (k, res.gains[k], c)
    assert res.interior and not res.at_edge
    assert all(w == 0 for w in res.widened.values())
    assert res.value == pytest.approx(bowl(centre)(res.gains))
    assert "interior" in res.describe()


def test_range_widened_until_interior() -> None:
    """The optimum lies 5× beyond the upper edge: the range grows past it, the result is
    interior and close to the true optimum."""
    res = tune_gains(bowl({"g": 50.0}), {"g": (1.0, 10.0)}, points=5, rounds=3, max_widen=3)
    assert res.widened["g"] >= 1
    lo, hi = res.ranges["g"]
    assert hi > 50.0 and lo == 1.0
    assert res.initial_ranges["g"] == (1.0, 10.0)
    assert not res.at_edge
    assert abs(math.log(res.gains["g"] / 50.0)) < math.log(1.3)


def test_lower_edge_widened() -> None:
    res = tune_gains(bowl({"g": 0.02}), {"g": (1.0, 10.0)}, points=4, rounds=2, max_widen=4)
    assert res.ranges["g"][0] < 0.02 and not res.at_edge


@pytest.mark.parametrize(("centre", "edge"), [(1e9, "upper"), (1e-9, "lower")])
def test_edge_reported_when_widening_exhausted(centre: float, edge: str) -> None:
    """An optimum far outside the range cannot be reached in ``max_widen`` widenings: the
    gain is reported at the edge it sits on."""
    res = tune_gains(bowl({"g": centre}), {"g": (1.0, 10.0)}, points=5, max_widen=2)
    assert res.at_edge == {"g": edge}
    assert res.widened["g"] == 2
    assert not res.interior
    assert "at edge" in res.describe()


def test_infinite_values_are_avoided() -> None:
    """A region where the objective is undefined (a failed run) is never chosen."""
    def J(g: Mapping[str, float]) -> float:
        return math.nan if g["g"] > 4.0 else -math.log(g["g"])
    res = tune_gains(J, {"g": (0.5, 16.0)}, points=5, rounds=3)
    assert res.gains["g"] <= 4.0
    assert math.isfinite(res.value)
    assert all(v == math.inf for g, v in res.evaluations if g["g"] > 4.0)


def test_evaluations_cached() -> None:
    calls: list[float] = []

    def J(g: Mapping[str, float]) -> float:
        calls.append(g["g"])
        return (g["g"] - 2.0) ** 2
    res = tune_gains(J, {"g": (1.0, 4.0)}, points=3, rounds=3)
    assert len(calls) == len(res.evaluations) == len({f"{c:.12g}" for c in calls})


@pytest.mark.parametrize(
    ("ranges", "kw", "match"),
    [
        ({}, {}, "empty"),
        ({"g": (0.0, 1.0)}, {}, "0 < low < high"),
        ({"g": (2.0, 1.0)}, {}, "0 < low < high"),
        ({"g": (1.0, math.inf)}, {}, "0 < low < high"),
        ({"g": "ab"}, {}, "pair"),
        ({"g": (1.0, 2.0)}, {"points": 2}, "`points`"),
        ({"g": (1.0, 2.0)}, {"rounds": 0}, "`rounds`"),
        ({"g": (1.0, 2.0)}, {"max_widen": -1}, "`max_widen`"),
        ({"g": (1.0, 2.0)}, {"start": {"h": 1.0}}, "not in `ranges`"),
        ({"g": (1.0, 2.0)}, {"start": {"g": -1.0}}, "> 0"),
    ],
)
def test_bad_arguments(ranges: dict, kw: dict, match: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ParameterError, match=match):
        tune_gains(lambda g: 0.0, ranges, **kw)


@pytest.mark.parametrize(
    ("values", "expected"),
    [([1.0, 3.0, 2.0], 2.0), ([1.0, None, 2.0], 2.0), ([1.0, math.nan, math.inf], math.inf),
     ([4.0], 4.0), ([1.0, 2.0, None, 3.0], 2.5)],
)
def test_median_objective(values: list, expected: float) -> None:  # type: ignore[type-arg]
    assert median_objective(values) == expected


def test_median_objective_empty() -> None:
    with pytest.raises(ParameterError, match="empty"):
        median_objective([])


def test_gain_spaces_reproduce_documented_defaults(spong) -> None:  # type: ignore[no-untyped-def]
    """At their defaults the parametrised families are the classes' documented tunings."""
    ref = Sinusoid(1.0, 5.0)
    pd = BASELINE_SPACES["motor PD"]
    c = pd.build(spong, ref, pd.defaults, None)
    assert isinstance(c, MotorPD)
    # K_p = k = 100, K_d = 2·0.7·√(J(k + K_p)) = 1.4·√200 ≈ 19.8 (MotorPD docstring)
    assert np.allclose(c.proportional_gain, 100.0)
    assert np.allclose(c.derivative_gain, 1.4 * math.sqrt(200.0))
    pid = BASELINE_SPACES["composite PID"]
    c2 = pid.build(spong, ref, pid.defaults, None)
    d = CompositePID(spong, ref)
    assert isinstance(c2, CompositePID)
    for attr in ("proportional_gain", "derivative_gain", "integral_gain", "fast_damping"):
        assert np.allclose(getattr(c2, attr), getattr(d, attr)), attr
    assert np.allclose(c2.fast_damping, auto_fast_damping(spong))
    for space in BASELINE_SPACES.values():
        for k, (lo, hi) in space.ranges.items():
            assert lo < space.defaults[k] < hi, (space.name, k)


def test_vectorized_objective_same_result() -> None:
    """A vectorized objective (one call per sweep) gives the same search as the scalar one,
    in fewer calls."""
    J = bowl({"a": 2.0, "b": 30.0})
    calls: list[int] = []

    def Jv(gs: list[Mapping[str, float]]) -> list[float]:
        calls.append(len(gs))
        return [J(g) for g in gs]
    r1 = tune_gains(J, {"a": (0.5, 8.0), "b": (1.0, 10.0)}, rounds=2)
    r2 = tune_gains(Jv, {"a": (0.5, 8.0), "b": (1.0, 10.0)}, rounds=2, vectorized=True)
    assert r1.gains == r2.gains and r1.ranges == r2.ranges
    assert sum(calls) == len(r2.evaluations) and len(calls) < len(r2.evaluations)


def test_vectorized_objective_wrong_length() -> None:
    with pytest.raises(ParameterError, match="one value per gain set"):
        tune_gains(lambda gs: [0.0], {"g": (1.0, 2.0)}, vectorized=True)


def _counted(J):  # type: ignore[no-untyped-def]
    calls: list[int] = []

    def Jv(gs: list[Mapping[str, float]]) -> list[float]:
        calls.append(len(gs))
        return [J(g) for g in gs]
    return Jv, calls


@pytest.mark.parametrize("centre", [{"a": 0.02, "b": 3.0}, {"a": 2.0, "b": 400.0},
                                    {"a": 1.5, "b": 3.0}])
def test_speculative_widening_same_search_in_fewer_calls(centre) -> None:  # type: ignore[no-untyped-def]
    """speculate=True evaluates a first widening's points with each sweep: the same gains,
    value, ranges, widenings and edges as the plain search (optima below, above and inside
    the initial ranges; widening needed twice for a = 0.02), in fewer calls when it widens,
    and every plain evaluation is among the speculative ones."""
    J = bowl(centre)
    ranges = {"a": (0.5, 8.0), "b": (1.0, 10.0)}
    Jp, plain_calls = _counted(J)
    Js, spec_calls = _counted(J)
    plain = tune_gains(Jp, ranges, points=4, rounds=2, max_widen=2, vectorized=True)
    spec = tune_gains(Js, ranges, points=4, rounds=2, max_widen=2, vectorized=True,
                      speculate=True)
    assert (spec.gains, spec.value, spec.ranges, spec.widened, spec.at_edge) == (
        plain.gains, plain.value, plain.ranges, plain.widened, plain.at_edge)
    seen = {tuple(sorted(g.items())) for g, _ in spec.evaluations}
    assert all(tuple(sorted(g.items())) in seen for g, _ in plain.evaluations)
    if any(plain.widened.values()):
        assert len(spec_calls) < len(plain_calls)
    assert len(spec_calls) <= len(plain_calls)


def test_searches_together_equal_separate_searches() -> None:
    """Two searches run together (one objective call per round, requests tagged by search)
    are each their own tune_gains, and need only as many calls as the longer one."""
    Ja, Jb = bowl({"a": 0.1, "b": 3.0}), bowl({"c": 7.0})
    ra, rb = {"a": (0.5, 8.0), "b": (1.0, 10.0)}, {"c": (1.0, 100.0)}
    calls: list[int] = []

    def joint(requests):  # type: ignore[no-untyped-def]
        calls.append(len(requests))
        return [(Ja if i == 0 else Jb)(g) for i, g in requests]
    both = tune_gains_together(joint, [ra, rb], points=4, rounds=2, max_widen=2,
                               starts=[{"a": 1.0}, None], speculate=True)
    Jav, ca = _counted(Ja)
    Jbv, cb = _counted(Jb)
    alone = [tune_gains(Jav, ra, points=4, rounds=2, max_widen=2, start={"a": 1.0},
                        vectorized=True, speculate=True),
             tune_gains(Jbv, rb, points=4, rounds=2, max_widen=2, vectorized=True,
                        speculate=True)]
    for t, a in zip(both, alone, strict=True):
        assert (t.gains, t.value, t.ranges, t.at_edge) == (a.gains, a.value, a.ranges,
                                                            a.at_edge)
    assert len(calls) == max(len(ca), len(cb))
    assert sum(calls) == sum(ca) + sum(cb)
    with pytest.raises(ParameterError, match="one entry per search"):
        tune_gains_together(joint, [ra, rb], starts=[None])
