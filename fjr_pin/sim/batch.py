r"""Batched simulation: B sampled closed loops stepped together by the engine.

:func:`simulate_batch` runs B closed loops ``(plant_b, controller_b, x0_b)`` on one sample
grid ``t_k = k·h`` as the B rows of one loop of the engine
(:func:`fjr_pin.sim.engine.run_rows`).  At every sample the inputs of all B loops are
computed together (one :meth:`~fjr_pin.control.Controller.sampled_law` call per distinct
controller, or per group of controllers, on the stacked states: for the H∞ tracking
controller one polynomial evaluation over the batch and one shared feedforward table),
then every row is integrated to ``t_{k+1}`` with its own step control — step size, error
norm, accept/reject decision, counters and status, exactly as if it ran alone — by the
pair ``method`` names (DOPRI5, RK4 or DOP853).  A row that ends is masked out.  A loop of
the batch therefore follows the step sequence of its one-at-a-time run, and its result
agrees with :func:`~fjr_pin.sim.simulate` to rounding (the stacked polynomial evaluation
may round differently from the single-state one).

Memory is O(B × recorded samples × states).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin.control.base import Controller, copy_sharing_feedforward
from fjr_pin.exceptions import FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.batch_setup import (
    ENGINES,
    batch_rows,
    check_loop,
    run_singles,
    sampled_laws,
)
from fjr_pin.sim.engine import run_rows
from fjr_pin.sim.integrators import sampled_method
from fjr_pin.sim.laws import needs_measurements, shares_loops
from fjr_pin.sim.options import SimulationOptions, resolve_options
from fjr_pin.sim.options import sample_grid as _sample_grid
from fjr_pin.sim.result import SimulationResult, reference_rows_of
from fjr_pin.sim.result import run_result as _result
from fjr_pin.sim.sensors import Sensors
from fjr_pin.sim.simulate import simulate
from fjr_pin.sim.usercode import FaultGuard, user_code_error

__all__ = ["simulate_batch"]


# ------------------------------------------------------------------ entry point
def simulate_batch(
    plants: FlexibleJointRobot | Sequence[FlexibleJointRobot],
    controllers: Controller | Sequence[Controller],
    t_final: float,
    x0s: ArrayLike | None = None,
    *,
    options: SimulationOptions | None = None,
    engine: str = "auto",
    disturbance: Callable[[float], ArrayLike] | str | None = None,
    disturbance_scale: float = 1.0,
    sensors: Sensors | None = None,
    **legacy: Any,
) -> list[SimulationResult]:
    r"""Simulate B closed loops ``(plants[b], controllers[b], x0s[b])`` in lockstep.

    Parameters
    ----------
    plants : FlexibleJointRobot or sequence of B
        One plant shared by every loop, or one per loop (same number of joints).
    controllers : Controller or sequence of B
        One controller for every loop, or one per loop.  A controller that may not drive
        several loops at once (:func:`~fjr_pin.sim.laws.shares_loops`: it has a state, e.g.
        an integral, or it is not one of the package's) and drives several loops gets a
        copy per loop (the first loop runs the original).
    t_final : float
        End time [s].
    x0s : (B, 4n) or (4n,) array, optional
        Initial states; default each tracking controller's x*(0).
    options : SimulationOptions, optional
        As for :func:`fjr_pin.sim.simulate` (``max_wall_time`` is the whole batch's,
        ``max_steps`` each loop's).  ``control_period=None`` (continuous control) runs the
        loops one at a time with :func:`fjr_pin.sim.simulate`; every sampled ``method``
        (DOPRI5, RK4, DOP853) runs as asked.
    engine : {"auto", "lockstep", "singles"}
        ``"auto"`` and ``"lockstep"``: the loops as the rows of one engine loop;
        ``"singles"``: one :func:`~fjr_pin.sim.simulate` per loop.  The results are the
        one-at-a-time ones either way (to rounding).
    disturbance, disturbance_scale, sensors
        As for :func:`fjr_pin.sim.simulate` (with ``sensors``, or controllers over
        measurements, the loops run one at a time).
    **legacy
        The options as keywords, as in earlier releases (``control_period=5e-3``): they
        still work, with a ``DeprecationWarning``.

    Returns
    -------
    list of SimulationResult
        One per loop, in order; each as :func:`~fjr_pin.sim.simulate` returns it (its
        ``wall_time`` is the batch's; ``timings`` are the batch's).

    B is the length of the sequences given (all equal), or of ``x0s`` if only it is
    stacked.  The loops are integrated as described in the module docstring: per-loop
    step control, so each loop's result is the one-at-a-time result up to rounding.
    """
    t_start = time.perf_counter()
    pl, cl, x0_rows = batch_rows(plants, controllers, x0s)
    B, n = len(pl), pl[0].n_joints
    run_opts = resolve_options(options, legacy, "simulate_batch")
    extra: dict[str, Any] = {"disturbance": disturbance,
                             "disturbance_scale": disturbance_scale, "sensors": sensors}
    if run_opts.control_period is None:
        return [simulate(p, c, t_final, x0=x, options=run_opts, **extra)
                for p, c, x in zip(pl, cl, x0_rows, strict=True)]
    # one law per distinct controller (copies of shared stateful ones)
    first: dict[int, int] = {}
    ctrls: list[Controller] = []
    for c in cl:
        if id(c) in first and not shares_loops(c):
            c = copy_sharing_feedforward(c)
        first.setdefault(id(c), len(first))
        ctrls.append(c)
    guarded = disturbance
    if callable(disturbance) and not isinstance(disturbance, str):
        guarded = FaultGuard(n).guard(disturbance)  # the user's w(t) raising: a UserCodeError
    chk = [check_loop(pl[b], ctrls[b], t_final, x0_rows[b], run_opts, t_start,
                          guarded, disturbance_scale) for b in range(B)]
    o, h = chk[0][0], chk[0][2]
    if engine not in ENGINES:
        raise ParameterError(f"`engine` must be one of {ENGINES}, got {engine!r}.")
    tab = sampled_method(run_opts.method)
    if engine == "singles" or sensors is not None or any(needs_measurements(c) for c in ctrls):
        return run_singles(pl, ctrls, t_final, x0_rows, run_opts, extra, t_start)
    X = np.array([c[1] for c in chk])
    times, periods = _sample_grid(o.tf, h)
    t_p = time.perf_counter()
    order: dict[int, tuple[Controller, list[int]]] = {}
    for b, c in enumerate(ctrls):
        order.setdefault(id(c), (c, []))[1].append(b)
    try:
        laws = sampled_laws(list(order.values()), times[:-1].copy(), periods, o.worst)
    except Exception as exc:  # the controllers' precomputation from their references
        if isinstance(exc, FjrPinError):
            raise
        raise user_code_error("reference", None, None, exc) from exc
    t_prepare = time.perf_counter() - t_p
    runs = run_rows(pl, laws, X, times, h, o, tab, t_prepare)
    wall = time.perf_counter() - t_start
    refs: dict[Any, Any] = {}  # x*, u* on the record grid once per memo; loops take prefixes
    out: list[Any] = [None] * B
    for c, rows in order.values():
        longest = max(rows, key=lambda b: runs[b].t.shape[0])
        full = reference_rows_of(c, runs[longest].t, h, n, runs[longest].status == "completed",
                               refs)
        for b in rows:
            r = runs[b]
            K = r.t.shape[0]
            if r.status == runs[longest].status == "completed" or (
                    K < runs[longest].t.shape[0] and K and r.t[-1] == runs[longest].t[K - 1]
                    and r.status != "completed"):
                ref = (full[0][:K], full[1][:K])
            else:
                ref = reference_rows_of(c, r.t, h, n, r.status == "completed", refs)
            res = _result(r, c, h, t_start, ref, limit=o.limit, options=run_opts.to_dict())
            object.__setattr__(res, "wall_time", wall)
            out[b] = res
    return out
