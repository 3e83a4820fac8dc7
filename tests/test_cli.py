"""The `fjr-pin` command line: subcommands run through `main([...])`."""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.cli import main


def test_robots_lists_the_shipped_robots(capsys: pytest.CaptureFixture[str]) -> None:
    """`robots` lists both shipped robots with their joint counts and exits 0."""
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1] for line in out.splitlines()[1:]}
    assert rows["spong_1dof"] == "1"
    assert rows["yang_fu_2dof"] == "2"


def test_design_writes_a_loadable_design(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`design --out` prints γ* and writes a design whose γ is twice the printed γ*, and
    whose feedback equals a design computed through the Python API."""
    out = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--degree", "3", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    gstar = float(next(line.split()[1] for line in text.splitlines()
                       if line.startswith("gamma*")))
    d = fp.HinfDesign.load(out)
    assert d.gamma == pytest.approx(2 * gstar, rel=1e-5)
    robot = fp.load_robot("spong_1dof")
    x0, u0 = robot.equilibrium(np.zeros(1))
    sys_ = robot.taylor(x0, u0, 3)
    ref = fp.solve_hji(fp.HinfProblem(sys_, d.gamma), degree=3)
    x = np.array([0.05, -0.1, 0.02, 0.3])
    np.testing.assert_allclose(d.feedback(x), ref.feedback(x), rtol=1e-10)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["design", "no_such_robot"], "unknown robot"),
        (["design", "spong_1dof", "--gamma", "0.5", "--quiet"], "γ\\*"),
        (["design", "spong_1dof", "--stiffness", "-3", "--quiet"], "stiffness"),
        (["design", "spong_1dof", "--q", "0,0", "--quiet"], "--q"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(argv, match, capsys) -> None:  # type: ignore[no-untyped-def]
    """A user error prints one line on stderr naming the problem, with no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "Traceback" not in err
    import re

    assert re.search(match, err)
