"""A minimal progress bar: drawn on a terminal, silent otherwise (logs, CI, tests)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(
    items: Iterable[T], total: int | None = None, label: str = "", enabled: bool | None = None
) -> Iterator[T]:
    """Yield ``items``, drawing ``label [#####.....] k/N  elapsed`` on stderr.

    ``enabled=None`` draws only when stderr is a terminal.
    """
    show = sys.stderr.isatty() if enabled is None else enabled
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    t0 = time.perf_counter()
    k = 0
    for item in items:
        yield item
        k += 1
        if show:
            el = time.perf_counter() - t0
            if total:
                filled = int(30 * k / total)
                bar = "#" * filled + "." * (30 - filled)
                eta = el / k * (total - k)
                msg = f"\r{label} [{bar}] {k}/{total}  {el:6.1f}s  eta {eta:5.1f}s"
            else:
                msg = f"\r{label} {k}  {el:6.1f}s"
            sys.stderr.write(msg)
            sys.stderr.flush()
    if show:
        sys.stderr.write("\n")
        sys.stderr.flush()
