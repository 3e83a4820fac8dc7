"""The held-out benchmark's bookkeeping: scores, checks, arm selection and the table.

No simulation runs here: the records are written by hand and every expected figure is
worked out in the docstrings from the benchmark page's definitions.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str) -> ModuleType:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        if name in sys.modules:
            return sys.modules[name]
        spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


H = _load("heldout_arms")
T = _load("heldout_table")


def _ctrl(e: list[float], tail: list[float] | None = None) -> dict[str, Any]:
    return {"e_l2": e, "tail": tail if tail is not None else [0.01] * len(e)}


def _record(arm: str, task: str, half: str, ctrls: dict[str, dict[str, Any]]
            ) -> dict[str, Any]:
    return {"key": f"{arm}/{task}", "arm": arm, "half": half, "n": 3, "class": "2–3 joints",
            "task": task, "controllers": ctrls, "cpu_s": 1.0}


def _two_task_arm() -> list[dict[str, Any]]:
    """Arm A, three plants (nominal first):

    ==========  ===================  ===================
    controller  sine ‖e‖₂ (median)   step ‖e‖₂ (median)
    ==========  ===================  ===================
    default     1, 2, 3 (2)          4, 4, 4 (4)
    tuned H∞    1, 1, 1 (1)          1, 1, 1 (1)
    motor PD    2, 2, 2 (2)          2, 2, 2 (2)
    SP          1, 1, 1 (1)          8, 8, 8 (8)
    ==========  ===================  ===================

    Scores (geometric means): default √8, tuned 1, motor PD 2, SP √8; best baseline
    motor PD; default ratio √2, tuned ratio 1/2; per-task ratios 2/min(2, 1) = 2 and
    4/min(2, 8) = 2.  Tails: the default's sine tails are 9 (nominal), 0.1 and 0.4, whose
    median over the ±10 % plants is 0.25 (the nominal 9 left out); step tails 0.25 each:
    tail √(0.25·0.25) = 0.25 against motor PD's 0.2 (ratio 1.25).
    """
    return [
        _record("armA", "sine", "report", {
            "default H∞": _ctrl([1, 2, 3], [9.0, 0.1, 0.4]), "tuned H∞": _ctrl([1, 1, 1]),
            "motor PD": _ctrl([2, 2, 2], [0.0, 0.2, 0.2]), "SP composite": _ctrl([1, 1, 1])}),
        _record("armA", "step", "report", {
            "default H∞": _ctrl([4, 4, 4], [0.25] * 3), "tuned H∞": _ctrl([1, 1, 1]),
            "motor PD": _ctrl([2, 2, 2], [0.2] * 3), "SP composite": _ctrl([8, 8, 8])}),
    ]


def test_scores_ratios_and_tails_follow_the_definitions() -> None:
    arm = H.summarise(_two_task_arm())["arms"][0]
    assert arm["best baseline"] == "motor PD"
    assert arm["score"]["default H∞"] == pytest.approx(math.sqrt(8.0))
    assert arm["ratio"]["default H∞"] == pytest.approx(math.sqrt(2.0))
    assert arm["ratio"]["tuned H∞"] == pytest.approx(0.5)
    assert arm["task ratio"] == pytest.approx({"sine": 2.0, "step": 2.0})
    assert arm["tail"]["default H∞"] == pytest.approx(0.25)
    assert arm["tail ratio"] == pytest.approx(1.25)


def test_checks_pass_and_fail_by_their_thresholds() -> None:
    """Arm A (ratio √2, tasks 2×, tail 1.25×, tuned ½) plus arm B where the default equals
    the best baseline everywhere (ratio 1, tail 1): 50 % of arms ≤ 1.0× (fail), worst
    √2 > 1.25 (fail), tail no larger on 50 % (fail), worst task 2× (fail); tuned H∞: the
    geometric mean of ½ and 1 is √½ ≈ 0.707 ≤ 0.8 (pass)."""
    same = {"default H∞": _ctrl([1, 1, 1]), "tuned H∞": _ctrl([1, 1, 1]),
            "motor PD": _ctrl([1, 1, 1]), "SP composite": _ctrl([3, 3, 3])}
    records = _two_task_arm() + [_record("armB", t, "report", same) for t in ("sine", "step")]
    half = H.summarise(records)["halves"]["report"]
    passed = [c["pass"] for c in half["checks"].values()]
    assert passed == [False, False, False, False, True]
    assert half["tuned H∞"] == pytest.approx(math.sqrt(0.5))
    assert half["worst arm"] == "armA"
    assert half["share <= 1"] == pytest.approx(0.5)
    cls = half["classes"]["2–3 joints"]
    assert cls["score"] == pytest.approx(2.0 ** 0.25)  # √(√2 · 1)


def test_a_failed_run_counts_as_infinite() -> None:
    """A baseline that fails on two of three plants has an infinite median, so it can
    never be the best; a default that fails so gets an infinite ratio and fails the
    checks."""
    recs = _two_task_arm()
    recs[0]["controllers"]["motor PD"]["e_l2"] = [2, math.inf, math.inf]
    arm = H.summarise(recs)["arms"][0]
    assert arm["best baseline"] == "SP composite"
    recs[1]["controllers"]["default H∞"]["e_l2"] = [math.inf, math.inf, 4]
    half = H.summarise(recs)["halves"]["report"]
    assert math.isinf(half["worst ratio"])
    assert not half["checks"]["default ≤ 1.25× on every arm"]["pass"]


def test_arm_selection_by_half() -> None:
    """Even random arms are the tune half, odd ones the report half; the catalogue arms
    join the report half only."""
    assert H.parse_arms("6", "tune", True, 30) == ["arm00", "arm02", "arm04"]
    report = H.parse_arms("4", "report", True, 30)
    assert report == ["arm01", "arm03", *H.CATALOGUE]
    assert {"ur5", "panda"} <= set(H.CATALOGUE)
    assert H.parse_arms("arm03,arm04,ur5", "tune", True, 30) == ["arm04"]
    with pytest.raises(SystemExit, match="unknown arm 'ur55'"):
        H.parse_arms("arm03,ur55", "both", True, 30)


def test_table_and_its_insertion(tmp_path: Path) -> None:
    """The generated table quotes the per-class ratio and the checks of the result file;
    writing it twice gives the same file, and ``--check`` finds a stale table."""
    result = tmp_path / "r.json"
    H.write_result(result, {"tasks": ["sine", "step"], "t_final": 10.0, "plants": 2},
                   _two_task_arm())
    doc = json.loads(result.read_text(encoding="utf-8"))
    assert doc["schema"] == H.RESULT_SCHEMA
    block = T.table(H.read_result(result))
    assert "| 2–3 joints | 1 | 1.41× | 0.50× | 0% | armA (1.41×) | 0.25 | 0.2 |" in block
    assert "**not met**: no task worse than 1.5× (worst armA sine 2×)" in block
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n## Documentation\n\ntext\n", encoding="utf-8")
    assert T.main([str(result), "--write", str(readme)]) == 0
    once = readme.read_text(encoding="utf-8")
    assert once.index("## Held-out arms") < once.index("## Documentation")
    assert T.main([str(result), "--write", str(readme)]) == 0
    assert readme.read_text(encoding="utf-8") == once
    assert T.main([str(result), "--check", str(readme)]) == 0
    readme.write_text(once.replace("1.41×", "0.90×"), encoding="utf-8")
    assert T.main([str(result), "--check", str(readme)]) == 1
