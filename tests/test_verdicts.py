"""Tests of the claim-verdict rules (fjr_pin.studies.verdicts), table-driven.

Each row states the measured numbers and the verdict the rule must give; the rules are
the ones printed in the study reports (a difference below 1 % is a tie).
"""

from __future__ import annotations

import math

import pytest

from fjr_pin.studies.verdicts import (
    HOLDS,
    NOT_HOLDS,
    NOT_TESTED,
    TIE_VERDICT,
    compare,
    verdict_effort_vs_baselines,
    verdict_robustness,
    verdict_tracks_with_less_effort,
)


@pytest.mark.parametrize(
    ("a", "b", "outcome"),
    [
        (1.0, 1.0, "tie"),
        (0.0544323, 0.0544305, "tie"),        # claim 1 of the old report: 3e-5 apart
        (1.0, 1.0099, "tie"),                 # 0.98 % — inside the band
        (1.0, 1.0102, "better"),              # 1.01 % — outside
        (1.0102, 1.0, "worse"),
        (0.0, 0.0, "tie"),
        (1.0, math.inf, "better"),            # the competitor failed
        (math.nan, 2.0, "worse"),             # we failed
        (math.inf, math.inf, "tie"),
        (-1.0, -2.0, "worse"),                # lower is better also for negatives
    ],
)
def test_compare(a: float, b: float, outcome: str) -> None:
    assert compare(a, b).outcome == outcome


def test_compare_delta_sign_and_scale() -> None:
    c = compare(2.0, 4.0)
    assert c.delta == pytest.approx(0.5) and c.outcome == "better"
    assert "lower" in c.text()
    assert "tie" in compare(1.0, 1.001).text()


@pytest.mark.parametrize(
    ("error", "effort", "verdict"),
    [
        ((0.0544323, 0.0544305), (0.9584, 0.9584), TIE_VERDICT),   # the old "holds"
        ((0.05, 0.06), (0.90, 0.95), HOLDS),
        ((0.05, 0.0501), (0.90, 0.95), HOLDS),                      # error tie, effort lower
        ((0.05, 0.06), (0.95, 0.951), TIE_VERDICT),                 # effort tie
        ((0.07, 0.06), (0.50, 0.95), NOT_HOLDS),                    # tracks worse
        ((0.05, 0.06), (0.99, 0.95), NOT_HOLDS),                    # more effort
    ],
)
def test_tracks_with_less_effort(error: tuple[float, float], effort: tuple[float, float],
                                 verdict: str) -> None:
    assert verdict_tracks_with_less_effort(compare(*error), compare(*effort)) == verdict


@pytest.mark.parametrize(
    ("nominal", "worst", "verdict"),
    [
        (0.10, 0.15, HOLDS),
        (0.10, 0.20, HOLDS),          # exactly 2×
        (0.10, 0.2001, NOT_HOLDS),
        (0.10, math.inf, NOT_HOLDS),  # a perturbed run failed
        (0.0, 0.1, NOT_TESTED),
        (math.nan, 0.1, NOT_TESTED),
    ],
)
def test_robustness(nominal: float, worst: float, verdict: str) -> None:
    assert verdict_robustness(nominal, worst) == verdict


@pytest.mark.parametrize(
    ("ours", "baselines", "tracks", "verdict", "untracked"),
    [
        (10.0, {"pid": 30.0, "hinf": 25.0}, {"pid": True, "hinf": True}, HOLDS, []),
        (10.0, {"pid": 30.0, "hinf": 15.0}, {"pid": True, "hinf": True}, NOT_HOLDS, []),
        # a baseline that cannot track is not a win: only the tracking one counts
        (10.0, {"pid": 300.0, "hinf": 12.0}, {"pid": False, "hinf": True}, NOT_HOLDS, ["pid"]),
        (10.0, {"pid": 300.0, "hinf": 30.0}, {"pid": False, "hinf": True}, HOLDS, ["pid"]),
        (10.0, {"pid": 300.0}, {"pid": False}, NOT_TESTED, ["pid"]),
        (10.0, {"pid": 10.05}, {"pid": True}, TIE_VERDICT, []),
    ],
)
def test_effort_vs_baselines(ours: float, baselines: dict[str, float],
                             tracks: dict[str, bool], verdict: str,
                             untracked: list[str]) -> None:
    v, u = verdict_effort_vs_baselines(ours, baselines, tracks)
    assert v == verdict and u == untracked
