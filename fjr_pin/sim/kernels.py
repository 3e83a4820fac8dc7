r"""Compiled step control of the batched simulator for one-joint plants (numba).

:func:`fjr_pin.sim.batch.run_lockstep` advances each of B loops through a hold interval
[t_k, t_{k+1}] by embedded Runge–Kutta trial steps with its own step control.  A trial
step of size h: stages :math:`k_{i+1} = f(y + h\sum_{j\le i} a_{ij}k_j)`, the solution
:math:`y_{new} = y + h\sum_j b_j k_j`, :math:`k_S = f(y_{new})` (FSAL) and the error norm

.. math:: e = \Big(\tfrac{1}{4n}\sum_c \big(h\textstyle\sum_j E_j k_{j,c}
          \,/\,(\mathrm{atol}_c + \mathrm{rtol}_c\max(|y_c|, |y_{new,c}|))\big)^2\Big)^{1/2}.

For a one-joint plant (n = 1) with the closed-form rigid dynamics of
:mod:`fjr_pin.robot.stacked` the right-hand side of row r is, with the held input and
disturbance in ``bias`` (the same terms as :class:`~fjr_pin.sim.batch.BatchPlant`),

.. math::
    \ddot q = M_0^{-1}\big(k(\theta - q) - d_l\dot q + \mathrm{bias}_1 - a - b\cos q
              - c\sin q\big),\qquad
    \ddot\theta = J^{-1}\big(k(q - \theta) - d_m\dot\theta\big) + \mathrm{bias}_3,

so a whole interval of every row — its trial steps, accept/reject decisions and step
sizes, exactly the rules of the numpy loop (:func:`interval_reference`) — is one compiled
call instead of about a hundred numpy calls per trial step (whose fixed cost, not the
arithmetic, dominates batches of 1-DOF loops).  :func:`one_joint_interval` returns
``None`` when numba is not installed (the numpy loop is used).  Compiled once per install
(``cache=True``, a few seconds).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.hinf.fastpoly import jit
from fjr_pin.sim.integrators import LANDING

__all__ = ["IntervalKernel", "interval_reference", "one_joint_interval"]


def _rhs(x: FloatArray, P: FloatArray, r: int, bias: FloatArray,
         out: FloatArray) -> None:  # pragma: no cover - compiled
    """ẋ of row r at ``x`` (4,) into ``out`` (4,); ``P[:, r]`` = K, J⁻¹, D_l, D_m, M₀⁻¹, a, b, c."""
    q, v, th, thd = x[0], x[1], x[2], x[3]
    K = P[0, r]
    out[0] = v + bias[r, 0]
    out[1] = (K * (th - q) - P[2, r] * v + bias[r, 1] - P[5, r] - P[6, r] * math.cos(q)
              - P[7, r] * math.sin(q)) * P[4, r]
    out[2] = thd + bias[r, 2]
    out[3] = P[1, r] * (K * (q - th) - P[3, r] * thd) + bias[r, 3]


def _trial_row(r: int, h: float, KY: FloatArray, Y: FloatArray, ynew: FloatArray,
               A: FloatArray, Bw: FloatArray, E: FloatArray, P: FloatArray, bias: FloatArray,
               rtol: FloatArray, atol: FloatArray,
               st: FloatArray) -> tuple[float, float]:  # pragma: no cover - compiled
    """One trial step of row r with step h (module docstring): ``(e, max |y_new|)``.

    ``KY`` (S+1, B, 4): ``KY[1, r]`` holds f(y) on entry, stages 2…S are written; ``A``
    (S−2, S−2) the stage weights (row i on k_1 … k_{i+1}), ``Bw`` (S−1,) the solution
    weights, ``E`` (S,) the error weights.  ``max |y_new|`` is NaN if a component is NaN.
    """
    S = KY.shape[0] - 1
    for i in range(A.shape[0]):
        for c in range(4):
            acc = 0.0
            for j in range(i + 1):
                acc += A[i, j] * KY[j + 1, r, c]
            st[c] = Y[r, c] + h * acc
        _rhs_impl(st, P, r, bias, KY[i + 2, r])
    for c in range(4):
        acc = 0.0
        for j in range(S - 1):
            acc += Bw[j] * KY[j + 1, r, c]
        ynew[r, c] = Y[r, c] + h * acc
    _rhs_impl(ynew[r], P, r, bias, KY[S, r])
    s2 = 0.0
    am = 0.0
    bad = False
    for c in range(4):
        acc = 0.0
        for j in range(S):
            acc += E[j] * KY[j + 1, r, c]
        a_new = abs(ynew[r, c])
        z = h * acc / (max(abs(Y[r, c]), a_new) * rtol[c] + atol[c])
        s2 += z * z
        if a_new != a_new:
            bad = True
        elif a_new > am:
            am = a_new
    return math.sqrt(s2 / 4.0), (math.nan if bad else am)


#: end codes of :func:`interval_reference` (0: the row reached t1)
MAX_STEPS, DIVERGED, UNDERFLOW, NONFINITE = 1, 2, 3, 4


def interval_reference(KY: FloatArray, Y: FloatArray, ynew: FloatArray, t0: float, t1: float,
                       hs: FloatArray, live: NDArray[np.bool_], A: FloatArray, Bw: FloatArray,
                       E: FloatArray, P: FloatArray, bias: FloatArray, rtol: FloatArray,
                       atol: FloatArray, ctl: FloatArray, check_cap: bool,
                       n_steps: NDArray[np.int64], n_rej: NDArray[np.int64],
                       code: NDArray[np.int64], t_end: FloatArray,
                       aux: FloatArray) -> int:  # pragma: no cover - compiled
    """Integrate every live row of ``Y`` from t0 to t1 with step control, in place.

    Row by row, the loop of :func:`fjr_pin.sim.batch.run_lockstep`: a trial step of
    ``hh = t1 − t`` if ``t + LANDING·hs ≥ t1`` else ``hs``
    (:data:`~fjr_pin.sim.integrators.LANDING`); accepted if e ≤ 1 (then
    ``Y, KY[0] ← y_new``, ``KY[1] ← KY[S]``, the step grows by
    ``min(FAC_MAX, max(FAC_MIN, SAFETY·e^expo))``, at most 1 after a rejection, the last
    step of the interval keeping a larger ``hs``), else retried with ``hs = hh·max(FAC_MIN,
    SAFETY·e^expo)``.  ``ctl`` = (hmax, hmin, thr, cap, expo, SAFETY, FAC_MIN, FAC_MAX);
    the step cap is checked before every trial but the first (before the first too if
    ``check_cap``).  A row that ends gets ``code`` (MAX_STEPS, DIVERGED, UNDERFLOW,
    NONFINITE), ``t_end`` and ``aux`` = (max |y|, hs, e) for the failure message.  Returns
    the number of rows that ended.
    """
    hmax, hmin, thr, cap, expo = ctl[0], ctl[1], ctl[2], ctl[3], ctl[4]
    safety, fac_min, fac_max = ctl[5], ctl[6], ctl[7]
    S = KY.shape[0] - 1
    st = np.empty(4)
    failed = 0
    for r in range(Y.shape[0]):
        code[r] = 0
        if not live[r]:
            continue
        t = t0
        rejected = False
        first = True
        while True:
            if (not first or check_cap) and n_steps[r] + n_rej[r] >= cap:
                code[r], t_end[r] = MAX_STEPS, t
                break
            first = False
            last = t + LANDING * hs[r] >= t1
            hh = t1 - t if last else hs[r]
            en, amax = _trial_impl(r, hh, KY, Y, ynew, A, Bw, E, P, bias, rtol, atol, st)
            if en <= 1.0:
                fac = fac_max if en == 0.0 else min(fac_max, max(fac_min, safety * en**expo))
                if rejected:
                    fac = min(fac, 1.0)
                h_next = min(hh * fac, hmax)
                n_steps[r] += 1
                for c in range(4):
                    Y[r, c] = ynew[r, c]
                    KY[0, r, c] = ynew[r, c]
                    KY[1, r, c] = KY[S, r, c]
                if not amax <= thr:
                    code[r], t_end[r], aux[0, r] = DIVERGED, (t1 if last else t + hh), amax
                    break
                if last:
                    hs[r] = min(max(hs[r], h_next), hmax) if hh < hs[r] else h_next
                    break
                t += hh
                hs[r] = h_next
                rejected = False
            else:
                n_rej[r] += 1
                rejected = True
                ok = math.isfinite(en)
                hs[r] = hh * (max(fac_min, safety * en**expo) if ok else fac_min)
                if hs[r] < hmin:
                    code[r] = UNDERFLOW if ok else NONFINITE
                    t_end[r], aux[1, r], aux[2, r] = t, hs[r], en
                    break
        if code[r] != 0:
            failed += 1
    return failed


#: what :func:`_trial_row` calls: :func:`_rhs`, or its compiled version
_rhs_impl: Any = _rhs
_trial_impl: Any = _trial_row


def one_joint_interval() -> Callable[..., int] | None:
    """:func:`interval_reference` compiled by numba (once; cached on disk), or ``None``.

    Compiled by :func:`fjr_pin.hinf.fastpoly.jit` without fast math and with numba's
    ``"numpy"`` error model; :func:`_rhs` and :func:`_trial_row` are compiled first and
    bound to ``_rhs_impl`` / ``_trial_impl``, so the compiled caller calls them compiled.
    """
    global _rhs_impl, _trial_impl
    rhs = jit(_rhs, fastmath=False, error_model="numpy")
    if rhs is None:  # pragma: no cover - numba is a dependency
        return None
    _rhs_impl = rhs
    _trial_impl = jit(_trial_row, fastmath=False, error_model="numpy")
    return jit(interval_reference, fastmath=False, error_model="numpy")


class IntervalKernel:
    """The compiled interval of :func:`fjr_pin.sim.batch.run_lockstep`, set up for one run.

    ``make`` returns ``None`` without numba.  Calling it integrates every live row to t1
    (``live`` is cleared) and returns the rows that ended, as ``(row, status, time,
    message keywords)`` for :func:`fjr_pin.sim.options.failure_message`.
    """

    _STATUS = {MAX_STEPS: "max_steps", DIVERGED: "diverged", UNDERFLOW: "step_underflow",
               NONFINITE: "diverged_nonfinite"}

    def __init__(self, fn: Callable[..., int], A_rows: Sequence[FloatArray], b: FloatArray,
                 e: FloatArray, rtol: Any, atol: Any, nx: int, B: int,
                 control: tuple[float, float, float, int, float]) -> None:
        from fjr_pin.sim.integrators import FAC_MAX, FAC_MIN, SAFETY

        self.fn, self.b, self.e = fn, b, e
        self.A = np.zeros((len(A_rows), len(A_rows)))
        for i, row in enumerate(A_rows):
            self.A[i, : row.size] = row
        self.rtol, self.atol = rtol, atol
        self.rtol_v = np.ascontiguousarray(np.broadcast_to(rtol, (nx,)), dtype=float)
        self.atol_v = np.ascontiguousarray(np.broadcast_to(atol, (nx,)), dtype=float)
        self.cap, self.thr = int(control[3]), float(control[2])
        self.ctl = np.array([*control, SAFETY, FAC_MIN, FAC_MAX], dtype=float)
        self.code, self.t_end, self.aux = np.zeros(B, dtype=np.int64), np.zeros(B), np.zeros((3, B))

    @classmethod
    def make(cls, A_rows: Sequence[FloatArray], b: FloatArray, e: FloatArray, rtol: Any,
             atol: Any, nx: int, B: int, control: tuple[float, float, float, int, float]
             ) -> IntervalKernel | None:
        """The kernel for a tableau (stage rows, b, error weights) and step control, or None."""
        fn = one_joint_interval()
        return None if fn is None else cls(fn, A_rows, b, e, rtol, atol, nx, B, control)

    def __call__(self, KY: FloatArray, Y: FloatArray, scratch: FloatArray, t0: float,
                 t1: float, hs: FloatArray, live: NDArray[np.bool_], params: FloatArray,
                 bias: FloatArray, check_cap: bool, n_steps: NDArray[np.int64],
                 n_rej: NDArray[np.int64]) -> list[tuple[int, str, float, dict[str, Any]]]:
        """Run :func:`interval_reference` on the live rows; the rows that ended."""
        code, t_end, aux = self.code, self.t_end, self.aux  # rows beyond Y's are not touched
        failed = self.fn(KY, Y, scratch, t0, t1, hs, live, self.A, self.b, self.e, params, bias,
                         self.rtol_v, self.atol_v, self.ctl, check_cap, n_steps, n_rej, code,
                         t_end, aux)
        live[:] = False
        if not failed:
            return []
        out = []
        for r in np.flatnonzero(code[: live.size]).tolist():
            c = int(code[r])
            kw: dict[str, Any] = (
                {"cap": self.cap, "rtol": self.rtol} if c == MAX_STEPS else
                {"amax": float(aux[0, r]), "thr": self.thr} if c == DIVERGED else
                {"hs": float(aux[1, r]), "en": float(aux[2, r])} if c == UNDERFLOW else
                {"hs": float(aux[1, r])})
            out.append((r, self._STATUS[c], float(t_end[r]), kw))
        return out
