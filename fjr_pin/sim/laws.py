"""How the simulation loops get a controller's law: the engine's side of the protocol.

Every loop (:func:`~fjr_pin.sim.simulate`, :func:`~fjr_pin.sim.simulate_batch`, and so
the campaigns and the region-of-attraction searches) asks a controller for one thing, its
sampled law ``law(k, X) -> U`` (:meth:`~fjr_pin.control.Controller.sampled_law`), and
asks for it here, never directly:

* a class's batched law stands for the :meth:`~fjr_pin.control.Controller.sampled` of
  the class that defines it.  A subclass that overrides :meth:`sampled` (or
  ``__call__``) below that class changes what the law must compute, so such a
  controller runs its own :meth:`sampled`, row by row (:func:`law_of`), takes no part
  in a group law (:func:`group_key_of`) and gets a copy per loop in a batch
  (:func:`shares_loops`): its method may keep a state the batched law knew nothing of;
* a controller over measurements (``takes_measurements``, e.g.
  :class:`~fjr_pin.control.ObserverBased`) reads y_k, not x_k: the batch runs such loops
  one at a time through :func:`~fjr_pin.sim.simulate`, which feeds it its sensors
  (:func:`needs_measurements`).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin.control.base import Controller, SampledLaw

__all__ = ["group_key_of", "law_of", "needs_measurements", "overrides_sampled", "shares_loops"]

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
    overrides :meth:`sampled`, the row-by-row law over that method (which also accepts
    the loop positions a batch passes to a :attr:`~fjr_pin.control.Controller.loop_positions`
    controller, and ignores them: each loop has its own copy).
    """
    if not overrides_sampled(ctrl):
        return ctrl.sampled_law(times, periods)
    rows = Controller.sampled_law(ctrl, times, periods)

    def law(k: int, X: NDArray[np.float64], pos: Any = None) -> NDArray[np.float64]:
        return rows(k, X)

    return law


def group_key_of(ctrl: Controller) -> Hashable | None:
    """``ctrl``'s :meth:`~fjr_pin.control.Controller.group_key`, None if it overrides sampled."""
    return None if overrides_sampled(ctrl) else ctrl.group_key()


def shares_loops(ctrl: Controller) -> bool:
    """Whether one instance of ``ctrl`` may drive several loops of a batch at once."""
    return bool(ctrl.batch_safe) and not overrides_sampled(ctrl)


def needs_measurements(ctrl: Controller) -> bool:
    """Whether ``ctrl`` reads measurements y_k (then :func:`~fjr_pin.sim.simulate` runs it)."""
    return bool(getattr(ctrl, "takes_measurements", False))
