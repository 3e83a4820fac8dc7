r"""The compiled hold interval: every live row of a batch from t_k to t_{k+1}.

One call advances B ≥ 1 rows (B = 1 for :func:`fjr_pin.simulate`) through a hold interval
with an embedded Runge–Kutta pair of one error estimate (DOPRI5, RK4), each row with its
own step size, counters and end code.  A trial step of size ``hh`` of a row:

.. math::
    k_{i+1} = f\big(y + hh\textstyle\sum_{j\le i} a_{ij}k_j\big),\qquad
    y_{new} = y + hh\textstyle\sum_j b_j k_j,\qquad k_S = f(y_{new})\ \text{(FSAL)},

    e = \Big(\tfrac{1}{4n}\sum_c \big(hh\textstyle\sum_j E_j k_{j,c}
        \,/\,(\mathrm{atol}_c + \mathrm{rtol}_c\max(|y_c|, |y_{new,c}|))\big)^2\Big)^{1/2},

accepted or rejected by the step rule of :mod:`fjr_pin.sim.engine.steps` (the same
functions the numpy reference calls), with the right-hand side of
:mod:`fjr_pin.sim.engine.rhs` (the one-joint closed form or the compiled ABA).  The held
input enters through the bias row; the first stage of an interval is the last stage of
the one before, moved to the new input (u enters θ̈ only, as J⁻¹u: exact).

The arguments are packed (:class:`Packed`) into one float and one int array: each array a
compiled function receives from Python costs about 0.2 µs to unpack.  Compiled lazily,
once per install (numba's on-disk cache), on the first run that needs it.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.robot.fastaba import WORK_COLUMNS, Articulated
from fjr_pin.sim.engine.rhs import compiled_aba, compiled_spong, spong_row
from fjr_pin.sim.engine.steps import BAD_INPUT, MAX_STEPS, after_trial, lands

IntArray = NDArray[np.int64]

__all__ = ["Packed", "aba_of", "compiled_interval", "interval", "row_interval"]


def row_interval(r: int, KY: FloatArray, t0: float, t1: float, C: FloatArray,
                 rt: FloatArray, at: FloatArray, ctl: FloatArray, P: FloatArray,
                 closed: bool, parent: IntArray, kind: IntArray, placement: FloatArray,
                 axis: FloatArray, inertia: FloatArray, armature: FloatArray,
                 gravity: FloatArray, W: FloatArray, IA: FloatArray, Z: FloatArray,
                 bias: FloatArray, rows: FloatArray,
                 fresh: bool) -> int:  # pragma: no cover - compiled
    """Integrate row ``r`` of ``KY[0]`` from t0 to t1 in place; 0 or its end code.

    ``KY`` (S+1, B, 4n): row 0 the states, row 1 f(state) on entry (``fresh``: evaluated
    here first), both updated, rows
    2…S the stages.  ``C`` (S, S+1) is :meth:`~fjr_pin.sim.integrators.Tableau.
    coefficient_table`; ``rt``, ``at`` (4n,) the tolerances; ``ctl`` = (hmax, hmin, thr,
    cap, expo); ``Z`` (3, 4n) a stage's state, the solution and the error.  ``rows``
    (9, B) per row: step size, accepted and rejected steps, code, end time, the message's
    three values (max |y|; step, norm), live flag.
    """
    nx = KY.shape[2]
    S = KY.shape[0] - 1
    cap = ctl[3]
    hs = rows[0, r]
    y = KY[0, r]
    ytmp, ynew, err = Z[0], Z[1], Z[2]
    t = t0
    rejected = False
    code = -1
    while True:
        if rows[1, r] + rows[2, r] >= cap:
            code = MAX_STEPS
            rows[4, r] = t
            break
        last = _lands(t, hs, t1)
        hh = t1 - t if last else hs
        # the stages 2 … S−1 at y + hh Σ_j a_ij k_j, then the solution y_new (row S−2 of C)
        # and its FSAL stage k_S (first, if fresh, k_1 = f(y)): one evaluation site (one
        # inlined right-hand side)
        for i in range(-1 if fresh else 0, S - 1):
            pt = ytmp if i < S - 2 else ynew
            for c in range(nx):
                pt[c] = y[c]
            for j in range(i + 1):
                cj = hh * C[i, 1 + j]
                for c in range(nx):
                    pt[c] += cj * KY[1 + j, r, c]
            _spong(pt, KY, i + 2, r, bias, P, closed, parent, kind, placement, axis,
                   inertia, armature, gravity, W, IA)
        fresh = False
        for c in range(nx):
            err[c] = 0.0
        for j in range(S):
            cj = hh * C[S - 1, 1 + j]
            for c in range(nx):
                err[c] += cj * KY[1 + j, r, c]
        s2 = 0.0
        amax = 0.0
        bad = False
        for c in range(nx):
            a_new = abs(ynew[c])
            z = err[c] / (max(abs(y[c]), a_new) * rt[c] + at[c])
            s2 += z * z
            if a_new != a_new:
                bad = True
            elif a_new > amax:
                amax = a_new
        en = math.sqrt(s2 / nx)
        if en <= 1.0:
            for c in range(nx):
                y[c] = ynew[c]
                KY[1, r, c] = KY[S, r, c]
        code, t, hs, rejected = _after(en, math.nan if bad else amax, hh, hs, t, t1, last,
                                       rejected, rows, r, ctl)
        if code >= 0:
            break
    rows[0, r] = hs
    rows[3, r] = code
    return code


def interval(KY: FloatArray, U: FloatArray, t0: float, t1: float, fresh: bool,
             F: FloatArray, I: IntArray) -> int:  # pragma: no cover - compiled
    """Hold ``U`` (B, n) on every live row from t0 to t1; the number of rows that ended.

    ``F``, ``I``: the packed arguments (:class:`Packed`).  The bias row and the first stage
    ``KY[1]`` are moved to the new input first (``fresh``: f(state) evaluated instead); a
    row whose input is not finite ends with :data:`~fjr_pin.sim.engine.steps.BAD_INPUT`.
    """
    B, n, S = I[0], I[1], I[2]
    nx = 4 * n
    o = I[4:]
    closed = I[3] == 1
    rows = F[o[0]:o[1]].reshape((9, B))
    C = F[o[1]:o[2]].reshape((S, S + 1))
    rt, at, ctl = F[o[2]:o[3]], F[o[3]:o[4]], F[o[4]:o[5]]
    P = F[o[5]:o[6]].reshape((8, B, n))
    bias = F[o[6]:o[7]].reshape((B, nx))
    placement = F[o[7]:o[8]].reshape((B, n, 12))
    axis = F[o[8]:o[9]].reshape((B, n, 3))
    inertia = F[o[9]:o[10]].reshape((B, n, 13))
    armature = F[o[10]:o[11]].reshape((B, n))
    gravity = F[o[11]:o[12]].reshape((B, 3))
    W = F[o[12]:o[13]].reshape((n, WORK_COLUMNS))
    IA = F[o[13]:o[14]].reshape((n, 36))
    Z = F[o[14]:o[15]].reshape((3, nx))
    k0 = 4 + 16
    parent, kind = I[k0:k0 + n], I[k0 + n:k0 + 2 * n]
    n3 = 3 * n
    ended = 0
    for r in range(B):
        rows[3, r] = 0.0
        if rows[8, r] == 0.0:
            continue
        finite = True
        for i in range(n):
            finite = finite and math.isfinite(U[r, i])
        if not finite:  # the controller's failure: the row ends before its interval
            rows[3, r], rows[4, r] = BAD_INPUT, t0
            ended += 1
            continue
        for i in range(n):
            b = P[1, r, i] * U[r, i]
            if not fresh:
                KY[1, r, n3 + i] += b - bias[r, n3 + i]
            bias[r, n3 + i] = b
        if _row(r, KY, t0, t1, C, rt, at, ctl, P, closed, parent, kind, placement, axis,
                inertia, armature, gravity, W, IA, Z, bias, rows, fresh) != 0:
            ended += 1
    return ended


#: what the functions above call: the plain versions, or (once compiled) the compiled ones
_lands: Any = lands
_after: Any = after_trial
_spong: Any = spong_row
_row: Any = row_interval
_SEGMENTS = ("rows", "C", "rt", "at", "ctl", "P", "bias", "placement", "axis", "inertia",
             "armature", "gravity", "W", "IA", "Z")
_lock = threading.Lock()
_compiled: list[Callable[..., int] | None] = []


def compiled_interval() -> Callable[..., int] | None:
    """:func:`interval` compiled by numba (once per process; cached on disk), or None.

    Its callees are compiled first and bound to the names it calls, so the compiled
    caller calls them compiled: the step rule, the right-hand side and the ABA (the ABA with
    fast math, sums reassociated at rounding level; the rest in strict IEEE order).
    """
    global _lands, _after, _spong, _row
    from fjr_pin.hinf.fastpoly import jit

    with _lock:
        if _compiled:
            return _compiled[0]
        fn = None
        spong = compiled_spong(inline=True)
        if spong is not None:  # one compilation: everything but the ABA inlined into it
            _spong = spong
            _lands = jit(lands, fastmath=False, error_model="numpy", inline=True)
            _after = jit(after_trial, fastmath=False, error_model="numpy", inline=True)
            _row = jit(row_interval, fastmath=False, error_model="numpy", inline=True)
            fn = jit(interval, fastmath=False, error_model="numpy")
        _compiled.append(fn)
        return fn


#: largest |q̈ − pinocchio.aba|/(1 + |q̈|) accepted at the check states of a model
_CHECK_TOL = 1e-10


def aba_of(model: pin.Model, arts: Articulated | None = None
           ) -> Callable[[FloatArray, FloatArray, FloatArray], FloatArray] | None:
    """q̈ = ABA(q, q̇, τ) of ``model`` by the compiled kernel, or None.

    None when the model is not one :func:`~fjr_pin.robot.fastaba.articulated` reads, or
    when the compiled q̈ differs from ``pinocchio.aba``'s beyond 1e-10 relative at 16
    seeded states (the runs then take the numpy reference).  ``arts``: the model's arrays
    (:func:`~fjr_pin.robot.fastaba.articulated`), if read already.
    """
    from fjr_pin.robot.fastaba import articulated

    if arts is None:
        arts = articulated(model)
    fast_aba = None if arts is None else compiled_aba()
    if arts is None or fast_aba is None:
        return None
    n = arts.n
    W, IA = np.zeros((n, WORK_COLUMNS)), np.zeros((n, 36))
    stacked = (arts.placement[None], arts.axis[None], arts.inertia[None],
               arts.armature[None], arts.gravity[None])

    def fast(q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        out = np.empty(n)
        fast_aba(np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float),
                 np.ascontiguousarray(tau, dtype=float), 0, arts.parent, arts.kind, *stacked,
                 W, IA, out, 0, 0, 0, 0)
        return out

    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(16):
        q, v, tau = rng.uniform(-1.0, 1.0, (3, n)) * np.array([[3.0], [5.0], [20.0]])
        ref = pin.aba(model, data, q, v, tau)
        if not np.all(np.abs(fast(q, v, tau) - ref) <= _CHECK_TOL * (1.0 + np.abs(ref))):
            return None
    return fast


class Packed:
    """The packed arguments of :func:`interval` for one run, with views on its parts.

    ``rows`` (9, B) holds per row the step size, accepted and rejected steps, end code, end
    time, the failure message's values and the live flag; ``bias`` (B, 4n) the held input.
    """

    def __init__(self, B: int, n: int, coef: FloatArray, rtol: FloatArray, atol: FloatArray,
                 control: Sequence[float], P: FloatArray, arts: Sequence[Articulated] | None,
                 hs: float) -> None:
        nx = 4 * n
        rows = np.zeros((9, B))
        rows[0] = hs
        rows[8] = 1.0
        if arts is None:  # the closed form: no model arrays
            parts_m = [np.zeros((B, n, 12)), np.zeros((B, n, 3)), np.zeros((B, n, 13)),
                       np.zeros((B, n)), np.zeros((B, 3))]
            parent = kind = np.zeros(n, dtype=np.int64)
        else:
            parts_m = [np.array([a.placement for a in arts]), np.array([a.axis for a in arts]),
                       np.array([a.inertia for a in arts]),
                       np.array([a.armature for a in arts]),
                       np.array([a.gravity for a in arts])]
            parent, kind = arts[0].parent, arts[0].kind
        parts = [rows, coef, rtol, atol, np.asarray(control, dtype=float), P,
                 np.zeros((B, nx)), *parts_m, np.zeros((n, WORK_COLUMNS)), np.zeros((n, 36)),
                 np.zeros((3, nx))]
        sizes = [int(np.size(p)) for p in parts]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.F = np.zeros(int(offsets[-1]))
        for p, a, b in zip(parts, offsets[:-1], offsets[1:], strict=True):
            self.F[a:b] = np.ravel(p)
        self.I = np.concatenate([[B, n, coef.shape[0], 1 if arts is None else 0], offsets,
                                 parent, kind]).astype(np.int64)
        views = {name: self.F[a:b] for name, a, b in
                 zip(_SEGMENTS, offsets[:-1], offsets[1:], strict=True)}
        self.rows = views["rows"].reshape(9, B)
        self.bias = views["bias"].reshape(B, nx)
