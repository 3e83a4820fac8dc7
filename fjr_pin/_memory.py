"""Memory budgets: refuse a request before allocating when its estimate exceeds what is free."""

from __future__ import annotations

import os

from fjr_pin.exceptions import MemoryBudgetError

__all__ = ["PREPARE_BYTES", "available_memory", "check_memory", "check_run_size"]

#: Bytes a tracking controller's preparation (tabulated feedforward at the hold nodes)
#: and the time grid take per hold interval (conservative: a few (n,) arrays each).
PREPARE_BYTES = 1024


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


def check_run_size(
    n_intervals: int, nx: int, record_every: int, t_final: float, sampled: bool,
    memory_limit: int | None,
) -> None:
    """Size a simulation before it starts and refuse one over the memory budget.

    ``n_intervals`` hold intervals (or output steps) of a 4n = ``nx`` state plant keep
    ``8·(6 + 2·nx + nx)`` bytes per recorded row (t, x, u, w, x*, u*) and
    :data:`PREPARE_BYTES` per interval; above the budget
    (``t_final = 1e9`` s, ``control_period = 1e-9`` s) :class:`MemoryBudgetError` gives the
    estimate and the limit.
    """
    per = 8 * (6 + 3 * nx) / record_every + PREPARE_BYTES
    check_memory(
        int(n_intervals * per), memory_limit,
        f"a simulation of t_final = {t_final:g} s in {n_intervals:.3g} "
        f"{'hold intervals' if sampled else 'output steps'}",
        fix="shorten `t_final`, lengthen `control_period` (or `output_period`), or raise "
            "`record_every`",
    )
