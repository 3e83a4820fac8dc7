"""The drawing and saving functions refuse what is not a result or a robot in the
library's words (a ParameterError naming the argument), never with a builtin error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import fjr_pin as fp
from fjr_pin import viz

NOT_RESULTS = [None, "out/sim", {"t": [0.0, 1.0]}, 3.5, object()]

PLOTS = [viz.plot_tracking_error, viz.plot_effort, viz.plot_spring_twist,
         viz.plot_estimation_error]


@pytest.mark.parametrize("bad", NOT_RESULTS, ids=lambda b: type(b).__name__)
@pytest.mark.parametrize("plot", PLOTS, ids=lambda f: f.__name__)
def test_a_plot_refuses_what_is_not_a_result(plot: Any, bad: object, tmp_path: Path) -> None:
    with pytest.raises(fp.ParameterError, match="`result` must be a simulation result"):
        plot(bad, tmp_path / "p.png")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("bad", NOT_RESULTS, ids=lambda b: type(b).__name__)
def test_save_html_refuses_what_is_not_a_result(spong: fp.FlexibleJointRobot, bad: object,
                                                tmp_path: Path) -> None:
    with pytest.raises(fp.ParameterError, match="`result` must be a simulation result"):
        viz.save_html(spong, bad, tmp_path / "a.html")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("bad", [None, "spong_1dof", 1.0])
def test_an_animation_refuses_what_is_not_a_robot(bad: object, tmp_path: Path) -> None:
    with pytest.raises(fp.ParameterError, match="`robot` must be a FlexibleJointRobot"):
        viz.build_animation(bad, None)  # type: ignore[arg-type]
