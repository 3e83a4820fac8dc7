"""Set-up of :func:`fjr_pin.sim.batch.simulate_batch`.

The embedded Runge–Kutta pair, the plant's linear part, option checks, the sample grid and
the result of one loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, as_vector, positive_number
from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.exceptions import ArgumentError, DimensionError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.integrators import DOPRI5_A, DOPRI5_C, DOPRI5_E
from fjr_pin.sim.metrics import tracking_metrics
from fjr_pin.sim.options import _check_disturbance
from fjr_pin.sim.result import SimulationResult
from fjr_pin.sim.simulate import (
    _optional_positive,
    _Options,
    _Run,
    _tolerance,
    _torque_limit,
)

__all__ = ["DormandPrince54", "EmbeddedRK", "linear_part"]


# ------------------------------------------------------------------ integrator
@dataclass(frozen=True)
class EmbeddedRK:
    r"""An explicit embedded Runge–Kutta pair with the first-same-as-last property.

    Stages :math:`k_1 = f(y)`, :math:`k_{i+1} = f(y + h\sum_{j\le i} a_{ij}k_j)` for
    ``i = 1 … s−2``, the solution :math:`y_{new} = y + h\sum_j b_j k_j`, the last stage
    :math:`k_s = f(y_{new})` (the next step's :math:`k_1`), and the error estimate
    :math:`err = h\sum_j e_j k_j` (``s`` weights).  The step-size exponent is
    ``−1/(order + 1)`` with ``order`` the lower order of the pair.

    Attributes
    ----------
    name : str
    c : (s,) nodes
    a : tuple of (i,) arrays, i = 1 … s−2 (stage weights)
    b : (s−1,) solution weights
    e : (s,) error weights
    order : int
    """

    name: str
    c: FloatArray
    a: tuple[FloatArray, ...]
    b: FloatArray
    e: FloatArray
    order: int

    @property
    def stages(self) -> int:
        """s, the number of stages (the last one is reused by the next step)."""
        return int(self.e.shape[0])

    def coefficient_table(self) -> FloatArray:
        """Return the stage table applied to ``[y, k_1 … k_s]``.

        ``(s, s+1)`` table applied to ``[y, k_1 … k_s]``: rows ``0 … s−3`` give the stage
        states (column 0 is y, the others are multiplied by h at run time), row ``s−2``
        the solution, row ``s−1`` the error (no y).
        """
        s = self.stages
        tab = np.zeros((s, s + 1))
        for i, a in enumerate(self.a):
            tab[i, 1 : 2 + i] = a
        tab[s - 2, 1:s] = self.b
        tab[s - 1, 1:] = self.e
        return tab


#: Dormand–Prince 5(4) (the tableau of :mod:`fjr_pin.sim.integrators`), 7 stages, FSAL.
DormandPrince54 = EmbeddedRK(
    name="DOP5(4)", c=DOPRI5_C, a=tuple(DOPRI5_A[:5]), b=DOPRI5_A[5][:6], e=DOPRI5_E, order=4,
)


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


_KNOWN = frozenset({
    "disturbance", "disturbance_scale", "torque_limit", "rtol", "atol", "max_step",
    "divergence_threshold", "max_wall_time", "max_steps", "record_every", "output_period",
    "method",
})


def _check_options(plant: FlexibleJointRobot, controller: Controller, t_final: float,
                   x0: ArrayLike | None, control_period: float, options: dict[str, Any],
                   t_start: float) -> tuple[_Options, FloatArray, float]:
    """Validate the options of a sampled run: ``(options, x(0), h)``."""
    unknown = sorted(set(options) - _KNOWN)
    if unknown:
        raise ArgumentError(
            f"simulate_batch() got unexpected keyword argument(s) {unknown}; the options are "
            f"those of simulate(): {', '.join(sorted(_KNOWN))}."
        )
    n, nx = plant.n_joints, plant.nx
    if getattr(controller, "n_joints", n) != n:
        raise DimensionError(
            f"the controller is for {controller.n_joints} joint(s) but the plant "
            f"'{plant.name}' has {n}; design the controller for the plant's robot."
        )
    tf = positive_number(t_final, "t_final", " [s]")
    h = positive_number(control_period, "control_period", " [s] (or None)")
    record_every = options.get("record_every", 1)
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
        raise ParameterError(f"`record_every` must be an integer >= 1, got {record_every!r}.")
    rt = _tolerance(options.get("rtol", 1e-8), "rtol", nx, positive=True)
    at = _tolerance(options.get("atol", 1e-10), "atol", nx, positive=False)
    hmax = _optional_positive(options.get("max_step"), "max_step", " [s]")
    thr = positive_number(options.get("divergence_threshold", 1e3), "divergence_threshold")
    wall_limit = _optional_positive(options.get("max_wall_time"), "max_wall_time", " [s]")
    limit = _torque_limit(options.get("torque_limit"), n)
    scale = float(options.get("disturbance_scale", 1.0))
    if not math.isfinite(scale):
        raise ParameterError(f"`disturbance_scale` must be finite, got {scale!r}.")
    if x0 is None:
        if not isinstance(controller, TrackingController):
            raise ParameterError(
                f"`x0` is required: the controller {type(controller).__name__} has no "
                f"reference, so x*(0) is undefined; pass x0 = an array of shape ({nx},)."
            )
        xinit = np.array(controller.desired(0.0)[0], dtype=float)
    else:
        xinit = as_vector(x0, "x0", nx).copy()
    dist_fn, worst = _check_disturbance(options.get("disturbance"), controller, xinit, n)
    n_int = max(1, int(math.ceil(tf / h - 1e-9)))
    max_steps = options.get("max_steps")
    steps_cap = int(max_steps) if max_steps is not None else 100 * n_int + 100_000
    if steps_cap < 1:
        raise ParameterError(f"`max_steps` must be >= 1, got {max_steps!r}.")
    o = _Options(
        tf=tf, rtol=rt, atol=at, hmax=hmax if hmax is not None else math.inf, thr=thr,
        wall_limit=wall_limit, t_start=t_start, limit=limit, dist_fn=dist_fn, worst=worst,
        scale=scale, steps_cap=steps_cap, record_every=int(record_every),
    )
    return o, xinit, h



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


def _reference_rows(controller: Controller, t: FloatArray, h: float | None, n: int,
                    completed: bool) -> tuple[FloatArray, FloatArray]:
    """x*(t) and the feedforward u* at the recorded times ``t`` (NaN without a reference).

    Sampled mode (``h``): the feedforward the controller's hold rule applies on
    ``[t_k, t_k + h)``; the end row of a completed run repeats the last held input and is
    compared with that interval's feedforward, not with the next (never applied) one.
    """
    K = t.shape[0]
    x_star = np.full((K, 4 * n), np.nan)
    u_star = np.full((K, n), np.nan)
    if not isinstance(controller, TrackingController):
        return x_star, u_star
    desired, hold = controller.desired, controller.hold_feedforward
    for i, ti in enumerate(t.tolist()):
        xs, us = desired(ti)
        x_star[i] = xs
        u_star[i] = us if h is None else hold(ti, h)
    if h is not None and completed and K >= 2:
        t_end = float(t[-1])
        t_last = max(t_end - h, 0.0)
        u_star[-1] = hold(t_last, t_end - t_last)
    return x_star, u_star


def _result(run: _Run, controller: Controller, h: float | None, t_start: float,
            rows: tuple[FloatArray, FloatArray] | None = None,
            limit: FloatArray | None = None) -> SimulationResult:
    """Build the :class:`SimulationResult` of a raw run.

    The :class:`SimulationResult` of a raw run: x*, u* on its record and the metrics
    (``rows``: x*, u* already computed).
    """
    t_rec0 = time.perf_counter()
    n = run.u.shape[1]
    x_star, u_star = rows if rows is not None else _reference_rows(
        controller, run.t, h, n, run.status == "completed")
    q_d = x_star[:, :n].copy()
    e = run.x[:, :n] - q_d
    du = run.u - u_star
    met = tracking_metrics(run.t, e, du, run.u, torque_limit=limit)
    timings = dict(run.timings)
    timings["record"] = timings.get("record", 0.0) + time.perf_counter() - t_rec0
    return SimulationResult(
        t=run.t, x=run.x, u=run.u, w=run.w, x_star=x_star, u_star=u_star, q_d=q_d, e=e,
        du=du, success=run.status == "completed", status=run.status, message=run.message,
        t_fail=run.t_fail, wall_time=time.perf_counter() - t_start, n_steps=run.n_steps,
        n_rejected=run.n_rejected, metrics=met.overall, metrics_per_joint=met.per_joint,
        timings=timings, control_period=h,
    )
