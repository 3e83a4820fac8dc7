"""The files of a campaign folder: sample records, the campaign key, the folder lock.

:func:`fjr_pin.sim.campaign.monte_carlo` writes one ``sample_NNNNN.json`` per finished
sample (:class:`SampleRecord`), tagged with a key of the campaign's settings
(:class:`_Keyer`), while holding an exclusive lock on the folder (:class:`_FolderLock`).
Reading a sample file checks its size, encoding, format, version and fields
(:func:`_read_sample`); a damaged file is a :class:`~fjr_pin.exceptions.CampaignError`
that names it.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import math
import os
import socket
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


def _atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_text(path, text)


def _sample_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"sample_{index:05d}.json"


class _Keyer:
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
    """A stable, address-free description of ``obj`` (see :class:`_Keyer`)."""
    return _Keyer()(obj, "value")


def _campaign_key(settings: Mapping[str, Any]) -> str:
    payload = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:32]


# ------------------------------------------------------------------ the folder


LOCK_NAME = ".campaign.lock"


class _FolderLock:
    """An exclusive lock on a campaign folder: ``fcntl.flock`` on ``out_dir/.campaign.lock``.

    The lock file records its holder (pid, host, start time, campaign key); a second
    campaign on the same folder, in this process or another, is refused with
    :class:`~fjr_pin.exceptions.CampaignError` naming the holder.  The lock dies with its
    process (the kernel releases ``flock`` locks), so a crashed campaign never blocks
    the folder; the file is removed on release.
    """

    def __init__(self, out_dir: Path, key: str) -> None:
        self.path = out_dir / LOCK_NAME
        self.out_dir = out_dir
        self.key = key
        self.fd: int | None = None

    def __enter__(self) -> _FolderLock:
        for _ in range(10):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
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
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, (f"pid {os.getpid()} on {socket.gethostname()}, started "
                              f"{time.strftime('%Y-%m-%d %H:%M:%S')}, campaign key "
                              f"{self.key}").encode())
                self.fd = fd
                return self
            os.close(fd)
        raise CampaignError(  # pragma: no cover - ten lost races in a row
            f"could not lock `out_dir` '{self.out_dir}'; try again.", out_dir=str(self.out_dir))

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            try:
                os.unlink(self.path)
            finally:
                os.close(self.fd)  # releases the lock
                self.fd = None


def _corrupt(p: Path, why: str) -> CampaignError:
    return CampaignError(
        f"campaign sample '{p.name}' in '{p.parent}' is damaged ({why}); delete it (a "
        f"resumed campaign runs that sample again) or the whole folder.",
        out_dir=str(p.parent),
    )


def _read_sample(p: Path) -> tuple[str, SampleRecord]:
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
    try:
        rec = SampleRecord.from_json(d)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise _corrupt(p, f"field {exc} is missing or of the wrong type") from None
    if _sample_path(p.parent, rec.index).name != p.name:
        raise _corrupt(p, f"it holds sample {rec.index}")
    return str(d.get("campaign_key")), rec


def _sample_files(out_dir: Path) -> list[Path]:
    return sorted(out_dir.glob("sample_*.json"))


def _read_done(out_dir: Path, key: str, seeds: Sequence[int]) -> dict[int, SampleRecord]:
    """Return the samples of campaign ``key`` already in ``out_dir``.

    The samples of campaign ``key`` already in ``out_dir``; a damaged file is run again
    (its file is replaced atomically), a file of another campaign is refused.
    """
    done: dict[int, SampleRecord] = {}
    for p in _sample_files(out_dir):
        try:
            k, rec = _read_sample(p)
        except CampaignError:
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


def _prepare_folder(out: Path, key: str, resume: bool, overwrite: bool,
                    unkeyable: Sequence[str]) -> None:
    """Check ``out`` may be written by campaign ``key`` (called with the lock held)."""
    existing = _sample_files(out)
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
    for p in existing:
        p.unlink()


