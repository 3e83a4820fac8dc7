"""Headless-Chromium test of the exported meshcat page: the robot is drawn and it moves.

The page is a local file; Chromium renders WebGL in software (``--disable-gpu``).  Two
ways of moving the animation are checked:

* seeking: the URL fragment ``#t=SECONDS`` pauses the animation at that time;
* playing: without a fragment the page autoplays, so a longer virtual-time budget
  shows a later pose.

Pixels are counted against the page's uniform white background (grid and control panel
hidden).  Skipped only if no Chromium/Chrome binary is installed (CI installs Debian's
``chromium``).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import pytest
from browser import HEIGHT, changed, drawn, needs_browser, page_url, screenshot

from fjr_pin import viz
from fjr_pin.robot.model import FlexibleJointRobot

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
pytestmark = needs_browser

MIN_ROBOT_PIXELS = 2_000  # of 480 000; the 1-DOF arm covers ~5 000 at this camera
MIN_MOVED_PIXELS = 2_000


def moved(a: np.ndarray, b: np.ndarray) -> int:
    """How many pixels differ between two screenshots."""
    return int(np.count_nonzero(changed(a, b)))


class Swing:
    """A run with q = 0.9 sin 2t [rad], θ = q + 0.1 cos 3t, q_d lagging by 0.2 s."""

    def __init__(self, t_final: float = 3.0) -> None:
        self.t = np.arange(0.0, t_final + 5e-4, 1e-3)
        q = 0.9 * np.sin(2 * self.t)
        th = q + 0.1 * np.cos(3 * self.t)
        self.x = np.column_stack([q, np.gradient(q, self.t), th, np.gradient(th, self.t)])
        self.q_d = 0.9 * np.sin(2 * (self.t - 0.2))[:, None]


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    out = tmp_path_factory.mktemp("browser") / "animation.html"
    # q = 0.9 sin 2t: +0.9 rad at t = π/4 s, −0.9 rad at t = 3π/4 s
    return viz.save_html(robot, Swing(), out, grid=False)


def test_seek_draws_the_robot_at_two_times(page: Path) -> None:
    a = screenshot(page_url(page, "t=0.785&controls=0"), page.with_name("seek_a.png"))
    b = screenshot(page_url(page, "t=2.356&controls=0"), page.with_name("seek_b.png"))
    for img in (a, b):
        assert np.count_nonzero(drawn(img)) > MIN_ROBOT_PIXELS
        # the opaque link is drawn in its own blue, not only the ghosts
        r, g, bl = img[..., 0], img[..., 1], img[..., 2]
        assert np.count_nonzero((bl - r > 0.2) & (bl - g > 0.1)) > 200
    assert moved(a, b) > MIN_MOVED_PIXELS
    # the same time twice gives the same picture (the seek is deterministic)
    a2 = screenshot(page_url(page, "t=0.785&controls=0"), page.with_name("seek_a2.png"))
    assert moved(a, a2) < 50


def test_page_autoplays(page: Path) -> None:
    early = screenshot(page_url(page, "controls=0"), page.with_name("play_early.png"),
                       budget_ms=500)
    late = screenshot(page_url(page, "controls=0"), page.with_name("play_late.png"),
                      budget_ms=2500)
    assert np.count_nonzero(drawn(early)) > MIN_ROBOT_PIXELS
    assert np.count_nonzero(drawn(late)) > MIN_ROBOT_PIXELS
    assert moved(early, late) > MIN_MOVED_PIXELS


# ------------------------------------------------------------------ legend and framing
class BigSwing:
    """A 2-DOF run that sweeps the arm far: q1 = 1.4 sin t, q2 = 1.2 sin 1.3t [rad],
    θ = q + 0.15 (a visible spring twist), q_d lagging by 0.3 s."""

    def __init__(self, t_final: float = 6.0) -> None:
        self.t = np.arange(0.0, t_final + 5e-4, 1e-2)
        q = np.column_stack([1.4 * np.sin(self.t), 1.2 * np.sin(1.3 * self.t)])
        dq = np.gradient(q, self.t, axis=0)
        self.x = np.column_stack([q, dq, q + 0.15, dq])
        self.q_d = np.column_stack([1.4 * np.sin(self.t - 0.3), 1.2 * np.sin(1.3 * (self.t - 0.3))])


@pytest.fixture(scope="module")
def arm_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    out = tmp_path_factory.mktemp("browser_arm") / "animation.html"
    return viz.save_html(robot, BigSwing(), out, grid=False)


@pytest.mark.parametrize("t", [1.2, 2.9, 4.6])
def test_robot_stays_inside_the_frame(arm_page: Path, t: float) -> None:
    """At three seek times the whole drawing (links and both ghosts) is inside the
    picture: nothing drawn within 6 px of the border, and the robot is drawn."""
    img = screenshot(page_url(arm_page, f"t={t}&controls=0&legend=0"),
                     arm_page.with_name(f"frame_{t}.png"))
    mask = drawn(img)
    assert np.count_nonzero(mask) > 600  # thin links: ~1 700 pixels at this camera
    m = 6
    border = np.concatenate([mask[:m].ravel(), mask[-m:].ravel(), mask[:, :m].ravel(),
                             mask[:, -m:].ravel()])
    assert np.count_nonzero(border) == 0, f"{np.count_nonzero(border)} pixels on the border"


def test_legend_is_visible_and_hides_layers(arm_page: Path) -> None:
    """The legend shows its three swatches (link blue, motor orange, reference green) in
    the bottom-left corner; `hide=motor,reference` removes the ghosts from the scene."""
    img = screenshot(page_url(arm_page, "t=2&controls=0"), arm_page.with_name("legend.png"))
    corner = img[HEIGHT - 160:, :420]
    r, g, b = corner[..., 0], corner[..., 1], corner[..., 2]
    blue = (b - r > 0.2) & (b - g > 0.1)
    orange = (r > 0.8) & (g > 0.45) & (g < 0.8) & (b < 0.5)
    green = (g - r > 0.25) & (g - b > 0.2)
    text = np.max(corner, axis=-1) < 0.35  # dark legend text
    for name, sel in (("blue", blue), ("orange", orange), ("green", green), ("text", text)):
        assert np.count_nonzero(sel) > 40, name
    bare = screenshot(page_url(arm_page, "t=2&controls=0&legend=0"),
                     arm_page.with_name("bare.png"))
    only = screenshot(page_url(arm_page, "t=2&controls=0&legend=0&hide=motor,reference"),
                     arm_page.with_name("only_links.png"))
    # the two thin ghosts add about a quarter to the drawing (≈ 830 → 610 pixels here)
    assert np.count_nonzero(drawn(only)) < 0.85 * np.count_nonzero(drawn(bare))
    assert moved(only, bare) > 100
