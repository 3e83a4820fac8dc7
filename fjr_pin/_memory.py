"""Budgets: every request is sized by an O(1) estimate before work starts.

Memory (:func:`check_memory`) is a hard budget: a request over it is refused with the
estimate.  The budget is the ``memory_limit=`` argument, else the environment variable
``FJR_PIN_MEMORY_LIMIT`` [bytes], else 80 % of the memory available now.

Time (:func:`check_time`) is the caller's choice: with a ``time_limit=`` argument [s]
(else the environment variable ``FJR_PIN_TIME_LIMIT``, a fallback for scripts one cannot
change) an estimate above it is refused; without either there is no limit, and an
estimate of :data:`ANNOUNCE_SECONDS` or more is printed on stderr before the work starts
(the solvers then show their progress).  The argument always wins over the environment.
"""

from __future__ import annotations

import math
import os

from fjr_pin.exceptions import MemoryBudgetError, ParameterError, TimeBudgetError

__all__ = [
    "ANNOUNCE_SECONDS",
    "MEMORY_LIMIT_ENV",
    "PREPARE_BYTES",
    "TIME_LIMIT_ENV",
    "as_memory_limit",
    "available_memory",
    "check_memory",
    "check_model_size",
    "check_run_size",
    "check_time",
    "time_budget",
]

#: Environment variable: the memory budget [bytes] when no ``memory_limit`` is passed.
MEMORY_LIMIT_ENV = "FJR_PIN_MEMORY_LIMIT"
#: Environment variable: the time budget [s] when no ``time_limit`` is passed (``inf``: none).
TIME_LIMIT_ENV = "FJR_PIN_TIME_LIMIT"
#: Estimates [s] from which work without a time limit is announced on stderr.
ANNOUNCE_SECONDS = 10.0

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


def as_memory_limit(value: object, name: str = "memory_limit") -> int:
    """``value`` as a memory budget [bytes] (an integer >= 0), or :class:`ParameterError`.

    Numbers as such (``8e9`` is 8 GB); NaN, infinities, negative numbers, booleans and
    non-numbers are refused with the parameter's name.
    """
    import numbers

    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or not math.isfinite(float(value)) or float(value) < 0):
        raise ParameterError(
            f"`{name}` must be a number of bytes >= 0 (e.g. 8e9 for 8 GB) or None for the "
            f"default budget, got {value!r}")
    return int(min(float(value), 2.0**62))


def check_memory(
    required: int, memory_limit: int | None, what: str,
    fix: str = "lower `degree` or raise `memory_limit`",
) -> None:
    """Raise :class:`MemoryBudgetError` if ``required`` bytes exceed the budget.

    The budget is ``memory_limit`` [bytes], by default ``FJR_PIN_MEMORY_LIMIT`` if set,
    else 80 % of the memory available now; the message gives the estimate, the limit and
    ``fix``.
    """
    if memory_limit is not None:
        budget = as_memory_limit(memory_limit)
    else:
        env = _env_limit(MEMORY_LIMIT_ENV, "bytes, e.g. 8e9")
        budget = int(0.8 * available_memory()) if env is None else int(min(env, 2.0**62))
    if required > budget:
        raise MemoryBudgetError(
            f"{what} needs about {_gib(required)}, more than the {_gib(budget)} allowed; "
            f"{fix} (or set the environment variable {MEMORY_LIMIT_ENV}=BYTES)",
            required_bytes=int(required),
            available_bytes=budget,
        )


#: Bytes of one Pinocchio ``Data`` per nv³: its second-order derivative tensors (nv × nv
#: × nv each) dominate; measured 67 MB, 0.51 GB and 4.0 GB for 100-, 200- and 400-joint
#: chains (pinocchio 3), i.e. 64·nv³ bytes within 5 %.
PINOCCHIO_DATA_BYTES_PER_NV3 = 64


def check_model_size(n_joints: int, name: str, memory_limit: int | None = None) -> None:
    """Refuse a robot whose Pinocchio data (about 64·n³ bytes a copy) exceeds the budget.

    Checked before the data are allocated, so a 2000-joint chain (477 GiB) is refused at
    once instead of ending in a bare ``MemoryError`` (or the machine swapping).
    """
    n = int(n_joints)
    check_memory(
        PINOCCHIO_DATA_BYTES_PER_NV3 * n**3 + 2**20, memory_limit,
        f"the Pinocchio model data of the {n}-joint robot '{name}' (≈ 64·n³ bytes a copy)",
        fix="use fewer joints (lock joints with `joints=[...]`, or a shorter chain)",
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


def _env_limit(name: str, unit: str) -> float | None:
    """The positive number (or ``inf``) in environment variable ``name``, None if unset."""
    text = os.environ.get(name, "").strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value > 0:
        raise ParameterError(
            f"the environment variable {name} must be a number > 0 ({unit}; inf for no "
            f"limit), got {text!r}; fix or unset it"
        )
    return value


def time_budget(time_limit: float | None = None) -> float:
    """The time budget [s]: ``time_limit``, else ``FJR_PIN_TIME_LIMIT``, else ``inf``.

    ``inf`` means no limit (the default: work the caller asked for is not refused for
    its duration).  A ``time_limit`` that is not a number > 0 is refused.
    """
    if time_limit is None:
        env = _env_limit(TIME_LIMIT_ENV, "seconds")
        return math.inf if env is None else env
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not (
            float(time_limit) > 0):
        raise ParameterError(
            f"`time_limit` must be a number of seconds > 0 (inf for no limit), got "
            f"{time_limit!r}"
        )
    return float(time_limit)


def _duration(seconds: float) -> str:
    """Seconds as a readable duration: ``42 s``, ``1.4 h``, ``3.2e+05 h``."""
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    return f"{seconds / 3600:.3g} h"


def check_time(
    seconds: float, time_limit: float | None, what: str, fix: str,
) -> bool:
    """Refuse ``what`` if its estimate ``seconds`` exceeds the caller's time limit.

    The limit is :func:`time_budget` of ``time_limit`` (none by default).  Above a limit,
    :class:`TimeBudgetError` gives the estimate, the limit, ``fix`` and how to raise the
    limit (the argument, or the environment variable when it set the limit).  Without a
    limit, an estimate of :data:`ANNOUNCE_SECONDS` or more is printed on stderr (one line)
    and the work goes ahead.

    Returns
    -------
    bool
        Whether the estimate is long (>= :data:`ANNOUNCE_SECONDS`): the caller then shows
        its progress.
    """
    budget = time_budget(time_limit)
    if seconds > budget:
        raise_it = ("raise `time_limit`" if time_limit is not None else
                    f"raise the environment variable {TIME_LIMIT_ENV} that set the limit "
                    f"(or pass `time_limit`; inf for none)")
        raise TimeBudgetError(
            f"{what} would take about {_duration(seconds)} (an estimate made before "
            f"starting), more than the {_duration(budget)} allowed; {fix}, or {raise_it}",
            estimated_seconds=float(seconds), limit_seconds=budget,
        )
    long = seconds >= ANNOUNCE_SECONDS
    if long and math.isinf(budget):
        import sys

        print(f"[fjr_pin] {what} will take about {_duration(seconds)} (an estimate made "
              f"before starting); set a time limit to refuse such work instead "
              f"(`time_limit=SECONDS`, `--time-limit SECONDS` on the command line)",
              file=sys.stderr)
    return long
