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
are constant), so an embedded Runge–Kutta pair is run from ``t_k`` to exactly ``t_{k+1}``
by the engine (:mod:`fjr_pin.sim.engine`, the one loop over hold intervals, with B = 1):
``method="DOPRI5"`` (default; Dormand–Prince 5(4), 6 new evaluations per step),
``"RK4"`` (4) or ``"DOP853"`` (12) (:mod:`fjr_pin.sim.integrators`).

* error estimate ``err = h Σ_i E_i k_i``, weighted RMS norm ``‖err / (atol + rtol·max(|x_n|,
  |x_{n+1}|))‖_rms``; a step is accepted when the norm is ≤ 1.  ``rtol``/``atol`` thus
  bound the *local* error per step, relative to the state's size;
* the step rule, the landing on ``t_{k+1}`` and the end codes of
  :mod:`fjr_pin.sim.engine.steps` (the unclamped step size is carried to the next
  interval);
* FSAL: the last stage of an interval is reused as the first stage of the next one,
  corrected for the jump of the held torque, which enters only θ̈ through J⁻¹ (exact).
  A held link-side disturbance (``"worst_case"``) forces a fresh evaluation instead.

DOPRI5 and RK4 without a disturbance function run in the engine's compiled interval (the
one-joint closed form or a compiled articulated-body algorithm); DOP853, disturbance
functions and the worst case run in its numpy reference with ``pinocchio.aba``; which one
runs depends on the problem only.  The controller is called through its
:meth:`~fjr_pin.control.Controller.sampled_law` (x*, the hold-rule feedforward
precomputed), the law :func:`fjr_pin.simulate_batch` uses.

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

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller
from fjr_pin.control.sampled import warn_if_undersampled
from fjr_pin.exceptions import DimensionError, FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.sim.engine import run_rows
from fjr_pin.sim.engine.steps import UNDERFLOW_FRACTION
from fjr_pin.sim.folder import describe_controller, describe_reference, describe_robot
from fjr_pin.sim.integrators import METHODS, Tableau, sampled_method
from fjr_pin.sim.laws import law_of
from fjr_pin.sim.metrics import TrackingMetrics, tracking_metrics
from fjr_pin.sim.options import (
    RunSettings,
    SimulationOptions,
    check_run,
    resolve_options,
    sample_grid,
)
from fjr_pin.sim.plant import Plant as _Plant
from fjr_pin.sim.result import STATUSES, RawRun, SimulationResult, run_result
from fjr_pin.sim.sensors import Sensors, measurement_log
from fjr_pin.sim.usercode import FaultGuard, user_code_error

__all__ = ["SimulationResult", "TrackingMetrics", "simulate", "tracking_metrics", "STATUSES"]


_UNDERFLOW = UNDERFLOW_FRACTION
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
    tab = _DOPRI5 if h is None else sampled_method(method)
    ivp = "RK45" if method == "DOPRI5" else (method or "DOP853")
    if h is not None:
        warn_if_undersampled(plant, xinit, h)
    log = measurement_log(sensors, controller, n, h)
    fault.running = True
    try:
        with np.errstate(all="ignore"):
            if h is not None:
                run = _run_sampled(plant, log.wrap(controller), xinit, h, opts, tab)
            else:
                run = _run_continuous(_Plant(plant), controller, xinit, chk.output_period,
                                      n_int, opts, ivp)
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


def _run_sampled(plant: FlexibleJointRobot, ctrl: Controller, x0: FloatArray, h: float,
                 o: RunSettings, tab: Tableau) -> RawRun:
    """Run the zero-order-hold loop: the engine's :func:`~fjr_pin.sim.engine.run_rows`, B = 1.

    The controller is its sampled law (:func:`~fjr_pin.sim.laws.law_of`: x* and the held
    feedforward precomputed), called on the (1, 4n) state.
    """
    times, periods = sample_grid(o.tf, h)
    t_prep = time.perf_counter()
    try:
        law = law_of(ctrl, times[:-1].copy(), periods)
    except Exception as exc:
        if isinstance(exc, FjrPinError):
            raise
        raise _Stop("controller_error", str(exc), None, "reference") from exc
    t_prep = time.perf_counter() - t_prep
    return run_rows([plant], [(ctrl, law, [0])], x0[None, :].copy(), times, h, o, tab,
                    t_prep)[0]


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
