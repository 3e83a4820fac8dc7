"""numba's on-disk cache of the compiled kernels, made unable to fail a run.

numba caches compiled machine code beside the source (``__pycache__``) or in the user's
cache folder (``~/.cache``).  Either can be impossible (a read-only install and no
``HOME``: numba raises "cannot cache function …: no locator available"), and a damaged
cache file makes every load raise (``UnpicklingError``).  :func:`njit_cached` compiles a
kernel so that neither can fail the run:

1. numba's own cache locations, or ``NUMBA_CACHE_DIR`` if set;
2. if none can be written, a private per-user folder in the temporary directory,
   ``<tmp>/fjr_pin-numba-cache-<uid>`` (mode 0700, refused if it is a symlink, belongs to
   someone else or is writable by others: cached code is executed);
3. if that fails too, no cache (each process compiles again).

A cache file that cannot be read is reported, removed (it is the index of this kernel's
own cache) and the kernel compiled again; a cache that cannot be written is skipped.
Each of these gives one :class:`CacheWarning` per process, never an error.

A first compile is said aloud: :func:`watch_compiles` (installed by the package's one
kernel loader, :func:`fjr_pin.hinf.fastpoly.jit`) prints :data:`COMPILE_NOTICE` once per
process, on a terminal, when numba starts compiling a kernel of the package — not when it
loads one from the cache — and :func:`compile_notice` does the same for one block of code
(any kernel, with its own label), e.g. around the first call of a dispatcher.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

__all__ = ["COMPILE_NOTICE", "COMPILE_SECONDS", "CacheWarning", "compile_notice",
           "fallback_cache_dir", "njit_cached", "watch_compiles"]

#: CPU seconds a first run pays to compile the kernels it uses, rounded up from the cold-
#: start benchmark (``benchmarks/cold_start.py``, an empty numba cache against a warm one,
#: on a 2-core machine): about 6 s for ``fjr-pin simulate ur5 --t-final 2``, 5 s for a
#: 64-state ``solve_hji`` and 2 s for the paper's 1-DOF study.
COMPILE_SECONDS = 6
#: The line :func:`watch_compiles` and :func:`compile_notice` print (``{what}``: a label)
COMPILE_NOTICE = ("fjr_pin: compiling {what} (once, about {seconds} s; later runs load them "
                  "from the cache)")


class CacheWarning(UserWarning):
    """numba's cache of the compiled kernels could not be used as usual (runs go on)."""


_warned: set[str] = set()


def _warn_once(kind: str, message: str) -> None:
    if kind not in _warned:
        _warned.add(kind)
        warnings.warn(message, CacheWarning, stacklevel=3)


def fallback_cache_dir() -> Path | None:
    """The private per-user cache folder in the temporary directory, or None.

    Created with mode 0700 if missing; None if it cannot be created, or if what is
    there is a symlink, not a folder, not the user's own, or writable by group or others.
    """
    uid = os.getuid() if hasattr(os, "getuid") else 0
    d = Path(tempfile.gettempdir()) / f"fjr_pin-numba-cache-{uid}"
    try:
        d.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(d)
    except OSError:
        return None
    if (not stat.S_ISDIR(st.st_mode) or st.st_uid != uid
            or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
        return None
    return d


class _GuardedCache:
    """A numba function cache whose load and save never raise (see the module)."""

    def __init__(self, cache: Any, name: str) -> None:
        self._cache = cache
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._cache, attr)

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return self._cache.load_overload(sig, target_context)
        except Exception as exc:
            index = getattr(getattr(self._cache, "_cache_file", None), "_index_path", None)
            removed = ""
            if isinstance(index, str):
                try:
                    os.unlink(index)
                    removed = f"; removed the damaged '{index}'"
                except OSError:
                    removed = f"; delete '{index}' to stop this warning"
            _warn_once("load", f"numba's cache of the compiled kernel {self._name} could not "
                               f"be read ({type(exc).__name__}: {exc}){removed}; compiling "
                               "it again (the run is not affected)")
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        try:
            self._cache.save_overload(sig, data)
        except Exception as exc:
            _warn_once("save", f"numba's cache of the compiled kernel {self._name} could not "
                               f"be written ({type(exc).__name__}: {exc}); it will be "
                               "compiled again in the next process (the run is not affected)")


def njit_cached(numba: Any, fn: Callable[..., Any], **options: Any) -> Any:
    """``numba.njit(cache=True, **options)(fn)``, falling back as the module says.

    Returns numba's dispatcher (with caching on, in the fallback folder, or off).
    """
    name = getattr(fn, "__qualname__", repr(fn))
    try:
        disp = numba.njit(cache=True, **options)(fn)
    except Exception as exc:  # "cannot cache function …: no locator available"
        folder = None if numba.config.CACHE_DIR else fallback_cache_dir()
        disp = None
        if folder is not None:
            numba.config.CACHE_DIR = str(folder)
            try:
                disp = numba.njit(cache=True, **options)(fn)
            except Exception:
                numba.config.CACHE_DIR = ""
        if disp is not None:
            _warn_once("locate", f"numba cannot cache the compiled kernels beside the "
                                 f"installed package or in the user's cache folder ({exc}); "
                                 f"caching them in '{folder}' (set NUMBA_CACHE_DIR to "
                                 "choose a folder)")
        else:
            _warn_once("locate", f"numba cannot cache the compiled kernels ({exc}); they are "
                                 "compiled again in every process (set NUMBA_CACHE_DIR to a "
                                 "writable folder to cache them)")
            disp = numba.njit(**options)(fn)
    cache = getattr(disp, "_cache", None)
    if cache is not None and hasattr(cache, "load_overload"):
        disp._cache = _GuardedCache(cache, name)
    return disp


# ------------------------------------------------------------------ compile notices
def _is_terminal(stream: Any) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (OSError, ValueError):  # a closed stream
        return False


class _Notice:
    """A numba event listener that prints one line at the first compile it sees.

    ``modules``: only kernels whose Python function lives in a module with this prefix
    count (``""``: any kernel).  Thread-safe; ``printed`` says whether it printed.
    """

    def __init__(self, what: str, seconds: float, stream: TextIO | None, enabled: bool | None,
                 modules: str) -> None:
        self.what = what
        self.seconds = seconds
        self.stream = stream
        self.enabled = enabled
        self.modules = modules
        self.printed = False
        self.compiles = 0
        self.compile_seconds = 0.0
        self._started: dict[int, float] = {}
        self._lock = threading.Lock()

    def _ours(self, event: Any) -> bool:
        disp = (getattr(event, "data", None) or {}).get("dispatcher")
        module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
        return module.startswith(self.modules)

    def on_start(self, event: Any) -> None:
        if not self._ours(event):
            return
        global _said
        with self._lock:
            self.compiles += 1
            self._started[id(event.data.get("dispatcher"))] = time.perf_counter()
            if self.printed or _said or (self is _watcher and _active):
                return  # once per process; an open compile_notice block speaks instead
            self.printed = _said = True
        out = sys.stderr if self.stream is None else self.stream
        if self.enabled is False or (self.enabled is None and not _is_terminal(out)):
            return
        seconds = f"{self.seconds:g}"
        out.write(COMPILE_NOTICE.format(what=self.what, seconds=seconds) + "\n")
        out.flush()

    def on_end(self, event: Any) -> None:
        if not self._ours(event):
            return
        with self._lock:
            t0 = self._started.pop(id(event.data.get("dispatcher")), None)
            if t0 is not None:
                self.compile_seconds += time.perf_counter() - t0

    # numba's Listener interface (kept duck-typed so this module never imports numba)
    def notify(self, event: Any) -> None:
        if event.is_start:
            self.on_start(event)
        elif event.is_end:
            self.on_end(event)


def _listener(numba_event: Any, notice: _Notice) -> Any:
    """``notice`` wrapped as a :class:`numba.core.event.Listener` (numba checks the type)."""

    class _Adapter(numba_event.Listener):  # type: ignore[misc]
        def on_start(self, event: Any) -> None:
            notice.on_start(event)

        def on_end(self, event: Any) -> None:
            notice.on_end(event)

    return _Adapter()


_watcher: _Notice | None = None
#: whether a notice was printed in this process; open compile_notice blocks
_said = False
_active = 0


def watch_compiles(stream: TextIO | None = None, enabled: bool | None = None) -> bool:
    """Announce the first compile of any of the package's kernels, once per process.

    Installs a listener on numba's ``"numba:compile"`` event, which numba raises only when
    it compiles (a kernel loaded from the on-disk cache raises none).  The first compile of
    a kernel defined in ``fjr_pin`` prints :data:`COMPILE_NOTICE` (what: ``kernels``) on
    ``stream`` (default stderr) — only if it is a terminal, unless ``enabled`` says
    otherwise — before the compile starts.  Idempotent; returns whether it installed the
    listener now (False if it was installed before or numba is missing).
    """
    global _watcher
    if _watcher is not None:
        return False
    try:
        from numba.core import event as numba_event
    except ImportError:  # pragma: no cover - numba is a dependency
        return False
    _watcher = _Notice("kernels", COMPILE_SECONDS, stream, enabled, "fjr_pin")
    listener = _listener(numba_event, _watcher)
    numba_event.register("numba:compile", listener)  # type: ignore[no-untyped-call]
    return True


@contextmanager
def compile_notice(what: str = "kernels", *, seconds: float = COMPILE_SECONDS,
                   stream: TextIO | None = None, enabled: bool | None = None
                   ) -> Iterator[_Notice]:
    """Within the block, the first numba compile prints :data:`COMPILE_NOTICE` once.

    For code that calls a compiled kernel for the first time (``what`` names it, e.g.
    ``"the simulation kernels"``; ``seconds`` the expected compile time)::

        with compile_notice("the simulation kernels"):
            kernel(*args)

    Any kernel compiled inside the block counts (a kernel loaded from the cache does not).
    The line goes to ``stream`` (default stderr), only on a terminal unless ``enabled``,
    and at most once per process (with :func:`watch_compiles`'s notice).
    The yielded object tells what happened: ``.compiles`` (kernels compiled in the block),
    ``.compile_seconds`` (wall time numba spent compiling) and ``.printed``.
    """
    notice = _Notice(what, seconds, stream, enabled, "")
    try:
        from numba.core import event as numba_event
    except ImportError:  # pragma: no cover - numba is a dependency
        yield notice
        return
    global _active
    listener = _listener(numba_event, notice)
    numba_event.register("numba:compile", listener)  # type: ignore[no-untyped-call]
    _active += 1
    try:
        yield notice
    finally:
        _active -= 1
        numba_event.unregister("numba:compile", listener)  # type: ignore[no-untyped-call]
