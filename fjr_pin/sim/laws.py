"""How the simulation loops get a controller's law: the engine's side of the protocol.

A controller's public surface is its control law: ``ctrl(t, x)``, ``ctrl.sampled(t, x, h)``,
``ctrl.prepare(times, h)`` and one batched form of it, the sampled law
``law = ctrl.sampled_law(times, periods)``, ``law(k, X) -> U``
(:meth:`~fjr_pin.control.Controller.sampled_law`).  Every loop
(:func:`~fjr_pin.sim.simulate`, :func:`~fjr_pin.sim.simulate_batch`, and so the campaigns and
the region-of-attraction searches) asks for a controller's law here, never directly, and
this module alone decides how the loops of a batch share, group and stack laws:

* a class's batched law stands for the :meth:`~fjr_pin.control.Controller.sampled` of
  the class that defines it.  A subclass that overrides :meth:`sampled` (or
  ``__call__``) below that class changes what the law must compute, so such a
  controller runs its own :meth:`sampled`, row by row (:func:`law_of`), takes no part
  in a group law (:func:`group_key_of`) and gets a copy per loop in a batch
  (:func:`shares_loops`): its method may keep a state the batched law knew nothing of;
* a controller over measurements (``takes_measurements``, e.g.
  :class:`~fjr_pin.control.ObserverBased`) reads y_k, not x_k: the batch runs such loops
  one at a time through :func:`~fjr_pin.sim.simulate`, which feeds it its sensors
  (:func:`needs_measurements`);
* the package's own controllers also answer a private protocol, read by the functions of
  this module only: ``_shares_loops`` (one instance may drive several loops: no state that
  evolves during a run, or one state per loop kept by position), ``_positional`` (its law
  takes the positions of the rows' loops, :data:`~fjr_pin.control.base.PositionalLaw`),
  ``_group_key()`` and ``_group_law(ctrls, times, periods)`` (controllers of one key, e.g.
  the candidates of a gain search, driven by one stacked law).  A controller that does not
  answer it (any user class) shares nothing: each loop of a batch gets its own copy
  (:func:`~fjr_pin.control.base.copy_sharing_feedforward`) and runs its own sampled law.
  Wrappers such as :class:`~fjr_pin.control.ObserverBased` need not forward anything.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import NDArray

from fjr_pin.control.base import Controller, SampledLaw

__all__ = [
    "group_key_of", "group_law_of", "law_of", "needs_measurements", "overrides_sampled",
    "shares_loops", "takes_positions",
]

#: the methods a batched law stands for
_LAW_METHODS = ("sampled", "__call__")


def _owner(cls: type, name: str) -> type:
    """The class of ``cls``'s MRO that defines ``name``."""
    return next(k for k in cls.__mro__ if name in vars(k))


def overrides_sampled(ctrl: Controller) -> bool:
    """Whether ``ctrl`` overrides ``sampled`` or ``__call__`` below its batched law.

    True when the class that defines one of them is a strict subclass of the class that
    defines :meth:`~fjr_pin.control.Controller.sampled_law`.
    """
    cls = type(ctrl)
    law = _owner(cls, "sampled_law")
    return any(_owner(cls, m) is not law and issubclass(_owner(cls, m), law)
               for m in _LAW_METHODS)


def law_of(ctrl: Controller, times: NDArray[np.float64], periods: NDArray[np.float64]
           ) -> SampledLaw:
    """The law the loops run for ``ctrl`` (see the module doc).

    Its batched :meth:`~fjr_pin.control.Controller.sampled_law`, or, for a class that
    overrides :meth:`sampled`, the row-by-row law over that method (each loop has its own
    copy, so that law takes no loop positions: :func:`takes_positions` is False).
    """
    if not overrides_sampled(ctrl):
        return ctrl.sampled_law(times, periods)
    return Controller.sampled_law(ctrl, times, periods)


def group_key_of(ctrl: Controller) -> Hashable | None:
    """The key of ``ctrl``'s group law (None: none; always None if it overrides sampled).

    Controllers of a batch with one equal key are driven by one :func:`group_law_of`.
    """
    return None if overrides_sampled(ctrl) else ctrl._group_key()


def group_law_of(ctrls: Sequence[Controller], times: NDArray[np.float64],
                 periods: NDArray[np.float64]) -> SampledLaw:
    """One law (a :data:`~fjr_pin.control.base.PositionalLaw`) for ``ctrls[p]`` at position p.

    ``ctrls`` share one :func:`group_key_of` (not None); the same controller may drive
    several positions.
    """
    return ctrls[0]._group_law(ctrls, times, periods)


def shares_loops(ctrl: Controller) -> bool:
    """Whether one instance of ``ctrl`` may drive several loops of a batch at once."""
    return bool(ctrl._shares_loops) and not overrides_sampled(ctrl)


def takes_positions(ctrl: Controller) -> bool:
    """Whether ``ctrl``'s law takes the positions of its rows' loops, ``law(k, X, pos)``.

    True for a controller whose law keeps one state per loop itself; never for one whose
    class overrides sampled (its row-by-row :func:`law_of` takes none).
    """
    return bool(ctrl._positional) and not overrides_sampled(ctrl)


def needs_measurements(ctrl: Controller) -> bool:
    """Whether ``ctrl`` reads measurements y_k (then :func:`~fjr_pin.sim.simulate` runs it)."""
    return bool(getattr(ctrl, "takes_measurements", False))
