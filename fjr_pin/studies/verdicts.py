r"""The rules by which the studies judge the paper's claims (pure functions, table-tested).

Every comparison of two measured quantities a (the paper's design) and b (the competitor)
uses one relative difference,

.. math::  \delta = \frac{b - a}{\max(|a|, |b|)},

and a difference |δ| < 1 % (:data:`TIE`) is a **tie**: a claim that rests on it is
reported as "tie — not reproduced", never as "holds".
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "HOLDS",
    "NOT_HOLDS",
    "NOT_TESTED",
    "TIE",
    "TIE_VERDICT",
    "Comparison",
    "compare",
    "verdict_effort_vs_baselines",
    "verdict_robustness",
    "verdict_tracks_with_less_effort",
]

#: relative difference below which two measurements are a tie
TIE = 0.01
HOLDS = "holds"
NOT_HOLDS = "does NOT hold"
TIE_VERDICT = "tie — not reproduced"
NOT_TESTED = "not tested"

Outcome = Literal["better", "worse", "tie"]


@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b`` where lower is better.

    ``outcome`` is a's, ``delta`` = (b − a) / max(|a|, |b|) (> 0: a is lower).
    """

    a: float
    b: float
    delta: float
    outcome: Outcome

    def text(self) -> str:
        """Both values and the relative difference, e.g. ``1.2 vs 1.5 (20.0% lower)``."""
        if self.outcome == "tie":
            return f"{self.a:.4g} vs {self.b:.4g} (tie: differ by {100 * abs(self.delta):.2g} %)"
        word = "lower" if self.delta > 0 else "higher"
        return f"{self.a:.4g} vs {self.b:.4g} ({abs(self.delta):.1%} {word})"


def compare(a: float, b: float, tie: float = TIE) -> Comparison:
    """Compare a with b, lower is better; |δ| < ``tie`` is a tie.

    Non-finite values: a finite value beats an infinite or NaN one; two non-finite values
    tie.
    """
    fa, fb = math.isfinite(a), math.isfinite(b)
    if not (fa and fb):
        if fa:
            return Comparison(a, b, 1.0, "better")
        if fb:
            return Comparison(a, b, -1.0, "worse")
        return Comparison(a, b, 0.0, "tie")
    scale = max(abs(a), abs(b))
    delta = 0.0 if scale == 0 else (b - a) / scale
    if abs(delta) < tie:
        return Comparison(a, b, delta, "tie")
    return Comparison(a, b, delta, "better" if delta > 0 else "worse")


def verdict_tracks_with_less_effort(error: Comparison, effort: Comparison) -> str:
    """Claims 1 (and its 2-DOF analogue): "tracks as well or better with less effort".

    Holds if the error is better or tied **and** the effort is strictly lower (beyond the
    tie band).  If both are ties the claim is "tie — not reproduced"; if the effort ties
    and the error is better it is also "tie — not reproduced" (the claim is about effort).
    Otherwise it does not hold.
    """
    if error.outcome == "worse" or effort.outcome == "worse":
        return NOT_HOLDS
    if effort.outcome == "tie":
        return TIE_VERDICT
    return HOLDS


def verdict_robustness(nominal: float, perturbed_worst: float, *, factor: float = 2.0
                       ) -> str:
    """Claim 5: with ±10 % parameter error tracking degrades only slightly.

    ``nominal`` is the error of the nominal run and ``perturbed_worst`` the worst over the
    perturbed plants, under identical conditions (same design, start and reference).
    Holds if ``perturbed_worst ≤ factor · nominal``; a run that failed (non-finite) does
    not hold; a non-positive or non-finite nominal is "not tested".
    """
    if not (math.isfinite(nominal) and nominal > 0):
        return NOT_TESTED
    if not math.isfinite(perturbed_worst):
        return NOT_HOLDS
    return HOLDS if perturbed_worst <= factor * nominal else NOT_HOLDS


def verdict_effort_vs_baselines(ours: float, baselines: Mapping[str, float],
                                tracks: Mapping[str, bool], *, ratio: float = 0.5
                                ) -> tuple[str, list[str]]:
    """Claim 6: much less (total) effort than the baselines.

    Only baselines that track (``tracks[name]``) are compared; each must need at least
    ``1/ratio`` times our effort (``ours ≤ ratio · theirs``).  A baseline that cannot track
    is listed and not counted as a win.  With no tracking baseline the claim is "not
    tested".  If every tracking baseline satisfies the rule it holds; if ours is within the
    tie band of some baseline's, "tie — not reproduced"; else it does not hold.

    Returns (verdict, names of the baselines that do not track).
    """
    untracked = [k for k in baselines if not tracks.get(k, False)]
    fair = {k: v for k, v in baselines.items() if tracks.get(k, False)}
    if not fair:
        return NOT_TESTED, untracked
    if all(ours <= ratio * v for v in fair.values()):
        return HOLDS, untracked
    if any(compare(ours, v).outcome == "tie" for v in fair.values()):
        return TIE_VERDICT, untracked
    return NOT_HOLDS, untracked
