"""The user's own code inside a run: its exceptions as :class:`UserCodeError`.

:func:`fjr_pin.sim.simulate` and :func:`fjr_pin.sim.batch.simulate_batch` call the user's
controller, disturbance function and reference; an exception from them becomes a
:class:`~fjr_pin.exceptions.UserCodeError` with the time and the state
(:func:`user_code_error`), the original exception as its ``__cause__``.  :class:`FaultGuard`
guards a disturbance function so that a failure mid-run still leaves the run up to then.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._io import array_text
from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import FjrPinError, UserCodeError

__all__ = ["user_code_error"]


class FaultGuard:
    """The first exception of the user's disturbance function in a run.

    :meth:`guard` wraps ``w(t)``: before the run (the argument check) an exception is a
    :class:`UserCodeError` at once; during the run it is recorded and ``w`` becomes NaN,
    so the integrator stops at that time with the recorded part of the run, which
    :func:`simulate` then attaches to the :class:`UserCodeError` it raises.
    """

    def __init__(self, n: int) -> None:
        self.nan = np.full(2 * n, np.nan)
        self.running = False
        self.exc: Exception | None = None
        self.t = math.nan

    def guard(self, fn: Callable[[float], ArrayLike]) -> Callable[[float], ArrayLike]:
        def w(t: float) -> ArrayLike:
            if self.exc is not None:
                return self.nan
            try:
                return fn(t)
            except Exception as exc:
                if isinstance(exc, FjrPinError):
                    raise
                if not self.running:
                    raise user_code_error("disturbance", float(t), None, exc) from exc
                self.exc, self.t = exc, float(t)
                return self.nan
        return w


def user_code_error(where: str, t: float | None, x: FloatArray | None, exc: BaseException,
                    result: Any = None) -> UserCodeError:
    """The :class:`UserCodeError` for ``exc`` raised by the user's ``where`` at ``t``."""
    at = "" if t is None else f" at t = {t:.6g} s"
    state = "" if x is None else f" (state x = {array_text(x)})"
    kept = "; the run up to then is the error's `result`" if result is not None else ""
    return UserCodeError(
        f"the {where} raised {type(exc).__name__}: {exc}{at}{state}; fix the {where} "
        f"(the original exception is this error's __cause__{kept})",
        where=where, t=t, x=None if x is None else np.array(x, dtype=float), result=result)
