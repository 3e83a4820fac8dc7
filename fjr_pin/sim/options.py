"""Checks of simulation options shared by the simulators.

Shared by :func:`fjr_pin.sim.simulate` and :func:`fjr_pin.sim.batch.simulate_batch`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller
from fjr_pin.exceptions import DimensionError, ParameterError

__all__: list[str] = []


def _check_disturbance(disturbance: Any, controller: Controller, xinit: FloatArray, n: int
                       ) -> tuple[Callable[[float], ArrayLike] | None, bool]:
    """``(w(t) or None, worst_case)`` from the ``disturbance`` argument, checked once."""
    dist_fn: Callable[[float], ArrayLike] | None = None
    worst = False
    if disturbance is None:
        pass
    elif isinstance(disturbance, str):
        if disturbance != "worst_case":
            raise ParameterError(
                f"`disturbance` must be None, a function w(t) or 'worst_case', got "
                f"{disturbance!r}."
            )
        worst = True
        try:
            w_test = np.asarray(controller.worst_disturbance(0.0, xinit), dtype=float)
        except NotImplementedError as exc:
            raise ParameterError(
                f"`disturbance='worst_case'` needs a controller with a worst-case "
                f"disturbance: {exc}"
            ) from None
        if w_test.shape != (2 * n,):
            raise DimensionError(
                f"`controller.worst_disturbance` must return shape ({2 * n},), got "
                f"{w_test.shape}."
            )
    elif callable(disturbance):
        dist_fn = disturbance
        w_test = np.asarray(disturbance(0.0), dtype=float)
        if w_test.shape != (2 * n,):
            raise DimensionError(
                f"`disturbance(t)` must return w = [w_l; w_m] of shape ({2 * n},), but "
                f"returned shape {w_test.shape}."
            )
    else:
        raise ParameterError(
            f"`disturbance` must be None, a function w(t) or 'worst_case', got "
            f"{type(disturbance).__name__}."
        )
    return dist_fn, worst
