"""Headless-Chromium checks of the pictures on the 6- and 7-joint arms (UR5, Panda).

Each exported page is rendered at three times (``#t=...``) with layers switched on and off
through the URL fragment, and the screenshots are compared pixel by pixel:

* **ghosts**: the pixels the ghosts change are few next to the links' pixels, and most
  links' pixels keep the links' colour (the ghosts neither cover the links nor blend with
  them); the same measure on the ``ghosts="solid"`` page fails the bound, so the check
  can tell the two drawings apart;
* **grid**: the pixels the grid adds lie mostly below the robot in the picture, reach
  lower than the robot's lowest pixel (the floor in front of the base), and never cross
  the robot's pixels (the grid is behind and under it, never over it);
* **legend**: the exported page and the live viewer's page both show the legend's three
  swatches and its text in the bottom-left corner.

Skipped without a Chromium/Chrome binary (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser import HEIGHT, changed, drawn, needs_browser, page_url, screenshot

from fjr_pin import viz
from fjr_pin.robot.model import FlexibleJointRobot

pytestmark = [needs_browser, pytest.mark.slow]

TIMES = (0.5, 1.5, 2.5)
BARE = "controls=0&legend=0"  # no control panel, no legend


def link_blue(img: np.ndarray) -> np.ndarray:
    """Pixels of the links' blue (RGB 0.30, 0.42, 0.62 lit by meshcat's lights)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b - r > 0.15) & (b - g > 0.08)  # type: ignore[no-any-return]


class Sweep:
    """A run of an n-joint arm: q_i = 0.6 sin(1.5 t + i) [rad], the motors 0.12 rad
    ahead (a visible spring twist), q_d lagging by 0.25 s."""

    def __init__(self, n: int, t_final: float = 3.0) -> None:
        self.t = np.arange(0.0, t_final + 5e-4, 1e-2)
        q = 0.6 * np.sin(1.5 * self.t[:, None] + np.arange(n))
        dq = np.gradient(q, self.t, axis=0)
        self.x = np.column_stack([q, dq, q + 0.12, dq])
        self.q_d = 0.6 * np.sin(1.5 * (self.t[:, None] - 0.25) + np.arange(n))


@pytest.fixture(scope="module", params=["ur5", "panda"])
def arm(request: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    robot = FlexibleJointRobot.from_example_robot_data(request.param, stiffness=100.0,
                                                       motor_inertia=0.5)
    folder = tmp_path_factory.mktemp(f"pictures_{request.param}")
    run = Sweep(robot.n_joints)
    return {"name": request.param, "robot": robot, "run": run, "folder": folder,
            "page": viz.save_html(robot, run, folder / "animation.html")}


def shots(arm: dict[str, Any], page: Path, t: float, *names: str) -> dict[str, np.ndarray]:
    """Screenshots of ``page`` at time ``t``: "links" (ghosts and grid hidden), "ghosts"
    (links and ghosts, no grid), "grid" (links, ghosts and grid)."""
    fragments = {"links": f"{BARE}&grid=0&hide=motor,reference", "ghosts": f"{BARE}&grid=0",
                 "grid": BARE}
    out = {}
    for name in names:
        png = arm["folder"] / f"{page.stem}_{name}_{t}.png"
        out[name] = screenshot(page_url(page, f"t={t}&{fragments[name]}"), png)
    return out


def ghost_share(links: np.ndarray, ghosts: np.ndarray) -> tuple[float, float]:
    """(pixels the ghosts change / the links' pixels, share of the links' blue pixels that
    stay blue with the ghosts drawn)."""
    body = drawn(links)
    blue = link_blue(links)
    return (np.count_nonzero(changed(links, ghosts)) / np.count_nonzero(body),
            np.count_nonzero(blue & link_blue(ghosts)) / np.count_nonzero(blue))


# measured (share, kept): Panda at t = 0.5 s thin 0.25, 75 %, solid 0.79, 11 %;
# UR5 at t = 0.5, 1.5, 2.5 s thin 0.37, 0.33, 0.34 and 78 %, 87 %, 76 %, at 1.5 s solid 0.73
MAX_GHOST_SHARE = 0.5
MIN_BLUE_KEPT = 0.6


@pytest.mark.parametrize("t", TIMES)
def test_ghosts_are_thin_and_the_grid_is_under_the_robot(arm: dict[str, Any],
                                                         t: float) -> None:
    img = shots(arm, arm["page"], t, "links", "ghosts", "grid")
    body = drawn(img["links"])
    assert np.count_nonzero(body) > 3_000, "the robot is not drawn"
    # ghosts: drawn (a visible twist and lag), thin, and the links stay readable
    share, kept = ghost_share(img["links"], img["ghosts"])
    assert 0.01 < share < MAX_GHOST_SHARE, f"ghost pixels / link pixels = {share:.2f}"
    assert kept > MIN_BLUE_KEPT, f"only {kept:.0%} of the links' blue stays blue"
    # grid: the pixels it adds, against the robot's rows
    grid = changed(img["ghosts"], img["grid"])
    rows = np.nonzero(grid)[0]
    robot_rows = np.nonzero(body | drawn(img["ghosts"]))[0]
    assert rows.size > 500, "the grid is not drawn"
    assert rows.max() > robot_rows.max() + 10, "no floor in front of the base"
    assert np.median(rows) > np.median(robot_rows), "the grid is above the robot"
    assert rows.min() > robot_rows.min(), "grid lines above the robot's top"
    over = np.count_nonzero(grid & body)
    assert over < 0.02 * rows.size, f"{over} grid pixels drawn over the links"


def test_solid_ghosts_fail_the_thin_ghost_bound(arm: dict[str, Any]) -> None:
    """The ghost measure tells the drawings apart: full translucent copies of the meshes
    change more pixels than the bound allows."""
    page = viz.save_html(arm["robot"], arm["run"], arm["folder"] / "solid.html",
                         ghosts="solid")
    img = shots(arm, page, TIMES[1], "links", "ghosts")
    share, _ = ghost_share(img["links"], img["ghosts"])
    assert share > MAX_GHOST_SHARE, f"solid ghost pixels / link pixels = {share:.2f}"


def legend_present(img: np.ndarray) -> None:
    """The legend's swatches (link blue, motor orange, reference green) and dark text in
    the bottom-left corner."""
    corner = img[HEIGHT - 160:, :420]
    r, g, b = corner[..., 0], corner[..., 1], corner[..., 2]
    orange = (r > 0.8) & (g > 0.45) & (g < 0.8) & (b < 0.5)
    green = (g - r > 0.25) & (g - b > 0.2)
    text = np.max(corner, axis=-1) < 0.35
    for name, sel in (("blue", link_blue(corner)), ("orange", orange), ("green", green),
                      ("text", text)):
        assert np.count_nonzero(sel) > 40, f"no {name} in the legend's corner"


def test_exported_page_has_the_legend(arm: dict[str, Any]) -> None:
    page = arm["page"]
    with_legend = screenshot(page_url(page, "t=1.5&controls=0"),
                             arm["folder"] / "legend.png")
    legend_present(with_legend)
    without = screenshot(page_url(page, "t=1.5&controls=0&legend=0"),
                         arm["folder"] / "no_legend.png")
    with pytest.raises(AssertionError, match="in the legend's corner"):
        legend_present(without)  # the check fails without the legend


@pytest.mark.parametrize("arm", ["ur5"], indirect=True)
def test_live_viewer_has_the_legend(arm: dict[str, Any]) -> None:
    """`viz.serve` (what `fjr-pin view` runs): the served page shows the same legend."""
    url = viz.serve(arm["robot"], arm["run"])
    try:
        img = screenshot(f"{url}#t=1.5&controls=0", arm["folder"] / "live.png",
                         budget_ms=4000)
    finally:
        viz.close_servers()
    legend_present(img)
    assert np.count_nonzero(drawn(img[: HEIGHT - 170])) > 3_000, "the robot is not drawn"
