"""Memory budgets: refuse a request before allocating when its estimate exceeds what is free."""

from __future__ import annotations

import os

from fjr_pin.exceptions import MemoryBudgetError

__all__ = ["available_memory", "check_memory"]


def available_memory() -> int:
    """Bytes of memory available now (``MemAvailable``; 8 GiB when it cannot be read)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def check_memory(
    required: int, memory_limit: int | None, what: str,
    fix: str = "lower `degree` or raise `memory_limit`",
) -> None:
    """Raise :class:`MemoryBudgetError` if ``required`` bytes exceed the budget.

    The budget is ``memory_limit`` [bytes], by default 80 % of the memory available now;
    the message gives the estimate, the limit and ``fix``.
    """
    budget = int(0.8 * available_memory()) if memory_limit is None else int(memory_limit)
    if required > budget:
        raise MemoryBudgetError(
            f"{what} needs about {_gib(required)}, more than the {_gib(budget)} allowed; "
            f"{fix}",
            required_bytes=int(required),
            available_bytes=budget,
        )


def _gib(b: float) -> str:
    """Bytes as GiB (``1.2e+12 GiB`` for astronomically large estimates)."""
    g = float(b) / 2**30
    return f"{g:.2f} GiB" if g < 1e6 else f"{g:.3g} GiB"
