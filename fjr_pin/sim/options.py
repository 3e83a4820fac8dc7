"""Checks of simulation options: the one validation path of the simulators.

:func:`check_run` is shared by :func:`fjr_pin.sim.simulate` and
:func:`fjr_pin.sim.batch.simulate_batch` (which takes :func:`~fjr_pin.sim.simulate`'s
keywords and defaults).  :func:`failure_message` words the failure statuses of both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import (
    TORQUE_LIMIT_RANGE,
    FloatArray,
    as_count,
    as_real,
    as_real_array,
    as_vector,
    per_joint,
)
from fjr_pin._validation import positive_number as _positive
from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.exceptions import DimensionError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__: list[str] = []


@dataclass
class _Options:
    """The checked options of one run, as the integration loops read them."""

    tf: float
    rtol: FloatArray | float
    atol: FloatArray | float
    hmax: float
    thr: float
    wall_limit: float | None
    t_start: float
    limit: FloatArray | None
    dist_fn: Callable[[float], ArrayLike] | None
    worst: bool
    scale: float
    steps_cap: int
    record_every: int


@dataclass(frozen=True)
class CheckedRun:
    """What :func:`check_run` returns.

    Attributes
    ----------
    options : _Options
    x0 : (4n,) array
        The initial state (x*(0) of a tracking controller when ``x0`` was None).
    h : float or None
        Control period [s]; None: continuous control.
    n_int : int
        Number of hold intervals (sampled) or output intervals (continuous).
    output_period : float
        Recording grid of the continuous mode [s].
    """

    options: _Options
    x0: FloatArray
    h: float | None
    n_int: int
    output_period: float


def _optional_positive(value: Any, name: str, unit: str = "") -> float | None:
    return None if value is None else _positive(value, name, unit)


def _torque_limit(value: ArrayLike | None, n: int) -> FloatArray | None:
    """``|u_j| ≤ limit_j`` [N·m]: a positive scalar or one value per joint (inf = none)."""
    if value is None:
        return None
    return per_joint(value, "torque_limit", n, unit="N·m", allow_inf=True,
                     bounds=TORQUE_LIMIT_RANGE)


def _tolerance(value: ArrayLike, name: str, nx: int, *, positive: bool) -> FloatArray | float:
    arr = as_real_array(value, name)
    if arr.ndim == 0:
        v = float(arr)
        ok = math.isfinite(v) and (v > 0 if positive else v >= 0)
        if not ok:
            rule = "> 0" if positive else ">= 0"
            raise ParameterError(f"`{name}` must be finite and {rule}, got {value!r}.")
        return v
    if arr.shape != (nx,):
        raise DimensionError(
            f"`{name}` must be a scalar or have one entry per state ({nx}), but has shape "
            f"{arr.shape}."
        )
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(f"`{name}` entries must be finite and >= 0, got {arr.tolist()}.")
    return arr


def check_run(
    plant: FlexibleJointRobot, controller: Controller, t_final: float, *,
    x0: ArrayLike | None, control_period: float | None, t_start: float,
    disturbance: Callable[[float], ArrayLike] | str | None, disturbance_scale: float,
    torque_limit: ArrayLike | None, rtol: ArrayLike, atol: ArrayLike, max_step: float | None,
    divergence_threshold: float, max_wall_time: float | None, max_steps: int | None,
    record_every: int, output_period: float,
) -> CheckedRun:
    """Check the arguments of one closed-loop run (see :func:`fjr_pin.sim.simulate`).

    Every keyword is required here: the defaults are those of
    :func:`~fjr_pin.sim.simulate`'s signature, the one place they are written.  The step
    budget defaults to ``100·n_int + 10⁵`` trial steps.
    """
    n, nx = plant.n_joints, plant.nx
    if getattr(controller, "n_joints", n) != n:
        raise DimensionError(
            f"the controller is for {controller.n_joints} joint(s) but the plant "
            f"'{plant.name}' has {n}; design the controller for the plant's robot."
        )
    tf = _positive(t_final, "t_final", " [s]")
    h = _optional_positive(control_period, "control_period", " [s] (or None)")
    record_every = as_count(record_every, "record_every")
    rt = _tolerance(rtol, "rtol", nx, positive=True)
    at = _tolerance(atol, "atol", nx, positive=False)
    hmax = _optional_positive(max_step, "max_step", " [s]")
    thr = _positive(divergence_threshold, "divergence_threshold")
    wall_limit = _optional_positive(max_wall_time, "max_wall_time", " [s]")
    out_dt = _positive(output_period, "output_period", " [s]")
    limit = _torque_limit(torque_limit, n)
    scale = as_real(disturbance_scale, "disturbance_scale")
    if x0 is None:
        if not isinstance(controller, TrackingController):
            raise ParameterError(
                f"`x0` is required: the controller {type(controller).__name__} has no "
                f"reference, so x*(0) is undefined; pass x0 = an array of shape ({nx},)."
            )
        xinit = np.array(controller.desired(0.0)[0], dtype=float)
    else:
        xinit = as_vector(x0, "x0", nx).copy()
    dist_fn, worst = _check_disturbance(disturbance, controller, xinit, n)
    n_int = max(1, int(math.ceil(tf / (out_dt if h is None else h) - 1e-9)))
    steps_cap = (as_count(max_steps, "max_steps") if max_steps is not None
                 else 100 * n_int + 100_000)
    options = _Options(
        tf=tf, rtol=rt, atol=at, hmax=hmax if hmax is not None else math.inf, thr=thr,
        wall_limit=wall_limit, t_start=t_start, limit=limit, dist_fn=dist_fn, worst=worst,
        scale=scale, steps_cap=steps_cap, record_every=int(record_every),
    )
    return CheckedRun(options, xinit, h, n_int, out_dt)


#: The message of each failure status; ``{t}`` is the time [s] and the other fields
#: are the keywords of :func:`failure_message`.
_FAILURES = {
    "diverged": "the state diverged at t = {t:.6g} s: |x|∞ = {amax:.3g} > "
                "divergence_threshold = {thr:g}",
    "diverged_nonfinite": "the state diverged at t = {t:.6g} s: every trial step gives a "
                          "non-finite state, down to a step of {hs:.3g} s",
    "step_underflow": "the step size fell to {hs:.3g} s < 1e-12·h at t = {t:.6g} s (error "
                      "norm {en:.3g}): the closed loop is too stiff",
    "max_steps": "max_steps = {cap} integrator steps used up at t = {t:.6g} s; raise it, or "
                 "the closed loop is too stiff for rtol = {rtol}",
    "timeout": "max_wall_time = {limit:g} s elapsed at t = {t:.6g} s",
    "controller_error": "the controller failed at t = {t:.6g} s: {kind}: {exc}",
    "controller_nonfinite": "the controller returned a non-finite input u = {u} (or "
                            "worst-case disturbance) at t = {t:.6g} s",
}


def failure_message(status: str, t: float, **fields: Any) -> str:
    """The message of a failed sampled run ending with ``status`` at ``t`` [s].

    ``status`` is one of the keys of ``_FAILURES`` (``"diverged_nonfinite"``: every trial
    step was non-finite); ``fields`` fill its text.  ``"controller_error"`` takes ``exc``,
    the exception the controller raised, or else ``u``, the non-finite input it returned.
    """
    exc = fields.get("exc")
    if status == "controller_error":
        if exc is None:
            status = "controller_nonfinite"
        else:
            fields["kind"] = type(exc).__name__
    return _FAILURES[status].format(t=t, **fields)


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


def sample_grid(tf: float, h: float) -> tuple[FloatArray, FloatArray]:
    """Return the sample times and the hold period of each interval.

    Sample times ``t_0 … t_K`` (``t_k = k·h``, ``t_K = t_final``, ``K = ⌈t_final/h⌉``) and
    the hold period of each interval [s]: exactly h (so the controller's precomputed hold
    values match), except a shortened last interval.
    """
    n_int = max(1, int(math.ceil(tf / h - 1e-9)))
    times = np.arange(n_int + 1, dtype=float) * h
    times[-1] = tf
    dt = np.diff(times)
    return times, np.where(np.abs(dt - h) <= 1e-9 * h, h, dt)
