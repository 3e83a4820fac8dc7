"""The options of a closed-loop run, :class:`SimulationOptions`, and their checks.

:class:`SimulationOptions` holds what every loop (:func:`~fjr_pin.sim.simulate`,
:func:`~fjr_pin.sim.simulate_batch`, :func:`~fjr_pin.sim.monte_carlo`, the
region-of-attraction searches) is run with: the control period, the torque limit, the
integration method and tolerances, the recording, and the time, step and memory limits.
It is checked once, when it is made; :func:`check_run` adds the checks that need the plant
(per-joint and per-state lengths) and the controller (its design period), and is shared by
every loop.  :func:`resolve_options` turns the keywords of earlier releases
(``simulate(..., control_period=5e-3)``) into options, with a ``DeprecationWarning``.
:func:`failure_message` words the failure statuses.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._memory import check_run_size
from fjr_pin._validation import (
    TORQUE_LIMIT_RANGE,
    FloatArray,
    as_count,
    as_real,
    as_real_array,
    as_vector,
    per_joint,
)
from fjr_pin._validation import positive_number as _positive
from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.exceptions import ArgumentError, DimensionError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["RUN_KEYWORDS", "SimulationOptions", "call_keywords", "resolve_options",
           "split_keywords"]


def _scalar_or_tuple(value: Any, name: str, unit: str, *, positive: bool,
                     allow_inf: bool = False) -> float | tuple[float, ...]:
    """A number or a tuple of numbers (checked for sign and finiteness, not length)."""
    arr = as_real_array(value, name)
    if arr.ndim > 1 or arr.size == 0:
        raise DimensionError(f"`{name}` must be a number or a list of numbers{unit}, got "
                             f"{value!r}.")
    bad = np.isnan(arr) | (arr <= 0 if positive else arr < 0)
    if not allow_inf:
        bad |= ~np.isfinite(arr)
    if np.any(bad):
        rule = "> 0" if positive else ">= 0"
        raise ParameterError(f"`{name}` must hold {'' if allow_inf else 'finite '}numbers "
                             f"{rule}{unit}, got {value!r}.")
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


@dataclass(frozen=True)
class SimulationOptions:
    """How a closed loop is run: one object for every simulation loop.

    Checked once when made (a wrong value raises :class:`~fjr_pin.exceptions.ParameterError`
    naming the field); the lengths that depend on the robot (``torque_limit`` per joint,
    ``atol`` per state) are checked when the run starts.  ``str(options)`` prints the
    table, :meth:`to_dict` is what ``run.json`` records, :meth:`replace` makes a changed
    copy, :meth:`from_mapping` reads a TOML ``[simulation]`` table.

    Attributes
    ----------
    control_period : float or None
        Zero-order-hold period h [s] (default 1 ms); ``None``: continuous control.  A
        controller designed and checked for another period (``controller.control_period``)
        is refused.
    torque_limit : float or tuple of float, optional
        Symmetric saturation ``|u_j| ≤ limit_j`` [N·m] (one value, or one per joint;
        ``inf``: none).
    method : str, optional
        Sampled mode: ``"DOPRI5"`` (default), ``"RK4"`` or ``"DOP853"``; continuous mode:
        a ``solve_ivp`` method (default ``"DOP853"``).
    rtol, atol : float (atol: or one per state)
        Local error tolerances of the integrator (rtol > 0, atol ≥ 0).
    max_step : float, optional
        Largest integrator step [s].
    divergence_threshold : float
        ``|x|∞`` above which a run counts as diverged.
    record_every : int
        Record every ``record_every``-th sample (sampled mode) or output point.
    output_period : float
        Recording grid [s] of the continuous mode.
    max_wall_time : float, optional
        Stop with ``status="timeout"`` after this many seconds (for a batch: the batch's).
    max_steps : int, optional
        Bound on integrator trial steps per run (default ``100·(intervals) + 10⁵``).
    memory_limit : int, optional
        Byte budget of a run's records, sized before it starts.
    """

    control_period: float | None = 1e-3
    torque_limit: float | tuple[float, ...] | None = None
    method: str | None = None
    rtol: float = 1e-8
    atol: float | tuple[float, ...] = 1e-10
    max_step: float | None = None
    divergence_threshold: float = 1e3
    record_every: int = 1
    output_period: float = 1e-3
    max_wall_time: float | None = None
    max_steps: int | None = None
    memory_limit: int | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("control_period", _optional_positive(self.control_period, "control_period",
                                                 " [s] (or None)"))
        if self.torque_limit is not None:
            put("torque_limit", _scalar_or_tuple(self.torque_limit, "torque_limit", " [N·m]",
                                                 positive=True, allow_inf=True))
        if self.method is not None and not isinstance(self.method, str):
            raise ParameterError(f"`method` must be a method name such as 'DOPRI5', 'RK4' or "
                                 f"'DOP853' (or None), got {self.method!r}.")
        put("rtol", _positive(self.rtol, "rtol"))
        put("atol", _scalar_or_tuple(self.atol, "atol", "", positive=False))
        put("max_step", _optional_positive(self.max_step, "max_step", " [s]"))
        put("divergence_threshold", _positive(self.divergence_threshold,
                                              "divergence_threshold"))
        put("record_every", as_count(self.record_every, "record_every"))
        put("output_period", _positive(self.output_period, "output_period", " [s]"))
        put("max_wall_time", _optional_positive(self.max_wall_time, "max_wall_time", " [s]"))
        if self.max_steps is not None:
            put("max_steps", as_count(self.max_steps, "max_steps"))
        if self.memory_limit is not None:
            put("memory_limit", as_count(self.memory_limit, "memory_limit", hint=" [bytes]"))

    def replace(self, **changes: Any) -> SimulationOptions:
        """A copy with ``changes`` (checked like a new one)."""
        unknown = sorted(set(changes) - set(FIELDS))
        if unknown:
            raise ArgumentError(f"SimulationOptions has no field(s) {unknown}; its fields "
                                f"are {', '.join(FIELDS)}.")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON-able values (tuples as lists, inf as "inf")."""
        def plain(v: Any) -> Any:
            if isinstance(v, tuple):
                return [plain(x) for x in v]
            if isinstance(v, float) and math.isinf(v):
                return "inf"
            return v

        return {f: plain(getattr(self, f)) for f in FIELDS}

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: str = "options"
                     ) -> SimulationOptions:
        """Options from a mapping of field names (a TOML ``[simulation]`` table's keys)."""
        unknown = sorted(set(table) - set(FIELDS))
        if unknown:
            raise ArgumentError(f"{where}: unknown simulation option(s) {unknown}; the "
                                f"options are {', '.join(FIELDS)}.")
        return cls(**dict(table))

    def __str__(self) -> str:
        width = max(len(f) for f in FIELDS)
        return "\n".join(f"{f:<{width}}  {getattr(self, f)!r}" for f in FIELDS)


#: The fields of :class:`SimulationOptions`, in order.
FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SimulationOptions))


#: The keywords of :func:`~fjr_pin.sim.simulate` that are not options (nor ``x0``).
RUN_KEYWORDS = ("disturbance", "disturbance_scale", "sensors")


def call_keywords(kw: Mapping[str, Any], options: SimulationOptions | None = None
                  ) -> dict[str, Any]:
    """simulate()'s keywords from a mapping that holds option fields (no warning).

    The fields of :class:`SimulationOptions` in ``kw`` go into ``options=`` (on top of
    ``options`` or ``kw["options"]``); the other keys are kept as they are.  For library
    code that carries its runs' settings as one mapping.
    """
    rest = {k: v for k, v in kw.items() if k not in FIELDS and k != "options"}
    base = kw.get("options", options)
    fields = {k: v for k, v in kw.items() if k in FIELDS}
    opts = base if base is not None else SimulationOptions()
    return {**rest, "options": opts.replace(**fields) if fields else opts}


def split_keywords(kw: Mapping[str, Any], options: SimulationOptions | None, caller: str,
                   ) -> tuple[SimulationOptions, dict[str, Any]]:
    """``(options, other keywords)`` of the ``**simulate_options`` of ``caller``.

    Option fields among ``kw`` are the keywords of earlier releases
    (:func:`resolve_options`: a ``DeprecationWarning``); the others must be
    :data:`RUN_KEYWORDS`, or they are refused with the closest valid name.
    """
    import difflib

    rest = {k: v for k, v in kw.items() if k not in FIELDS}
    unknown = sorted(k for k in rest if k not in RUN_KEYWORDS)
    if unknown:
        valid = [*FIELDS, *RUN_KEYWORDS]
        hints = [f"'{k}'" + (f" (did you mean '{m[0]}'?)" if (m := difflib.get_close_matches(
            k, valid, 1)) else "") for k in unknown]
        raise ArgumentError(f"{caller}() got unexpected simulate option(s) "
                            f"{', '.join(hints)}; valid options are those of "
                            f"fp.SimulationOptions and {', '.join(RUN_KEYWORDS)}.")
    legacy = {k: v for k, v in kw.items() if k in FIELDS}
    return resolve_options(options, legacy, caller, stacklevel=4), rest


def resolve_options(options: SimulationOptions | None, legacy: Mapping[str, Any],
                    caller: str, *, stacklevel: int = 3) -> SimulationOptions:
    """``options`` (default :class:`SimulationOptions`) with the keywords of earlier releases.

    ``legacy`` holds keywords named like the fields (``control_period=5e-3``); they still
    work, with a ``DeprecationWarning`` that shows the new call, and override ``options``.
    Any other keyword is refused naming ``caller``.
    """
    if options is not None and not isinstance(options, SimulationOptions):
        raise ParameterError(f"`options` must be an fp.SimulationOptions, got "
                             f"{type(options).__name__}; e.g. "
                             f"options=fp.SimulationOptions(control_period=1e-3).")
    base = SimulationOptions() if options is None else options
    if not legacy:
        return base
    unknown = sorted(set(legacy) - set(FIELDS))
    if unknown:
        raise ArgumentError(f"{caller}() got unexpected keyword argument(s) {unknown}; the "
                            f"simulation options are those of fp.SimulationOptions: "
                            f"{', '.join(FIELDS)}.")
    given = ", ".join(f"{k}={v!r}" for k, v in legacy.items())
    warnings.warn(f"{caller}({given}) is deprecated; pass options=fp.SimulationOptions("
                  f"{given}) (the keywords will be removed in the next release).",
                  DeprecationWarning, stacklevel=stacklevel)
    return base.replace(**legacy)


@dataclass
class RunSettings:
    """The checked options of one run, as the integration loops read them."""

    tf: float
    rtol: FloatArray | float
    atol: FloatArray | float
    hmax: float
    thr: float
    wall_limit: float | None
    t_start: float
    limit: FloatArray | None
    dist_fn: Callable[[float], ArrayLike] | None
    worst: bool
    scale: float
    steps_cap: int
    record_every: int


@dataclass(frozen=True)
class CheckedRun:
    """What :func:`check_run` returns.

    Attributes
    ----------
    options : RunSettings
    x0 : (4n,) array
        The initial state (x*(0) of a tracking controller when ``x0`` was None).
    h : float or None
        Control period [s]; None: continuous control.
    n_int : int
        Number of hold intervals (sampled) or output intervals (continuous).
    output_period : float
        Recording grid of the continuous mode [s].
    """

    options: RunSettings
    x0: FloatArray
    h: float | None
    n_int: int
    output_period: float


def _optional_positive(value: Any, name: str, unit: str = "") -> float | None:
    return None if value is None else _positive(value, name, unit)


def _torque_limit(value: ArrayLike | None, n: int) -> FloatArray | None:
    """``|u_j| ≤ limit_j`` [N·m]: a positive scalar or one value per joint (inf = none)."""
    if value is None:
        return None
    return per_joint(value, "torque_limit", n, unit="N·m", allow_inf=True,
                     bounds=TORQUE_LIMIT_RANGE)


def _tolerance(value: ArrayLike, name: str, nx: int, *, positive: bool) -> FloatArray | float:
    arr = as_real_array(value, name)
    if arr.ndim == 0:
        v = float(arr)
        ok = math.isfinite(v) and (v > 0 if positive else v >= 0)
        if not ok:
            rule = "> 0" if positive else ">= 0"
            raise ParameterError(f"`{name}` must be finite and {rule}, got {value!r}.")
        return v
    if arr.shape != (nx,):
        raise DimensionError(
            f"`{name}` must be a scalar or have one entry per state ({nx}), but has shape "
            f"{arr.shape}."
        )
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(f"`{name}` entries must be finite and >= 0, got {arr.tolist()}.")
    return arr


def design_period(controller: object) -> float | None:
    """The control period [s] a controller (or the one it wraps) was designed and checked for."""
    seen = 0
    while controller is not None and seen < 16:
        period = getattr(controller, "control_period", None)
        if isinstance(period, (int, float)) and not isinstance(period, bool):
            return float(period)
        controller, seen = getattr(controller, "inner", None), seen + 1
    return None


def check_period(controller: object, h: float | None) -> None:
    """Refuse a sampled run at another period than ``controller`` was designed for.

    The design's sampled-data check (:mod:`fjr_pin.control.sampled`: stability and margins
    of the linear loop at h) holds at its own period only; a design checked at 1 ms and
    run at 10 ms could be unstable there.
    """
    period = design_period(controller)
    if h is None or period is None or math.isclose(period, h, rel_tol=1e-9, abs_tol=0.0):
        return
    raise ParameterError(
        f"the controller was designed and checked for control_period = {period:g} s, but "
        f"the run's control_period is {h:g} s; build the controller with "
        f"control_period={h:g}, or run it with SimulationOptions(control_period={period:g})."
    )


def check_run(
    plant: FlexibleJointRobot, controller: Controller, t_final: float,
    opts: SimulationOptions, *, x0: ArrayLike | None, t_start: float,
    disturbance: Callable[[float], ArrayLike] | str | None = None,
    disturbance_scale: float = 1.0,
) -> CheckedRun:
    """Check one closed-loop run (see :func:`fjr_pin.sim.simulate`) against ``opts``.

    The fields of ``opts`` are checked already; this adds what needs the plant and the
    controller: the joint count, the lengths of ``torque_limit`` and ``atol``, ``x0``, the
    disturbance, the size of the records (``memory_limit``) and the design period
    (:func:`check_period`).  The step budget defaults
    to ``100·n_int + 10⁵`` trial steps.
    """
    n, nx = plant.n_joints, plant.nx
    if getattr(controller, "n_joints", n) != n:
        raise DimensionError(
            f"the controller is for {controller.n_joints} joint(s) but the plant "
            f"'{plant.name}' has {n}; design the controller for the plant's robot."
        )
    tf = _positive(t_final, "t_final", " [s]")
    h = opts.control_period
    rt = _tolerance(opts.rtol, "rtol", nx, positive=True)
    at = _tolerance(opts.atol, "atol", nx, positive=False)
    out_dt = opts.output_period
    limit = _torque_limit(opts.torque_limit, n)
    scale = as_real(disturbance_scale, "disturbance_scale")
    if x0 is None:
        if not isinstance(controller, TrackingController):
            raise ParameterError(
                f"`x0` is required: the controller {type(controller).__name__} has no "
                f"reference, so x*(0) is undefined; pass x0 = an array of shape ({nx},)."
            )
        xinit = np.array(controller.desired(0.0)[0], dtype=float)
    else:
        xinit = as_vector(x0, "x0", nx).copy()
    dist_fn, worst = _check_disturbance(disturbance, controller, xinit, n)
    n_int = max(1, int(math.ceil(tf / (out_dt if h is None else h) - 1e-9)))
    check_run_size(n_int, nx, opts.record_every, tf, h is not None, opts.memory_limit)
    check_period(controller, h)
    steps_cap = opts.max_steps if opts.max_steps is not None else 100 * n_int + 100_000
    options = RunSettings(
        tf=tf, rtol=rt, atol=at, hmax=opts.max_step if opts.max_step is not None else math.inf,
        thr=opts.divergence_threshold, wall_limit=opts.max_wall_time, t_start=t_start,
        limit=limit, dist_fn=dist_fn, worst=worst, scale=scale, steps_cap=steps_cap,
        record_every=opts.record_every,
    )
    return CheckedRun(options, xinit, h, n_int, out_dt)


#: The message of each failure status; ``{t}`` is the time [s] and the other fields
#: are the keywords of :func:`failure_message`.
_FAILURES = {
    "diverged": "the state diverged at t = {t:.6g} s: |x|∞ = {amax:.3g} > "
                "divergence_threshold = {thr:g}",
    "diverged_nonfinite": "the state diverged at t = {t:.6g} s: every trial step gives a "
                          "non-finite state, down to a step of {hs:.3g} s",
    "step_underflow": "the step size fell to {hs:.3g} s < 1e-12·h at t = {t:.6g} s (error "
                      "norm {en:.3g}): the closed loop is too stiff",
    "max_steps": "max_steps = {cap} integrator steps used up at t = {t:.6g} s; raise it, or "
                 "the closed loop is too stiff for rtol = {rtol}",
    "timeout": "max_wall_time = {limit:g} s elapsed at t = {t:.6g} s",
    "controller_error": "the controller failed at t = {t:.6g} s: {kind}: {exc}",
    "controller_nonfinite": "the controller returned a non-finite input u = {u} (or "
                            "worst-case disturbance) at t = {t:.6g} s",
}


def failure_message(status: str, t: float, **fields: Any) -> str:
    """The message of a failed sampled run ending with ``status`` at ``t`` [s].

    ``status`` is one of the keys of ``_FAILURES`` (``"diverged_nonfinite"``: every trial
    step was non-finite); ``fields`` fill its text.  ``"controller_error"`` takes ``exc``,
    the exception the controller raised, or else ``u``, the non-finite input it returned.
    """
    exc = fields.get("exc")
    if status == "controller_error":
        if exc is None:
            status = "controller_nonfinite"
        else:
            fields["kind"] = type(exc).__name__
    return _FAILURES[status].format(t=t, **fields)


def _check_disturbance(disturbance: Any, controller: Controller, xinit: FloatArray, n: int
                       ) -> tuple[Callable[[float], ArrayLike] | None, bool]:
    """``(w(t) or None, worst_case)`` from the ``disturbance`` argument, checked once."""
    dist_fn: Callable[[float], ArrayLike] | None = None
    worst = False
    if disturbance is None:
        pass
    elif isinstance(disturbance, str):
        if disturbance != "worst_case":
            raise ParameterError(
                f"`disturbance` must be None, a function w(t) or 'worst_case', got "
                f"{disturbance!r}."
            )
        worst = True
        try:
            w_test = np.asarray(controller.worst_disturbance(0.0, xinit), dtype=float)
        except NotImplementedError as exc:
            raise ParameterError(
                f"`disturbance='worst_case'` needs a controller with a worst-case "
                f"disturbance: {exc}"
            ) from None
        if w_test.shape != (2 * n,):
            raise DimensionError(
                f"`controller.worst_disturbance` must return shape ({2 * n},), got "
                f"{w_test.shape}."
            )
    elif callable(disturbance):
        dist_fn = disturbance
        w_test = np.asarray(disturbance(0.0), dtype=float)
        if w_test.shape != (2 * n,):
            raise DimensionError(
                f"`disturbance(t)` must return w = [w_l; w_m] of shape ({2 * n},), but "
                f"returned shape {w_test.shape}."
            )
    else:
        raise ParameterError(
            f"`disturbance` must be None, a function w(t) or 'worst_case', got "
            f"{type(disturbance).__name__}."
        )
    return dist_fn, worst


def sample_grid(tf: float, h: float) -> tuple[FloatArray, FloatArray]:
    """Return the sample times and the hold period of each interval.

    Sample times ``t_0 … t_K`` (``t_k = k·h``, ``t_K = t_final``, ``K = ⌈t_final/h⌉``) and
    the hold period of each interval [s]: exactly h (so the controller's precomputed hold
    values match), except a shortened last interval.
    """
    n_int = max(1, int(math.ceil(tf / h - 1e-9)))
    times = np.arange(n_int + 1, dtype=float) * h
    times[-1] = tf
    dt = np.diff(times)
    return times, np.where(np.abs(dt - h) <= 1e-9 * h, h, dt)
