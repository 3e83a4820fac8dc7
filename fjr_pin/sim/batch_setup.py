"""Set-up of :func:`fjr_pin.sim.batch.simulate_batch`.

The plant's linear part, the option checks (those of :func:`fjr_pin.sim.simulate`, through
:func:`fjr_pin.sim.options.check_run`) and the sample grid.  The integrator is the DOPRI5
:class:`~fjr_pin.sim.integrators.Tableau`; the result of a loop is built by
:func:`fjr_pin.sim.result.run_result`.
"""

from __future__ import annotations

import inspect
from typing import Any

from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, positive_number
from fjr_pin.control.base import Controller
from fjr_pin.exceptions import ArgumentError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.integrators import METHODS, Tableau, get_tableau
from fjr_pin.sim.options import _Options, check_run, sample_grid
from fjr_pin.sim.plant import linear_part
from fjr_pin.sim.simulate import simulate

__all__ = ["linear_part", "sample_grid", "sampled_laws"]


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
    :func:`~fjr_pin.sim.simulate` (``method`` is checked by the batch: ``"RK4"`` runs RK4,
    anything else Dormand–Prince 5(4)).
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


def _batch_method(method: Any) -> Tableau:
    """The pair a batch runs for simulate()'s ``method``: ``"RK4"`` as asked, DOPRI5 else.

    DOP853's two error estimates are not stepped in lockstep: ``"DOP853"`` (like the
    default) runs DOPRI5.  A name simulate() does not know is refused.
    """
    if method is None or isinstance(method, Tableau):
        tab = METHODS["DOPRI5"] if method is None else method
    else:
        tab = get_tableau(str(method))
    return tab if tab.e3 is None else METHODS["DOPRI5"]


def sampled_laws(order: list[tuple[Controller, list[int]]], times: FloatArray,
                 periods: FloatArray, worst: bool) -> list[tuple[Controller, Any, list[int]]]:
    """The laws of a batch: ``(controller, law, loops)`` per distinct controller or group.

    Controllers whose :meth:`~fjr_pin.control.Controller.group_key` is equal (and not None)
    share one :meth:`~fjr_pin.control.Controller.group_law` over the loops of all of them
    (e.g. the candidates of a gain search: one stacked evaluation per sample instead of one
    per candidate), except with the worst-case disturbance, which asks each controller.
    """
    groups: dict[Any, list[tuple[Controller, list[int]]]] = {}
    for c, rows in order:
        key = c.group_key()
        groups.setdefault(id(c) if worst or key is None else key, []).append((c, rows))
    laws: list[tuple[Controller, Any, list[int]]] = []
    for grp in groups.values():
        c = grp[0][0]
        if len(grp) == 1:
            laws.append((c, c.sampled_law(times, periods), grp[0][1]))
        else:
            # positions in increasing loop order: a group covering every row of the batch
            # gets the stacked states as they are (run_lockstep passes them unpermuted)
            pairs = sorted((b, ci) for ci, rows in grp for b in rows)
            laws.append((c, c.group_law([ci for _, ci in pairs], times, periods),
                         [b for b, _ in pairs]))
    return laws
