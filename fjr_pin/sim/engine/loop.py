r"""The loop over hold intervals: B ≥ 1 sampled closed loops, stepped together.

:func:`run_rows` is the only loop over hold intervals of the package:
:func:`fjr_pin.simulate` runs it with B = 1, :func:`fjr_pin.simulate_batch` (and so the
campaigns and the region-of-attraction searches) with a row per loop.  At each sample
``t_k``:

1. every controller's sampled law gives the inputs of its rows at once, ``U = law(k, X)``
   (one evaluation over the stacked states of its live rows), clipped to the torque limit;
   with the worst-case disturbance, each row's ``w*(t_k, x_k)`` is held too;
2. the samples are recorded (every ``record_every``-th);
3. one call advances every live row to ``t_{k+1}`` (:meth:`Stepper.advance`), each with its
   own step control; a row that ends (a failure) is masked out of the later intervals.

The path of step 3 is decided by the problem, never by what happens to be imported:

* the **compiled interval** (:mod:`fjr_pin.sim.engine.interval`) for a pair with one
  error estimate (DOPRI5, RK4), without a disturbance function or the worst case, on
  one-joint plants (closed form) or models the compiled ABA reads (one tree for all rows);
* the **numpy reference** (:mod:`fjr_pin.sim.engine.reference`, ``pinocchio.aba``)
  otherwise: DOP853, a disturbance function, the worst case, other joints.

Failures are results: a row ends with a status and message
(:func:`~fjr_pin.sim.options.failure_message`), its record kept up to the last good sample.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Sequence
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller, PositionalLaw, SampledLaw
from fjr_pin.exceptions import DimensionError, FjrPinError
from fjr_pin.robot.fastaba import Articulated, articulated
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.stacked import OneJointTerms, one_joint_terms
from fjr_pin.sim.engine.steps import BAD_INPUT, STATUS, TIMEOUT, UNDERFLOW_FRACTION
from fjr_pin.sim.integrators import Tableau
from fjr_pin.sim.laws import takes_positions
from fjr_pin.sim.options import RunSettings, failure_message
from fjr_pin.sim.plant import Plant
from fjr_pin.sim.result import RawRun
from fjr_pin.sim.usercode import user_code_error

__all__ = ["CompiledStepper", "Stepper", "run_rows", "stepper_for"]


class Stepper(Protocol):
    """What :func:`run_rows` asks of a hold-interval path.

    ``KY[0]`` (B, 4n) are the rows' states, ``rows`` (9, B) their step control (step size,
    accepted and rejected steps, end code, end time, the failure's values, live flag).
    """

    KY: FloatArray
    rows: FloatArray

    def advance(self, U: FloatArray, WH: FloatArray | None, t0: float, t1: float,
                fresh: bool, deadline: float | None) -> int:
        """Hold ``U`` (and ``WH``) on every live row from t0 to t1; the rows that ended."""
        ...


class CompiledStepper:
    """The compiled interval of one run (:mod:`fjr_pin.sim.engine.interval`)."""

    def __init__(self, fn: Any, packed: Any, KY: FloatArray) -> None:
        self.fn, self.KY = fn, KY
        self.F, self.I = packed.F, packed.I
        self.rows: FloatArray = packed.rows

    def advance(self, U: FloatArray, WH: FloatArray | None, t0: float, t1: float,
                fresh: bool, deadline: float | None) -> int:
        """Hold ``U`` (B, n) on every live row from t0 to t1; the number of rows that ended."""
        ended: int = self.fn(self.KY, U, t0, t1, fresh, self.F, self.I)
        return ended


#: the compiled ABA's arrays of a plant's model (None: not compiled), and the one-joint
#: closed form's terms (None: none), while the plant lives
_ARTS: weakref.WeakKeyDictionary[FlexibleJointRobot, tuple[Articulated | None]] = (
    weakref.WeakKeyDictionary())
_TERMS: weakref.WeakKeyDictionary[FlexibleJointRobot, tuple[OneJointTerms | None]] = (
    weakref.WeakKeyDictionary())


def _models(plants: Sequence[FlexibleJointRobot]) -> tuple[FloatArray, list[Articulated] | None
                                                           ] | None:
    """(P's closed-form rows (4, B, n), the rows' ABA arrays or None), or None: no kernel."""
    from fjr_pin.sim.engine.interval import aba_of

    B, n = len(plants), plants[0].n_joints
    closed = np.zeros((4, B, n))
    if n == 1:
        for p in plants:
            if p not in _TERMS:
                _TERMS[p] = (one_joint_terms(p.model),)
        if all(_TERMS[p][0] is not None for p in plants):
            for r, p in enumerate(plants):
                M0, a, b, c = cast(tuple[float, float, float, float], _TERMS[p][0])
                closed[:, r, 0] = (1.0 / M0, a, b, c)
            return closed, None
    for p in plants:
        if p not in _ARTS:
            art = articulated(p.model)
            _ARTS[p] = (art if art is not None and aba_of(p.model, art) else None,)
    rows = [_ARTS[p][0] for p in plants]
    if any(a is None for a in rows):
        return None
    good = cast(list[Articulated], rows)
    if any(not (np.array_equal(a.parent, good[0].parent)
                and np.array_equal(a.kind, good[0].kind)) for a in good):
        return None
    return closed, good


def stepper_for(plants: Sequence[FlexibleJointRobot], tab: Tableau, o: RunSettings, h: float,
                reference: bool = False) -> Stepper:
    """The hold-interval path of a run (module docstring): compiled, or the numpy reference.

    ``reference`` asks for the numpy reference whatever the problem (the tests' oracle).
    """
    from fjr_pin.sim.engine.reference import ReferenceStepper

    B, n = len(plants), plants[0].n_joints
    nx = 4 * n
    expo = -1.0 / (tab.error_order + 1)
    control = (o.hmax, UNDERFLOW_FRACTION * h, o.thr, float(o.steps_cap), expo)
    hs = min(h, o.hmax)
    models = None
    if not (reference or tab.e3 is not None or o.dist_fn is not None or o.worst):
        models = _models(plants)
    if models is not None:
        from fjr_pin.sim.engine.interval import Packed, compiled_interval

        fn = compiled_interval()
        if fn is not None:
            P = np.zeros((8, B, n))
            for r, p in enumerate(plants):
                P[:4, r] = [np.broadcast_to(a, (n,)) for a in (
                    p.stiffness, 1.0 / np.asarray(p.motor_inertia, dtype=float),
                    p.link_damping, p.motor_damping)]
            P[4:] = models[0]
            rt = np.ascontiguousarray(np.broadcast_to(o.rtol, (nx,)), dtype=float)
            at = np.ascontiguousarray(np.broadcast_to(o.atol, (nx,)), dtype=float)
            packed = Packed(B, n, tab.coefficient_table(), rt, at, control, P, models[1], hs)
            return CompiledStepper(fn, packed, np.zeros((tab.stages + 2, B, nx)))
    shared: dict[int, Plant] = {}
    rhs = [shared.setdefault(id(p), Plant(p)) for p in plants]
    return ReferenceStepper(rhs, tab, o.rtol, o.atol, control, hs, o.dist_fn, o.scale)


def _check_u(u: Any, rows: int, n: int, t: float) -> FloatArray:
    """The first input of a law: shape (rows, n), or (n,) for every row."""
    arr = np.asarray(u, dtype=float)
    if arr.shape != (rows, n) and arr.shape != (n,):
        shown = arr.shape[1:] if arr.ndim == 2 else arr.shape
        raise DimensionError(
            f"the controller returned shape {shown} at t = {t}; expected ({n},).")
    return arr


class _Group:
    """One law of the run and the rows it drives (its live rows, their positions)."""

    def __init__(self, ctrl: Controller, law: SampledLaw, rows: Sequence[int], B: int) -> None:
        self.ctrl = ctrl
        self.law = law
        self.positional = cast(PositionalLaw, law) if takes_positions(ctrl) else None
        self.members = np.asarray(rows, dtype=np.intp)
        self.rows = self.members
        self.pos: NDArray[np.intp] | None = None
        self.whole = self.members.size == B and bool(np.all(self.members == np.arange(B)))

    def drop(self, alive: NDArray[np.bool_]) -> None:
        """Keep the live rows only."""
        keep = alive[self.members]
        self.rows = self.members[keep]
        self.pos = np.flatnonzero(keep)
        self.whole = False

    def inputs(self, k: int, X: FloatArray) -> FloatArray:
        """The law's inputs at sample k on the states ``X`` of its rows (or all of them)."""
        return self.law(k, X) if self.positional is None else self.positional(k, X, self.pos)


class _Records:
    """The recorded samples of B rows (a common time grid, a count per row)."""

    def __init__(self, B: int, n: int, n_int: int, m: int) -> None:
        R = n_int // m + 2
        self.T = np.empty(R)
        self.X = np.empty((B, R, 4 * n))
        self.U = np.empty((B, R, n))
        self.W = np.zeros((B, R, 2 * n))
        self.count = np.zeros(B, dtype=int)
        self.last = np.full(B, math.nan)  # time of a row's extra last record
        self.common = 0

    def sample(self, t: float, Y: FloatArray, U: FloatArray, w: FloatArray | None,
               alive: NDArray[np.bool_] | None) -> None:
        """Record sample ``t`` of every row, or of the rows ``alive`` (the others ended)."""
        j = self.common
        self.T[j] = t
        if alive is None:
            self.X[:, j] = Y
            self.U[:, j] = U
            if w is not None:
                self.W[:, j] = w
        else:
            self.X[alive, j] = Y[alive]
            self.U[alive, j] = U[alive]
            if w is not None:
                self.W[alive, j] = np.broadcast_to(w, (Y.shape[0], w.shape[-1]))[alive]
        self.common += 1

    def end(self, r: int, t: float | None, x: FloatArray, u: FloatArray,
            w: FloatArray | None) -> None:
        """Row ``r`` ends: its records up to now, and one more at ``t`` (None: none)."""
        j = self.common
        self.count[r] = j
        if t is None:
            return
        self.X[r, j], self.U[r, j], self.last[r] = x, u, t
        if w is not None:
            self.W[r, j] = w
        self.count[r] += 1

    def run(self, r: int, **fields: Any) -> RawRun:
        """Row ``r``'s :class:`~fjr_pin.sim.result.RawRun`."""
        c = int(self.count[r])
        tt = self.T[:c].copy()
        if c and math.isfinite(self.last[r]):
            tt[c - 1] = self.last[r]
        return RawRun(t=tt, x=self.X[r, :c].copy(), u=self.U[r, :c].copy(),
                      w=self.W[r, :c].copy(), **fields)


def run_rows(plants: Sequence[FlexibleJointRobot],
             laws: Sequence[tuple[Controller, SampledLaw, Sequence[int]]], X0: FloatArray,
             times: FloatArray, h: float, o: RunSettings, tab: Tableau,
             t_prepare: float = 0.0, reference: bool = False) -> list[RawRun]:
    """Run B sampled closed loops on the sample grid ``times`` (see the module docstring).

    ``laws`` lists ``(controller, law, rows)``: a sampled law and the rows it drives (each
    row exactly once).  ``X0`` (B, 4n) the initial states, ``h`` the control period [s],
    ``tab`` the Runge–Kutta pair; ``reference`` runs the numpy reference whatever the
    problem.  Returns one raw run per row.
    The controller failing at the first sample, or a disturbance function failing, raises
    (:class:`~fjr_pin.exceptions.UserCodeError`); later failures end their rows.
    """
    with np.errstate(all="ignore"):  # non-finite trial steps are statuses, not warnings
        return _Run(plants, laws, X0, times, h, o, tab, reference).run(t_prepare)


class _Run:
    """The state of one :func:`run_rows` call."""

    def __init__(self, plants: Sequence[FlexibleJointRobot],
                 laws: Sequence[tuple[Controller, SampledLaw, Sequence[int]]],
                 X0: FloatArray, times: FloatArray, h: float, o: RunSettings, tab: Tableau,
                 reference: bool) -> None:
        B, nx = X0.shape
        self.B, self.n, self.o, self.times = B, nx // 4, o, times
        self.stepper = stepper_for(plants, tab, o, h, reference)
        self.stepper.KY[0] = X0
        self.groups = [_Group(c, law, rows, B) for c, law, rows in laws]
        g0 = self.groups[0]
        #: the one law of every row (no positions, no worst case), while every row lives
        self.single = (g0.law if len(self.groups) == 1 and g0.whole and g0.positional is None
                       and not o.worst else None)
        self.alive = np.ones(B, dtype=bool)
        self.U = np.zeros((B, self.n))
        self.U_prev = np.zeros((B, self.n))
        self.WH: FloatArray | None = np.zeros((B, 2 * self.n)) if o.worst else None
        self.rec = _Records(B, self.n, times.size - 1, o.record_every)
        self.status = ["completed"] * B
        self.message = [""] * B
        self.t_fail: list[float | None] = [None] * B
        self.ended: dict[int, tuple[str, str, float, bool]] = {}

    def end(self, r: int, st: str, t: float, applied: bool = True, **kw: Any) -> None:
        """Row ``r`` ends in this interval with status ``st`` at ``t``.

        ``applied``: the row's input of this interval was held; else (its controller
        failed) the row keeps the input of the interval before.
        """
        if r not in self.ended:
            self.ended[r] = ("diverged" if st == "diverged_nonfinite" else st,
                             failure_message(st, t, **kw), t, applied)
            if not applied:
                self.U[r] = self.U_prev[r]

    def w_at(self, t: float, r: int | None = None) -> FloatArray | None:
        """The disturbance of row ``r`` (None: every row) at ``t``, or None without one."""
        o, WH = self.o, self.WH
        held = None if WH is None else (WH if r is None else WH[r])
        if o.dist_fn is None:
            return held
        w: FloatArray = o.scale * np.asarray(o.dist_fn(t), dtype=float)
        return w if held is None else w + held

    def controls(self, k: int, t0: float) -> None:
        """Every group's inputs at sample k (and the held worst case); failures end rows."""
        Y, U = self.stepper.KY[0], self.U
        for g in self.groups:
            if g.rows.size == 0:
                continue
            try:
                Ug = g.inputs(k, Y if g.whole else Y[g.rows])
                if k == 0:
                    Ug = _check_u(Ug, g.rows.size, self.n, t0)
                if g.whole:
                    U[...] = Ug
                else:
                    U[g.rows] = Ug
            except Exception as exc:
                if k == 0:
                    if isinstance(exc, FjrPinError):
                        raise
                    raise user_code_error("controller", t0, Y[g.rows[0]].copy(), exc) from exc
                self.isolate(g, k, t0, exc)
            if self.WH is not None:
                for r in g.rows.tolist():
                    try:
                        self.WH[r] = self.o.scale * np.asarray(
                            g.ctrl.worst_disturbance(t0, Y[r].copy()), dtype=float)
                    except Exception as exc_r:
                        if k == 0:
                            raise user_code_error("controller", t0, Y[r].copy(),
                                                  exc_r) from exc_r
                        self.end(r, "controller_error", t0, False, exc=exc_r)

    def isolate(self, g: _Group, k: int, t0: float, exc: Exception) -> None:
        """The law raised on a group: the rows whose own input cannot be computed end."""
        Y = self.stepper.KY[0]
        if g.rows.size == 1:
            self.end(int(g.rows[0]), "controller_error", t0, False, exc=exc)
            return
        for i, r in enumerate(g.rows.tolist()):
            try:
                self.U[r] = (g.law(k, Y[r:r + 1]) if g.positional is None else g.positional(
                    k, Y[r:r + 1], np.arange(i, i + 1) if g.pos is None else g.pos[i:i + 1]))
            except Exception as exc_r:  # noqa: BLE001 - a result, not a crash
                self.end(r, "controller_error", t0, False, exc=exc_r)

    def check_inputs(self, t0: float) -> None:
        """Clip the inputs; rows with a non-finite input (or worst case) end."""
        U, WH, limit = self.U, self.WH, self.o.limit
        if limit is not None:
            np.minimum(np.maximum(U, -limit, out=U), limit, out=U)
        # one sum tells whether every input is finite (a nan or ±inf makes it non-finite)
        if not math.isfinite(U.sum()) or (WH is not None and not np.isfinite(WH).all()):
            finite = np.isfinite(U).all(axis=1)
            if WH is not None:
                finite &= np.isfinite(WH).all(axis=1)
            for r in np.flatnonzero(~finite & self.alive).tolist():
                self.end(r, "controller_error", t0, False, u=U[r])

    def run(self, t_prepare: float) -> list[RawRun]:
        """The loop over hold intervals.

        ``U`` and ``U_prev`` swap at each sample: ``U`` gets the inputs of this interval,
        ``U_prev`` keeps those of the one before (for the rows whose controller fails).
        """
        perf = time.perf_counter
        o, times, stepper, rec = self.o, self.times, self.stepper, self.rec
        m = o.record_every
        deadline = None if o.wall_limit is None else o.t_start + o.wall_limit
        n_int = times.size - 1
        Y = stepper.KY[0]
        advance = stepper.advance
        plain = o.dist_fn is None and self.WH is None
        checked = o.limit is not None or self.WH is not None  # else only a non-finite U
        t_int0 = perf()
        all_alive = True
        tl = times.tolist()
        TR, XR, UR = rec.T, rec.X, rec.U
        t_ctrl = 0.0
        k = 0
        for k in range(n_int):
            t0, t1 = tl[k], tl[k + 1]
            Yk = Y.copy() if k % m else Y  # the start of an unrecorded interval
            U, self.U_prev = self.U_prev, self.U
            self.U = U
            c0 = perf()
            if k and self.single is not None:  # the usual case: one law over every row
                try:
                    U[...] = self.single(k, Y)
                except Exception as exc:  # noqa: BLE001 - a result, not a crash
                    self.isolate(self.groups[0], k, t0, exc)
            else:
                self.controls(k, t0)
            t_ctrl += perf() - c0
            if checked:  # else a non-finite input ends its row in the interval (BAD_INPUT)
                self.check_inputs(t0)
            if k % m == 0:
                if plain and all_alive:  # the usual case, inlined
                    j = rec.common
                    TR[j] = t0
                    XR[:, j] = Y
                    UR[:, j] = U
                    rec.common = j + 1
                else:
                    rec.sample(t0, Y, self.U, None if plain else self.w_at(t0),
                               None if all_alive else self.alive)
            if self.ended:
                for r in self.ended:
                    stepper.rows[8, r] = 0.0
            if advance(U, self.WH, t0, t1, k == 0, deadline):
                self.collect(k % m == 0)
            if deadline is not None and k + 1 < n_int and perf() > deadline:
                for r in np.flatnonzero(stepper.rows[8]).tolist():
                    self.end(r, "timeout", t1, limit=o.wall_limit)
            if self.ended:
                self.retire(k, t0, t1, Yk)
                all_alive = False
                self.single = None
                if not self.alive.any():
                    break
        timings = {"prepare": t_prepare, "controller": t_ctrl,
                   "integrator": perf() - t_int0 - t_ctrl}
        tk = float(times[k + 1])
        for r in np.flatnonzero(self.alive).tolist():  # the end state, the last input held
            rec.end(r, tk, Y[r], self.U[r], self.w_at(tk, r))
        return [rec.run(r, status=self.status[r], message=self.message[r],
                        t_fail=self.t_fail[r], n_steps=int(stepper.rows[1, r]),
                        n_rejected=int(stepper.rows[2, r]), timings=dict(timings))
                for r in range(self.B)]

    def collect(self, recorded: bool) -> None:
        """The rows the interval ended, with their statuses.

        A row whose input was not finite (:data:`~fjr_pin.sim.engine.steps.BAD_INPUT`) ends
        as its controller's failure: it keeps the input before, also in the sample just
        recorded (``recorded``).
        """
        rows, o = self.stepper.rows, self.o
        for r in np.flatnonzero(rows[3]).tolist():
            code, t = int(rows[3, r]), float(rows[4, r])
            if code == BAD_INPUT:
                self.end(r, "controller_error", t, False, u=self.U[r].copy())
                if recorded:
                    self.rec.U[r, self.rec.common - 1] = self.U_prev[r]
                continue
            st = STATUS[code]
            kw: dict[str, Any] = (
                {"cap": o.steps_cap, "rtol": o.rtol} if st == "max_steps" else
                {"amax": float(rows[5, r]), "thr": o.thr} if st == "diverged" else
                {"limit": o.wall_limit} if code == TIMEOUT else
                {"hs": float(rows[6, r]), "en": float(rows[7, r])})
            self.end(r, st, t, **kw)

    def retire(self, k: int, t0: float, t1: float, Yk: FloatArray) -> None:
        """The rows that ended in interval k: statuses and last records; masked out."""
        m, rec, Y = self.o.record_every, self.rec, self.stepper.KY[0]
        for r, (st, msg, tf, _) in self.ended.items():
            self.status[r], self.message[r], self.t_fail[r] = st, msg, tf
            self.alive[r] = False
            self.stepper.rows[8, r] = 0.0
            if st == "timeout" and tf == t1:  # stopped at the end of a good interval
                rec.end(r, t1, Y[r], self.U[r], self.w_at(t1, r))
            elif k % m:  # failed in interval k: keep its (good) start sample
                rec.end(r, t0, Yk[r], self.U[r], self.w_at(t0, r))
            else:
                rec.end(r, None, Y[r], self.U[r], None)
            self.U[r] = self.U_prev[r] = 0.0
        self.ended.clear()
        for g in self.groups:
            g.drop(self.alive)
