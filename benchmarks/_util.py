"""Helpers shared by the benchmark scripts: run a case in a fresh process and report
its wall time and peak resident memory, and print aligned tables."""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from collections.abc import Callable, Sequence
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
