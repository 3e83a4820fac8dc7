"""First use said aloud: a kernel numba compiles (not one it loads) is announced, once."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fjr_pin import _jitcache

numba = pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def _fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_jitcache, "_said", False)


def _new_kernel() -> object:
    """A kernel never compiled before in this process (a new function object, no cache)."""

    def add_one(x: float) -> float:
        return x + 1.0

    return numba.njit(add_one)


def test_a_compile_in_the_block_is_announced_once_on_a_terminal() -> None:
    out = _Terminal()
    with _jitcache.compile_notice("the test kernels", seconds=3, stream=out) as notice:
        assert _new_kernel()(1.0) == 2.0  # type: ignore[operator]
        assert _new_kernel()(1.0) == 2.0  # type: ignore[operator]
    assert out.getvalue() == ("fjr_pin: compiling the test kernels (once, about 3 s; later "
                              "runs load them from the cache)\n")
    assert notice.compiles == 2 and notice.printed
    assert notice.compile_seconds > 0.0


def test_no_compile_a_pipe_or_a_second_block_says_nothing() -> None:
    kernel = _new_kernel()
    kernel(1.0)  # type: ignore[operator]
    out = _Terminal()
    with _jitcache.compile_notice(stream=out) as notice:
        kernel(2.0)  # type: ignore[operator]  # compiled already: no compile event
    assert out.getvalue() == "" and notice.compiles == 0
    pipe = io.StringIO()  # not a terminal: logs and CI stay quiet
    with _jitcache.compile_notice(stream=pipe) as notice:
        _new_kernel()(1.0)  # type: ignore[operator]
    assert pipe.getvalue() == "" and notice.compiles == 1
    with _jitcache.compile_notice(stream=out):  # the pipe's block used up the one notice
        _new_kernel()(1.0)  # type: ignore[operator]
    assert out.getvalue() == ""


def test_forced_notice_is_printed_even_on_a_pipe() -> None:
    pipe = io.StringIO()
    with _jitcache.compile_notice("x", stream=pipe, enabled=True):
        _new_kernel()(1.0)  # type: ignore[operator]
    assert pipe.getvalue().startswith("fjr_pin: compiling x (once, about ")


def _run(code: str, cache: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=300, check=False)


@pytest.mark.slow
def test_a_package_kernel_is_announced_when_compiled_not_when_loaded(tmp_path: Path) -> None:
    """numba's own dispatcher with the cache in a new folder: compiled the first time (the
    notice), loaded from the cache the second (silence)."""
    code = ("import io, numpy as np\n"
            "from fjr_pin import _jitcache\n"
            "from fjr_pin.hinf import fastpoly\n"
            "class T(io.StringIO):\n"
            "    def isatty(self): return True\n"
            "t = T()\n"
            "_jitcache.watch_compiles(stream=t)\n"
            "k = fastpoly.compiled_kernel()\n"
            "out = k(np.ones(2), np.zeros((0, 4), dtype=np.int64), np.ones((1, 3)),\n"
            "        np.empty(3), np.empty(1))\n"
            "assert out[0] == 3.0, out\n"
            "print(t.getvalue(), end='')\n")
    first = _run(code, tmp_path / "cache")
    assert first.returncode == 0, first.stderr
    assert first.stdout == ("fjr_pin: compiling kernels (once, about "
                            f"{_jitcache.COMPILE_SECONDS} s; later runs load them from "
                            "the cache)\n")
    second = _run(code, tmp_path / "cache")
    assert second.returncode == 0, second.stderr
    assert second.stdout == ""
