"""Set-up of :func:`fjr_pin.sim.batch.simulate_batch`.

The plant's linear part, the option checks (those of :func:`fjr_pin.sim.simulate`, through
:func:`fjr_pin.sim.options.check_run`) and the sample grid.  The integrator is the DOPRI5
:class:`~fjr_pin.sim.integrators.Tableau`; the result of a loop is built by
:func:`fjr_pin.sim.result.run_result`.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, positive_number
from fjr_pin.control.base import Controller
from fjr_pin.exceptions import ArgumentError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.options import _Options, check_run
from fjr_pin.sim.simulate import simulate

__all__ = ["linear_part"]


def linear_part(K: FloatArray, Jinv: FloatArray, Dl: FloatArray, Dm: FloatArray) -> FloatArray:
    r"""The constant matrix L of the Spong model's right-hand side, ``(..., 4n, 4n)``.

    With x = [q, q̇, θ, θ̇] the model is ẋ = L x + [0, w_l, 0, J⁻¹(u + w_m)] except in the
    rows of q̈, where L x holds the spring and damping torque τ = K(θ − q) − D_l q̇ that
    ABA turns into q̈ = ABA(q, q̇, τ + w_l).  ``K, Jinv, Dl, Dm`` are (n,) or stacked (B, n).
    """
    K, Jinv, Dl, Dm = (np.asarray(a, dtype=float) for a in (K, Jinv, Dl, Dm))
    n = K.shape[-1]
    L = np.zeros((*K.shape[:-1], 4 * n, 4 * n))
    i = np.arange(n)
    L[..., i, n + i] = 1.0                  # q̇
    L[..., n + i, i] = -K                   # τ = K(θ − q) − D_l q̇
    L[..., n + i, n + i] = -Dl
    L[..., n + i, 2 * n + i] = K
    L[..., 2 * n + i, 3 * n + i] = 1.0      # θ̇
    L[..., 3 * n + i, i] = Jinv * K         # θ̈ = J⁻¹(K(q − θ) − D_m θ̇) (+ J⁻¹u)
    L[..., 3 * n + i, 2 * n + i] = -Jinv * K
    L[..., 3 * n + i, 3 * n + i] = -Jinv * Dm
    return L


def _simulate_defaults() -> dict[str, Any]:
    """The keyword options of :func:`~fjr_pin.sim.simulate` and their defaults."""
    skip = {"x0", "control_period", "sensors", "memory_limit"}  # not options of a batch
    return {name: p.default for name, p in inspect.signature(simulate).parameters.items()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and name not in skip}


_DEFAULTS = _simulate_defaults()
_KNOWN = frozenset(_DEFAULTS)


def _check_options(plant: FlexibleJointRobot, controller: Controller, t_final: float,
                   x0: ArrayLike | None, control_period: float, options: dict[str, Any],
                   t_start: float) -> tuple[_Options, FloatArray, float]:
    """Validate the options of a sampled run: ``(options, x(0), h)``.

    The checks are :func:`~fjr_pin.sim.options.check_run`'s, with the defaults of
    :func:`~fjr_pin.sim.simulate` (``method`` is accepted and not used: a batch always
    runs Dormand–Prince 5(4)).
    """
    unknown = sorted(set(options) - _KNOWN)
    if unknown:
        raise ArgumentError(
            f"simulate_batch() got unexpected keyword argument(s) {unknown}; the options are "
            f"those of simulate(): {', '.join(sorted(_KNOWN))}."
        )
    kw = {**_DEFAULTS, **options}
    del kw["method"]
    h = positive_number(control_period, "control_period", " [s] (or None)")
    chk = check_run(plant, controller, t_final, x0=x0, control_period=h, t_start=t_start,
                    **kw)
    return chk.options, chk.x0, h


def _sample_grid(tf: float, h: float) -> tuple[FloatArray, FloatArray]:
    """Return the sample times and the hold period of each interval.

    Sample times ``t_0 … t_K`` (``t_K = t_final``) and the hold period of each interval:
    exactly h (so the controller's precomputed hold values match), except a shortened
    last interval.
    """
    n_int = max(1, int(math.ceil(tf / h - 1e-9)))
    times = np.arange(n_int + 1, dtype=float) * h
    times[-1] = tf
    dt = np.diff(times)
    return times, np.where(np.abs(dt - h) <= 1e-9 * h, h, dt)
