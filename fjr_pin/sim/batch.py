r"""Batched lockstep simulation: B sampled closed loops stepped together.

:func:`simulate_batch` runs B closed loops ``(plant_b, controller_b, x0_b)`` on one sample
grid ``t_k = k·h``.  At every sample the inputs of all B loops are computed together
(one :meth:`~fjr_pin.control.Controller.sampled_law` call per distinct controller, on the
stacked states: for the H∞ tracking controller one polynomial evaluation over the batch
and one shared feedforward table), then every loop is integrated to ``t_{k+1}`` by the
same embedded Dormand–Prince 5(4) pair as :func:`fjr_pin.sim.simulate`.

Step control is **per sample, with masking**: each loop keeps its own step size, error
norm, accept/reject decision, step counters and status, exactly as if it ran alone; the
Runge–Kutta stages are evaluated on the stacked states (one ``pinocchio.aba`` per live
loop per stage — for one-joint plants the closed form of :mod:`fjr_pin.robot.stacked`
for all rows at once, checked against ``pinocchio.aba`` —, the linear part of the Spong
model as one stacked matrix product), and a
loop that has reached ``t_{k+1}`` or failed is masked out.  A loop of the batch therefore
follows the step sequence of its one-at-a-time run, and its result agrees with
:func:`~fjr_pin.sim.simulate` to rounding (the stacked polynomial evaluation and matrix
products may round differently from the single-state ones; the adaptive steps keep such
differences at the level of the integrator tolerance — tested).

The plant's right-hand side, per loop b (the model of :meth:`FlexibleJointRobot.dynamics`):

.. math::
    \dot x = L_b x + \begin{bmatrix}0\\ w_l\\ 0\\ J_b^{-1}(u + w_m)\end{bmatrix},\qquad
    \ddot q = \mathrm{ABA}_b\big(q, \dot q, K_b(\theta - q) - D_{l,b}\dot q + w_l\big),

where :math:`L_b` holds the constant (linear) part — the rows of q̈ carry the spring and
damping torque τ that ABA turns into q̈.

Memory is O(B × recorded samples × states).
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller, PositionalLaw, SampledLaw, copy_sharing_feedforward
from fjr_pin.exceptions import DimensionError, FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.stacked import OneJointTerms, one_joint_terms
from fjr_pin.sim.batch_setup import (
    ENGINES,
    batch_method,
    batch_rows,
    check_loop,
    linear_part,
    run_singles,
    sampled_laws,
    singles_pay,
)
from fjr_pin.sim.integrators import FAC_MAX as _FAC_MAX
from fjr_pin.sim.integrators import FAC_MIN as _FAC_MIN
from fjr_pin.sim.integrators import LANDING, METHODS, Tableau
from fjr_pin.sim.integrators import SAFETY as _SAFETY
from fjr_pin.sim.kernels import (
    IntervalKernel,
)
from fjr_pin.sim.laws import needs_measurements, shares_loops
from fjr_pin.sim.options import RunSettings, SimulationOptions, resolve_options
from fjr_pin.sim.options import failure_message as _fail_text
from fjr_pin.sim.options import sample_grid as _sample_grid
from fjr_pin.sim.result import RawRun, SimulationResult, reference_rows_of
from fjr_pin.sim.result import run_result as _result
from fjr_pin.sim.sensors import Sensors
from fjr_pin.sim.simulate import simulate
from fjr_pin.sim.usercode import FaultGuard, user_code_error

__all__ = ["BatchPlant", "run_lockstep", "simulate_batch"]

_UNDERFLOW = 1e-12


# ------------------------------------------------------------------ stacked plants
_TERMS: weakref.WeakKeyDictionary[FlexibleJointRobot, tuple[OneJointTerms | None]] = (
    weakref.WeakKeyDictionary())


def _one_joint(plant: FlexibleJointRobot) -> OneJointTerms | None:
    """The closed-form terms of a one-joint plant (memoised per plant; None: use ABA)."""
    hit = _TERMS.get(plant)
    if hit is None:
        hit = _TERMS[plant] = (one_joint_terms(plant.model),)
    return hit[0]


class BatchPlant:
    """Right-hand sides of B plants on stacked states (see the module docstring).

    The plant works on buffers it owns: ``src[i]`` (B, 4n) state buffers and the stage
    array ``KY`` (s+1, B, 4n).  ``rhs(i, j, live)`` writes ẋ of every row of ``src[i]`` into
    ``KY[j]`` — the linear part for all rows as one matrix product, plus ``bias`` (B, 4n),
    the input and disturbance terms — and q̈ by one ``pinocchio.aba`` for each row index in
    ``live`` (the other rows keep intermediate values); for one-joint plants q̈ of every
    row is one array expression, the closed form of :mod:`fjr_pin.robot.stacked`.  Per-row
    views are made once, so the inner loop does no slicing.  Loops that share a plant object
    share its ``Data``.
    """

    def __init__(self, plants: Sequence[FlexibleJointRobot], n_src: int, n_stages: int) -> None:
        n = plants[0].n_joints
        self.n = n
        seen: dict[int, tuple[Any, Any]] = {}
        models, datas = [], []
        for p in plants:
            hit = seen.get(id(p))
            if hit is None:
                hit = (p.model, p.model.createData())
                seen[id(p)] = hit
            models.append(hit[0])
            datas.append(hit[1])
        self.models, self.datas = models, datas
        self.K = np.array([np.broadcast_to(p.stiffness, n) for p in plants], dtype=float)
        self.Jinv = 1.0 / np.array([np.broadcast_to(p.motor_inertia, n) for p in plants],
                                   dtype=float)
        Dl = np.array([np.broadcast_to(p.link_damping, n) for p in plants], dtype=float)
        Dm = np.array([np.broadcast_to(p.motor_damping, n) for p in plants], dtype=float)
        # one-joint plants: q̈ in closed form (fjr_pin.robot.stacked), one array expression
        terms = [_one_joint(p) for p in plants] if n == 1 else [None]
        self.closed: FloatArray | None = None
        #: rows K, J⁻¹, D_l, D_m, M₀⁻¹, a, b, c of one-joint plants (the compiled trial step)
        self.params: FloatArray | None = None
        if all(t is not None for t in terms):
            T = np.array(terms, dtype=float)
            self.closed = np.vstack([1.0 / T[:, 0], T[:, 1:].T])  # rows M₀⁻¹, a, b, c
            self.params = np.ascontiguousarray(np.vstack([self.K.T, self.Jinv.T, Dl.T, Dm.T,
                                                          self.closed]))
        L = linear_part(self.K, self.Jinv, Dl, Dm)
        self.shared = bool(np.all(L == L[:1]))
        # transposed: rows as states, ẋ = x Lᵀ; one matrix when every loop shares it
        self.LT = np.ascontiguousarray(np.swapaxes(L[:1] if self.shared else L, 1, 2))
        self._alloc(len(plants), n_src, n_stages)

    def _alloc(self, B: int, n_src: int, n_stages: int) -> None:
        n, nx = self.n, 4 * self.n
        self.src = [np.zeros((B, nx)) for _ in range(n_src)]
        self.KY = np.zeros((n_stages + 1, B, nx))
        self.bias = np.zeros((B, nx))
        # the arguments of each row's pin.aba, per (source buffer, stage): (model, data, q, q̇,
        # τ → q̈), views made once (the inner loop only unpacks them)
        self._args = [[[(self.models[r], self.datas[r], s[r, :n], s[r, n:2 * n],
                         self.KY[j, r, n:2 * n]) for r in range(B)]
                       for j in range(n_stages + 1)] for s in self.src]
        # (B, 1, 4n) views for the per-loop linear parts, made once
        self._src3 = [s[:, None, :] for s in self.src]
        self._KY3 = [self.KY[j][:, None, :] for j in range(n_stages + 1)]

    def take(self, keep: Sequence[int] | NDArray[np.intp]) -> None:
        """Keep only the rows ``keep`` (indices, in order) of every buffer and parameter."""
        keep = np.asarray(keep, dtype=np.intp)
        idx = [int(i) for i in keep]
        self.models = [self.models[i] for i in idx]
        self.datas = [self.datas[i] for i in idx]
        self.K, self.Jinv = self.K[keep], self.Jinv[keep]
        if self.closed is not None and self.params is not None:
            self.closed = self.closed[:, keep]
            self.params = np.ascontiguousarray(self.params[:, keep])
        if not self.shared:
            self.LT = self.LT[keep]
        src, KY, bias = self.src, self.KY, self.bias
        self._alloc(len(idx), len(src), KY.shape[0] - 1)
        for a, b in zip(self.src, src, strict=True):
            a[...] = b[keep]
        self.KY[...] = KY[:, keep]
        self.bias[...] = bias[keep]

    def rhs(self, i: int, j: int, live: Sequence[int] | NDArray[np.intp]) -> None:
        """Write ẋ of every row of ``src[i]`` into ``KY[j]`` (q̈ by ABA for the rows ``live``)."""
        out = self.KY[j]
        if self.shared:
            np.dot(self.src[i], self.LT[0], out=out)
        else:
            np.matmul(self._src3[i], self.LT, out=self._KY3[j])
        out += self.bias
        if self.closed is not None:
            # q̈ = M₀⁻¹(τ − a − b cos q − c sin q) for every row (the others are discarded)
            Minv, a, b, c = self.closed
            q = self.src[i][:, 0]
            tau = out[:, 1]
            tau -= a
            tau -= b * np.cos(q)
            tau -= c * np.sin(q)
            tau *= Minv
            return
        aba, args = pin.aba, self._args[i][j]
        if len(live) != len(args):
            args = [args[r] for r in np.asarray(live).tolist()]
        for model, data, q, v, t in args:
            t[:] = aba(model, data, q, v, t)


# ------------------------------------------------------------------ runs
def _check_u(u: Any, shape: tuple[int, int], where: str) -> FloatArray:
    arr = np.asarray(u, dtype=float)
    if arr.shape != shape and arr.shape != shape[1:]:
        raise DimensionError(
            f"the controller returned shape {arr.shape[1:] if arr.ndim == 2 else arr.shape} "
            f"{where}; expected ({shape[1]},)."
        )
    return arr


@np.errstate(all="ignore")  # non-finite trial steps are statuses, not warnings
def run_lockstep(  # noqa: C901 - the hold-interval loop, to be split into the engine
    plants: Sequence[FlexibleJointRobot],
    laws: Sequence[tuple[Controller, SampledLaw, Sequence[int]]],
    X0: FloatArray,
    times: FloatArray,
    periods: FloatArray,
    o: RunSettings,
    t_prepare: float = 0.0,
    method: Tableau = METHODS["DOPRI5"],
) -> list[RawRun]:
    """Integrate B sampled loops in lockstep (see the module docstring).

    ``laws`` lists ``(controller, law, loops)``: the sampled law of one controller and the
    loop indices it drives (every loop exactly once).  Returns one raw run per loop, in
    order.  ``method`` is a FSAL pair with one error estimate (not DOP853's two).
    """
    perf = time.perf_counter
    B, nx = X0.shape
    n = nx // 4
    n2, n3 = 2 * n, 3 * n
    n_int = times.shape[0] - 1
    h = float(periods[0])
    meth = method
    if meth.e3 is not None:
        raise ParameterError(f"run_lockstep() takes a tableau with one error estimate; "
                             f"{meth.name} has two: use METHODS['DOPRI5'].")
    S = meth.stages + 1              # the FSAL stage f(y_{n+1}) included
    TAB = meth.coefficient_table()   # (S, S+1) on [y, k_1 … k_S]
    A_ROWS = [TAB[i, 1 : i + 2].copy() for i in range(S - 2)]
    B_ROW, E_ROW = TAB[S - 2, 1:S].copy(), TAB[S - 1, 1:].copy()
    Cn = meth.c
    expo = -1.0 / (meth.error_order + 1)
    rtol, atol, thr, hmax = o.rtol, o.atol, o.thr, o.hmax
    limit, dist_fn, scale, worst = o.limit, o.dist_fn, o.scale, o.worst
    hmin = _UNDERFLOW * h
    cap = o.steps_cap
    nlimit = None if limit is None else -limit
    # buffers: src[0] the stage state, src[1], src[2] the current and the new state
    plant = BatchPlant(plants, 3, S)

    # ---- per loop (index b): records and counters
    m = o.record_every
    R = n_int // m + 2
    T_rec = np.empty(R)
    X_rec = np.empty((B, R, nx))
    U_rec = np.empty((B, R, n))
    W_rec = np.zeros((B, R, 2 * n))
    n_rec = np.zeros(B, dtype=int)
    T_last = np.full(B, math.nan)  # time of a loop's extra last record (failure/end)
    n_steps = np.zeros(B, dtype=np.int64)
    n_rej = np.zeros(B, dtype=np.int64)
    status = ["completed"] * B
    message = [""] * B
    t_fail: list[float | None] = [None] * B
    r_common = 0  # records of the loops still running

    # ---- per active row (compacted when loops end)
    ids = np.arange(B)              # loop of each row
    rows_all = np.arange(B)         # every row index (while no loop has ended)
    row_of = np.arange(B)           # row of each loop (−1 once it ended)
    members = [np.asarray(rows, dtype=int) for _, _, rows in laws]
    group_rows = [mb.copy() for mb in members]
    # positional laws (per-loop state in the law) get the positions of their live loops
    positional = [cast(PositionalLaw, law) if c.loop_positions else None for c, law, _ in laws]
    group_pos: list[NDArray[np.intp] | None] = [None] * len(laws)
    cur = 1
    plant.src[cur][...] = X0
    plant.KY[0] = X0
    U = np.zeros((B, n))
    U_prev = np.zeros((B, n))
    WH: FloatArray | None = np.zeros((B, 2 * n)) if worst else None
    hs = np.full(B, min(h, hmax))
    have_k0 = False
    t_ctrl = 0.0
    t_int0 = perf()

    def w_at(tt: FloatArray, held: FloatArray | None) -> FloatArray | None:
        """Disturbance of each row at its time ``tt`` (rows,), plus the held part."""
        if dist_fn is None:
            return held
        if np.all(tt == tt[0]):
            w = np.broadcast_to(scale * np.asarray(dist_fn(float(tt[0])), dtype=float),
                                (tt.size, 2 * n))
        else:
            w = np.array([scale * np.asarray(dist_fn(float(ti)), dtype=float) for ti in tt])
        return w if held is None else w + held

    def set_bias(w: FloatArray | None) -> None:
        bias = plant.bias
        if w is None:
            np.multiply(U, plant.Jinv, out=bias[:, n3:])
            return
        bias[:, n3:] = U
        bias[:, n:n2] = w[:, :n]
        bias[:, n3:] += w[:, n:]
        bias[:, n3:] *= plant.Jinv

    ended: dict[int, tuple[str, str, float, bool]] = {}  # row -> (status, msg, t, u applied)

    def end(r: int, st: str, t_: float, applied: bool = True, **kw: Any) -> None:
        if r not in ended:
            ended[r] = ("diverged" if st == "diverged_nonfinite" else st,
                        _fail_text(st, t_, **kw), t_, applied)

    coef_cache: dict[float, list[FloatArray]] = {}

    def coefficients(hh: float) -> list[FloatArray]:
        """Rows [1, hh·a_i] (stages), [1, hh·b] (solution), hh·e (error) on [y, k_1 …]."""
        c = coef_cache.get(hh)
        if c is None:
            if len(coef_cache) > 64:
                coef_cache.clear()
            c = [np.concatenate([[1.0], hh * a]) for a in A_ROWS]
            c.append(np.concatenate([[1.0], hh * B_ROW]))
            c.append(hh * E_ROW)
            coef_cache[hh] = c
        return c

    # one-joint plants, no time-varying disturbance: one compiled call per interval (kernels)
    kernel = (IntervalKernel.make(A_ROWS, B_ROW, E_ROW, rtol, atol, nx, B,
                                  (hmax, hmin, thr, cap, expo))
              if plant.params is not None and dist_fn is None else None)

    def trial(hh: FloatArray, equal: bool, L: NDArray[np.intp], Y: FloatArray, ynew: FloatArray,
              t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Take one Dormand–Prince trial step of every row.

        One Dormand–Prince trial step of every row (rows not in ``L`` have hh = 0);
        writes the stages into KY and the solution into ``ynew``; returns (en, |ynew|).
        """
        KY = plant.KY
        Bn = Y.shape[0]
        flat = KY.reshape(S + 1, Bn * nx)
        stage = plant.src[0]
        if equal:
            cs = coefficients(float(hh[0]))
            stage_flat = stage.reshape(Bn * nx)
            for i in range(S - 2):
                np.dot(cs[i], flat[: i + 2], out=stage_flat)
                if dist_fn is not None:
                    set_bias(w_at(t + Cn[i + 1] * hh, WH))
                plant.rhs(0, i + 2, L)
            np.dot(cs[S - 2], flat[:S], out=ynew.reshape(Bn * nx))
            if dist_fn is not None:
                set_bias(w_at(t + hh, WH))
            plant.rhs(nxt_of(ynew), S, L)
            err = np.dot(cs[S - 1], flat[1:]).reshape(Bn, nx)
        else:
            hcol = hh[:, None]
            for i in range(S - 2):
                np.matmul(A_ROWS[i], flat[1 : i + 2], out=stage.reshape(Bn * nx))
                stage *= hcol
                stage += Y
                if dist_fn is not None:
                    set_bias(w_at(t + Cn[i + 1] * hh, WH))
                plant.rhs(0, i + 2, L)
            np.matmul(B_ROW, flat[1:S], out=ynew.reshape(Bn * nx))
            ynew *= hcol
            ynew += Y
            if dist_fn is not None:
                set_bias(w_at(t + hh, WH))
            plant.rhs(nxt_of(ynew), S, L)
            err = np.matmul(E_ROW, flat[1:]).reshape(Bn, nx)
            err *= hcol
        an = np.abs(ynew)
        sc = np.abs(Y)
        np.maximum(sc, an, out=sc)
        sc *= rtol
        sc += atol
        err /= sc
        en = np.einsum("ij,ij->i", err, err)
        en /= nx
        return np.sqrt(en, out=en), an

    def nxt_of(buf: FloatArray) -> int:
        return 1 if buf is plant.src[1] else 2

    k = 0
    it = 0
    stop_all = False
    for k in range(n_int):
        t0 = float(times[k])
        t1 = float(times[k + 1])
        Y = plant.src[cur]
        Ba = Y.shape[0]
        Yk = Y.copy() if k % m else Y  # the start state of an unrecorded interval
        # ---------------------------------------------------- controllers: u_k (B, n)
        c0 = perf()
        for (ctrl, law, _), rows, plaw, pos in zip(laws, group_rows, positional, group_pos,
                                                  strict=True):
            if rows.size == 0:
                continue
            try:
                whole = rows.size == Ba
                Xg = Y if whole else Y[rows]
                Ug = law(k, Xg) if plaw is None else plaw(k, Xg, pos)
                if k == 0:
                    Ug = _check_u(Ug, (rows.size, n), f"at t = {t0}")
                if whole:
                    U[...] = Ug
                else:
                    U[rows] = Ug
            except Exception as exc:
                if k == 0:
                    if isinstance(exc, FjrPinError):
                        raise
                    raise user_code_error("controller", t0, Y[rows[0]].copy(), exc) from exc
                for i, r in enumerate(rows):  # isolate the loops whose input cannot be computed
                    try:
                        U[r] = law(k, Y[r : r + 1]) if plaw is None else plaw(
                            k, Y[r : r + 1], np.arange(i, i + 1) if pos is None else pos[i : i + 1])
                    except Exception as exc_r:  # noqa: BLE001 - a result, not a crash
                        end(int(r), "controller_error", t0, False, exc=exc_r)
                del exc
            if WH is not None:
                for r in rows:
                    try:
                        WH[r] = scale * np.asarray(ctrl.worst_disturbance(t0, Y[r]), dtype=float)
                    except Exception as exc_r:  # noqa: BLE001
                        if k == 0:
                            raise
                        end(int(r), "controller_error", t0, False, exc=exc_r)
        if limit is not None and nlimit is not None:
            np.minimum(np.maximum(U, nlimit, out=U), limit, out=U)
        t_ctrl += perf() - c0
        # one sum tells whether every input is finite (a nan or ±inf makes it non-finite)
        if not math.isfinite(float(np.add.reduce(U, axis=None))) or (
                WH is not None and not np.isfinite(WH).all()):
            finite = np.isfinite(U).all(axis=1)
            if WH is not None:
                finite &= np.isfinite(WH).all(axis=1)
            for r in np.flatnonzero(~finite):
                end(int(r), "controller_error", t0, False, u=U[r])
        live = np.ones(Ba, dtype=bool)
        for r in ended:
            live[r] = False
        if k % m == 0:
            T_rec[r_common] = t0
            every = ids if Ba < B else slice(None)  # basic indexing while no loop ended
            X_rec[every, r_common] = Y
            U_rec[every, r_common] = U if not ended else np.where(live[:, None], U, U_prev)
            w0 = None if dist_fn is None and WH is None else w_at(np.full(Ba, t0), WH)
            if w0 is not None:
                W_rec[every, r_common] = w0
            r_common += 1
        # ---------------------------------------------------- first stage (FSAL)
        KY = plant.KY
        if have_k0 and not worst:
            # the held torque enters only θ̈, through J⁻¹: correct the reused stage exactly
            dU = U - U_prev
            dU *= plant.Jinv
            KY[1, :, n3:] += dU
        else:
            set_bias(w_at(np.full(Ba, t0), WH))
            plant.rhs(cur, 1, np.flatnonzero(live))
        U_prev[:] = U
        if dist_fn is None:
            set_bias(WH)
        # ---------------------------------------------------- adaptive steps to t1
        t = np.empty_like(hs)
        t.fill(t0)
        rejected = np.zeros(Ba, dtype=bool)
        any_rejected = False
        first_trial = True
        if kernel is not None and plant.params is not None:  # every row to t1, none left live
            ns, nr = n_steps[ids], n_rej[ids]
            for r, st_, tf_, kw in kernel(plant.KY, plant.src[cur], plant.src[3 - cur], t0, t1,
                                          hs, live, plant.params, plant.bias, k * 2 >= cap,
                                          ns, nr):
                end(r, st_, tf_, **kw)
            n_steps[ids], n_rej[ids] = ns, nr
            first_trial = False
        while True:
            L = rows_all if first_trial and not ended else np.flatnonzero(live)
            if L.size == 0:
                break
            if not first_trial or k * 2 >= cap:
                over = (n_steps + n_rej)[ids[L]] >= cap
                if over.any():
                    for r in L[over]:
                        end(int(r), "max_steps", float(t[r]), cap=cap, rtol=rtol)
                        live[r] = False
                    continue
            Y = plant.src[cur]
            nxt = 3 - cur
            ynew = plant.src[nxt]
            all_live = L.size == Ba
            if first_trial and all_live and t0 + LANDING * float(np.minimum.reduce(hs)) >= t1:
                hh = np.empty_like(hs)          # the usual case: one step to t1 for all
                hh.fill(t1 - t0)
                last = live.copy()
                equal = every_last = True
            else:
                last = t + LANDING * hs >= t1
                every_last = False
                hh = np.where(last, t1 - t, hs)
                if not all_live:
                    hh[~live] = 0.0
                equal = all_live and bool(hh.max() == hh.min())
            first_trial = False
            en, an = trial(hh, equal, L, Y, ynew, t)
            it += 1
            KY = plant.KY
            if all_live and float(np.maximum.reduce(en)) <= 1.0:
                # every row accepts (en = 0 gives en**expo = inf, clipped to FAC_MAX)
                fac = en**expo
                fac *= _SAFETY
                np.minimum(np.maximum(fac, _FAC_MIN, out=fac), _FAC_MAX, out=fac)
                if any_rejected:
                    fac[rejected] = np.minimum(fac[rejected], 1.0)
                h_next = hh * fac
                if hmax != math.inf:
                    np.minimum(h_next, hmax, out=h_next)
                if Ba == B:
                    n_steps += 1
                else:
                    n_steps[ids] += 1
                cur = nxt
                KY[0] = ynew
                KY[1] = KY[S]
                if not float(np.maximum.reduce(an, axis=None)) <= thr:
                    amax = an.max(axis=1)
                    for r in np.flatnonzero(~(amax <= thr)):
                        tf_ = t1 if last[r] else float(t[r] + hh[r])
                        end(int(r), "diverged", tf_, amax=float(amax[r]), thr=thr)
                        live[r] = False
                if every_last:
                    carry = np.maximum(hs, h_next)
                    if hmax != math.inf:
                        np.minimum(carry, hmax, out=carry)
                    hs = np.where(hh < hs, carry, h_next)
                    break
                hs = np.where(last & (hh < hs), np.minimum(np.maximum(hs, h_next), hmax),
                              h_next)
                if last.all():
                    break
                live &= ~last
                t = np.where(last, t, t + hh)
                rejected[:] = False
                any_rejected = False
            else:
                # some row rejects: accept/reject row by row, as arrays
                e = en[L]
                acc = e <= 1.0
                A, R = L[acc], L[~acc]
                if A.size:
                    eA = e[acc]
                    with np.errstate(divide="ignore"):
                        facA = np.where(eA == 0.0, _FAC_MAX, np.minimum(
                            _FAC_MAX, np.maximum(_FAC_MIN, _SAFETY * eA**expo)))
                    facA = np.where(rejected[A], np.minimum(facA, 1.0), facA)
                    hn = np.minimum(hh[A] * facA, hmax)
                    n_steps[ids[A]] += 1
                    Y[A] = ynew[A]
                    KY[0, A] = ynew[A]
                    KY[1, A] = KY[S, A]
                    amaxA = an[A].max(axis=1)
                    good = amaxA <= thr
                    for ra, am in zip(A[~good].tolist(), amaxA[~good].tolist(), strict=True):
                        tf_ = t1 if last[ra] else float(t[ra] + hh[ra])
                        end(ra, "diverged", tf_, amax=am, thr=thr)
                        live[ra] = False
                    fin = good & last[A]
                    rl, hl = A[fin], hn[fin]
                    hs[rl] = np.where(hh[rl] < hs[rl], np.minimum(np.maximum(hs[rl], hl), hmax),
                                      hl)
                    live[rl] = False
                    mid = good & ~last[A]
                    rm = A[mid]
                    t[rm] += hh[rm]
                    hs[rm] = hn[mid]
                    rejected[rm] = False
                if R.size:
                    eR = e[~acc]
                    n_rej[ids[R]] += 1
                    rejected[R] = True
                    any_rejected = True
                    ok = np.isfinite(eR)
                    with np.errstate(invalid="ignore", over="ignore"):
                        facR = np.where(ok, np.maximum(_FAC_MIN, _SAFETY * eR**expo), _FAC_MIN)
                    hs[R] = hh[R] * facR
                    for rj, e_r, ok_r in zip(R.tolist(), eR.tolist(), ok.tolist(), strict=True):
                        if hs[rj] < hmin:
                            if ok_r:
                                end(rj, "step_underflow", float(t[rj]), hs=float(hs[rj]),
                                    en=e_r)
                            else:
                                end(rj, "diverged_nonfinite", float(t[rj]),
                                    hs=float(hs[rj]))
                            live[rj] = False
            if o.wall_limit is not None and (it & 63) == 0 and perf() - o.t_start > o.wall_limit:
                stop_all = True
                for r in np.flatnonzero(live):
                    end(int(r), "timeout", float(t[r]), limit=o.wall_limit)
                break
        have_k0 = True
        Y = plant.src[cur]
        if (not stop_all and o.wall_limit is not None and k + 1 < n_int
                and perf() - o.t_start > o.wall_limit):
            stop_all = True
            for r in range(Ba):
                end(r, "timeout", t1, limit=o.wall_limit)
        # ---------------------------------------------------- retire the ended loops
        if ended:
            for r, (st, msg, tf_, applied) in ended.items():
                b = int(ids[r])
                status[b], message[b], t_fail[b] = st, msg, tf_
                n_rec[b] = r_common
                j = r_common
                if st == "timeout" and tf_ == t1:
                    # stopped at the end of a good interval: its end state is kept
                    xe, ue, te = Y[r], U_prev[r], t1
                elif k % m != 0:
                    # failed in interval k: keep its (good) start sample
                    xe, ue, te = Yk[r], (U[r] if applied else U_prev[r]), t0
                else:
                    continue
                X_rec[b, j], U_rec[b, j], T_last[b] = xe, ue, te
                we = w_at(np.array([te]), None if WH is None else WH[r : r + 1])
                if we is not None:
                    W_rec[b, j] = we[0]
                n_rec[b] += 1
            keep = np.array([r for r in range(Ba) if r not in ended], dtype=int)
            row_of[ids[list(ended)]] = -1
            ended.clear()
            ids = ids[keep]
            row_of[ids] = np.arange(keep.size)
            U, U_prev, hs = U[keep], U_prev[keep], hs[keep]
            if WH is not None:
                WH = WH[keep]
            plant.take(keep)
            rows_all = np.arange(keep.size)
            group_rows = [row_of[mb][row_of[mb] >= 0] for mb in members]
            group_pos = [np.flatnonzero(row_of[mb] >= 0) for mb in members]
            if keep.size == 0:
                break
        if stop_all:
            break
    t_int = perf() - t_int0 - t_ctrl
    # loops that completed: the end state (the input is the last held one)
    tk = float(times[k + 1])
    Y = plant.src[cur]
    for re_, b in enumerate(ids.tolist()):
        n_rec[b] = r_common
        X_rec[b, r_common], U_rec[b, r_common], T_last[b] = Y[re_], U_prev[re_], tk
        we = w_at(np.array([tk]), None if WH is None else WH[re_ : re_ + 1])
        if we is not None:
            W_rec[b, r_common] = we[0]
        n_rec[b] += 1
    timings = {"prepare": t_prepare, "controller": t_ctrl, "integrator": t_int}
    runs = []
    for b in range(B):
        c = int(n_rec[b])
        tt = T_rec[:c].copy()
        if c and math.isfinite(T_last[b]):
            tt[c - 1] = T_last[b]
        runs.append(RawRun(
            t=tt, x=X_rec[b, :c].copy(), u=U_rec[b, :c].copy(), w=W_rec[b, :c].copy(),
            status=status[b], message=message[b], t_fail=t_fail[b],
            n_steps=int(n_steps[b]), n_rejected=int(n_rej[b]), timings=dict(timings),
        ))
    return runs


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
        One controller for every loop, or one per loop.  A controller that is not
        :attr:`~fjr_pin.control.Controller.batch_safe` (it has a state, e.g. an integral)
        and drives several loops gets a copy per loop (the first loop runs the original).
    t_final : float
        End time [s].
    x0s : (B, 4n) or (4n,) array, optional
        Initial states; default each tracking controller's x*(0).
    options : SimulationOptions, optional
        As for :func:`fjr_pin.sim.simulate` (``max_wall_time`` is the whole batch's,
        ``max_steps`` each loop's).  ``control_period=None`` (continuous control), and
        ``method="DOP853"`` (two error estimates, not stepped in lockstep), run the loops
        one at a time with :func:`fjr_pin.sim.simulate`, so the method asked for is the
        one that runs.
    engine : {"auto", "lockstep", "singles"}
        ``"auto"``: one :func:`~fjr_pin.sim.simulate` per loop where its compiled interval
        is faster (:func:`~fjr_pin.sim.batch_setup.singles_pay`: multi-joint arms), else
        the lockstep loop.  The results are the one-at-a-time ones either way.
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
    if engine == "singles" or sensors is not None or run_opts.method == "DOP853" or any(
            needs_measurements(c) for c in ctrls) or (engine == "auto" and singles_pay(
            pl, o, run_opts.method, B * int(round(o.tf / h)))):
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
    with np.errstate(all="ignore"):
        runs = run_lockstep(pl, laws, X, times, periods, o, t_prepare,
                            batch_method(run_opts.method))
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
