"""`result.save` of a 5 s run of a 6-joint arm: at most 3 MB of HTML.

The time of the save (at most 3 s of CPU) is a benchmark, not a test, since a shared
machine's load changes it: ``benchmarks/save_budget.py`` prints it.

The animation page holds each mesh once (the ghosts take the links' geometry in the
page), sends the mesh index as 16-bit integers and the keyframes as float32 arrays; the
ghosts still render as whole arms (checked in headless Chromium when it is installed).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from browser import drawn, needs_browser, page_url, screenshot

import fjr_pin as fp
from fjr_pin import viz

MB = 1_000_000


@pytest.fixture(scope="module")
def run(ur5: fp.FlexibleJointRobot) -> tuple[fp.FlexibleJointRobot, fp.SimulationResult, object]:
    q = np.zeros(6)
    q[1] = -0.5
    ctrl = fp.HinfTrackingController(ur5, fp.Sinusoid(0.2, 1.0, offset=list(q)), degree=1)
    x0 = ctrl.desired(0.0)[0] + np.r_[0.2 * np.ones(6), np.zeros(18)]
    result = fp.simulate(ur5.perturbed(relative=0.1, seed=1), ctrl, 5.0, x0=x0)
    assert result.success and result.t.size == 5001
    return ur5, result, ctrl


@pytest.mark.slow
def test_save_of_a_5_s_run_is_small(run: tuple, tmp_path: Path) -> None:
    """The animation page of a 5 s, 1 kHz UR5 run is at most 3 MB."""
    robot, result, ctrl = run
    result.save(tmp_path / "r0", value_fn=ctrl.value)  # type: ignore[attr-defined]
    html = (tmp_path / "r0" / "animation.html").stat().st_size
    assert html <= 3 * MB, f"animation.html is {html / MB:.2f} MB"


@pytest.mark.slow
def test_each_mesh_is_sent_once(run: tuple, tmp_path: Path) -> None:
    robot, result, _ = run
    page = viz.save_html(robot, result, tmp_path / "a.html", ghosts="solid")
    text = page.read_text(encoding="utf-8")
    info = json.loads(re.search(r'id="fjr-info">(.*?)</script>', text, re.S).group(1))
    layers = [layer["name"] for layer in info["layers"]]
    assert {"link", "motor", "reference"} <= set(layers)
    n_meshes = sum(1 for p in viz.load_robot_geometry(robot) if p.kind == "mesh")
    assert n_meshes > 0
    # every ghost mesh names the link mesh it shares
    assert len(info["shared"]) == n_meshes * (len(layers) - 1)
    for ghost, link in info["shared"]:
        assert "/link/" in link and "/link/" not in ghost
        assert ghost.rsplit("/", 1)[1] == link.rsplit("/", 1)[1]
    anim = json.loads(re.search(r'id="fjr-animation">(.*?)</script>', text, re.S).group(1))
    assert anim["animations"] and all(tr["width"] in (3, 4) for a in anim["animations"]
                                      for tr in a["tracks"])


@pytest.mark.slow
@needs_browser
def test_the_ghosts_are_drawn_with_the_shared_meshes(run: tuple, tmp_path: Path) -> None:
    robot, result, _ = run
    page = viz.save_html(robot, result, tmp_path / "a.html", grid=False, ghosts="solid")
    ghost = screenshot(page_url(page, "t=0.05&controls=0&legend=0&hide=link,motor"),
                       tmp_path / "ghost.png", budget_ms=3000)
    # the reference ghost alone covers an arm's worth of pixels, not a few placeholders
    assert np.count_nonzero(drawn(ghost)) > 2000
    r, g, b = ghost[..., 0], ghost[..., 1], ghost[..., 2]
    assert np.count_nonzero((g - r > 0.1) & (g - b > 0.1)) > 1000  # green
