"""Atomic file writes and result folders.

An interrupted write leaves the old file or folder (or none) intact, never a partial one.

* :func:`atomic_path` / :func:`atomic_write_text`: one file, written beside its target
  and renamed over it (``os.replace`` replaces a symlink itself, never the file it points
  to).  The file gets the usual ``0o666 & ~umask`` mode, not ``mkstemp``'s 0600.
* :func:`result_folder`: a whole folder, written into a hidden sibling and renamed into
  place after a completion marker (:data:`MARKER`) that lists every file with its size
  and SHA-256.  :func:`check_result_folder` is what readers (``fjr-pin view``) call: it
  refuses a folder without the marker, with a symlink, or with a file that does not
  match the marker.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .exceptions import ParameterError, ResultFolderError

__all__ = [
    "MARKER",
    "array_text",
    "atomic_path",
    "atomic_write_text",
    "check_output_path",
    "check_result_folder",
    "result_folder",
    "script_json",
]

#: Completion marker of a result folder, written last.
MARKER = "COMPLETE.json"
_MARKER_FORMAT = "fjr_pin.result_folder"
#: Files of a result folder; a folder holding only such files (one written before the
#: marker existed) may be replaced too.
_RESULT_FILE = re.compile(r"(metrics|run)\.json|report\.md|result\.npz|animation\.html|"
                          r"robot\.urdf|[\w-]+\.(png|svg)")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path that replaces ``path`` atomically on success.

    Yield a temporary path beside ``path``; on success it replaces ``path`` atomically
    (``os.replace``), on any exception it is removed.  The temporary name keeps the
    suffix of ``path`` (so writers that pick a format from it, like matplotlib, work).
    The final file has mode ``0o666 & ~umask`` (like ``open(path, "w")``).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.is_dir() and not target.is_symlink():
        raise ParameterError(f"'{target}' is a folder; give a file name to write to")
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.",
                               suffix=target.suffix + ".tmp" if not target.suffix
                               else ".tmp" + target.suffix)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, flushed to disk; returns the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


def check_output_path(path: str | os.PathLike[str] | None, name: str = "out") -> Path:
    """``path`` as a folder to (re)write, or :class:`ParameterError`.

    Refused: an empty path (which would mean the working directory), an existing
    non-folder, and an existing non-empty folder that is not a result folder (it holds
    no :data:`MARKER`, and files other than a result's), so that writing a result never
    deletes unrelated files.
    """
    if path is None or not str(path).strip():
        raise ParameterError(
            f"`{name}` must name a folder to write the result into, got an empty path "
            f"{str(path or '')!r}; give e.g. out/run1"
        )
    p = Path(path)
    if os.path.lexists(p) and not p.is_dir():
        raise ParameterError(
            f"`{name}` = '{p}' exists and is not a folder; choose another folder name"
        )
    if p.is_dir():
        entries = [e for e in os.listdir(p) if not e.startswith(".")]
        if entries and not (p / MARKER).is_file() and not all(
                _RESULT_FILE.fullmatch(e) and (p / e).is_file() for e in entries):
            raise ParameterError(
                f"`{name}` = '{p}' is a non-empty folder that is not an fjr_pin result "
                f"folder (no {MARKER}); choose a new or empty folder (it would be replaced)"
            )
    return p


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _listing(folder: Path) -> dict[str, dict[str, object]]:
    files: dict[str, dict[str, object]] = {}
    for entry in sorted(os.listdir(folder)):
        p = folder / entry
        st = os.lstat(p)
        if entry == MARKER:
            continue
        if stat.S_ISLNK(st.st_mode):
            raise ResultFolderError(f"'{p}' is a symlink; a result folder holds plain files")
        if stat.S_ISREG(st.st_mode):
            files[entry] = {"size": st.st_size, "sha256": _digest(p)}
    return files


@contextmanager
def result_folder(path: str | os.PathLike[str], name: str = "out") -> Iterator[Path]:
    """Yield a fresh hidden folder beside ``path`` to write a result into.

    On success the marker :data:`MARKER` (every file with its size and SHA-256) is
    written last, and the folder replaces ``path``: an old result folder at ``path`` is
    renamed aside, the new one renamed into place, and the old one deleted.  At every
    instant ``path`` is either the old complete folder, absent, or the new complete
    folder.  On any exception (Ctrl-C, a full disk) the hidden folder is deleted.
    ``path`` is checked by :func:`check_output_path` first.
    """
    target = check_output_path(path, name)
    parent = target.parent if str(target.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.partial-"))
    old: Path | None = None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        record = {"format": _MARKER_FORMAT, "format_version": 1, "files": _listing(tmp)}
        atomic_write_text(tmp / MARKER, json.dumps(record, indent=2) + "\n")
        if os.path.lexists(target):
            check_output_path(target, name)  # still a result folder (or empty)?
            old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.old-"))
            os.rmdir(old)
            os.rename(target, old)
        os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not os.path.lexists(target):
            os.rename(old, target)  # put the old folder back
            old = None
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def check_result_folder(path: str | os.PathLike[str]) -> dict[str, dict[str, object]]:
    """The files of a complete result folder, or :class:`ResultFolderError`.

    The folder must hold :data:`MARKER`, no symlinks, and every file the marker lists with
    its recorded size and SHA-256 (a truncated or swapped file is refused).
    """
    d = Path(path)
    if d.is_symlink() or not d.is_dir():
        raise ResultFolderError(f"'{d}' is not a result folder (not a plain folder)")
    m = d / MARKER
    if m.is_symlink() or not m.is_file():
        raise ResultFolderError(
            f"'{d}' has no completion marker {MARKER}: it is not a result folder, or its "
            "writing was interrupted; write it again (`fjr-pin simulate/run --out`, "
            "`result.save(dir)`)"
        )
    try:
        rec = json.loads(m.read_text(encoding="utf-8"))
        listed = dict(rec["files"])
        fmt = rec.get("format")
    except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as exc:
        raise ResultFolderError(f"'{m}' is not a valid completion marker ({exc})") from None
    if fmt != _MARKER_FORMAT:
        raise ResultFolderError(f"'{m}' is not a completion marker (format {fmt!r})")
    found = _listing(d)
    for fname, meta in listed.items():
        if fname not in found:
            raise ResultFolderError(f"'{d / fname}' is listed in {MARKER} but missing")
        if found[fname] != meta:
            raise ResultFolderError(
                f"'{d / fname}' does not match {MARKER} (size or checksum differs: the "
                "folder was changed or damaged after it was written); write it again"
            )
    return listed


def script_json(value: object) -> str:
    r"""``json.dumps(value)`` made safe to embed in an HTML ``<script>`` element.

    ``<``, ``>`` and ``&`` become ``\u003c``, ``\u003e``, ``\u0026`` (so no ``</script>``
    or ``<!--`` can end or alter the script, whatever a robot or joint name holds), and
    U+2028 / U+2029 become ``\u2028`` / ``\u2029`` (line terminators in older
    JavaScript).  The result is a JavaScript literal equal to ``value`` (and, without
    NaN or infinities, JSON that ``json.loads`` reads back unchanged).
    """
    text = json.dumps(value)
    for ch, esc in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"),
                    ("\u2028", "\\u2028"), ("\u2029", "\\u2029")):
        text = text.replace(ch, esc)
    return text


def array_text(values: object, precision: int = 4) -> str:
    """Format ``values`` with ``np.array2string``, without negative zeros.

    ``np.array2string`` of ``values`` rounded to ``precision`` digits, with no
    negative zeros ("-0." for a value that rounds to zero reads as a sign that is not
    there): ``[0.1235, 0., -2.]``.
    """
    import numpy as np

    a = np.round(np.asarray(values, dtype=float), precision) + 0.0  # -0.0 + 0.0 = 0.0
    return np.array2string(a, precision=precision, suppress_small=True)
