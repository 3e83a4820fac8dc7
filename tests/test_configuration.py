"""Configuration comes through arguments; the environment variables are documented fallbacks."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.exceptions import MemoryBudgetError

PKG = Path(fp.__file__).parent
DOC = PKG.parent / "docs" / "configuration.md"


def test_the_environment_is_read_in_one_place_and_every_variable_is_documented():
    """os.environ / getenv occur in fjr_pin/_memory.py only, and each FJR_PIN_* name the
    package mentions is a row of the table in docs/configuration.md."""
    readers = sorted(str(p.relative_to(PKG)) for p in PKG.rglob("*.py")
                     if re.search(r"os\.environ|getenv\(", p.read_text(encoding="utf-8")))
    assert readers == ["_memory.py"]
    names = set()
    for p in PKG.rglob("*.py"):
        names |= set(re.findall(r"\bFJR_PIN_[A-Z_]+\b", p.read_text(encoding="utf-8")))
    rows = set(re.findall(r"^\| `(FJR_PIN_[A-Z_]+)`", DOC.read_text(encoding="utf-8"), re.M))
    assert names == rows == {"FJR_PIN_MEMORY_LIMIT", "FJR_PIN_TIME_LIMIT"}


def _problem() -> fp.HinfProblem:
    robot = fp.load_robot("spong_1dof")
    x0, u0 = robot.equilibrium([0.0])
    return fp.HinfProblem(robot.taylor(x0, u0, 2), 20.0)


def test_the_memory_argument_wins_over_the_variable(monkeypatch):
    """FJR_PIN_MEMORY_LIMIT = 1 kB refuses a degree-2 design only without `memory_limit`;
    a generous variable does not lift a tight `memory_limit` either."""
    problem = _problem()
    need = problem.memory_estimate(2)
    monkeypatch.setenv("FJR_PIN_MEMORY_LIMIT", "1e3")
    with pytest.raises(MemoryBudgetError, match=r"more than the 0\.00 GiB allowed"):
        fp.solve_hji(problem, 2)
    design = fp.solve_hji(problem, 2, memory_limit=10 * need)
    assert np.max(design.closed_loop_eigenvalues.real) < 0
    monkeypatch.setenv("FJR_PIN_MEMORY_LIMIT", "1e15")
    with pytest.raises(MemoryBudgetError) as info:
        fp.solve_hji(problem, 2, memory_limit=need // 2)
    assert info.value.available_bytes == need // 2


def test_without_limits_nothing_is_announced_for_short_work(monkeypatch, capsys):
    """No time limit and a millisecond estimate: no line on stderr (the announcement is
    for estimates of ANNOUNCE_SECONDS or more)."""
    from fjr_pin._memory import ANNOUNCE_SECONDS, check_time

    monkeypatch.delenv("FJR_PIN_TIME_LIMIT", raising=False)
    fp.solve_hji(_problem(), 2, progress=False)
    assert capsys.readouterr().err == ""
    assert check_time(ANNOUNCE_SECONDS * 0.99, None, "x", "y") is False
    assert check_time(ANNOUNCE_SECONDS, None, "a test job", "y") is True
    assert capsys.readouterr().err.startswith("[fjr_pin] a test job will take about 10 s")
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "inf")
    assert check_time(1e9, None, "x", "y") is True  # inf: no limit, announced
