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
  a rejection; the last step of an interval carries the larger of the unclamped step and
  the new one to the next interval (:func:`after_trial`);
* **rejected** (e > 1): retried with :math:`h\max(0.2, 0.9\,e^{-1/(q+1)})` (0.2 for a
  non-finite norm).

End codes of a row (0: it reached t_{k+1}): :data:`MAX_STEPS` (``max_steps`` trial steps
used), :data:`DIVERGED` (a state entry non-finite or beyond the divergence threshold after an
accepted step), :data:`UNDERFLOW` (the step fell below ``1e-12·h``), :data:`NONFINITE` (a
non-finite error norm drove it there), :data:`TIMEOUT` (``max_wall_time`` elapsed),
:data:`BAD_INPUT` (the held input is not finite: the controller's failure).
"""

from __future__ import annotations

import math

from fjr_pin._validation import FloatArray

__all__ = ["BAD_INPUT", "DIVERGED", "FAC_MAX", "FAC_MIN", "LANDING", "MAX_STEPS", "NONFINITE",
           "SAFETY", "STATUS", "TIMEOUT", "UNDERFLOW", "UNDERFLOW_FRACTION", "after_trial",
           "lands"]

#: the landing rule: a trial step from t takes the rest of the interval, ``t1 − t``, when
#: ``t + LANDING·hs ≥ t1``
LANDING = 1.05
#: the step-size controller's safety factor and its bounds on the change of a step
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0
#: a step below this fraction of the control period is an underflow
UNDERFLOW_FRACTION = 1e-12
#: end codes of a row in a hold interval (0: it reached the end of the interval)
MAX_STEPS, DIVERGED, UNDERFLOW, NONFINITE, TIMEOUT, BAD_INPUT = 1, 2, 3, 4, 5, 6
#: the status of :class:`~fjr_pin.sim.SimulationResult` for each end code
#: (``"diverged_nonfinite"`` is reported as ``"diverged"``, with its own message)
STATUS = {MAX_STEPS: "max_steps", DIVERGED: "diverged", UNDERFLOW: "step_underflow",
          NONFINITE: "diverged_nonfinite", TIMEOUT: "timeout", BAD_INPUT: "controller_error"}


def lands(t: float, hs: float, t1: float) -> bool:
    """Whether a trial step of size ``hs`` from ``t`` is the last one of the interval."""
    return t + LANDING * hs >= t1


def after_trial(en: float, amax: float, hh: float, hs: float, t: float, t1: float,
                last: bool, rejected: bool, rows: FloatArray, r: int,
                ctl: FloatArray) -> tuple[int, float, float, bool]:
    """Accept or reject a trial step of size ``hh`` from ``t`` with error norm ``en``.

    ``amax`` is max |y_new| (NaN if an entry is NaN), ``hs`` the step size, ``last``
    whether the step lands on ``t1``, ``rejected`` whether the step before was rejected;
    ``ctl`` = (hmax, hmin, thr, cap, expo) with expo = −1/(q + 1).  Updates row ``r``'s
    counters ``rows[1, r]`` (accepted), ``rows[2, r]`` (rejected) and, on an end,
    ``rows[4:8, r]`` (end time, max |y|, step, norm).  Returns ``(code, t, hs,
    rejected)``: code −1 the interval goes on, 0 it reached ``t1``, else the end code.
    Accepted (en ≤ 1): the next step is
    ``hh·min(FAC_MAX, max(FAC_MIN, SAFETY·en^expo))`` (FAC_MAX for en = 0), at most ``hh``
    right after a rejection, at most hmax; the landing step carries the larger of ``hs``
    and that to the next interval.  Rejected: ``hh·max(FAC_MIN, SAFETY·en^expo)``
    (FAC_MIN for a non-finite norm).
    """
    hmax, hmin, thr, expo = ctl[0], ctl[1], ctl[2], ctl[4]
    if en <= 1.0:
        rows[1, r] += 1.0
        fac = FAC_MAX if en == 0.0 else min(FAC_MAX, max(FAC_MIN, SAFETY * en**expo))
        if rejected:
            fac = min(fac, 1.0)
        h_next = min(hh * fac, hmax)
        if not amax <= thr:
            rows[4, r] = t1 if last else t + hh
            rows[5, r] = amax
            return DIVERGED, t, hs, False
        if last:
            if hh < hs:
                return 0, t1, min(max(hs, h_next), hmax), False
            return 0, t1, h_next, False
        return -1, t + hh, h_next, False
    rows[2, r] += 1.0
    finite = math.isfinite(en)
    hs = hh * (max(FAC_MIN, SAFETY * en**expo) if finite else FAC_MIN)
    if hs < hmin:
        rows[4, r], rows[6, r], rows[7, r] = t, hs, en
        return (UNDERFLOW if finite else NONFINITE), t, hs, True
    return -1, t, hs, True
