r"""Closed-loop simulation of a flexible-joint plant under a controller.

:func:`simulate` integrates the Spong model of a *plant* (a :class:`FlexibleJointRobot`,
possibly different from the controller's design model, e.g. ``robot.perturbed(0.1)``)

.. math::  \dot x = f(x) + G_u u + G_w(x)\, w,\qquad x = [q, \dot q, \theta, \dot\theta]

in one of two modes.

Sampled control (default, ``control_period = h = 1e-3`` s)
    At every sample ``t_k = k·h`` the controller gives ``u_k = controller.sampled(t_k,
    x_k, h)``; it is clipped to ``±torque_limit`` and held (zero-order hold) on
    ``[t_k, t_{k+1})``.  The last interval is shortened if ``t_final`` is not a multiple
    of ``h``.  ``controller.prepare(sample_times, h)`` is called once before the run.

Continuous control (``control_period=None``)
    ``u(t) = controller(t, x(t))`` is evaluated inside the right-hand side and the ODE
    is integrated by :mod:`scipy.integrate` (``method="DOP853"`` by default; any
    ``solve_ivp`` method name); the state is recorded on a grid of spacing
    ``output_period`` from the dense output.

Integrator of the sampled mode
------------------------------
Inside each hold interval the right-hand side is smooth (u and any held disturbance
are constant), so an embedded Dormand–Prince 5(4) pair (the ``RK45`` tableau of
``solve_ivp``) is run from ``t_k`` to exactly ``t_{k+1}``:

* error estimate ``err = h Σ_i E_i k_i`` (5th minus 4th order solution), weighted RMS
  norm ``‖err / (atol + rtol·max(|x_n|, |x_{n+1}|))‖_rms``; a step is accepted when the
  norm is ≤ 1.  ``rtol``/``atol`` thus bound the *local* error per step, relative to
  the state's size; the global error after T seconds is of the order of the number of
  steps times that bound times the growth of errors along the closed loop (measured in
  ``tests/test_sim.py``: halving the tolerances' exponent shrinks the final-state
  difference to a 1e-12 reference run accordingly).
* step-size controller ``h ← h·min(10, max(0.2, 0.9·err^{-1/5}))``, no growth right
  after a rejection;
* the step is clamped to land on ``t_{k+1}`` (the landing rule
  :data:`~fjr_pin.sim.integrators.LANDING`: a remainder of a little more than one step
  is taken as one step, so no slivers are left); the unclamped step size is carried to
  the next interval;
* FSAL: the last stage of an interval is reused as the first stage of the next one,
  corrected for the jump of the held torque, which enters only θ̈ through J⁻¹ (exact).
  A held link-side disturbance (``"worst_case"``) forces a fresh evaluation instead.

``method="RK4"`` runs the same loop with the classical 4th-order pair (4 evaluations per
step instead of 6, error exponent 1/4; :mod:`fjr_pin.sim.integrators`), ``"DOP853"`` its
own stepper.  The loop works on preallocated buffers holding the augmented state
``[x, 1]``: a stage is ``[x, 1] @ LTa`` — the constant linear part of the Spong model
(:func:`fjr_pin.sim.plant.linear_part`) and, in the last row, the held input
``J⁻¹(u + w_m)`` and ``w_l`` — plus one ``pinocchio.aba`` on a private ``Data`` (no
per-call validation) that turns the τ rows into q̈; it is the same model as
:meth:`FlexibleJointRobot.dynamics` (checked in the tests).  The controller is called
through its :meth:`~fjr_pin.control.Controller.sampled_law` (x*, the hold-rule
feedforward precomputed), the law :func:`fjr_pin.simulate_batch` uses.

Disturbances
------------
``disturbance`` is ``None``, a function ``w(t) -> (2n,)`` [N·m] (``w = [w_l; w_m]``,
evaluated at every integrator stage, so it may vary within a hold interval), or
``"worst_case"``: the controller's :meth:`~fjr_pin.control.Controller.worst_disturbance`
``w*(t_k, x_k)``, **sample-held** like the input (the worst case of a sampled game).
Both are multiplied by ``disturbance_scale``.

Failures are results, not exceptions
------------------------------------
The run stops cleanly and returns ``success=False`` with ``status``

* ``"diverged"``: a non-finite state or ``|x|∞ > divergence_threshold``;
* ``"step_underflow"``: the step size fell below ``1e-12·h`` (``h`` the control period,
  or ``t_final`` in continuous mode);
* ``"max_steps"``: more than ``max_steps`` integrator trial steps (a guard against a
  plant too stiff for an explicit method: the run can never hang);
* ``"timeout"``: ``max_wall_time`` seconds elapsed;
* ``"controller_error"``: the controller raised, or returned a non-finite input, after
  the first sample.

The user's own code failing where no result can be made of it is a
:class:`~fjr_pin.exceptions.UserCodeError` (the original exception as its
``__cause__``, the time and state in its message and attributes): the controller at the
initial state, the controller's precomputation from its reference, and a
``disturbance`` function (at any time: the run up to then is the error's ``result``).

``message`` gives the time and reason and ``t_fail`` the time.  The arrays hold the
recorded samples up to the last good one; ``metrics`` describe that part.  Invalid
arguments raise :class:`~fjr_pin.exceptions.ParameterError` /
:class:`~fjr_pin.exceptions.DimensionError`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller
from fjr_pin.control.sampled import warn_if_undersampled
from fjr_pin.exceptions import DimensionError, FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.folder import describe_controller, describe_reference, describe_robot
from fjr_pin.sim.integrators import (
    LANDING,
    METHODS,
    HoldStep,
    Tableau,
    get_tableau,
    integrate_hold,
    step_factor,
)
from fjr_pin.sim.kernels_n import CompiledInterval
from fjr_pin.sim.laws import law_of
from fjr_pin.sim.metrics import TrackingMetrics, tracking_metrics
from fjr_pin.sim.options import (
    RunSettings,
    SimulationOptions,
    check_run,
    failure_message,
    resolve_options,
    sample_grid,
)
from fjr_pin.sim.plant import Plant as _Plant
from fjr_pin.sim.result import STATUSES, RawRun, SimulationResult, run_result
from fjr_pin.sim.sensors import Sensors, measurement_log
from fjr_pin.sim.usercode import FaultGuard, user_code_error

__all__ = ["SimulationResult", "TrackingMetrics", "simulate", "tracking_metrics", "STATUSES"]


_UNDERFLOW = 1e-12
_DOPRI5 = METHODS["DOPRI5"]


class _FunctionController(Controller):
    """Adapter for a plain function ``u = fn(t, x)``."""

    def __init__(self, fn: Callable[[float, FloatArray], ArrayLike], n: int) -> None:
        self._fn = fn
        self.n_joints = n
        self.name = getattr(fn, "__name__", "function")

    def __call__(self, t: float, x: FloatArray) -> FloatArray:
        return np.asarray(self._fn(t, x), dtype=float)


# ------------------------------------------------------------------------ simulate


class _Stop(Exception):
    """Internal: ends the continuous-mode integration with a status.

    Raised before the first step (the controller at x0, the controller's precomputation
    from its reference), it ends :func:`simulate` with a
    :class:`~fjr_pin.exceptions.UserCodeError`.
    """

    def __init__(self, status: str, message: str, t: float | None, where: str = "controller",
                 x: FloatArray | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.t = t
        self.where = where
        self.x = x


def simulate(
    plant: FlexibleJointRobot,
    controller: Controller | Callable[[float, FloatArray], ArrayLike],
    t_final: float,
    *,
    x0: ArrayLike | None = None,
    options: SimulationOptions | None = None,
    disturbance: Callable[[float], ArrayLike] | str | None = None,
    disturbance_scale: float = 1.0,
    sensors: Sensors | None = None,
    **legacy: Any,
) -> SimulationResult:
    r"""Simulate ``plant`` under ``controller`` on ``[0, t_final]``.

    See the module docstring for the modes, the integrator and the failure statuses.

    Parameters
    ----------
    plant : FlexibleJointRobot
        The "true" robot that is integrated (may differ from the controller's model).
    controller : Controller or callable
        A :class:`~fjr_pin.control.Controller`, or a function ``u = fn(t, x)``.
    t_final : float
        End time [s], > 0.
    x0 : (4n,) array, optional
        Initial plant state; default ``x*(0)`` of a tracking controller.
    options : SimulationOptions, optional
        The control period, torque limit, method, tolerances, recording and limits of the
        run (:class:`~fjr_pin.sim.options.SimulationOptions`; default: its defaults, a
        1 ms zero-order hold).  A controller designed for another control period is
        refused.
    disturbance : None, callable ``w(t) -> (2n,)`` [N·m], or ``"worst_case"``
        Torque disturbance ``[w_l; w_m]``; ``"worst_case"`` is the controller's
        ``worst_disturbance(t_k, x_k)``, sample-held (sampled mode) or continuous.
    disturbance_scale : float
        Factor applied to the disturbance.
    sensors : Sensors, optional
        Output feedback: the controller gets y_k instead of x_k (:mod:`fjr_pin.sim.sensors`).
    **legacy
        The options as keywords (``control_period=5e-3``, ``rtol=1e-6``, …), as in earlier
        releases: they still work, with a ``DeprecationWarning``, and override
        ``options``.

    Returns
    -------
    SimulationResult
    """
    t_start = time.perf_counter()
    if not isinstance(plant, FlexibleJointRobot):
        raise ParameterError(
            f"`plant` must be a FlexibleJointRobot, got {type(plant).__name__}."
        )
    n = plant.n_joints
    if not isinstance(controller, Controller):
        if not callable(controller):
            raise ParameterError(
                f"`controller` must be a Controller or a function u = fn(t, x), got "
                f"{type(controller).__name__}."
            )
        controller = _FunctionController(controller, n)
    fault = FaultGuard(n)
    if callable(disturbance) and not isinstance(disturbance, str):
        disturbance = fault.guard(disturbance)
    run_opts = resolve_options(options, legacy, "simulate")
    method = run_opts.method
    chk = check_run(plant, controller, t_final, run_opts, x0=x0, t_start=t_start,
                    disturbance=disturbance, disturbance_scale=disturbance_scale)
    opts, xinit, h, n_int = chk.options, chk.x0, chk.h, chk.n_int
    tab = _DOPRI5 if h is None or method in (None, "DOPRI5", "RK45") else get_tableau(method)
    ivp = "RK45" if method == "DOPRI5" else (method or "DOP853")
    if h is not None:
        warn_if_undersampled(plant, xinit, h)
    rhs = _Plant(plant)

    log = measurement_log(sensors, controller, n, h)
    fault.running = True
    try:
        with np.errstate(all="ignore"):
            if h is not None:
                run = _run_sampled(rhs, log.wrap(controller), xinit, h, n_int, opts, tab)
            else:
                run = _run_continuous(rhs, controller, xinit, chk.output_period, n_int, opts,
                                      ivp)
    except _Stop as stop:  # the user's code failed before the first step
        cause = stop.__cause__ if stop.__cause__ is not None else stop
        raise user_code_error(stop.where, stop.t, stop.x, cause) from cause

    result = run_result(
        run, controller, h, t_start, limit=opts.limit, **log.result_fields(run.t, run.x),
        robot=describe_robot(getattr(controller, "robot", None) or plant),
        controller=describe_controller(controller),
        reference=describe_reference(getattr(controller, "reference", None)),
        options=run_opts.to_dict(),
    )
    if fault.exc is not None:  # the disturbance function raised during the run
        x_last = result.x[-1] if len(result.x) else xinit
        raise user_code_error("disturbance", fault.t, x_last, fault.exc,
                              result) from fault.exc
    return result


def _finite(u: FloatArray, w: FloatArray | None) -> bool:
    """Whether the input ``u`` and the held disturbance ``w`` (or None) are finite."""
    return bool(np.isfinite(u).all()) and (w is None or bool(np.isfinite(w).all()))


def _check_u(u: Any, n: int, where: str) -> FloatArray:
    arr = np.asarray(u, dtype=float)
    if arr.shape == (1, n):  # a sampled law's batch of one
        arr = arr[0]
    if arr.shape != (n,):
        raise DimensionError(f"the controller returned shape {arr.shape} {where}; expected ({n},).")
    return arr


def _run_sampled(  # noqa: C901 - the hold-interval loop, to be split into the engine
    plant: _Plant, ctrl: Controller, x0: FloatArray, h: float, n_int: int, o: RunSettings,
    tab: Tableau = _DOPRI5,
) -> RawRun:
    """Run the zero-order-hold loop with an embedded Runge–Kutta pair.

    A pair with one error estimate (DOPRI5, RK4) runs inlined on the augmented state
    ``[x, 1]``: each stage is ``[x, 1] @ LTa`` (the linear part and the held input, one
    product) and one ``pinocchio.aba`` for q̈, on preallocated buffers; DOP853 runs
    through :func:`~fjr_pin.sim.integrators.integrate_hold`.  The controller is its
    :meth:`~fjr_pin.control.Controller.sampled_law` (x* and the held feedforward
    precomputed), called on the (1, 4n) state.
    """
    n, nx = plant.n, 4 * plant.n
    n2, n3 = 2 * n, 3 * n
    perf = time.perf_counter
    times, periods = sample_grid(o.tf, h)
    t_prep = perf()
    try:
        law = law_of(ctrl, times[:-1].copy(), periods)
    except Exception as exc:
        if isinstance(exc, FjrPinError):
            raise
        raise _Stop("controller_error", str(exc), None, "reference") from exc
    timings = {"prepare": perf() - t_prep, "controller": 0.0, "integrator": 0.0}

    m = o.record_every
    R = n_int // m + 2
    T = np.empty(R)
    X = np.empty((R, nx))
    U = np.empty((R, n))
    W = np.zeros((R, 2 * n))
    n_rec = 0

    model, data, aba = plant.model, plant.data, pin.aba
    LTa, set_bias = plant.LTa, plant.bias
    brow_m = LTa[nx, n3:]                  # J⁻¹(u + w_m) of the bias row
    Jinv = plant.Jinv
    rtol, atol, thr, hmax = o.rtol, o.atol, o.thr, o.hmax
    limit, dist_fn, scale, worst = o.limit, o.dist_fn, o.scale, o.worst
    nlimit = None if limit is None else -limit
    wall_limit, t_start, steps_cap = o.wall_limit, o.t_start, o.steps_cap
    hmin = _UNDERFLOW * h
    thr2 = thr * thr
    inline = tab.e3 is None
    S = tab.stages + 1                     # evaluations of a step, the FSAL one included
    Cc = tab.c
    expo = -1.0 / (tab.error_order + 1)
    # KY = [y, k_1 … k_S] on [x, 1] (the k's end in 0); ABIG rows: [1, a_i], [1, b], e
    nxa = nx + 1
    KY = np.zeros((S + 1, nxa))
    KY[0, nx] = 1.0
    ABIG = tab.coefficient_table()
    COEF = np.empty_like(ABIG)
    h_coef = math.nan
    ytmp = np.empty(nxa)
    ynew = np.empty(nxa)
    err = np.empty(nxa)
    sc = np.empty(nxa)
    ay = np.empty(nxa)                     # |y| and |y_new|, swapped on acceptance
    an = np.empty(nxa)
    ay_x, an_x = ay[:nx], an[:nx]
    rt = np.append(np.broadcast_to(rtol, nx), 1.0)   # per entry: vector ops are faster
    at = np.append(np.broadcast_to(atol, nx), 1.0)
    # views made once: the stage rows [1, hh·a_i] on KY[: i + 2], the solution and error rows
    c_st = [COEF[i, : i + 2] for i in range(S - 2)]
    k_st = [KY[: i + 2] for i in range(S - 2)]
    c_sol, k_sol, c_err, k_err = COEF[S - 2, :S], KY[:S], COEF[S - 1, 1:], KY[1:]
    kout = [KY[j, :nx] for j in range(S + 1)]
    ktau = [KY[j, n:n2] for j in range(S + 1)]
    q_tmp, v_tmp, q_new, v_new = ytmp[:n], ytmp[n:n2], ynew[:n], ynew[n:n2]
    max_reduce = np.maximum.reduce
    qv_y = (KY[0, :n], KY[0, n:n2])
    y_x = KY[0, :nx]                       # the state (a view)
    kf = KY[1, n3:nx]                      # θ̈ of the reused first stage
    Y2 = KY[0:1, :nx]                      # the state as a batch of one, for the law
    KY[0, :nx] = x0
    np.abs(KY[0], out=ay)
    u = u_prev = np.zeros(n)
    wh: FloatArray | None = None
    have_k0 = False
    hs = min(h, hmax)
    fast: CompiledInterval | None = None  # made after the first input (kernels_n.MIN_WORK)
    n_steps = n_rej = trials = 0
    status, message, t_fail = "completed", "", None
    t_ctrl = 0.0
    t_int0 = perf()

    def w_at(t: float, held: FloatArray | None) -> FloatArray | None:
        if dist_fn is None:
            return held
        wt: FloatArray = scale * np.asarray(dist_fn(t), dtype=float)
        return wt if held is None else wt + held

    def record(t: float, yy: FloatArray, uu: FloatArray, ww: FloatArray | None) -> None:
        nonlocal n_rec
        T[n_rec] = t
        X[n_rec] = yy
        U[n_rec] = uu
        if ww is not None:
            W[n_rec] = ww
        n_rec += 1

    k = 0
    y_k = x0
    for k in range(n_int):  # noqa: B007 - k is used after the loop
        t0 = float(times[k])
        t1 = float(times[k + 1])
        if k % m:
            y_k = y_x.copy()  # the start of an unrecorded interval, kept for a failure
        # ---- controller: u_k (and the held worst-case disturbance)
        c0 = perf()
        try:
            u = law(k, Y2)
            if k == 0:
                u = _check_u(u, n, f"at t = {t0}")
            elif u.ndim != 1:
                u = u.reshape(n)
            if nlimit is not None and limit is not None:
                u = np.minimum(np.maximum(u, nlimit), limit)
            if worst:
                wh = scale * np.asarray(ctrl.worst_disturbance(t0, y_x.copy()), dtype=float)
        except Exception as exc:
            if k == 0:
                if isinstance(exc, FjrPinError):
                    raise
                raise _Stop("controller_error", str(exc), t0, "controller", y_x.copy()) from exc
            status, t_fail = "controller_error", t0
            message = failure_message(status, t0, exc=exc)
            break
        t_ctrl += perf() - c0
        # a non-finite u makes the first trial step non-finite: it is caught there (inline
        # loop, below) instead of being checked here on every interval
        if (not inline or k == 0 or wh is not None) and not _finite(u, wh):
            status, t_fail = "controller_error", t0
            message = failure_message(status, t0, u=u)
            break
        if k == 0:  # the compiled interval (multi-joint, no disturbance function) or None
            fast = CompiledInterval.make(plant, KY, LTa[nx], ABIG, inline, dist_fn is None and
                                         not worst, n_int, (hmax, hmin, thr, steps_cap, expo),
                                         rtol, atol, hs)
        if k % m == 0:
            if wh is None and dist_fn is None:  # the usual case, inlined
                T[n_rec] = t0
                X[n_rec] = y_x
                U[n_rec] = u
                n_rec += 1
            else:
                record(t0, y_x, u, w_at(t0, wh))
        # ---- first stage: FSAL, corrected for the torque jump (u enters θ̈ as J⁻¹u)
        if have_k0 and fast is not None:
            pass  # the compiled interval moves k_1 and the bias row to the new input
        elif have_k0 and not worst:
            kf -= brow_m
            if dist_fn is None:
                np.multiply(u, Jinv, out=brow_m)
            else:
                set_bias(u, w_at(t0, wh))
            kf += brow_m
        else:
            set_bias(u, wh if dist_fn is None else w_at(t0, wh))
            np.matmul(KY[0], LTa, out=kout[1])
            ktau[1][:] = aba(model, data, qv_y[0], qv_y[1], ktau[1])
        u_k_prev, u_prev = u_prev, u
        if not inline:
            hold, status, message = _hold_with(tab, plant.rhs, u, wh, w_at if dist_fn else None,
                                               t0, t1, y_x.copy(), kout[1].copy(), hs, o,
                                               steps_cap - trials)
            n_steps, n_rej = n_steps + hold.steps, n_rej + hold.rejected
            trials += hold.steps + hold.rejected
            y_x[:] = hold.y
            kout[1][:] = hold.f
            hs = hold.h_next
            t_fail = None if status == "completed" else hold.t
        # ---- adaptive steps from t0 to exactly t1 (pairs with one error estimate)
        if fast is not None and (code := fast(u, t0, t1)):
            status, t_fail, kw = fast.failure(code)
            if status == "controller_error":  # as the numpy loop's check below
                kw = {"u": u}
                n_rec -= k % m == 0
                u_prev = u_k_prev
            message = failure_message(status, t_fail, **kw)
            status = "diverged" if status == "diverged_nonfinite" else status
        t = t0
        rejected = False
        while inline and fast is None:
            if trials >= steps_cap:
                status, t_fail = "max_steps", t
                message = failure_message(status, t, cap=steps_cap, rtol=rtol)
                break
            if t + LANDING * hs >= t1:
                hh = t1 - t
                last = True
            else:
                hh = hs
                last = False
            if hh != h_coef:
                # rows i: [1, hh·a_i] applied to [y, k_1 … k_S]; last row: hh·E
                np.multiply(ABIG, hh, out=COEF)
                COEF[: S - 1, 0] = 1.0
                h_coef = hh
            for i in range(S - 2):
                np.dot(c_st[i], k_st[i], out=ytmp)
                if dist_fn is not None:
                    set_bias(u, w_at(t + Cc[i + 1] * hh, wh))
                np.dot(ytmp, LTa, out=kout[i + 2])
                tq = ktau[i + 2]
                tq[:] = aba(model, data, q_tmp, v_tmp, tq)
            np.dot(c_sol, k_sol, out=ynew)
            if dist_fn is not None:
                set_bias(u, w_at(t + hh, wh))
            np.dot(ynew, LTa, out=kout[S])
            tq = ktau[S]
            tq[:] = aba(model, data, q_new, v_new, tq)
            np.dot(c_err, k_err, out=err)
            np.abs(ynew, out=an)
            np.maximum(ay, an, out=sc)
            sc *= rt
            sc += at
            err /= sc
            en = math.sqrt(float(np.dot(err, err)) / nx)
            trials += 1
            if en <= 1.0:
                n_steps += 1
                h_next = min(hh * step_factor(en, expo, rejected), hmax)
                KY[0] = ynew
                KY[1] = KY[S]
                ay, an, ay_x, an_x = an, ay, an_x, ay_x
                # |y|∞ ≤ thr: Σ y² ≤ thr² is enough (one dot); else the exact max (nan: fails)
                if not float(np.dot(ay, ay)) <= thr2 and not float(max_reduce(ay_x)) <= thr:
                    amax = float(max_reduce(ay_x))
                    t_fail = t1 if last else t + hh
                    status = "diverged"
                    message = failure_message(status, t_fail, amax=amax, thr=thr)
                    break
                if last:
                    # carry the unclamped step size to the next interval
                    hs = min(max(hs, h_next), hmax) if hh < hs else h_next
                    break
                t += hh
                hs = h_next
                rejected = False
            else:
                finite = math.isfinite(en)
                if not finite and t == t0 and not _finite(u, wh):
                    # the held input itself is not finite: end as the controller's failure,
                    # with the interval's start sample unrecorded (as if checked up front)
                    status, t_fail = "controller_error", t0
                    message = failure_message(status, t0, u=u)
                    if k % m == 0:
                        n_rec -= 1
                    u_prev = u_k_prev
                    break
                n_rej += 1
                rejected = True
                hs = hh * step_factor(en, expo)
                if hs < hmin:
                    t_fail = t
                    status = "step_underflow" if finite else "diverged"
                    message = failure_message(status if finite else "diverged_nonfinite", t,
                                              hs=hs, en=en)
                    break
            if wall_limit is not None and (trials & 63) == 0 and perf() - t_start > wall_limit:
                status, t_fail = "timeout", t
                message = failure_message(status, t, limit=wall_limit)
                break
        if status != "completed":
            break
        have_k0 = True
        if wall_limit is not None and perf() - t_start > wall_limit and k + 1 < n_int:
            status, t_fail = "timeout", t1
            message = failure_message(status, t1, limit=wall_limit)
            break
    if fast is not None:
        n_steps, n_rej, trials = fast.counts()
    timings["integrator"] = perf() - t_int0 - t_ctrl
    timings["controller"] = t_ctrl
    if status == "completed" or (status == "timeout" and t_fail == float(times[k + 1])):
        # end state (input: the last held one repeats)
        tk = float(times[k + 1])
        record(tk, y_x, u_prev, w_at(tk, wh))
    elif n_rec == 0 or T[n_rec - 1] != float(times[k]):
        # failure in interval k: keep its (good) start sample if it fell between records
        tk = float(times[k])
        record(tk, y_k if k % m else y_x, u if status != "controller_error" else u_prev,
               w_at(tk, wh))
    return RawRun(
        t=T[:n_rec].copy(), x=X[:n_rec].copy(), u=U[:n_rec].copy(),
        w=W[:n_rec].copy(), status=status, message=message, t_fail=t_fail,
        n_steps=n_steps, n_rejected=n_rej, timings=timings,
    )


def _hold_with(
    tab: Tableau, rhs: Callable[[FloatArray, FloatArray, FloatArray | None, FloatArray], None],
    u: FloatArray, wh: FloatArray | None, w_at: Callable[[float, FloatArray | None],
                                                       FloatArray | None] | None,
    t0: float, t1: float, y: FloatArray, f0: FloatArray, hs: float, o: RunSettings, budget: int,
) -> tuple[HoldStep, str, str]:
    """Integrate one hold interval.

    One hold interval with :func:`~fjr_pin.sim.integrators.integrate_hold`; the status
    and message in :func:`simulate`'s terms.
    """

    def f(t: float, yy: FloatArray, out: FloatArray) -> None:
        rhs(yy, u, wh if w_at is None else w_at(t, wh), out)

    r = integrate_hold(tab, f, t0, t1, y, f0, hs, rtol=o.rtol, atol=o.atol, hmax=o.hmax,
                       hmin=_UNDERFLOW * (t1 - t0), threshold=o.thr, max_trials=budget)
    why = {"ok": "", "max_steps": "max_steps integrator steps used up",
           "diverged": f"|x|∞ > divergence_threshold = {o.thr:g} (or non-finite)",
           "step_underflow": f"the step fell to {r.h_next:.3g} s < 1e-12·h: too stiff"}
    status = "completed" if r.status == "ok" else r.status
    return r, status, (f"{r.status} at t = {r.t:.6g} s: {why[r.status]}" if why[r.status] else "")


def _run_continuous(
    plant: _Plant, ctrl: Controller, x0: FloatArray, dt: float, n_int: int, o: RunSettings,
    method: str,
) -> RawRun:
    """Continuous control inside the ODE, scipy's adaptive solver, dense output on a grid."""
    from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, OdeSolution, Radau

    METHODS: dict[str, Any] = {
        "RK45": RK45, "RK23": RK23, "DOP853": DOP853, "Radau": Radau, "BDF": BDF, "LSODA": LSODA,
    }

    if method not in METHODS:
        raise ParameterError(
            f"`method` must be one of {', '.join(METHODS)} (solve_ivp methods), got {method!r}."
        )
    n, nx = plant.n, 4 * plant.n
    perf = time.perf_counter
    grid = np.arange(n_int + 1, dtype=float) * dt
    grid[-1] = o.tf
    grid = grid[:: o.record_every] if n_int % o.record_every == 0 else np.append(
        grid[:: o.record_every], o.tf
    )
    t_prep = perf()
    try:
        ctrl.prepare(grid.copy(), None)
    except Exception as exc:
        if isinstance(exc, FjrPinError):
            raise
        raise _Stop("controller_error", str(exc), None, "reference") from exc
    timings = {"prepare": perf() - t_prep, "controller": 0.0, "integrator": 0.0}
    limit, dist_fn, scale, worst = o.limit, o.dist_fn, o.scale, o.worst
    clock = {"ctrl": 0.0, "calls": 0}

    def control(t: float, y: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        c0 = perf()
        try:
            u = np.asarray(ctrl(t, y), dtype=float)
            w = scale * np.asarray(ctrl.worst_disturbance(t, y), dtype=float) if worst else None
        except Exception as exc:
            raise _Stop(
                "controller_error",
                f"the controller failed at t = {t:.6g} s: {type(exc).__name__}: {exc}", t,
            ) from exc
        clock["ctrl"] += perf() - c0
        if u.shape != (n,):
            raise DimensionError(f"the controller returned shape {u.shape}; expected ({n},).")
        if limit is not None:
            u = np.clip(u, -limit, limit)
        if dist_fn is not None:
            wt = scale * np.asarray(dist_fn(t), dtype=float)
            w = wt if w is None else w + wt
        return u, w

    def fun(t: float, y: FloatArray) -> FloatArray:
        u, w = control(t, y)
        out = np.empty(nx)
        plant.rhs(y, u, w, out)
        return out

    # the first evaluation (inside the solver's constructor) is at the validated x0:
    # exceptions there are set-up errors and propagate.
    try:
        u0, _ = control(0.0, x0)
    except _Stop as stop:
        stop.x = x0
        raise
    t0_int = perf()
    solver = METHODS[method](
        fun, 0.0, x0, o.tf, rtol=o.rtol, atol=o.atol, max_step=o.hmax,
        first_step=None,
    )
    ts = [0.0]
    interps = []
    status, message, t_fail = "completed", "", None
    n_steps = 0
    hmin = _UNDERFLOW * o.tf
    while solver.status == "running":
        t_prev = solver.t
        try:
            msg = solver.step()
        except _Stop as stop:
            status, message, t_fail = stop.status, stop.message, t_prev
            break
        if solver.status == "failed":
            status, t_fail = "step_underflow", t_prev
            message = f"the integrator failed at t = {t_prev:.6g} s: {msg}"
            break
        n_steps += 1
        y = solver.y
        amax = float(np.max(np.abs(y)))
        if not amax <= o.thr:
            status, t_fail = "diverged", float(solver.t)
            message = (
                f"the state diverged at t = {solver.t:.6g} s: |x|∞ = {amax:.3g} > "
                f"divergence_threshold = {o.thr:g}"
            )
            break
        ts.append(float(solver.t))
        interps.append(solver.dense_output())
        if solver.status == "running" and (solver.t - t_prev) < hmin:
            status, t_fail = "step_underflow", float(solver.t)
            message = f"the step size fell below 1e-12·t_final at t = {solver.t:.6g} s"
            break
        if n_steps >= o.steps_cap:
            status, t_fail = "max_steps", float(solver.t)
            message = (
                f"more than max_steps = {o.steps_cap} integrator steps at t = {solver.t:.6g} s"
            )
            break
        if o.wall_limit is not None and perf() - o.t_start > o.wall_limit:
            status, t_fail = "timeout", float(solver.t)
            message = f"max_wall_time = {o.wall_limit:g} s elapsed at t = {solver.t:.6g} s"
            break
    timings["integrator"] = perf() - t0_int - clock["ctrl"]
    timings["controller"] = clock["ctrl"]
    t_end = ts[-1]
    keep = grid[grid <= t_end + 1e-12 * max(1.0, t_end)]
    if interps:
        sol = OdeSolution(np.asarray(ts), interps)
        X = np.atleast_2d(sol(np.minimum(keep, t_end)).T)
    else:
        keep = grid[:1]
        X = x0[None, :].copy()
    U = np.empty((keep.size, n))
    W = np.zeros((keep.size, 2 * n))
    c0 = perf()
    for i, ti in enumerate(keep):
        try:
            ui, wi = control(float(ti), X[i])
        except _Stop:
            U[i:] = np.nan
            break
        U[i] = ui
        if wi is not None:
            W[i] = wi
    timings["record"] = perf() - c0
    del u0
    return RawRun(
        t=keep.copy(), x=X, u=U, w=W, status=status, message=message, t_fail=t_fail,
        n_steps=n_steps, n_rejected=0, timings=timings,
    )
