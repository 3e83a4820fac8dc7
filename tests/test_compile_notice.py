"""First use said aloud: a kernel about to be compiled is announced on a terminal, once."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fjr_pin.hinf import fastpoly

ROOT = Path(__file__).resolve().parents[1]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Dispatcher:
    def __init__(self, index: Path) -> None:
        self._cache = type("Cache", (), {"_index_path": str(index)})()


@pytest.fixture(autouse=True)
def _fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fastpoly, "_announced", False)


def test_a_missing_cache_is_announced_once_on_a_terminal(tmp_path: Path) -> None:
    out = _Terminal()
    assert fastpoly.announce_compile(_Dispatcher(tmp_path / "k.nbi"), out)
    assert out.getvalue() == (f"fjr_pin: compiling kernels (once, about "
                              f"{fastpoly.COMPILE_SECONDS} s; later runs load them from "
                              "the cache)\n")
    assert not fastpoly.announce_compile(_Dispatcher(tmp_path / "other.nbi"), out)
    assert out.getvalue().count("compiling") == 1


def test_a_cached_kernel_or_a_pipe_says_nothing(tmp_path: Path) -> None:
    index = tmp_path / "k.nbi"
    index.write_bytes(b"")
    out = _Terminal()
    assert not fastpoly.announce_compile(_Dispatcher(index), out)
    assert out.getvalue() == ""
    pipe = io.StringIO()  # not a terminal: logs and CI stay quiet
    assert not fastpoly.announce_compile(_Dispatcher(tmp_path / "missing.nbi"), pipe)
    assert pipe.getvalue() == ""


@pytest.mark.slow
def test_a_real_kernel_with_an_empty_cache_is_announced(tmp_path: Path) -> None:
    """numba's own dispatcher, with the cache in a new folder: the index is missing."""
    code = ("import io, numpy as np\n"
            "from fjr_pin.hinf import fastpoly\n"
            "class T(io.StringIO):\n"
            "    def isatty(self): return True\n"
            "t = T()\n"
            "fastpoly.announce_compile = (lambda f: lambda d, s=None: f(d, t))("
            "fastpoly.announce_compile)\n"
            "k = fastpoly.compiled_kernel()\n"
            "print(t.getvalue(), end='')\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("fjr_pin: compiling kernels (once, about")
