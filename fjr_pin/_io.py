"""Atomic file writes and result folders.

An interrupted write leaves the old file or folder (or none) intact, never a partial one,
and a folder is written into only where every file that would be replaced is ours.

* :func:`atomic_path` / :func:`atomic_write_text`: one file, written beside its target
  and renamed over it (``os.replace`` replaces a symlink itself, never the file it points
  to).  The file gets the usual ``0o666 & ~umask`` mode, not ``mkstemp``'s 0600.  A
  failed write (full disk, no permission) is an :class:`~fjr_pin.exceptions.OutputError`.
* :func:`result_folder`: a whole folder of files.  They are written into a hidden staging
  folder inside the target, then moved into place; the ownership marker :data:`MARKER`
  (a regular file listing every file written, with its size and SHA-256) is written
  last.  A folder is *ours* only if it carries that marker: only the files it lists, and
  only while their SHA-256 is unchanged, are ever replaced or removed.  Every other
  entry is kept, and a save that would overwrite one is refused
  (:class:`~fjr_pin.exceptions.ResultFolderError`).  A folder without the marker is
  written into only if it is empty (no entries at all, hidden ones included).
* :func:`write_user_file` / :func:`save_user_figure`: one file at a path the user names
  (``save_csv``, ``to_csv``, ``plot(path=)``, ``save_html``, the ``plot_*`` figures).
  The file is *signed*: it ends with fjr_pin's signature, which holds the SHA-256 of
  everything before it (a last comment line for text, a private chunk before ``IEND``
  for PNG).  An existing file at that path is replaced only if it carries a signature
  that matches its content (we wrote it, and it was not changed since); anything else
  (a file of the user's, one edited after we wrote it, a symlink, a format that cannot
  carry the signature) is refused with :class:`~fjr_pin.exceptions.ParameterError`
  unless ``overwrite=True``.  A symlink is replaced itself, never written through.
* :func:`check_result_folder` is what readers (``fjr-pin view``) call: it refuses a
  folder without the marker, with a listed file that is a symlink or does not match the
  marker, or whose writing was interrupted.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import shutil
import socket
import stat
import struct
import tempfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ._validation import as_bool
from .exceptions import FjrPinError, OutputError, ParameterError, ResultFolderError

__all__ = [
    "MARKER",
    "array_text",
    "as_file_path",
    "atomic_path",
    "atomic_write_text",
    "check_output_path",
    "check_replace",
    "check_result_folder",
    "missing_file",
    "output_error",
    "result_folder",
    "save_user_figure",
    "script_json",
    "signed_by_us",
    "write_user_file",
    "writing_folder",
]

#: Ownership and completion marker of a result folder, written last.
MARKER = "COMPLETE.json"
_MARKER_FORMAT = "fjr_pin.result_folder"
#: Largest marker read [bytes] (a real one has about 2 kB).
_MAX_MARKER_BYTES = 1 << 24
#: Hidden staging folders of :func:`result_folder`: ``.fjr_pin-writing-<pid>-<random>``.
_STAGING = re.compile(r"\.fjr_pin-writing-(\d+)-[A-Za-z0-9_]+")
_OWNER = ".owner"
#: The staging folders of the :func:`result_folder` calls under way in this process.
_STAGES: set[Path] = set()

_FIXES = {
    errno.ENOSPC: "the disk is full: free some space or write to another disk",
    errno.EDQUOT: "the disk quota is exceeded: free some space or write to another disk",
    errno.EACCES: "permission denied: choose a folder you can write to",
    errno.EPERM: "permission denied: choose a folder you can write to",
    errno.EROFS: "the file system is read-only: choose a folder on a writable disk",
    errno.EISDIR: "a folder is in the way: remove it or choose another file name",
    errno.ENOTDIR: "a part of the path is a file, not a folder: choose another path",
    errno.ELOOP: "a part of the path is a symbolic link loop: choose another path",
    errno.ENAMETOOLONG: "the name is too long: choose a shorter path",
}


def output_error(path: str | os.PathLike[str], exc: OSError, verb: str = "write"
                 ) -> OutputError:
    """The :class:`~fjr_pin.exceptions.OutputError` for a failed write of ``path``.

    The message names the file, the system's reason and what to do (free space, choose a
    writable folder …), chosen by ``exc.errno``; ``verb`` says what failed.
    """
    why = exc.strerror or str(exc) or type(exc).__name__
    fix = _FIXES.get(exc.errno or 0, "check the path and try again")
    return OutputError(f"cannot {verb} '{os.fspath(path)}': {why}; {fix}",
                       path=os.fspath(path))


def missing_file(path: str | os.PathLike[str], what: str) -> str:
    """Why ``path`` is not a readable ``what`` file, as the start of an error message.

    "… is a folder, not a file", "… is not a regular file" or "… does not exist"; the
    caller adds the fix.
    """
    p = Path(path)
    if p.is_dir():
        return f"{what} '{os.fspath(path)}' is a folder, not a file"
    if os.path.lexists(p) and not p.is_file():
        return f"{what} '{os.fspath(path)}' is not a regular file"
    return f"{what} '{os.fspath(path)}' does not exist"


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
    The final file has mode ``0o666 & ~umask`` (like ``open(path, "w")``).  An
    ``OSError`` while writing (full disk, no permission) becomes
    :class:`~fjr_pin.exceptions.OutputError` naming ``path``.
    """
    target = Path(path)
    if not str(path).strip():
        raise ParameterError(f"the file name to write is empty ({os.fspath(path)!r}); "
                             "give a file name")
    if target.is_dir() and not target.is_symlink():
        raise OutputError(f"'{target}' is a folder; give a file name to write to",
                          path=str(target))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.",
                                   suffix=target.suffix + ".tmp" if not target.suffix
                                   else ".tmp" + target.suffix)
        os.close(fd)
    except OSError as exc:
        raise output_error(target, exc) from exc
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException as exc:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, FjrPinError):
            raise output_error(target, exc) from exc
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, flushed to disk; returns the path."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(path)


# ------------------------------------------------------------------ single files

#: Start of fjr_pin's signature; the 64 hex digits of a SHA-256 follow.
_SIGN = b"written by fjr_pin, sha256 "
#: How a signature is written, by the kind of file: (before, after) the signature text.
_TEXT_SIGNS = {"#": (b"# ", b"\n"), "xml": (b"<!-- ", b" -->\n")}
#: The private, not-safe-to-copy PNG chunk that carries the signature (an editor that
#: changes the image drops it).
_PNG_CHUNK = b"fjRP"
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_IEND = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))


def _signature(digest: bytes, kind: str) -> bytes:
    """The bytes appended to a body whose SHA-256 is ``digest`` (hex), for ``kind``."""
    if kind == "png":
        payload = _SIGN + digest
        return (struct.pack(">I", len(payload)) + _PNG_CHUNK + payload
                + struct.pack(">I", zlib.crc32(_PNG_CHUNK + payload)) + _IEND)
    before, after = _TEXT_SIGNS[kind]
    return before + _SIGN + digest + after


def _sign(data: bytes, kind: str) -> bytes:
    """``data`` with fjr_pin's signature (the SHA-256 of what precedes it) appended.

    ``kind`` ``"#"``: a last line ``# written by fjr_pin, sha256 <hex>`` (CSV, text);
    ``"xml"``: a last comment ``<!-- … -->`` (HTML, SVG, URDF); ``"png"``: a chunk
    ``fjRP`` just before ``IEND``.
    """
    if kind == "png":
        if not (data.startswith(_PNG_MAGIC) and data.endswith(_IEND)):
            raise OutputError("internal error: the figure is not a PNG; report this")
        data = data[:-len(_IEND)]
    elif data and not data.endswith(b"\n"):
        data += b"\n"
    return data + _signature(hashlib.sha256(data).hexdigest().encode(), kind)


def signed_by_us(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a regular file (not a link) that fjr_pin wrote, unchanged since.

    True only if the file ends with fjr_pin's signature (:func:`write_user_file`) and the
    SHA-256 in it is that of the rest of the file.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        return False
    size = st.st_size
    with os.fdopen(fd, "rb") as fh:
        for kind in ("#", "xml", "png"):
            blank = _signature(b"0" * 64, kind)
            fixed = blank.index(b"0" * 64)
            if size < len(blank):
                continue
            fh.seek(size - len(blank))
            tail = fh.read(len(blank))
            if tail[:fixed] != blank[:fixed]:
                continue
            fh.seek(0)
            h, left = hashlib.sha256(), size - len(blank)
            while left > 0:
                block = fh.read(min(left, 1 << 20))
                if not block:
                    return False
                h.update(block)
                left -= len(block)
            return tail == _signature(h.hexdigest().encode(), kind)
    return False


def check_replace(path: str | os.PathLike[str], overwrite: bool, name: str) -> None:
    """Refuse to replace ``path`` unless it is absent, ours (signed) or ``overwrite``.

    Refused: a symlink, anything but a regular file, a file without fjr_pin's matching
    signature (:func:`signed_by_us`); a :class:`ParameterError` naming ``name`` and the
    ways out.
    """
    path = as_file_path(path, name)
    if not os.path.lexists(path) or as_bool(overwrite, "overwrite"):
        return
    if path.is_symlink():
        why = "is a symbolic link"
    elif not path.is_file():
        why = "exists and is not a regular file"
    elif signed_by_us(path):
        return
    else:
        why = ("exists and was not written by fjr_pin, or was changed since (it does not "
               "end with fjr_pin's matching signature)")
    raise ParameterError(
        f"`{name}` = '{path}' {why}; fjr_pin does not replace a file it did not write: "
        "choose another file name, move that file away, or pass overwrite=True to "
        "replace it")


def as_file_path(path: object, name: str) -> Path:
    """``path`` (text or path-like, not empty) as a Path, or ParameterError naming ``name``."""
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"`{name}` must be a file name (text or a path), got "
                             f"{type(path).__name__}")
    if not str(path).strip():
        raise ParameterError(f"`{name}` is empty ({os.fspath(path)!r}); give a file name")
    return Path(path)


def write_user_file(path: str | os.PathLike[str], data: str | bytes, *,
                    overwrite: bool = False, name: str = "path",
                    sign: str | None = "#") -> Path:
    """Write ``data`` to the user-named file ``path`` atomically, signed; return the path.

    ``sign`` is the kind of signature (see :func:`_sign`: ``"#"``, ``"xml"``, ``"png"``;
    None for a format that cannot carry one).  An existing ``path`` is replaced only if
    :func:`signed_by_us` or ``overwrite`` (else :class:`ParameterError` naming ``name``);
    a symlink at ``path`` is replaced itself, never written through.
    """
    target = as_file_path(path, name)
    overwrite = as_bool(overwrite, "overwrite")
    if target.is_dir() and not target.is_symlink():
        raise ParameterError(f"`{name}` = '{target}' is a folder; give a file name to "
                             f"write to (e.g. '{target / 'out'}')")
    check_replace(target, overwrite, name)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    if sign is not None:
        raw = _sign(raw, sign)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
    return target


def save_user_figure(fig: object, path: str | os.PathLike[str], *, overwrite: bool = False,
                     name: str = "path", **savefig: object) -> Path:
    """Save the matplotlib figure ``fig`` to the user-named file ``path``.

    The format is the file's suffix (matplotlib's default, PNG, without one).  PNG and
    SVG files are signed (:func:`write_user_file`); other formats cannot carry the
    signature, so an existing file is replaced only with ``overwrite``.
    """
    import matplotlib

    target = as_file_path(path, name)
    overwrite = as_bool(overwrite, "overwrite")
    fmt = target.suffix[1:].lower() or str(matplotlib.rcParams["savefig.format"])
    if target.is_dir() and not target.is_symlink():
        raise ParameterError(f"`{name}` = '{target}' is a folder; give a file name to "
                             f"write to (e.g. '{target / 'figure.png'}')")
    check_replace(target, bool(overwrite), name)  # before the (slow) drawing
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=fmt, **savefig)  # type: ignore[attr-defined]
    except ValueError as exc:
        raise ParameterError(f"`{name}` = '{target}': matplotlib cannot write the format "
                             f"{fmt!r} ({exc}); use .png, .svg or .pdf") from None
    return write_user_file(target, buf.getvalue(), overwrite=overwrite, name=name,
                           sign={"png": "png", "svg": "xml"}.get(fmt))


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _file_meta(path: Path) -> dict[str, object] | None:
    """``{"size", "sha256"}`` of a regular file (not a link), or None for anything else."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return {"size": st.st_size, "sha256": _digest(path)}


def _read_marker(folder: Path, name: str) -> dict[str, object] | None:
    """The marker record of ``folder``, None without one; ParameterError if not ours.

    The marker must be a regular file (a symlink never makes a folder ours) holding a
    JSON object of format :data:`_MARKER_FORMAT` with a ``files`` table.
    """
    m = folder / MARKER
    try:
        st = os.lstat(m)
    except FileNotFoundError:
        return None
    refuse = (f"`{name}` = '{folder}' is not an fjr_pin result folder: its {MARKER} ")
    fix = "; choose a new or empty folder"
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(refuse + "is not a regular file (a symlink or a folder)" + fix)
    if st.st_size > _MAX_MARKER_BYTES:
        raise ParameterError(refuse + f"has {st.st_size} bytes, more than a marker has" + fix)
    try:
        fd = os.open(m, os.O_RDONLY | os.O_NOFOLLOW)
        with os.fdopen(fd, "rb") as fh:
            rec = json.loads(fh.read().decode("utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        raise ParameterError(refuse + "is not a readable marker" + fix) from None
    if not isinstance(rec, dict) or rec.get("format") != _MARKER_FORMAT:
        raise ParameterError(refuse + "was not written by fjr_pin" + fix)
    for table in ("files", "previous"):
        files = rec.get(table, {})
        if not isinstance(files, dict) or not all(
                isinstance(k, str) and isinstance(v, dict) for k, v in files.items()):
            raise ParameterError(refuse + f"has an invalid `{table}` table" + fix)
        bad = [k for k in files if not _plain_name(k)]
        if bad:  # a forged marker naming "../x" must not make a file elsewhere ours
            raise ParameterError(refuse + f"lists {bad[0]!r}, which is not a file name in "
                                 "the folder" + fix)
    return rec


def _plain_name(name: str) -> bool:
    """Whether ``name`` names an entry of the folder itself (no separator, not . or ..)."""
    seps = [os.sep] + ([os.altsep] if os.altsep else [])
    return (name not in ("", ".", "..", MARKER) and "\0" not in name
            and not any(sep in name for sep in seps) and not _STAGING.fullmatch(name))


def _owned(folder: Path, name: str) -> dict[str, list[dict[str, object]]]:
    """The files of ``folder`` that are ours: name -> the (size, SHA-256) they may have.

    Those listed in :data:`MARKER` (and, for a write that was interrupted, those of the
    folder before it).  A folder without the marker owns nothing.
    """
    rec = _read_marker(folder, name)
    owned: dict[str, list[dict[str, object]]] = {}
    if rec is None:
        return owned
    for table in ("files", "previous"):
        for fname, meta in dict(rec.get(table, {})).items():  # type: ignore[call-overload]
            owned.setdefault(fname, []).append(
                {"size": meta.get("size"), "sha256": meta.get("sha256")})
    return owned


def _is_ours(path: Path, allowed: list[dict[str, object]] | None) -> bool:
    return bool(allowed) and _file_meta(path) in (allowed or [])


def _clean_stale(folder: Path) -> None:
    """Remove staging folders of :func:`result_folder` left by a process that died.

    Only hidden folders named like ours, holding our owner record of this host whose
    process is gone, are removed.
    """
    try:
        entries = os.listdir(folder)
    except OSError:
        return
    for entry in entries:
        m = _STAGING.fullmatch(entry)
        p = folder / entry
        if m is None or p.is_symlink() or not p.is_dir():
            continue
        try:
            owner = json.loads((p / _OWNER).read_text(encoding="utf-8"))
            pid, host = int(owner["pid"]), str(owner["host"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if host != socket.gethostname() or pid != int(m.group(1)) or _alive(pid):
            continue
        shutil.rmtree(p, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process
        return True
    return True


def check_output_path(path: str | os.PathLike[str] | None, name: str = "out") -> Path:
    """``path`` as a folder to write a result into, or :class:`ParameterError`.

    Refused: an empty path (which would mean the working directory), an existing
    non-folder, a symbolic link, and an existing folder that is neither empty (no entries
    at all, hidden ones included, apart from our own staging folders) nor ours (it has
    no :data:`MARKER`, or one that is a symlink or not fjr_pin's).
    """
    if path is None or not str(path).strip():
        raise ParameterError(
            f"`{name}` must name a folder to write the result into, got an empty path "
            f"{str(path or '')!r}; give e.g. out/run1"
        )
    p = Path(path)
    if p.is_symlink():
        raise ParameterError(
            f"`{name}` = '{p}' is a symbolic link; give the folder it points to"
        )
    if os.path.lexists(p) and not p.is_dir():
        raise ParameterError(
            f"`{name}` = '{p}' exists and is not a folder; choose another folder name"
        )
    if p.is_dir():
        try:
            entries = [e for e in os.listdir(p) if not _STAGING.fullmatch(e)]
        except OSError as exc:
            raise output_error(p, exc) from exc
        if entries and _read_marker(p, name) is None:
            shown = ", ".join(sorted(entries)[:3]) + (", …" if len(entries) > 3 else "")
            raise ParameterError(
                f"`{name}` = '{p}' is a non-empty folder ({shown}) that is not an fjr_pin "
                f"result folder (no {MARKER}); choose a new or empty folder"
            )
    return p


@contextmanager
def result_folder(path: str | os.PathLike[str], name: str = "out") -> Iterator[Path]:
    """Yield a staging folder whose files become the result folder ``path``.

    ``path`` is checked by :func:`check_output_path` and created if missing.  The
    caller writes plain files into the yielded hidden folder (inside ``path``).  On
    success each file is moved into ``path``, files of the previous result that the new
    one does not have are removed (only if unchanged since written), and :data:`MARKER`
    (every new file with its size and SHA-256) is written last.  Before anything is
    moved, every entry that would be replaced is checked to be ours (listed in the
    marker, SHA-256 unchanged); otherwise :class:`ResultFolderError` names it and
    nothing is changed.  Entries that are not ours are never touched.  While files are
    moved the marker says the writing is under way (readers refuse the folder, the next
    save still knows the files as ours).  On any exception (Ctrl-C, a full disk) the
    staging folder is removed, and ``path`` too if this call created it.
    """
    target = check_output_path(path, name)
    created = not os.path.lexists(target)
    try:
        target.mkdir(parents=True, exist_ok=True)
        _clean_stale(target)
        stage = Path(tempfile.mkdtemp(dir=target, prefix=f".fjr_pin-writing-{os.getpid()}-"))
    except OSError as exc:
        raise output_error(target, exc) from exc
    try:
        os.chmod(stage, 0o777 & ~_umask())
        atomic_write_text(stage / _OWNER, json.dumps(
            {"pid": os.getpid(), "host": socket.gethostname()}) + "\n")
        _STAGES.add(stage.resolve())
        yield stage
        _STAGES.discard(stage.resolve())
        _commit(target, stage, name)
    except BaseException as exc:
        _STAGES.discard(stage.resolve())
        shutil.rmtree(stage, ignore_errors=True)
        if created:
            try:
                os.rmdir(target)  # only if nothing else was put there meanwhile
            except OSError:
                pass
        cause = exc.__cause__ if isinstance(exc, OutputError) else exc
        if isinstance(cause, OSError) and not isinstance(cause, FjrPinError):
            raise output_error(target, cause) from cause  # name the folder, not the staging
        raise
    shutil.rmtree(stage, ignore_errors=True)


@contextmanager
def writing_folder(path: str | os.PathLike[str], name: str = "out") -> Iterator[Path]:
    """Yield the folder a writer of a whole result folder writes its files into.

    ``path`` itself if it is the staging folder of a :func:`result_folder` under way in
    this process (the writer is called by one that already owns the folder), else the
    staging folder of a new :func:`result_folder` on ``path``, with all its rules.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"`{name}` must be a folder name (text or a path), got "
                             f"{type(path).__name__}; give e.g. out/run1")
    p = Path(path) if str(path).strip() else None
    if p is not None and not p.is_symlink() and p.is_dir() and p.resolve() in _STAGES:
        yield p
        return
    with result_folder(path, name) as stage:
        yield stage


def _marker_text(files: dict[str, dict[str, object]],
                 previous: dict[str, dict[str, object]] | None = None) -> str:
    rec: dict[str, object] = {"format": _MARKER_FORMAT, "format_version": 1,
                              "status": "writing" if previous is not None else "complete",
                              "files": files}
    if previous is not None:
        rec["previous"] = previous
    return json.dumps(rec, indent=2) + "\n"


def _commit(target: Path, stage: Path, name: str) -> None:
    """Move the files of ``stage`` into ``target`` (see :func:`result_folder`)."""
    new: dict[str, dict[str, object]] = {}
    for entry in sorted(os.listdir(stage)):
        if entry == _OWNER:
            continue
        meta = _file_meta(stage / entry)
        if meta is None or entry == MARKER:
            raise ResultFolderError(  # pragma: no cover - our writers write plain files
                f"'{entry}' in the result is not a plain file; a result folder holds files")
        new[entry] = meta
    owned = _owned(target, name)  # read again: the folder may have changed meanwhile
    fix = (f"move or rename it, or save to another folder (fjr_pin replaces only the "
           f"files it wrote, as listed in {MARKER})")
    for fname in new:
        dest = target / fname
        if not os.path.lexists(dest) or _is_ours(dest, owned.get(fname)):
            continue
        if fname not in owned:
            why = "was not written by fjr_pin"
        elif dest.is_symlink() or not dest.is_file():
            why = "is a symlink or a folder where fjr_pin wrote a file"
        else:
            why = "was changed after fjr_pin wrote it (its SHA-256 differs)"
        raise ResultFolderError(f"'{dest}' {why}; saving would replace it: {fix}")
    present = {f: meta for f, allowed in owned.items()
               if (meta := _file_meta(target / f)) is not None and meta in allowed}
    atomic_write_text(target / MARKER, _marker_text(new, present))
    for fname in new:
        os.replace(stage / fname, target / fname)
    for fname in present:
        if fname not in new and _is_ours(target / fname, [present[fname]]):
            os.unlink(target / fname)  # a file of the previous result only, unchanged
    atomic_write_text(target / MARKER, _marker_text(new))


def check_result_folder(path: str | os.PathLike[str]) -> dict[str, dict[str, object]]:
    """The files of a complete result folder, or :class:`ResultFolderError`.

    The folder must hold :data:`MARKER` (a regular file, whose writing finished), and
    every file the marker lists as a regular file with its recorded size and SHA-256 (a
    truncated, swapped or symlinked file is refused).  Other entries are ignored.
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
        rec = _read_marker(d, "folder")
    except ParameterError as exc:
        raise ResultFolderError(f"'{m}' is not a valid completion marker ({exc})") from None
    assert rec is not None
    if rec.get("status", "complete") != "complete":
        raise ResultFolderError(
            f"the writing of '{d}' was interrupted ({MARKER} says it is under way); write "
            "it again (`fjr-pin simulate/run --out`, `result.save(dir)`)")
    listed: dict[str, dict[str, object]] = dict(rec["files"])  # type: ignore[call-overload]
    for fname, meta in listed.items():
        p = d / fname
        if p.is_symlink():
            raise ResultFolderError(f"'{p}' is a symlink; a result folder holds plain files")
        if not os.path.lexists(p):
            raise ResultFolderError(f"'{p}' is listed in {MARKER} but missing")
        if _file_meta(p) != {"size": meta.get("size"), "sha256": meta.get("sha256")}:
            raise ResultFolderError(
                f"'{p}' does not match {MARKER} (size or checksum differs: the "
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
