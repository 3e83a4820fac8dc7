"""Helpers shared by the benchmark scripts: run a case in a fresh process and report
its wall time and peak resident memory, and print aligned tables."""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


def _child(fn: Callable[..., dict[str, Any]], args: tuple[Any, ...], q: Any) -> None:
    t0 = time.perf_counter()
    try:
        out = fn(*args)
    except Exception as exc:  # noqa: BLE001 - reported to the parent as a row
        out = {"error": f"{type(exc).__name__}: {exc}"}
    out.setdefault("seconds", time.perf_counter() - t0)
    out["peak_rss_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    q.put(out)


def isolated(fn: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    """Run ``fn(*args)`` in a new process; return its dict plus ``peak_rss_gib``.

    A failure in the child comes back as ``{"error": ...}``; a child that dies without
    answering (e.g. killed for memory) as ``{"error": "exit code ..."}`` — never a hang.
    """
    import queue

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(fn, args, q))
    p.start()
    while True:
        try:
            out = q.get(timeout=1.0)
            break
        except queue.Empty:
            if not p.is_alive():
                out = {"error": f"the benchmark process died (exit code {p.exitcode})"}
                break
    p.join()
    return out  # type: ignore[no-any-return]


def table(rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]]) -> str:
    """Format rows as a Markdown table with the given (key, header) columns."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.4g}"
        return str(v)

    head = "| " + " | ".join(h for _, h in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(fmt(r.get(k, "")) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])


# ------------------------------------------------------------------ history
HISTORY = Path(__file__).resolve().parent / "history.jsonl"


def aba_seconds(model: Any, reps: int = 2000, rounds: int = 5,
                clock: Callable[[], float] = time.perf_counter) -> float:
    """Seconds per ``pinocchio.aba`` call on ``model`` from Python (median of ``rounds``
    timings of ``reps`` calls at a fixed state, on ``clock``: wall time by default,
    ``time.process_time`` for CPU time): the unit every figure is quoted in."""
    import numpy as np
    import pinocchio as pin

    data = model.createData()
    q = np.full(model.nq, 0.1)
    v = np.full(model.nv, 0.2)
    tau = np.full(model.nv, 0.3)
    pin.aba(model, data, q, v, tau)
    times = []
    for _ in range(rounds):
        t0 = clock()
        for _ in range(reps):
            pin.aba(model, data, q, v, tau)
        times.append((clock() - t0) / reps)
    return sorted(times)[rounds // 2]


def machine() -> dict[str, Any]:
    """Host, CPU count and load averages (the machine is shared: say how loaded it was)."""
    import os
    import platform

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"host": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "load_1m": load[0], "load_5m": load[1]}


def commit() -> str:
    """The checked-out commit (``+dirty`` if the work tree has changes), or ``unknown``."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty.strip() else "")


def append_history(benchmark: str, rows: Sequence[dict[str, Any]], *,
                   calibration: dict[str, float], path: Path = HISTORY) -> dict[str, Any]:
    """Append one JSON line for this run to ``benchmarks/history.jsonl``.

    The line holds the benchmark name, UTC time, commit, machine (with its load), the
    ``pin.aba`` calibration [µs] measured in the same run, and the rows.  It is written
    with a single ``write`` on a descriptor opened with ``O_APPEND`` under an exclusive
    ``flock``, so concurrent runs never interleave or truncate lines.
    """
    import datetime
    import fcntl
    import json
    import os

    record = {
        "benchmark": benchmark,
        "utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": commit(),
        "machine": machine(),
        "aba_us": calibration,
        "rows": list(rows),
    }
    line = (json.dumps(record, sort_keys=True, default=float) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, line)
    finally:
        os.close(fd)
    return record
