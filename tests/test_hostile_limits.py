"""Hostile inputs, second part (issue 15): the gaps the first suite left open.

* Ctrl-C during the console script's start (while Pinocchio imports): status 130, one line.
* Requests sized before work starts: a Riccati / γ* solve on hundreds of states is refused
  by an O(1) time estimate that gives the estimate, the limit and the way to raise it.
* Design files: the higher-degree coefficients must be the ones the recorded problem
  gives (a hand-edited V₃, u or w is refused, naming the member).
* Result folders of `fjr-pin run`: an interrupted write leaves no folder at all.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import fjr_pin
from fjr_pin.exceptions import MemoryBudgetError, ParameterError, TimeBudgetError

ROOT = Path(fjr_pin.__file__).resolve().parent.parent
URDF_DIR = ROOT / "urdf"


def _console_script() -> tuple[str, str]:
    """``module, function`` of the ``fjr-pin`` console script declared in pyproject.toml."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        spec = tomllib.load(fh)["project"]["scripts"]["fjr-pin"]
    module, func = spec.split(":")
    return module, func


# the child blocks inside `import pinocchio` (a meta-path finder that announces itself and
# sleeps), so SIGINT always arrives during the package import, never before or after it
_BLOCK_IN_IMPORT = """
import sys, time
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "pinocchio":
            print("importing pinocchio", flush=True)
            time.sleep(60)
        return None
sys.meta_path.insert(0, Block())
sys.argv = ["fjr-pin", *sys.argv[1:]]
from {module} import {func}
sys.exit({func}())
"""


def test_ctrl_c_while_the_console_script_imports_the_package_exits_130(tmp_path):
    """SIGINT while `fjr-pin` imports Pinocchio (the console script's own entry point, as
    pyproject.toml declares it): status 130 and exactly one line on stderr."""
    module, func = _console_script()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.Popen(
        [sys.executable, "-c", _BLOCK_IN_IMPORT.format(module=module, func=func), "robots"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "importing pinocchio"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err == "fjr-pin: interrupted\n"
    assert out == ""


def test_the_console_script_entry_imports_nothing_heavy():
    """The entry module is light: importing it loads neither fjr_pin nor numpy."""
    module, _ = _console_script()
    code = (f"import sys; import {module}; "
            "print(sorted(m for m in ('fjr_pin', 'numpy', 'pinocchio') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"


# ------------------------------------------------------------ requests sized in O(1)
def _spong_problem(gamma=5.0):
    robot = fjr_pin.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    x0, u0 = robot.equilibrium([0.0])
    return fjr_pin.HinfProblem(robot.taylor(x0, u0, 1), gamma)


def test_the_gamma_star_bisection_of_800_states_is_refused_before_it_starts():
    """n = 800 (a 200-link arm): refused at once with the estimate (40 tests of
    3.3e-8·1600³ s = 90 min), the limit (10 min) and both ways to raise it."""
    from fjr_pin.hinf.riccati import gamma_star

    n = 800
    A, B = np.zeros((n, n)), np.zeros((n, 200))
    t0 = time.perf_counter()
    with pytest.raises(TimeBudgetError) as info:
        gamma_star(A, B, B, np.eye(n), np.eye(200))
    assert time.perf_counter() - t0 < 0.5
    assert str(info.value) == (
        "the γ* bisection on n = 800 states (40 Schur factorisations of the 1600 × 1600 "
        "Hamiltonian) would take about 90.1 min (an estimate made before starting), more than "
        "the 10 min allowed; design on a smaller model (lock joints with `joints=[...]`, or "
        "fewer links), or raise the limit (`time_limit=SECONDS`, or the environment variable "
        "FJR_PIN_TIME_LIMIT=SECONDS; inf for none)")
    assert info.value.estimated_seconds == pytest.approx(40 * 3.3e-8 * 1600**3)
    assert info.value.limit_seconds == 600.0
    assert isinstance(info.value, ValueError)


def test_the_riccati_step_of_a_design_is_sized_and_the_limit_can_be_raised(monkeypatch):
    """solve_hji sizes its Riccati step (4 factorisations of the 8 × 8 Hamiltonian of the
    1-DOF arm: 4·3.3e-8·8³ s); `time_limit=` and FJR_PIN_TIME_LIMIT set the budget."""
    monkeypatch.delenv("FJR_PIN_TIME_LIMIT", raising=False)
    with pytest.raises(TimeBudgetError, match=r"^a degree-1 design \(its Riccati step\) on n "
                       r"= 4 states \(4 Schur factorisations of the 8 × 8 Hamiltonian\) would "
                       r"take about 6\.76e-05 s .* more than the 1e-06 s allowed"):
        fjr_pin.solve_hji(_spong_problem(), 1, time_limit=1e-6)
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "1e-6")
    with pytest.raises(TimeBudgetError, match=r"the γ\* bisection on n = 4 states"):
        _spong_problem().gamma_star  # noqa: B018 - the property does the work
    with pytest.raises(TimeBudgetError, match=r"the game Riccati equation on n = 4 states"):
        _spong_problem().riccati()
    design = fjr_pin.solve_hji(_spong_problem(), 1, time_limit=1.0)  # the argument wins
    assert np.max(design.closed_loop_eigenvalues.real) < 0
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "inf")
    assert _spong_problem().gamma_star > 0


@pytest.mark.parametrize(("value", "match"), [
    ("abc", r"FJR_PIN_TIME_LIMIT must be a number > 0 \(seconds; inf for no limit\), got 'abc'"),
    ("-5", r"FJR_PIN_TIME_LIMIT must be a number > 0 .* got '-5'"),
    ("nan", r"FJR_PIN_TIME_LIMIT must be a number > 0 .* got 'nan'"),
])
def test_a_bad_time_limit_variable_is_named(value, match, monkeypatch):
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", value)
    with pytest.raises(ParameterError, match=match):
        _spong_problem().gamma_star  # noqa: B018


@pytest.mark.parametrize("limit", [True, "10", -1.0, 0.0, math.nan])
def test_a_bad_time_limit_argument_is_refused(limit):
    with pytest.raises(ParameterError, match=r"`time_limit` must be a number of seconds > 0"):
        fjr_pin.solve_hji(_spong_problem(), 1, time_limit=limit)


def test_the_memory_limit_variable_sets_the_budget(monkeypatch):
    """FJR_PIN_MEMORY_LIMIT (bytes) is the budget when no `memory_limit` is passed."""
    monkeypatch.setenv("FJR_PIN_MEMORY_LIMIT", "1e8")
    with pytest.raises(MemoryBudgetError, match=r"more than the 0\.09 GiB allowed; lower "
                       r"`degree` or raise `memory_limit` \(or set the environment variable "
                       r"FJR_PIN_MEMORY_LIMIT=BYTES\)"):
        fjr_pin.solve_hji(_spong_problem(), 1)


def test_a_200_link_design_on_the_command_line_is_refused_before_the_expansion(tmp_path):
    """`fjr-pin design` of a 200-link URDF at degree 1: exit 2 within seconds, one line
    with the estimate (44 tests: γ* and the Riccati solve), the limit and the fix."""
    import contextlib
    import io

    from fjr_pin.cli import main
    from fjr_pin.robot.chains import write_planar_chain

    path = write_planar_chain(tmp_path / "long.urdf", 200)
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        status = main(["design", path, "--degree", "1", "--stiffness", "100",
                       "--motor-inertia", "1", "--quiet"])
    elapsed = time.perf_counter() - t0
    assert status == 2
    line = err.getvalue()
    assert line.count("\n") == 1
    assert re.fullmatch(
        r"fjr-pin: error: a design for \S+ \(γ\* bisection and Riccati solve\) on n = 800 "
        r"states \(44 Schur factorisations of the 1600 × 1600 Hamiltonian\) would take about "
        r"99\.1 min \(an estimate made before starting\), more than the 10 min allowed; design "
        r"on a smaller model \(lock joints with `joints=\[\.\.\.\]`, or fewer links\), or raise "
        r"the limit \(the environment variable FJR_PIN_TIME_LIMIT=SECONDS; inf for none\)\n",
        line), line
    assert elapsed < 10.0
