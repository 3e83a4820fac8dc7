"""The immutable outcome of a closed-loop simulation (:class:`SimulationResult`).

:func:`run_result` turns the raw record of an integration loop (``RawRun``) into it, for
:func:`fjr_pin.sim.simulate` and :func:`fjr_pin.sim.batch.simulate_batch` alike.
"""

from __future__ import annotations

import io
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, cast

import numpy as np

from fjr_pin._io import write_user_file
from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.sim.metrics import tracking_metrics

__all__ = ["SimulationResult", "STATUSES", "run_result"]

#: Every value of :attr:`SimulationResult.status`.
STATUSES = ("completed", "diverged", "step_underflow", "max_steps", "timeout", "controller_error")


@dataclass(frozen=True)
class SimulationResult:
    """The outcome of :func:`simulate`; immutable, with read-only arrays.

    Attributes
    ----------
    t : (K+1,) ndarray
        Recorded times [s] (the sample times, every ``record_every``-th, and the end).
    x : (K+1, 4n) ndarray
        Plant states [q, q̇, θ, θ̇].
    u : (K+1, n) ndarray
        Input [N·m] applied from each recorded time on (the held sample; the last row
        repeats the last held input).  In continuous mode, u(t).
    w : (K+1, 2n) ndarray
        Disturbance [w_l; w_m] [N·m] at the recorded times (held value for
        ``"worst_case"``, zeros without disturbance).
    x_star, u_star : (K+1, 4n), (K+1, n) ndarrays
        Desired state ``x*(t)`` and the feedforward: in sampled mode the value the
        controller's hold rule applies on ``[t_k, t_k + h)`` (so Δu = u − u* is the
        feedback alone), in continuous mode ``u*(t)`` (NaN if the controller is
        not a :class:`~fjr_pin.control.TrackingController`).
    q_d : (K+1, n) ndarray
        Link reference (``x_star[:, :n]``).
    e : (K+1, n) ndarray
        Link tracking error q − q_d [rad].
    du : (K+1, n) ndarray
        u − u* [N·m].
    success : bool
    status : str
        One of :data:`STATUSES` (see the module docstring).
    message : str
    t_fail : float or None
        Time of the failure [s]; ``None`` on success.
    wall_time : float
        Wall-clock time of the whole call [s].
    n_steps : int
        Accepted integrator steps (``n_rejected`` rejected ones).
    metrics : dict
        :func:`tracking_metrics` ``.overall`` of the recorded run.
    metrics_per_joint : dict
        ``.per_joint``, (n,) arrays.
    timings : dict
        Seconds spent in ``prepare``, the controller, the integrator (plant plus
        Runge–Kutta) and recording.
    control_period : float or None
        h [s]; ``None`` for continuous control.
    y : (K+1, m) ndarray or None
        With ``sensors=``: the measurement the controller received at each recorded
        sample (NaN on the end row); ``None`` for full-state feedback.
    x_hat, estimation_error : (K+1, 4n) ndarrays or None
        The controller's estimate x̂_k (from its ``estimate``, e.g.
        :class:`~fjr_pin.control.ObserverBased`) and x̂ − x; NaN where there is none.
    robot, controller, reference : dict or None
        What the run was made of, as plain data (:mod:`fjr_pin.sim.folder`): a
        ``[robot]`` table that rebuilds the design robot, the controller's description
        (name, γ, gains …) and a ``[reference]`` table; :meth:`save` writes them.
    """

    t: FloatArray
    x: FloatArray
    u: FloatArray
    w: FloatArray
    x_star: FloatArray
    u_star: FloatArray
    q_d: FloatArray
    e: FloatArray
    du: FloatArray
    success: bool
    status: str
    message: str
    t_fail: float | None
    wall_time: float
    n_steps: int
    n_rejected: int
    metrics: dict[str, float]
    metrics_per_joint: dict[str, FloatArray]
    timings: dict[str, float] = field(default_factory=dict)
    control_period: float | None = None
    y: FloatArray | None = None
    x_hat: FloatArray | None = None
    estimation_error: FloatArray | None = None
    robot: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    controller: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    reference: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    #: the run's :class:`~fjr_pin.sim.options.SimulationOptions` as a dict (``to_dict``)
    options: dict[str, Any] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("t", "x", "u", "w", "x_star", "u_star", "q_d", "e", "du"):
            getattr(self, name).setflags(write=False)
        for name in ("y", "x_hat", "estimation_error"):
            arr = getattr(self, name)
            if arr is not None:
                arr.setflags(write=False)

    @property
    def n_joints(self) -> int:
        """Number of joints ``n``."""
        return int(self.u.shape[1])

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python (JSON-serialisable) copy: arrays as nested lists.

        Every field in order, except the descriptions ``robot``, ``controller`` and
        ``reference`` and the output-feedback arrays that are ``None``.
        """
        def plain(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                return v.tolist()
            return {k: plain(x) for k, x in v.items()} if isinstance(v, dict) else v

        return {f.name: plain(getattr(self, f.name)) for f in fields(self)
                if f.name not in ("robot", "controller", "reference")
                and not (f.name in ("y", "x_hat", "estimation_error")
                         and getattr(self, f.name) is None)}

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        robot: Any = None,
        value_fn: Callable[[float, np.ndarray], float] | None = None,
        plots: bool = True,
        animation: bool = True,
    ) -> Path:
        """Write the result folder of this run.

        Write the result folder that ``fjr-pin simulate --out`` writes and ``fjr-pin
        view DIR`` opens (metrics.json, report.md, plots, animation.html, result.npz,
        run.json and the completion marker; :mod:`fjr_pin.sim.folder`).

        ``robot`` draws the animation (default: the robot rebuilt from :attr:`robot`);
        ``value_fn(t, x)`` adds the plot of V along the run (e.g.
        ``HinfTrackingController.value``).  ``directory`` must be new, empty (no entries at
        all), or an earlier result folder: only the files the earlier result wrote are
        replaced, any other file is kept, and a save that would overwrite a file fjr_pin
        did not write (or one changed since) is refused with
        :class:`~fjr_pin.exceptions.ResultFolderError`.
        Returns ``Path(directory)``.
        """
        from fjr_pin.sim.folder import write_result_folder

        write_result_folder(directory, self, robot=robot, value_fn=value_fn, plots=plots,
                            animation=animation)
        return Path(directory)

    def save_csv(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write t, x, u, q_d, e, du, one row per recorded time, to ``path`` (CSV, atomically).

        The header names the columns (``q1, dq1, th1, dth1, u1, qd1, e1, du1`` …, joints
        numbered from 1); comment lines starting with ``#`` give the status and metrics
        (first line) and fjr_pin's signature (last line).  An existing file at ``path`` is
        replaced only if fjr_pin wrote it and it is unchanged since, or with
        ``overwrite=True`` (else :class:`~fjr_pin.exceptions.ParameterError`).
        """
        n = self.n_joints
        cols = ["t"]
        for block in ("q", "dq", "th", "dth"):
            cols += [f"{block}{j + 1}" for j in range(n)]
        for block in ("u", "qd", "e", "du"):
            cols += [f"{block}{j + 1}" for j in range(n)]
        data = np.column_stack([self.t, self.x, self.u, self.q_d, self.e, self.du])
        meta = f"status={self.status}; " + "; ".join(
            f"{k}={v:.6g}" for k, v in self.metrics.items()
        )
        buf = io.StringIO()
        buf.write(f"# {meta}\n")
        np.savetxt(buf, data, delimiter=",", header=",".join(cols), comments="")
        return write_user_file(path, buf.getvalue(), overwrite=overwrite, name="path")

    def __repr__(self) -> str:
        t_end = float(self.t[-1]) if self.t.size else 0.0
        e = self.metrics.get("e_linf", math.nan)
        return (
            f"SimulationResult(status={self.status!r}, t=[0, {t_end:.4g}] s, "
            f"n={self.n_joints}, samples={self.t.size}, e_linf={e:.3g} rad, "
            f"steps={self.n_steps}, wall={self.wall_time:.3g} s)"
        )




@dataclass
class RawRun:
    """The raw record of one integration loop (before x*, u* and the metrics)."""

    t: FloatArray
    x: FloatArray
    u: FloatArray
    w: FloatArray
    status: str
    message: str
    t_fail: float | None
    n_steps: int
    n_rejected: int
    timings: dict[str, float]


def reference_rows_of(controller: Controller, t: FloatArray, h: float | None, n: int,
                    completed: bool, cache: dict[Any, Any] | None = None
                    ) -> tuple[FloatArray, FloatArray]:
    """x*(t) and the feedforward u* at the recorded times ``t`` (NaN without a reference).

    Sampled mode (``h``): the feedforward the controller's hold rule applies on
    ``[t_k, t_k + h)``; the end row of a completed run repeats the last held input and is
    compared with that interval's feedforward, not with the next (never applied) one.
    With ``cache`` (a dict kept by the caller for one record grid) controllers that share
    their feedforward memo and hold rule share the rows (read-only arrays).
    """
    if not isinstance(controller, TrackingController):
        K = t.shape[0]
        return np.full((K, 4 * n), np.nan), np.full((K, n), np.nan)
    if cache is None:
        return controller.reference_rows(t, h, completed)
    key = (id(controller._ff), controller.hold, t.shape[0], float(t[-1]) if t.size else 0.0,
           h, completed)
    hit = cache.get(key)
    if hit is None:
        hit = cache[key] = controller.reference_rows(t, h, completed)
        for a in hit:
            a.setflags(write=False)
    return cast(tuple[FloatArray, FloatArray], hit)


def run_result(run: RawRun, controller: Controller, h: float | None, t_start: float,
               rows: tuple[FloatArray, FloatArray] | None = None, /, *,
               limit: FloatArray | None = None, **extra: Any) -> SimulationResult:
    """Build the :class:`SimulationResult` of a raw run.

    x*, u* on the run's record (``rows``: already computed), e = q − q_d, Δu = u − u*, the
    metrics (with ``limit`` the torque limit [N·m]) and the time spent recording;
    ``extra`` are further fields (measurements, descriptions).  ``t_start`` is the
    ``perf_counter`` time the call began (for ``wall_time``).
    """
    t_rec0 = time.perf_counter()
    n = run.u.shape[1]
    x_star, u_star = rows if rows is not None else reference_rows_of(
        controller, run.t, h, n, run.status == "completed")
    q_d = x_star[:, :n].copy()
    e = run.x[:, :n] - q_d
    du = run.u - u_star
    met = tracking_metrics(run.t, e, du, run.u, torque_limit=limit)
    timings = dict(run.timings)
    timings["record"] = timings.get("record", 0.0) + time.perf_counter() - t_rec0
    return SimulationResult(
        t=run.t, x=run.x, u=run.u, w=run.w, x_star=x_star, u_star=u_star, q_d=q_d, e=e,
        du=du, success=run.status == "completed", status=run.status, message=run.message,
        t_fail=run.t_fail, wall_time=time.perf_counter() - t_start, n_steps=run.n_steps,
        n_rejected=run.n_rejected, metrics=met.overall, metrics_per_joint=met.per_joint,
        timings=timings, control_period=h, **extra,
    )
