r"""The step rule and the end codes of the hold-interval engine, written once.

Plain scalar functions: the compiled interval (:mod:`fjr_pin.sim.engine.interval`,
compiled by numba) and the numpy reference (:mod:`fjr_pin.sim.engine.reference`) call
the same ones.

Inside a hold interval ``[t_k, t_{k+1}]`` a trial step of size ``hh`` from ``t``:

* **landing** (:func:`lands`): the step takes the rest of the interval, ``hh = t_{k+1} − t``,
  when :math:`t + L\,h_s \ge t_{k+1}` with L = :data:`LANDING` (a remainder of at most L steps is
  one step, so no sliver is left), else ``hh = h_s``;
* **accepted** when the weighted RMS error norm ``e ≤ 1``; the next step is
  :math:`h\min(10, \max(0.2, 0.9\,e^{-1/(q+1)}))` (10 for e = 0), at most ``h`` right after
  a rejection (:func:`step_factor`); the last step of an interval carries the larger of the
  unclamped step and the new one to the next interval (:func:`carried_step`);
* **rejected** (e > 1): retried with :math:`h\max(0.2, 0.9\,e^{-1/(q+1)})` (0.2 for a
  non-finite norm).

End codes of a row (0: it reached t_{k+1}): :data:`MAX_STEPS` (``max_steps`` trial steps
used), :data:`DIVERGED` (a state entry non-finite or beyond the divergence threshold after an
accepted step), :data:`UNDERFLOW` (the step fell below ``1e-12·h``), :data:`NONFINITE` (a
non-finite error norm drove it there), :data:`TIMEOUT` (``max_wall_time`` elapsed).
"""

from __future__ import annotations

import math

__all__ = ["DIVERGED", "FAC_MAX", "FAC_MIN", "LANDING", "MAX_STEPS", "NONFINITE", "SAFETY",
           "STATUS", "TIMEOUT", "UNDERFLOW", "UNDERFLOW_FRACTION", "carried_step", "lands",
           "step_factor"]

#: the landing rule: a trial step from t takes the rest of the interval, ``t1 − t``, when
#: ``t + LANDING·hs ≥ t1``
LANDING = 1.05
#: the step-size controller's safety factor and its bounds on the change of a step
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0
#: a step below this fraction of the control period is an underflow
UNDERFLOW_FRACTION = 1e-12
#: end codes of a row in a hold interval (0: it reached the end of the interval)
MAX_STEPS, DIVERGED, UNDERFLOW, NONFINITE, TIMEOUT = 1, 2, 3, 4, 5
#: the status of :class:`~fjr_pin.sim.SimulationResult` for each end code
#: (``"diverged_nonfinite"`` is reported as ``"diverged"``, with its own message)
STATUS = {MAX_STEPS: "max_steps", DIVERGED: "diverged", UNDERFLOW: "step_underflow",
          NONFINITE: "diverged_nonfinite", TIMEOUT: "timeout"}


def lands(t: float, hs: float, t1: float) -> bool:
    """Whether a trial step of size ``hs`` from ``t`` is the last one of the interval."""
    return t + LANDING * hs >= t1


def step_factor(en: float, expo: float, after_reject: bool = False) -> float:
    """Next-step factor h_new/h after a trial step with error norm ``en``.

    Accepted (en ≤ 1): ``min(FAC_MAX, max(FAC_MIN, SAFETY·en^expo))`` (FAC_MAX for en = 0),
    and at most 1 right after a rejection; rejected (en > 1): ``max(FAC_MIN,
    SAFETY·en^expo)``, and FAC_MIN for a non-finite norm.  ``expo`` = −1/(q + 1) for an
    embedded order q.
    """
    if en <= 1.0:
        if en == 0.0:
            fac = FAC_MAX
        else:
            fac = min(FAC_MAX, max(FAC_MIN, SAFETY * en**expo))
        if after_reject:
            return min(fac, 1.0)
        return fac
    if math.isfinite(en):
        return max(FAC_MIN, SAFETY * en**expo)
    return FAC_MIN


def carried_step(hh: float, hs: float, h_next: float, hmax: float) -> float:
    """The step the next interval starts with, after the last step ``hh`` of this one.

    A landing step shorter than the step size ``hs`` keeps the larger of ``hs`` and the
    controller's ``h_next`` (at most ``hmax``); otherwise ``h_next``.
    """
    if hh < hs:
        return min(max(hs, h_next), hmax)
    return h_next
