"""The files of a campaign folder: sample records, the campaign key, the folder lock.

:func:`fjr_pin.sim.campaign.monte_carlo` writes one ``sample_NNNNN.json`` per finished
sample (:class:`SampleRecord`), tagged with a key of the campaign's settings
(:class:`Keyer`), while holding an exclusive lock on the folder (:class:`FolderLock`).
Reading a sample file checks its size, encoding, format, version and fields
(:func:`read_sample`); a damaged file is a :class:`~fjr_pin.exceptions.CampaignError`
that names it.
"""

from __future__ import annotations

import errno
import fcntl
import functools
import hashlib
import json
import math
import os
import re
import socket
import stat
import time
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fjr_pin._io import atomic_write_text
from fjr_pin.exceptions import CampaignError

__all__ = ["CAMPAIGN_FORMAT_VERSION", "LOCK_NAME", "MAX_SAMPLE_BYTES", "SampleRecord"]

#: Version of the per-sample JSON files.
CAMPAIGN_FORMAT_VERSION = 1

#: Largest accepted sample file [bytes] (a real one has about 1 kB).
MAX_SAMPLE_BYTES = 1 << 20

@dataclass(frozen=True)
class SampleRecord:
    """The outcome of one sample of a campaign (what is written to ``sample_NNNNN.json``).

    ``metrics`` are the scalar metrics of the run (NaN when ``status == "error"``: the
    controller could not be built or the run could not be set up; ``message`` says why).
    ``perturbation`` maps each perturbed parameter to its (n,) factors.
    """

    index: int
    seed: int
    success: bool
    status: str
    message: str
    metrics: dict[str, float]
    perturbation: dict[str, list[float]]
    wall_time: float
    t_fail: float | None = None

    def to_json(self, key: str) -> dict[str, Any]:
        """The JSON object of the sample file for campaign ``key`` (the seed as a string)."""
        return {
            "format": "fjr_pin.campaign.sample",
            "format_version": CAMPAIGN_FORMAT_VERSION,
            "campaign_key": key,
            "index": self.index,
            "seed": str(self.seed),  # 64-bit: keep exact in any JSON reader
            "success": self.success,
            "status": self.status,
            "message": self.message,
            "t_fail": self.t_fail,
            "wall_time": self.wall_time,
            "metrics": {k: _json_float(v) for k, v in self.metrics.items()},
            "perturbation": self.perturbation,
        }

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> SampleRecord:
        """Read back a record written by :meth:`to_json`."""
        return cls(
            index=int(d["index"]),
            seed=int(d["seed"]),
            success=bool(d["success"]),
            status=str(d["status"]),
            message=str(d["message"]),
            metrics={k: _from_json_float(v) for k, v in d["metrics"].items()},
            perturbation={k: [float(x) for x in v] for k, v in d["perturbation"].items()},
            wall_time=float(d["wall_time"]),
            t_fail=None if d.get("t_fail") is None else float(d["t_fail"]),
        )


def _json_float(v: float) -> float | str:
    v = float(v)
    return v if math.isfinite(v) else repr(v)  # "nan", "inf" (JSON has no NaN)


def _from_json_float(v: float | str) -> float:
    return float(v)



# ------------------------------------------------------------------ files


def write_sample_text(path: Path, text: str) -> Path:
    return atomic_write_text(path, text)


def sample_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"sample_{index:05d}.json"


class Keyer:
    """Stable, address-free descriptions of option values for the campaign key.

    Functions (lambdas, closures, module functions) are keyed by what they compute: the
    bytes of their code object, its constants and names (recursively for nested code),
    their defaults, the values in their closure and the plain-data globals they read
    (numbers, strings, arrays), so editing a ``disturbance`` function changes the key.
    Objects with ``describe()`` or ``model_hash()`` are keyed by those, other objects by
    their type and attributes.  What cannot be keyed this way (an object of a C extension
    type with no such method, a value nested too deep) is listed in ``unkeyable``; a
    campaign refuses to resume then, since it cannot tell whether the samples on disk
    were made with the same value.
    """

    MAX_DEPTH = 8

    def __init__(self) -> None:
        self.unkeyable: list[str] = []
        self._seen: set[int] = set()

    def __call__(self, obj: Any, where: str, depth: int = 0) -> Any:
        if obj is None or isinstance(obj, (bool, int, str)):
            return obj
        if isinstance(obj, float):
            return obj if math.isfinite(obj) else repr(obj)
        if isinstance(obj, (np.floating, np.integer, np.bool_)):
            return self(obj.item(), where, depth)
        if isinstance(obj, np.ndarray):
            if obj.dtype.kind in "biufc":
                arr = np.ascontiguousarray(obj)
                return {"array": hashlib.sha256(arr.tobytes()).hexdigest()[:32],
                        "shape": list(arr.shape), "dtype": str(arr.dtype)}
            return self._unkeyable(obj, where)
        if depth > self.MAX_DEPTH or id(obj) in self._seen:
            return self._unkeyable(obj, where)
        self._seen.add(id(obj))
        try:
            return self._compound(obj, where, depth + 1)
        finally:
            self._seen.discard(id(obj))

    def _unkeyable(self, obj: Any, where: str) -> str:
        self.unkeyable.append(f"{where} ({type(obj).__module__}.{type(obj).__qualname__})")
        return f"<unkeyable {type(obj).__qualname__}>"

    def _compound(self, obj: Any, where: str, depth: int) -> Any:
        if isinstance(obj, Mapping):
            return {str(k): self(v, f"{where}[{k!r}]", depth)
                    for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
        if isinstance(obj, (list, tuple)):
            return [self(v, f"{where}[{i}]", depth) for i, v in enumerate(obj)]
        if isinstance(obj, functools.partial):
            return {"partial": self(obj.func, f"{where}.func", depth),
                    "args": self(list(obj.args), f"{where}.args", depth),
                    "keywords": self(dict(obj.keywords), f"{where}.keywords", depth)}
        if isinstance(obj, types.MethodType):
            return {"method": self(obj.__func__, where, depth),
                    "self": self(obj.__self__, f"{where}.__self__", depth)}
        if isinstance(obj, types.FunctionType):
            return self._function(obj, where, depth)
        if isinstance(obj, (type, types.BuiltinFunctionType, np.ufunc)):
            return f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', obj)}"
        model_hash = getattr(obj, "model_hash", None)
        if callable(model_hash):
            return {"type": type(obj).__qualname__, "model_hash": str(model_hash())}
        describe = getattr(obj, "describe", None)
        if callable(describe):
            try:
                desc = describe()
            except Exception:  # a describe() that fails: fall back to the attributes
                desc = None
            if isinstance(desc, Mapping):
                return {"type": type(obj).__qualname__, **self(dict(desc), where, depth)}
        state = getattr(obj, "__dict__", None)
        if isinstance(state, dict):
            return {"type": f"{type(obj).__module__}.{type(obj).__qualname__}",
                    "state": self(state, where, depth)}
        return self._unkeyable(obj, where)

    def _function(self, fn: types.FunctionType, where: str, depth: int) -> Any:
        code = fn.__code__
        glob = fn.__globals__
        data_globals = {}
        for name in _code_names(code):
            if name in glob:
                v = glob[name]
                if isinstance(v, (bool, int, float, str, np.ndarray, np.number)):
                    data_globals[name] = self(v, f"{where}: global {name}", depth)
                elif isinstance(v, (types.FunctionType, functools.partial)) and v is not fn:
                    data_globals[name] = self(v, f"{where}: global {name}", depth)
        closure = [self(c.cell_contents, f"{where}: closure {name}", depth)
                   for name, c in zip(code.co_freevars, fn.__closure__ or (), strict=False)]
        return {
            "function": f"{fn.__module__}.{fn.__qualname__}",
            "code": _code_digest(code),
            "defaults": self(list(fn.__defaults__ or ()), f"{where}: defaults", depth),
            "kwdefaults": self(dict(fn.__kwdefaults__ or {}), f"{where}: defaults", depth),
            "closure": closure,
            "globals": data_globals,
        }


def _code_names(code: types.CodeType) -> list[str]:
    names = list(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names += _code_names(c)
    return sorted(set(names))


def _code_digest(code: types.CodeType) -> str:
    """SHA-256 of a code object's bytecode, constants and names (nested code recursively)."""
    h = hashlib.sha256()
    h.update(code.co_code)
    h.update(repr((code.co_names, code.co_varnames, code.co_argcount,
                   code.co_kwonlyargcount)).encode())
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            h.update(_code_digest(c).encode())
        else:
            h.update(repr((type(c).__name__, c)).encode())
    return h.hexdigest()[:32]


def _describe(obj: Any) -> Any:
    """A stable, address-free description of ``obj`` (see :class:`Keyer`)."""
    return Keyer()(obj, "value")


def campaign_key_of(settings: Mapping[str, Any]) -> str:
    payload = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:32]


# ------------------------------------------------------------------ the folder


LOCK_NAME = ".campaign.lock"


class FolderLock:
    """An exclusive lock on a campaign folder: ``fcntl.flock`` on ``out_dir/.campaign.lock``.

    The lock file records its holder (pid, host, start time, campaign key); a second
    campaign on the same folder, in this process or another, is refused with
    :class:`~fjr_pin.exceptions.CampaignError` naming the holder.  The lock dies with its
    process (the kernel releases ``flock`` locks), so a crashed campaign never blocks
    the folder; the file is removed on release.

    The file is created with ``O_CREAT | O_EXCL | O_NOFOLLOW``; an existing one (left by
    a crashed campaign) is reused only if it is a regular file with a single link whose
    content is empty or a holder record of ours, checked on the opened descriptor.  A
    symlink, a folder, a hard link or another file in its place is a
    :class:`~fjr_pin.exceptions.CampaignError`, and is never written to.
    """

    def __init__(self, out_dir: Path, key: str) -> None:
        self.path = out_dir / LOCK_NAME
        self.out_dir = out_dir
        self.key = key
        self.fd: int | None = None

    def _refuse(self, why: str) -> CampaignError:
        return CampaignError(
            f"'{LOCK_NAME}' in `out_dir` '{self.out_dir}' {why}; it is not a lock of "
            f"fjr_pin and was left untouched: remove it (or use another `out_dir`).",
            out_dir=str(self.out_dir))

    def _open(self) -> int | None:
        """A descriptor of the lock file, created or reused; None if it vanished."""
        flags = os.O_RDWR | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
        try:
            return os.open(self.path, flags | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            pass
        except OSError as exc:
            raise CampaignError(
                f"cannot create the lock '{self.path}': {exc.strerror}; choose an `out_dir` "
                f"you can write to.", out_dir=str(self.out_dir)) from None
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return None
        if stat.S_ISLNK(st.st_mode):
            raise self._refuse("is a symbolic link")
        if stat.S_ISDIR(st.st_mode):
            raise self._refuse("is a folder")
        if not stat.S_ISREG(st.st_mode):
            raise self._refuse("is not a regular file")
        try:
            fd = os.open(self.path, flags)
        except FileNotFoundError:
            return None
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise self._refuse("is a symbolic link") from None
            raise CampaignError(
                f"cannot open the lock '{self.path}': {exc.strerror} (another user's "
                f"campaign?); use another `out_dir`.", out_dir=str(self.out_dir)) from None
        fst = os.fstat(fd)
        why = ("is not a regular file" if not stat.S_ISREG(fst.st_mode) else
               "has other hard links (it is also the name of another file)"
               if fst.st_nlink != 1 else None)
        if why is None:
            head = os.pread(fd, 4096, 0)
            if head and not re.fullmatch(rb"pid \d+ on .*, campaign key [0-9a-zA-Z]+", head,
                                         flags=re.S):
                why = "holds something else than an fjr_pin lock record"
        if why is not None:
            os.close(fd)
            raise self._refuse(why)
        return fd

    def __enter__(self) -> FolderLock:
        for _ in range(10):
            fd = self._open()
            if fd is None:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 4096).decode("utf-8", "replace").strip() or "unknown"
                os.close(fd)
                raise CampaignError(
                    f"`out_dir` '{self.out_dir}' is in use by another campaign ({holder}); "
                    f"wait for it to finish or use another `out_dir`.",
                    out_dir=str(self.out_dir),
                ) from None
            try:  # the file may have been removed by its previous holder meanwhile
                st = os.stat(self.path, follow_symlinks=False)
                fst = os.fstat(fd)
                same = (fst.st_ino, fst.st_dev, fst.st_nlink) == (st.st_ino, st.st_dev, 1)
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.pwrite(fd, (f"pid {os.getpid()} on {socket.gethostname()}, started "
                               f"{time.strftime('%Y-%m-%d %H:%M:%S')}, campaign key "
                               f"{self.key}").encode(), 0)
                self.fd = fd
                return self
            os.close(fd)
        raise CampaignError(  # pragma: no cover - ten lost races in a row
            f"could not lock `out_dir` '{self.out_dir}'; try again.", out_dir=str(self.out_dir))

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            try:
                st = os.stat(self.path, follow_symlinks=False)
                fst = os.fstat(self.fd)
                if (st.st_ino, st.st_dev) == (fst.st_ino, fst.st_dev):
                    os.unlink(self.path)  # still our file: remove it
            except FileNotFoundError:
                pass
            finally:
                os.close(self.fd)  # releases the lock
                self.fd = None


def _corrupt(p: Path, why: str) -> CampaignError:
    return CampaignError(
        f"campaign sample '{p.name}' in '{p.parent}' is damaged ({why}); delete it (a "
        f"resumed campaign runs that sample again) or the whole folder.",
        out_dir=str(p.parent),
    )


def read_sample(p: Path) -> tuple[str, SampleRecord]:
    """``(campaign key, record)`` of one sample file; :class:`CampaignError` if damaged."""
    try:
        size = p.stat(follow_symlinks=False).st_size
        if p.is_symlink() or not p.is_file():
            raise _corrupt(p, "not a regular file")
        if size > MAX_SAMPLE_BYTES:
            raise _corrupt(p, f"{size} bytes, more than the {MAX_SAMPLE_BYTES} a sample has")
        d = json.loads(p.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise _corrupt(p, "not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise _corrupt(p, f"not JSON: {exc.msg} at line {exc.lineno}") from None
    except OSError as exc:
        raise _corrupt(p, f"unreadable: {exc.strerror}") from None
    if not isinstance(d, dict) or d.get("format") != "fjr_pin.campaign.sample":
        raise _corrupt(p, "not an fjr_pin campaign sample")
    version = d.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise _corrupt(p, f"invalid format_version {version!r}")
    if version > CAMPAIGN_FORMAT_VERSION:
        raise _corrupt(p, f"format_version {version} is newer than this fjr_pin's "
                          f"{CAMPAIGN_FORMAT_VERSION}; upgrade fjr_pin")
    missing = [k for k in ("index", "seed", "success", "status", "message", "metrics",
                           "perturbation", "wall_time") if k not in d]
    if missing:
        raise _corrupt(p, f"field {missing[0]!r} is missing or of the wrong type")
    why = _forged(d)
    if why is not None:
        raise _corrupt(p, why)
    try:
        rec = SampleRecord.from_json(d)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:  # pragma: no cover
        raise _corrupt(p, f"field {exc} is missing or of the wrong type") from None
    if sample_path(p.parent, rec.index).name != p.name:
        raise _corrupt(p, f"it holds sample {rec.index}")
    return str(d.get("campaign_key")), rec


#: Statuses a sample may have: those of a run, and ``error`` (no run).
_SAMPLE_STATUSES = ("completed", "diverged", "step_underflow", "max_steps", "timeout",
                    "controller_error", "error")


def _forged(d: Mapping[str, Any]) -> str | None:
    """Why the fields of a sample file cannot have been written by a campaign, or None.

    Types exactly as :meth:`SampleRecord.to_json` writes them (no numbers as strings or
    booleans as numbers), a known status agreeing with ``success``, a 64-bit seed,
    numbers finite where a run gives finite numbers (wall time, t_fail, factors > 0).
    """
    def real(v: object) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    index, seed, status, success = d["index"], d["seed"], d["status"], d["success"]
    if not isinstance(index, int) or isinstance(index, bool) or index < 0:
        return f"index {index!r} is not a sample number"
    if not isinstance(seed, str) or not seed.isdigit() or not 0 <= int(seed) < 2**64:
        return f"seed {seed!r} is not a 64-bit seed written as a string"
    if not isinstance(success, bool) or not isinstance(d["message"], str):
        return "`success` is not true/false or `message` is not text"
    if status not in _SAMPLE_STATUSES:
        return f"unknown status {status!r}"
    if success != (status == "completed"):
        return f"success = {success} contradicts status {status!r}"
    wall, t_fail = d["wall_time"], d.get("t_fail")
    if not real(wall) or not math.isfinite(wall) or wall < 0:
        return f"wall_time {wall!r} is not a duration"
    if t_fail is not None and (not real(t_fail) or not math.isfinite(t_fail)
                               or t_fail < 0 or success):
        return f"t_fail {t_fail!r} is not the time of a failure"
    metrics = d.get("metrics")
    if not isinstance(metrics, dict) or not all(
            isinstance(k, str) and (real(v) or v in ("nan", "inf", "-inf"))
            for k, v in metrics.items()):
        return "a metric is not a number"
    pert = d.get("perturbation")
    if not isinstance(pert, dict) or not all(
            isinstance(v, list) and all(real(x) and math.isfinite(x) and x > 0 for x in v)
            for v in pert.values()) or len({len(v) for v in pert.values()}) > 1:
        return "a perturbation factor is not a positive number, or their lengths differ"
    return None


def sample_files(out_dir: Path) -> list[Path]:
    return sorted(out_dir.glob("sample_*.json"))


#: The temporary file of a sample being written (:func:`fjr_pin._io.atomic_path`).
_TEMP_SAMPLE = re.compile(r"\.sample_\d{5}\.[A-Za-z0-9_]+\.tmp\.json")


def _remove_temporaries(out_dir: Path) -> None:
    """Remove the temporary sample files a killed campaign left (with the lock held)."""
    for entry in os.listdir(out_dir):
        p = out_dir / entry
        if _TEMP_SAMPLE.fullmatch(entry) and stat.S_ISREG(os.lstat(p).st_mode):
            p.unlink()


def _is_ours(p: Path) -> bool:
    """Whether ``p`` is a regular file tagged as a campaign sample of fjr_pin.

    Such a file may be replaced (a damaged sample is run again) or deleted
    (``overwrite=True``); any other file named like a sample is the user's.
    """
    try:
        st = os.lstat(p)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_SAMPLE_BYTES:
            return False
        d = json.loads(p.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(d, dict) and d.get("format") == "fjr_pin.campaign.sample"


def _not_ours(out_dir: Path, p: Path, would: str) -> CampaignError:
    return CampaignError(
        f"`out_dir` '{out_dir}' holds '{p.name}', which is not a campaign sample written by "
        f"fjr_pin; {would} it: move it away, or use another `out_dir`.", out_dir=str(out_dir))


def read_done(out_dir: Path, key: str, seeds: Sequence[int]) -> dict[int, SampleRecord]:
    """Return the samples of campaign ``key`` already in ``out_dir``.

    The samples of campaign ``key`` already in ``out_dir``; a damaged file is run again
    (its file is replaced atomically), a file of another campaign is refused.
    """
    done: dict[int, SampleRecord] = {}
    for p in sample_files(out_dir):
        try:
            k, rec = read_sample(p)
        except CampaignError:
            if not _is_ours(p):
                raise _not_ours(out_dir, p, "resuming would replace") from None
            continue
        if k != key:
            raise CampaignError(
                f"`out_dir` '{out_dir.name}' holds '{p.name}' of a different campaign "
                f"(other robot, relative, seed, t_final, controller, reference or simulate "
                f"options); use another `out_dir`, or `resume=False, overwrite=True` to "
                f"delete its samples.", out_dir=str(out_dir))
        if rec.index < len(seeds):
            if rec.seed != seeds[rec.index]:  # pragma: no cover - excluded by the key
                raise _corrupt(p, f"its seed is not that of sample {rec.index}")
            done[rec.index] = rec
    return done


def prepare_folder(out: Path, key: str, resume: bool, overwrite: bool,
                    unkeyable: Sequence[str]) -> None:
    """Check ``out`` may be written by campaign ``key`` (called with the lock held).

    Temporary files of a killed campaign are removed; with ``overwrite``, only sample
    files of fjr_pin are deleted (:func:`_is_ours`), any other is refused.
    """
    _remove_temporaries(out)
    existing = sample_files(out)
    if resume:
        if unkeyable:
            raise CampaignError(
                "cannot resume: the campaign's settings contain values that cannot be "
                "keyed, so the samples on disk cannot be told to come from the same "
                "campaign: " + "; ".join(unkeyable) + ". Pass module-level functions, "
                "functools.partial objects with plain arguments or objects with a "
                "`describe()` method, or run with `resume=False, overwrite=True`.",
                out_dir=str(out))
        return
    if existing and not overwrite:
        raise CampaignError(
            f"`out_dir` '{out}' already holds {len(existing)} campaign sample(s) (e.g. "
            f"'{existing[0].name}'); pass `resume=True` to continue that campaign, "
            f"`overwrite=True` to delete them, or use another `out_dir`.", out_dir=str(out))
    foreign = [p for p in existing if not _is_ours(p)]
    if foreign:
        raise _not_ours(out, foreign[0], "`overwrite=True` would delete")
    for p in existing:
        p.unlink()


