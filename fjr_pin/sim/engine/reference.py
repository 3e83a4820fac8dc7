r"""The numpy reference of the hold interval, with ``pinocchio.aba``: the tests' oracle.

:func:`hold` advances one state through one hold interval with any
:class:`~fjr_pin.sim.integrators.Tableau` — DOPRI5, RK4 and DOP853, whose error norm
combines two estimates (Hairer's :math:`hh\,\|e_5\|^2/\sqrt{N(\|e_5\|^2 +
0.01\|e_3\|^2)}`) — calling a right-hand side ``rhs(t, y, out)`` at each stage time, so a
disturbance may vary inside the interval.  The step rule and the end codes are those of
:mod:`fjr_pin.sim.engine.steps`, the functions the compiled interval calls.

:class:`ReferenceStepper` runs it on the rows of a batch with the plant's
``pinocchio.aba`` right-hand side (:class:`~fjr_pin.sim.plant.Plant`): the path of
DOP853, of a disturbance function ``w(t)`` and of the worst-case disturbance, of models
the compiled ABA does not read, and the oracle the tests compare the compiled interval
with.  :func:`integrate_hold` is :func:`hold` for a user's own right-hand side.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.sim.engine.steps import (
    BAD_INPUT,
    DIVERGED,
    MAX_STEPS,
    NONFINITE,
    TIMEOUT,
    UNDERFLOW,
    after_trial,
    lands,
)
from fjr_pin.sim.integrators import Tableau
from fjr_pin.sim.plant import Plant

__all__ = ["HoldStep", "ReferenceStepper", "hold", "integrate_hold"]

#: a right-hand side ``rhs(t, y, out)`` writing ẏ into ``out``
Rhs = Callable[[float, FloatArray, FloatArray], None]


def hold(tab: Tableau, rhs: Rhs, t0: float, t1: float, y: FloatArray, K: FloatArray,
         row: FloatArray, rtol: FloatArray | float, atol: FloatArray | float,
         ctl: Sequence[float], deadline: float | None = None) -> int:
    """Advance ``y`` (with ``K[0] = rhs(t0, y)``) from t0 to exactly t1; 0 or the end code.

    ``K`` (s+1, N) the stages (``K[0]`` is f at the end state on return); ``row`` the
    row's (step size, accepted, rejected, code, end time, max |y|, step, norm) as in
    :func:`fjr_pin.sim.engine.interval.row_interval`, updated; ``ctl`` = (hmax, hmin, thr,
    cap, expo).  ``deadline``: a :func:`time.perf_counter` time checked every 64 trial
    steps (:data:`~fjr_pin.sim.engine.steps.TIMEOUT`).
    """
    nx = y.size
    s = tab.stages
    ctl_a = np.asarray(ctl, dtype=float)
    rows = row[:, None]  # the row as after_trial's (9, 1) table (a view)
    cap = ctl_a[3]
    c, a, b, e, e3 = tab.c, tab.a, tab.b, tab.e, tab.e3
    ytmp = np.empty(nx)
    t = t0
    hs = float(row[0])
    rejected = False
    code = -1
    while True:
        trials = row[1] + row[2]
        if trials >= cap:
            code, row[4] = MAX_STEPS, t
            break
        if deadline is not None and int(trials) & 63 == 0 and time.perf_counter() > deadline:
            code, row[4] = TIMEOUT, t
            break
        last = lands(t, hs, t1)
        hh = t1 - t if last else hs
        for i in range(1, s):
            np.dot(hh * a[i - 1], K[:i], out=ytmp)
            ytmp += y
            rhs(t + c[i] * hh, ytmp, K[i])
        ynew = y + np.dot(hh * b, K[:s])
        rhs(t + hh, ynew, K[s])
        sc = np.maximum(np.abs(y), np.abs(ynew))
        sc *= rtol
        sc += atol
        err5 = np.dot(hh * e, K) / sc
        if e3 is None:
            en = math.sqrt(float(np.dot(err5, err5)) / nx)
        else:
            err3 = np.dot(hh * e3, K) / sc
            n5, n3 = float(np.dot(err5, err5)), float(np.dot(err3, err3))
            den = n5 + 0.01 * n3
            en = 0.0 if den == 0.0 else n5 / math.sqrt(den * nx)
        if en <= 1.0:
            y[:] = ynew
            K[0] = K[s]
        code, t, hs, rejected = after_trial(en, float(np.max(np.abs(ynew))), hh, hs, t, t1,
                                            last, rejected, rows, 0, ctl_a)
        if code >= 0:
            break
    row[0] = hs
    row[3] = code
    return code


class ReferenceStepper:
    """The hold interval of B rows in numpy with ``pinocchio.aba`` (module docstring).

    The interface of :class:`~fjr_pin.sim.engine.loop.CompiledStepper`: ``KY[0]`` the
    states (B, 4n), ``rows`` (9, B) the per-row step control, :meth:`advance`.
    """

    def __init__(self, plants: Sequence[Plant], tab: Tableau, rtol: FloatArray | float,
                 atol: FloatArray | float, control: Sequence[float], hs: float,
                 dist: Callable[[float], ArrayLike] | None, scale: float) -> None:
        B, n = len(plants), plants[0].n
        self.plants, self.tab, self.n = plants, tab, n
        self.rtol, self.atol, self.ctl = rtol, atol, tuple(control)
        self.KY = np.zeros((tab.stages + 2, B, 4 * n))
        self.rows = np.zeros((9, B))
        self.rows[0] = hs
        self.rows[8] = 1.0
        self.dist, self.scale = dist, scale
        self._u = np.zeros((B, n))

    def w_at(self, t: float, held: FloatArray | None) -> FloatArray | None:
        """The disturbance at ``t``: the function's (scaled) plus the held one (or None)."""
        if self.dist is None:
            return held
        wt: FloatArray = self.scale * np.asarray(self.dist(t), dtype=float)
        return wt if held is None else wt + held

    def advance(self, U: FloatArray, WH: FloatArray | None, t0: float, t1: float,
                fresh: bool, deadline: float | None) -> int:
        """Hold ``U`` (B, n) (and ``WH`` (B, 2n), or None) on the live rows; rows ended."""
        rows, KY, ended = self.rows, self.KY, 0
        for r in np.flatnonzero(rows[8]).tolist():
            rows[3, r] = 0.0
            p, u = self.plants[r], U[r]
            wh = None if WH is None else WH[r]
            if not (np.isfinite(u).all() and (wh is None or np.isfinite(wh).all())):
                rows[3, r], rows[4, r] = BAD_INPUT, t0  # the controller's failure
                ended += 1
                continue
            K = KY[1:, r]
            if fresh or wh is not None:
                p.rhs(KY[0, r], u, self.w_at(t0, wh), K[0])
            else:  # the last stage at t0, moved to the new input: θ̈ += J⁻¹(u − u_prev)
                K[0, 3 * self.n:] += (u - self._u[r]) * p.Jinv
            self._u[r] = u

            def f(t: float, yy: FloatArray, out: FloatArray, p: Plant = p, u: FloatArray = u,
                  wh: FloatArray | None = wh) -> None:
                p.rhs(yy, u, self.w_at(t, wh), out)

            y = KY[0, r].copy()
            Kc = K.copy()
            code = hold(self.tab, f, t0, t1, y, Kc, rows[:, r], self.rtol, self.atol,
                        self.ctl, deadline)
            KY[0, r], K[...] = y, Kc
            ended += code != 0
        return ended


@dataclass
class HoldStep:
    """Outcome of :func:`integrate_hold`.

    ``status`` is ``"ok"``, ``"diverged"``, ``"step_underflow"`` or ``"max_steps"``; ``t``
    the time reached, ``y``/``f`` the state and its derivative there, ``h_next`` the step
    to start the next interval with; ``evaluations`` of the right-hand side.
    """

    status: str
    t: float
    y: FloatArray
    f: FloatArray
    h_next: float
    steps: int
    rejected: int
    evaluations: int


def integrate_hold(tab: Tableau, rhs: Rhs, t0: float, t1: float, y: FloatArray,
                   f0: FloatArray, h: float, *, rtol: FloatArray | float,
                   atol: FloatArray | float, hmax: float = math.inf, hmin: float = 0.0,
                   threshold: float = math.inf, max_trials: int = 10**9) -> HoldStep:
    """:func:`hold` of a state ``y`` with ``f0 = rhs(t0, y)`` and first trial step ``h``.

    The run stops early with status ``"diverged"`` when ``|y|∞ > threshold`` (or a
    non-finite trial down to ``hmin``), ``"step_underflow"`` when the step falls below
    ``hmin``, ``"max_steps"`` after ``max_trials`` trial steps.
    """
    K = np.empty((tab.stages + 1, y.size))
    K[0] = f0
    row = np.zeros(9)
    row[0] = min(h, hmax)
    yy = np.array(y, dtype=float)
    expo = -1.0 / (tab.error_order + 1)
    code = hold(tab, rhs, t0, t1, yy, K, row, rtol, atol,
                (hmax, hmin, threshold, max_trials, expo))
    status = {0: "ok", MAX_STEPS: "max_steps", DIVERGED: "diverged",
              UNDERFLOW: "step_underflow", NONFINITE: "diverged"}[code]
    steps, rejected = int(row[1]), int(row[2])
    return HoldStep(status, t1 if code == 0 else float(row[4]), yy, K[0].copy(),
                    float(row[0]), steps, rejected, (steps + rejected) * tab.stages)
