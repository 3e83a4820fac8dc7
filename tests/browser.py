"""Headless Chromium for the picture tests: one launcher, one screenshot reader.

``screenshot(url, out)`` renders ``url`` (a ``file://`` page or the live viewer's
``http://127.0.0.1:PORT``) in a fresh profile beside ``out`` and returns the picture as
(H, W, 3) floats in [0, 1].  ``needs_browser`` skips a test module where no
Chromium/Chrome binary is installed (CI installs Debian's ``chromium``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which(
    "google-chrome"
)
needs_browser = pytest.mark.skipif(
    BROWSER is None, reason="no chromium / chromium-browser / google-chrome on PATH")

WIDTH, HEIGHT = 800, 600


def screenshot(url: str, out: Path, *, budget_ms: int = 1500) -> np.ndarray:
    """Render ``url`` headless (``WIDTH`` × ``HEIGHT``) and return the screenshot.

    Chromium renders WebGL in software (``--disable-gpu``) for ``budget_ms`` of virtual
    time; a run that hangs (it rarely does, on a busy machine) is killed with its helper
    processes and tried once more.
    """
    from matplotlib.image import imread

    assert BROWSER is not None
    profile = out.parent / ("profile_" + out.stem)
    cmd = [
        BROWSER, "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--allow-file-access-from-files", "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--screenshot={out}", f"--window-size={WIDTH},{HEIGHT}",
        f"--virtual-time-budget={budget_ms}", url,
    ]
    err = b""
    for _ in range(2):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)
        try:
            err = proc.communicate(timeout=90)[1]
            break
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # Chromium and its helper processes
            err = proc.communicate()[1]
    shutil.rmtree(profile, ignore_errors=True)
    assert out.is_file(), f"no screenshot (exit {proc.returncode}): {err[-2000:]!r}"
    img = np.asarray(imread(out), dtype=float)[..., :3]
    assert img.shape == (HEIGHT, WIDTH, 3)
    return img


def page_url(page: Path, fragment: str = "") -> str:
    """The ``file://`` URL of ``page`` with an optional ``#fragment``."""
    return page.resolve().as_uri() + (f"#{fragment}" if fragment else "")


def drawn(img: np.ndarray) -> np.ndarray:
    """Mask of pixels that differ from the white background."""
    return np.max(np.abs(img - 1.0), axis=-1) > 0.15  # type: ignore[no-any-return]


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask of pixels that differ between two screenshots."""
    return np.max(np.abs(a - b), axis=-1) > 0.15  # type: ignore[no-any-return]
