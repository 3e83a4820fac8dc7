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
"""

from __future__ import annotations

import os
import stat
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["CacheWarning", "fallback_cache_dir", "njit_cached"]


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
