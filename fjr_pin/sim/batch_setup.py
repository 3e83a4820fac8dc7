"""Set-up of :func:`fjr_pin.sim.batch.simulate_batch`.

The option checks (those of :func:`fjr_pin.sim.simulate`, through
:func:`fjr_pin.sim.options.check_run`), the pair of the sampled mode, the laws of the rows
and the sample grid; the result of a loop is built by :func:`fjr_pin.sim.result.run_result`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller
from fjr_pin.exceptions import DimensionError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.laws import group_key_of, group_law_of, law_of
from fjr_pin.sim.options import RunSettings, SimulationOptions, check_run, sample_grid
from fjr_pin.sim.simulate import simulate

__all__ = ["ENGINES", "batch_rows", "run_singles", "sample_grid", "sampled_laws"]

#: the engines of :func:`~fjr_pin.sim.simulate_batch`: ``"auto"`` and ``"lockstep"`` step
#: the loops together as the rows of one engine loop; ``"singles"`` runs them one after the
#: other with :func:`~fjr_pin.sim.simulate`
ENGINES = ("auto", "lockstep", "singles")


def check_loop(plant: FlexibleJointRobot, controller: Controller, t_final: float,
                   x0: ArrayLike | None, opts: SimulationOptions, t_start: float,
                   disturbance: Any, disturbance_scale: float,
                   ) -> tuple[RunSettings, FloatArray, float]:
    """Check one loop of a sampled batch: ``(options, x(0), h)`` (:func:`check_run`)."""
    chk = check_run(plant, controller, t_final, opts, x0=x0, t_start=t_start,
                    disturbance=disturbance, disturbance_scale=disturbance_scale)
    assert chk.h is not None  # a sampled batch
    return chk.options, chk.x0, chk.h


def sampled_laws(order: list[tuple[Controller, list[int]]], times: FloatArray,
                 periods: FloatArray, worst: bool) -> list[tuple[Controller, Any, list[int]]]:
    """The laws of a batch: ``(controller, law, loops)`` per distinct controller or group.

    Controllers whose :func:`~fjr_pin.sim.laws.group_key_of` is equal (and not None)
    share one :func:`~fjr_pin.sim.laws.group_law_of` over the loops of all of them
    (e.g. the candidates of a gain search: one stacked evaluation per sample instead of one
    per candidate), except with the worst-case disturbance, which asks each controller.
    """
    groups: dict[Any, list[tuple[Controller, list[int]]]] = {}
    for c, rows in order:
        key = group_key_of(c)
        groups.setdefault(id(c) if worst or key is None else key, []).append((c, rows))
    laws: list[tuple[Controller, Any, list[int]]] = []
    for grp in groups.values():
        c = grp[0][0]
        if len(grp) == 1:
            laws.append((c, law_of(c, times, periods), grp[0][1]))
        else:
            # positions in increasing loop order: a group covering every row of the batch
            # gets the stacked states as they are (the engine passes them unpermuted)
            pairs = sorted((b, ci) for ci, rows in grp for b in rows)
            laws.append((c, group_law_of([ci for _, ci in pairs], times, periods),
                         [b for b, _ in pairs]))
    return laws


def run_singles(plants: Sequence[FlexibleJointRobot], controllers: Sequence[Controller],
                t_final: float, x0s: Sequence[FloatArray | None], opts: SimulationOptions,
                extra: dict[str, Any], t_start: float) -> list[Any]:
    """The loops of a batch one after the other (:func:`~fjr_pin.sim.simulate` each).

    ``extra`` holds simulate()'s other keywords (disturbance, sensors).  ``max_wall_time``
    is the batch's: each run gets what is left of it.  Every result's ``wall_time`` is the
    batch's, as in the lockstep engine.
    """
    budget = opts.max_wall_time
    out = []
    for p, c, x in zip(plants, controllers, x0s, strict=True):
        run = opts if budget is None else opts.replace(
            max_wall_time=max(float(budget) - (time.perf_counter() - t_start), 1e-9))
        out.append(simulate(p, c, t_final, x0=x, options=run, **extra))
    wall = time.perf_counter() - t_start
    for r in out:
        object.__setattr__(r, "wall_time", wall)
    return out


def _as_list(value: Any, kind: type, name: str) -> list[Any] | None:
    if isinstance(value, kind):
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ParameterError(
            f"`{name}` must be one {kind.__name__} or a sequence of them, got "
            f"{type(value).__name__}."
        )
    items = list(value)
    for i, v in enumerate(items):
        if not isinstance(v, kind):
            raise ParameterError(
                f"`{name}[{i}]` must be a {kind.__name__}, got {type(v).__name__}."
            )
    return items


def batch_rows(plants: Any, controllers: Any, x0s: ArrayLike | None
               ) -> tuple[list[FlexibleJointRobot], list[Controller], list[FloatArray | None]]:
    """The B loops of a batch: one plant, controller and x(0) (or None) per loop.

    A single plant, controller or (4n,) state is shared by every loop; sequences (and a
    (B, 4n) array) must agree on B ≥ 1, and every plant must have plants[0]'s joints.
    """
    plist = _as_list(plants, FlexibleJointRobot, "plants")
    clist = _as_list(controllers, Controller, "controllers")
    X0 = None if x0s is None else np.asarray(x0s, dtype=float)
    sizes = {len(v) for v in (plist, clist) if v is not None}
    if X0 is not None and X0.ndim == 2:
        sizes.add(X0.shape[0])
    if len(sizes) > 1:
        raise DimensionError(
            f"`plants`, `controllers` and `x0s` must describe the same number of loops, got "
            f"{sorted(sizes)}; pass one of each per loop, or a single shared one."
        )
    B = sizes.pop() if sizes else 1
    if B < 1:
        raise ParameterError("the batch is empty; pass at least one plant/controller/x0.")
    pl: list[FlexibleJointRobot] = (
        plist if plist is not None else [cast(FlexibleJointRobot, plants)] * B)
    cl: list[Controller] = clist if clist is not None else [cast(Controller, controllers)] * B
    n = pl[0].n_joints
    for i, p in enumerate(pl):
        if p.n_joints != n:
            raise DimensionError(
                f"every plant of a batch must have {n} joints like plants[0]; plants[{i}] "
                f"'{p.name}' has {p.n_joints}."
            )
    x0_rows: list[FloatArray | None]
    if X0 is None:
        x0_rows = [None] * B
    elif X0.ndim == 1:
        x0_rows = [X0] * B
    elif X0.ndim == 2:
        x0_rows = list(X0)
    else:
        raise DimensionError(
            f"`x0s` must have shape (B, {4 * n}) or ({4 * n},), got {X0.shape}.")
    return pl, cl, x0_rows
