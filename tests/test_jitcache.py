"""numba's cache cannot fail a run: a read-only install without HOME, no writable folder
at all, and a damaged cache file each give the right result and one CacheWarning."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SCRIPT = textwrap.dedent("""
    import json, sys, warnings
    mode, kernels = sys.argv[1], sys.argv[2]
    sys.path.insert(0, kernels)
    import numba
    import numba.core.caching as caching

    def deny(self):  # what numba's locators meet on a read-only install / without HOME
        raise PermissionError(13, "Permission denied")

    if mode in ("readonly-nohome", "nothing"):
        caching.InTreeCacheLocator.ensure_cache_path = deny
        caching.UserWideCacheLocator.ensure_cache_path = deny
    if mode == "nothing":
        caching.UserProvidedCacheLocator.ensure_cache_path = deny
    from fjr_pin.hinf.fastpoly import jit
    import tiny_kernel
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = jit(tiny_kernel.cubic, fastmath=False)
        value = f(1.5)
    print(json.dumps({"value": value, "cache_dir": numba.config.CACHE_DIR,
                      "warnings": [str(w.message) for w in caught
                                   if type(w.message).__name__ == "CacheWarning"]}))
""")


def _run(tmp_path: Path, mode: str, cache_dir: Path | None = None) -> dict[str, object]:
    kernels = tmp_path / "site"
    kernels.mkdir(exist_ok=True)
    (kernels / "tiny_kernel.py").write_text("def cubic(x):\n    return x * x * x + 1.0\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("HOME", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env["TMPDIR"] = str(tmp_path / "tmp")
    (tmp_path / "tmp").mkdir(exist_ok=True)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    out = subprocess.run([sys.executable, "-c", SCRIPT, mode, str(kernels)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rec: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    assert rec["value"] == 1.5**3 + 1.0
    return rec


@pytest.mark.slow
def test_read_only_install_without_home_caches_in_a_private_folder(tmp_path: Path) -> None:
    rec = _run(tmp_path, "readonly-nohome")
    folder = tmp_path / "tmp" / f"fjr_pin-numba-cache-{os.getuid()}"
    assert rec["cache_dir"] == str(folder)
    assert rec["warnings"] == [
        f"numba cannot cache the compiled kernels beside the installed package or in the "
        f"user's cache folder (cannot cache function 'cubic': no locator available for file "
        f"'{tmp_path / 'site' / 'tiny_kernel.py'}'); caching them in '{folder}' (set "
        f"NUMBA_CACHE_DIR to choose a folder)"]
    assert oct(folder.stat().st_mode & 0o777) == "0o700"
    assert list(folder.rglob("*.nbi"))  # the kernel was cached there


@pytest.mark.slow
def test_no_writable_folder_at_all_runs_without_a_cache(tmp_path: Path) -> None:
    rec = _run(tmp_path, "nothing")
    assert rec["cache_dir"] == ""
    assert len(rec["warnings"]) == 1  # type: ignore[arg-type]
    assert str(rec["warnings"][0]).startswith(  # type: ignore[index]
        "numba cannot cache the compiled kernels (cannot cache function 'cubic': no locator "
        "available")
    assert str(rec["warnings"][0]).endswith(  # type: ignore[index]
        "they are compiled again in every process (set NUMBA_CACHE_DIR to a writable folder "
        "to cache them)")


@pytest.mark.slow
def test_a_damaged_cache_file_is_replaced_not_fatal(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    assert _run(tmp_path, "plain", cache)["warnings"] == []
    index = list(cache.rglob("*.nbi"))
    assert len(index) == 1
    index[0].write_bytes(b"\x00garbage, not a pickle")
    rec = _run(tmp_path, "plain", cache)
    assert len(rec["warnings"]) == 1  # type: ignore[arg-type]
    msg = str(rec["warnings"][0])  # type: ignore[index]
    assert msg.startswith("numba's cache of the compiled kernel cubic could not be read "
                          "(UnpicklingError: ")
    assert msg.endswith(f"; removed the damaged '{index[0]}'; compiling it again (the run is "
                        "not affected)")
    assert _run(tmp_path, "plain", cache)["warnings"] == []  # written afresh
