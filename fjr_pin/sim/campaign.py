r"""Monte-Carlo campaigns: one controller against many perturbed "true" plants.

:func:`monte_carlo` draws ``n_samples`` plants ``robot.perturbed(relative, seed=s_i)``,
simulates each under the controller and tabulates the metrics of
:func:`fjr_pin.sim.simulate` (``e_l2, e_linf, e_linf_tail, du_l2, du_linf, u_linf, ...``)
together with the drawn parameter factors (``plant.perturbation``).

Seeds
    The seed of sample ``i`` is the first 64-bit word of
    ``np.random.SeedSequence(seed).spawn(n_samples)[i]``.  It depends only on ``seed`` and
    ``i`` (not on ``n_samples``, the executor or the worker), so sample ``i`` is the same
    plant in every run, and ``robot.perturbed(relative, seed=result.seeds[i])`` rebuilds it.

Executors
    ``executor=None`` runs the samples one after the other; any
    :class:`concurrent.futures.Executor` (thread or process pool,
    ``dask.distributed.Client(...).get_executor()``) runs them in parallel.  Results are
    identical sample by sample whatever the executor: each sample gets its own copy of the
    controller (no state leaks between samples or threads) and its own plant.

Pickling
    :class:`~fjr_pin.FlexibleJointRobot` and the controllers pickle (Pinocchio models
    pickle), so jobs carry the nominal robot and the controller themselves; a worker
    rebuilds the plant from ``(robot, relative, seed)``.  For a process pool a
    ``make_controller`` factory must be picklable: a module-level function, a class
    (``fp.HinfTrackingController``) or a ``functools.partial`` of one, not a lambda
    (dask pickles with cloudpickle and accepts lambdas).

Resuming
    With ``out_dir``, every finished sample is written to ``out_dir/sample_00042.json``
    atomically (temporary file + :func:`os.replace`), by the calling process, as soon as it
    completes; ``resume=True`` reads the samples already there and runs only the others.
    Each file records a key of the campaign's settings; files of a different campaign are
    refused (:class:`~fjr_pin.exceptions.ParameterError`) instead of being mixed in.

The same machinery (:func:`map_samples`) runs any list of independent jobs, e.g. the
directions of :func:`fjr_pin.roa.region_of_attraction`.
"""

from __future__ import annotations

import contextlib
import inspect
import json
import math
import os
import pickle
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from fjr_pin._io import save_user_figure, write_user_file
from fjr_pin._memory import check_memory
from fjr_pin._progress import progress as _progress
from fjr_pin._validation import as_bool, as_count
from fjr_pin.control.base import copy_sharing_feedforward
from fjr_pin.exceptions import CampaignError, NotFoundError, ParameterError
from fjr_pin.sim.options import SimulationOptions, split_keywords
from fjr_pin.sim.samples import (
    CAMPAIGN_FORMAT_VERSION,
    FolderLock,
    Keyer,
    SampleRecord,
    campaign_key_of,
    prepare_folder,
    read_done,
    read_sample,
    sample_files,
    sample_path,
    write_sample_text,
)

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from fjr_pin.control.base import Controller
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference

__all__ = [
    "CampaignResult",
    "SampleRecord",
    "map_samples",
    "monte_carlo",
    "sample_seeds",
    "CAMPAIGN_FORMAT_VERSION",
]

#: Memory a campaign holds per sample (its seed, record and table rows) [bytes]; a
#: conservative figure (measured: ≈ 1.5 kB per sample for a 1-joint robot).
BYTES_PER_SAMPLE = 4096

#: Percentiles reported by :meth:`CampaignResult.summary`.
PERCENTILES = (5.0, 50.0, 95.0)

T = TypeVar("T")
R = TypeVar("R")
Design = Literal["nominal", "plant"]


# ------------------------------------------------------------------ executors


def map_samples(
    fn: Callable[[T], R],
    jobs: Sequence[T],
    executor: Executor | None = None,
    *,
    progress: bool | None = None,
    label: str = "",
    on_result: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[fn(job) for job in jobs]``, serially or on ``executor``, in the order of ``jobs``.

    Parameters
    ----------
    fn : callable
        Applied to each job; must be picklable (module-level) for a process pool.
    jobs : sequence
        Independent inputs.
    executor : concurrent.futures.Executor, optional
        ``None``: run in this process, one after the other.  Otherwise every job is
        submitted at once and collected as it completes.
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).
    on_result : callable ``(index, result) -> None``, optional
        Called in this process as each job finishes (in completion order), e.g. to save it.

    If a job raises, the pending jobs are cancelled and the exception propagates; so does
    ``KeyboardInterrupt``.
    """
    n = len(jobs)
    out: list[Any] = [None] * n
    if executor is None:
        for i, job in enumerate(_progress(jobs, total=n, label=label, enabled=progress)):
            r = fn(job)
            out[i] = r
            if on_result is not None:
                on_result(i, r)
        return out
    if not isinstance(executor, Executor):
        raise ParameterError(
            f"`executor` must be a concurrent.futures.Executor (e.g. ProcessPoolExecutor(2) "
            f"or dask's Client.get_executor()) or None, got {type(executor).__name__}."
        )
    futures: dict[Future[R], int] = {}
    try:
        for i, job in enumerate(jobs):
            futures[executor.submit(fn, job)] = i
        for fut in _progress(as_completed(futures), total=n, label=label, enabled=progress):
            i = futures[fut]
            r = fut.result()
            out[i] = r
            if on_result is not None:
                on_result(i, r)
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    return out


def sample_seeds(seed: int, n_samples: int) -> list[int]:
    """Per-sample seeds: ``SeedSequence(seed).spawn(n_samples)[i]``'s first 64-bit word.

    Seed ``i`` depends only on ``seed`` and ``i``.
    """
    children = np.random.SeedSequence(int(seed)).spawn(int(n_samples))
    return [int(c.generate_state(1, dtype=np.uint64)[0]) for c in children]


@dataclass(frozen=True)
class CampaignResult:
    """Results of :func:`monte_carlo`, one entry per sample (sample order).

    Attributes
    ----------
    table : dict of str -> ndarray
        Each metric name -> (N,) array over the samples (NaN where a sample errored);
        each perturbed parameter (``"mass"``, ``"stiffness"``, ...) -> (N, n) factors;
        ``"success"`` (N,) bool; ``"seed"`` (N,) uint64; ``"wall_time"`` (N,) [s].
    metric_names, parameter_names : tuple of str
        Which keys of ``table`` are metrics and which are parameter factors.
    status, message : tuple of str
        Per sample, as in :class:`fjr_pin.sim.SimulationResult`, or ``"error"``.
    samples : tuple of SampleRecord
    settings : dict
        The campaign's settings (relative, seed, t_final, simulate options, ...).
    wall_time : float
        Wall-clock time of the call [s]; ``n_resumed`` samples were read from ``out_dir``.
    """

    table: dict[str, NDArray[Any]]
    metric_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    status: tuple[str, ...]
    message: tuple[str, ...]
    samples: tuple[SampleRecord, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
    n_resumed: int = 0

    def __post_init__(self) -> None:
        for v in self.table.values():
            v.setflags(write=False)

    @classmethod
    def from_samples(
        cls,
        samples: Sequence[SampleRecord],
        settings: Mapping[str, Any] | None = None,
        *,
        wall_time: float = 0.0,
        n_resumed: int = 0,
    ) -> CampaignResult:
        """Assemble the table from sample records (e.g. read back from ``out_dir``)."""
        samples = sorted(samples, key=lambda s: s.index)
        metric_names: list[str] = []
        param_names: list[str] = []
        for s in samples:
            metric_names += [k for k in s.metrics if k not in metric_names]
            param_names += [k for k in s.perturbation if k not in param_names]
        table: dict[str, NDArray[Any]] = {}
        for k in metric_names:
            table[k] = np.array([s.metrics.get(k, math.nan) for s in samples], dtype=float)
        for k in param_names:
            table[k] = np.array([s.perturbation.get(k) for s in samples], dtype=float)
        table["success"] = np.array([s.success for s in samples], dtype=bool)
        table["seed"] = np.array([s.seed for s in samples], dtype=np.uint64)
        table["wall_time"] = np.array([s.wall_time for s in samples], dtype=float)
        return cls(
            table=table,
            metric_names=tuple(metric_names),
            parameter_names=tuple(param_names),
            status=tuple(s.status for s in samples),
            message=tuple(s.message for s in samples),
            samples=tuple(samples),
            settings=dict(settings or {}),
            wall_time=wall_time,
            n_resumed=n_resumed,
        )

    # ------------------------------------------------------------- views
    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return len(self.samples)

    @property
    def seeds(self) -> list[int]:
        """Per-sample seeds (``robot.perturbed(relative, seed=seeds[i])`` is plant i)."""
        return [s.seed for s in self.samples]

    @property
    def success(self) -> NDArray[np.bool_]:
        """Success flag of each sample, shape ``(n_samples,)``."""
        return self.table["success"]

    @property
    def success_rate(self) -> float:
        """Fraction of successful samples (NaN without samples)."""
        return float(np.mean(self.success)) if self.n_samples else math.nan

    def summary(self, *, successful_only: bool = True) -> dict[str, dict[str, float]]:
        """Statistics of each metric over the samples.

        Returns ``{metric: {"mean", "std", "min", "max", "p5", "p50", "p95", "count"}}``,
        over the successful samples (default) or all finite values.  NaN entries are
        ignored; a metric without values gives NaN statistics and ``count = 0``.
        """
        out: dict[str, dict[str, float]] = {}
        mask = self.success if successful_only else np.ones(self.n_samples, dtype=bool)
        for k in self.metric_names:
            v = self.table[k][mask]
            v = v[np.isfinite(v)]
            stats: dict[str, float] = {"count": float(v.size)}
            if v.size:
                stats.update(
                    mean=float(np.mean(v)), std=float(np.std(v)), min=float(np.min(v)),
                    max=float(np.max(v)),
                )
                for p, val in zip(PERCENTILES, np.percentile(v, PERCENTILES), strict=True):
                    stats[f"p{p:g}"] = float(val)
            else:
                stats.update(mean=math.nan, std=math.nan, min=math.nan, max=math.nan)
                for p in PERCENTILES:
                    stats[f"p{p:g}"] = math.nan
            out[k] = stats
        return out

    def format_summary(self, metrics: Sequence[str] | None = None) -> str:
        """The summary as a fixed-width text table."""
        names = list(metrics) if metrics is not None else list(self.metric_names)
        s = self.summary()
        cols = ["mean", "std", "min", "p5", "p50", "p95", "max"]
        lines = [f"{'metric':<14}" + "".join(f"{c:>11}" for c in cols)]
        for k in names:
            lines.append(f"{k:<14}" + "".join(f"{s[k][c]:>11.4g}" for c in cols))
        lines.append(f"success: {int(np.sum(self.success))}/{self.n_samples}")
        return "\n".join(lines)

    def to_csv(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """One row per sample: index, seed, success, status, metrics, factors (atomically).

        The last line is fjr_pin's signature, a ``#`` comment (read the table with
        ``comment="#"``).  An existing file at ``path`` is replaced only if fjr_pin wrote
        it and it is unchanged since, or with ``overwrite=True`` (else
        :class:`~fjr_pin.exceptions.ParameterError`).
        """
        header = ["index", "seed", "success", "status", *self.metric_names]
        for k in self.parameter_names:
            header += [f"{k}_{j}" for j in range(self.table[k].shape[1])]
        rows = []
        for i, s in enumerate(self.samples):
            row = [str(s.index), str(s.seed), str(int(s.success)), s.status]
            row += [repr(float(self.table[k][i])) for k in self.metric_names]
            for k in self.parameter_names:
                row += [repr(float(v)) for v in self.table[k][i]]
            rows.append(",".join(row))
        text = ",".join(header) + "\n" + "\n".join(rows) + "\n"
        return write_user_file(path, text, overwrite=overwrite, name="path")

    def plot(
        self,
        metrics: Sequence[str] | None = None,
        *,
        path: str | os.PathLike[str] | None = None,
        bins: int = 30,
        overwrite: bool = False,
    ) -> Figure:
        """Histograms of the metrics (successful samples), one panel each (matplotlib, Agg).

        Written to ``path`` (any matplotlib format) if given; the figure is returned.  An
        existing file at ``path`` is replaced only if fjr_pin wrote it and it is unchanged
        since (PNG and SVG carry fjr_pin's signature; other formats cannot), or with
        ``overwrite=True`` (else :class:`~fjr_pin.exceptions.ParameterError`).
        """
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure

        names = list(metrics) if metrics is not None else list(self.metric_names)
        for k in names:
            if k not in self.metric_names:
                raise ParameterError(
                    f"unknown metric '{k}' in `metrics`; valid: {', '.join(self.metric_names)}."
                )
        ncols = min(3, max(len(names), 1))
        nrows = max(1, math.ceil(len(names) / ncols))
        fig = Figure(figsize=(4.0 * ncols, 3.0 * nrows), layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
        for ax, k in zip(axes, names, strict=False):
            v = self.table[k][self.success]
            v = v[np.isfinite(v)]
            if v.size:
                ax.hist(v, bins=bins, color="C0", alpha=0.8)
                for p, ls in ((50.0, "-"), (95.0, "--")):
                    ax.axvline(float(np.percentile(v, p)), color="k", ls=ls, lw=1,
                               label=f"p{p:g}")
                ax.legend(fontsize=7)
            ax.set_title(k)
            ax.set_ylabel("samples")
        for ax in axes[len(names):]:
            ax.set_visible(False)
        fig.suptitle(
            f"Monte-Carlo campaign: {self.n_samples} plants, "
            f"{int(np.sum(self.success))} succeeded"
        )
        if path is not None:
            save_user_figure(fig, path, overwrite=overwrite, name="path")
        return fig

    def __repr__(self) -> str:
        return (
            f"CampaignResult(n_samples={self.n_samples}, success_rate={self.success_rate:.3g}, "
            f"metrics={list(self.metric_names)})"
        )


# ------------------------------------------------------------------ one sample


@dataclass(frozen=True)
class _Job:
    index: int
    seed: int
    robot: FlexibleJointRobot
    relative: float
    parameters: tuple[str, ...] | None
    controller: Any  # a Controller (design="nominal") or a factory (design="plant")
    reference: Any
    design: Design
    t_final: float
    options: dict[str, Any]


def _build_controller(factory: Callable[..., Any], robot: Any, reference: Any) -> Any:
    return factory(robot, reference) if _takes_two(factory) else factory(robot)


def _takes_two(fn: Callable[..., Any]) -> bool:
    """Whether ``fn`` accepts two positional arguments (robot, reference)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return False
    count = 0
    for p in sig.parameters.values():
        if p.kind is p.VAR_POSITIONAL:
            return True
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
            count += 1
    return count >= 2


def _job_plant(job: _Job) -> tuple[FlexibleJointRobot, dict[str, list[float]]]:
    """Sample ``job.index``'s plant and its drawn parameter factors (JSON-ready)."""
    kwargs = {} if job.parameters is None else {"parameters": job.parameters}
    plant = job.robot.perturbed(job.relative, seed=job.seed, **kwargs)
    return plant, {k: [float(x) for x in v] for k, v in (plant.perturbation or {}).items()}


def _run_sample(job: _Job) -> SampleRecord:
    """Draw plant ``job.index``, (build and) copy the controller, simulate, record."""
    from fjr_pin.sim.simulate import simulate

    t0 = time.perf_counter()
    plant, pert = _job_plant(job)
    try:
        if job.design == "plant":
            ctrl = _build_controller(job.controller, plant, job.reference)
        else:
            ctrl = copy_sharing_feedforward(job.controller)
        res = simulate(plant, ctrl, job.t_final, **job.options)
    except Exception as exc:  # e.g. no admissible design for this plant, a failing factory
        return _error_record(job, pert, exc, time.perf_counter() - t0)
    return _result_record(job, pert, res, time.perf_counter() - t0)


def _error_record(job: _Job, pert: dict[str, list[float]], exc: BaseException,
                  wall: float) -> SampleRecord:
    """The record of a sample that raised ``exc`` (``status="error"``) after ``wall`` [s]."""
    return SampleRecord(
        index=job.index, seed=job.seed, success=False, status="error",
        message=f"{type(exc).__name__}: {exc}", metrics={}, perturbation=pert, wall_time=wall,
    )


def _result_record(job: _Job, pert: dict[str, list[float]], res: Any,
                   wall: float) -> SampleRecord:
    """The record of a sample's :class:`~fjr_pin.sim.SimulationResult` ``res``."""
    return SampleRecord(
        index=job.index,
        seed=job.seed,
        success=bool(res.success),
        status=str(res.status),
        message=str(res.message),
        metrics={k: float(v) for k, v in res.metrics.items()},
        perturbation=pert,
        wall_time=wall,
        t_fail=None if res.t_fail is None else float(res.t_fail),
    )


def _run_chunk(jobs: Sequence[_Job]) -> list[SampleRecord]:
    """Run a chunk of samples as one lockstep batch (:func:`fjr_pin.sim.simulate_batch`).

    Each sample's plant is drawn and its controller built (``design="plant"``) or taken
    from one copy of the shared controller; the runs are stepped together, so each
    result is its one-at-a-time run (:func:`_run_sample`) to rounding.  A sample whose
    controller cannot be built is recorded as ``status="error"``; if the batch as a whole
    raises (e.g. a controller that fails at t = 0), the chunk's samples are run one at a
    time so that each failure is recorded with its own sample.
    """
    from fjr_pin.sim.batch import simulate_batch

    t0 = time.perf_counter()
    records: dict[int, SampleRecord] = {}
    ready: list[tuple[_Job, FlexibleJointRobot, Any, dict[str, list[float]]]] = []
    shared = None
    for job in jobs:
        plant, pert = _job_plant(job)
        try:
            if job.design == "plant":
                ctrl = _build_controller(job.controller, plant, job.reference)
            else:
                # one copy per chunk, sharing the nominal controller's feedforward memo
                shared = copy_sharing_feedforward(job.controller) if shared is None else shared
                ctrl = shared
        except Exception as exc:  # e.g. no admissible design for this plant
            records[job.index] = _error_record(job, pert, exc, time.perf_counter() - t0)
            continue
        ready.append((job, plant, ctrl, pert))
    if ready:
        opts = dict(jobs[0].options)
        one: SimulationOptions = opts["options"]
        if one.max_wall_time is not None:
            opts["options"] = one.replace(max_wall_time=one.max_wall_time * len(ready))
        try:
            results = simulate_batch([p for _, p, _, _ in ready], [c for _, _, c, _ in ready],
                                     jobs[0].t_final, **opts)
        except Exception:  # isolate the failing sample(s): one at a time
            for job, _, _, _ in ready:
                records[job.index] = _run_sample(job)
        else:
            wall = (time.perf_counter() - t0) / len(ready)
            for (job, _, _, pert), res in zip(ready, results, strict=True):
                records[job.index] = _result_record(job, pert, res, wall)
    return [records[job.index] for job in jobs]


#: Samples per lockstep batch of :func:`monte_carlo` (the default ``batch_size``).
BATCH_SIZE = 32


# ------------------------------------------------------------------ entry point


def monte_carlo(
    robot: FlexibleJointRobot,
    make_controller: Controller | Callable[..., Controller],
    *,
    reference: Reference | None = None,
    t_final: float,
    n_samples: int,
    relative: float = 0.1,
    seed: int = 0,
    executor: Executor | None = None,
    design: Design = "nominal",
    parameters: Sequence[str] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool | None = None,
    memory_limit: int | None = None,
    batch_size: int | None = None,
    options: SimulationOptions | None = None,
    **simulate_options: Any,
) -> CampaignResult:
    r"""Simulate one controller against ``n_samples`` perturbed plants (see the module doc).

    Parameters
    ----------
    robot : FlexibleJointRobot
        The nominal (design) model.  Sample ``i`` simulates
        ``robot.perturbed(relative, seed=seeds[i])``.
    make_controller : Controller or callable
        A controller (reused: every sample runs its own copy), or a factory called as
        ``make_controller(design_robot, reference)`` if it takes two positional arguments,
        else ``make_controller(design_robot)``; e.g. ``fp.HinfTrackingController`` or
        ``functools.partial(fp.HinfTrackingController, degree=3)``.
    reference : Reference, optional
        The joint reference handed to a two-argument factory.
    t_final : float
        Simulated time per sample [s].
    n_samples : int
        Number of plants, ≥ 1.
    relative : float
        Parameter spread: factors uniform in [1 − relative, 1 + relative] (0.1 = ±10 %).
    seed : int
        Master seed of the per-sample seeds (:func:`sample_seeds`).
    executor : concurrent.futures.Executor, optional
        ``None`` runs serially.  Process pools need picklable factories.
    design : {"nominal", "plant"}
        ``"nominal"``: the factory is called once with ``robot`` (robust-control
        campaign: design on the nominal model, run on the perturbed plants).
        ``"plant"``: the factory is called in each sample with the perturbed plant
        (the controller knows the true parameters); a library error while building it
        is recorded as ``status="error"``.
    parameters : sequence of str, optional
        Perturbed parameters (default those of :meth:`FlexibleJointRobot.perturbed`).
    out_dir : path, optional
        Write ``sample_NNNNN.json`` per finished sample (atomically).  The folder is
        locked while the campaign runs (``.campaign.lock``, :class:`FolderLock`): a
        second campaign on it is refused with :class:`~fjr_pin.exceptions.CampaignError`
        naming the holder.
    resume : bool
        Read finished samples from ``out_dir`` and run only the missing ones.  Samples of
        another campaign (another key) are refused; so is resuming when a setting (e.g.
        a ``disturbance`` object) cannot be keyed.
    overwrite : bool
        With ``resume=False``: delete the samples already in ``out_dir`` first.  Without
        it a folder that holds samples is refused (its stale files would mix with the
        new ones).
    progress : bool, optional
        Progress bar (default: when stderr is a terminal).
    memory_limit : int, optional
        Byte budget for the per-sample records (default 80 % of the memory available);
        ``n_samples · BYTES_PER_SAMPLE`` above it is refused before any work.
    batch_size : int, optional
        Samples simulated together as one lockstep batch
        (:func:`fjr_pin.sim.simulate_batch`; results equal the one-at-a-time runs to
        rounding).  Default :data:`BATCH_SIZE`, and with an ``executor`` at most
        ⌈n/8⌉ so that the workers share the chunks.  ``1`` runs every sample alone.
        A batch's ``max_wall_time`` is the per-sample one times its size.
    options : SimulationOptions, optional
        How every sample is simulated (:class:`~fjr_pin.sim.options.SimulationOptions`:
        control period, torque limit, tolerances, ``max_wall_time`` per sample, ...).
    **simulate_options
        simulate()'s other keywords (``disturbance``, ``disturbance_scale``,
        ``sensors``); the option fields as keywords (``control_period=...``) still work,
        with a ``DeprecationWarning``.

    Returns
    -------
    CampaignResult
    """
    from fjr_pin.robot.model import FlexibleJointRobot

    t_start = time.perf_counter()
    if not isinstance(robot, FlexibleJointRobot):
        raise ParameterError(f"`robot` must be a FlexibleJointRobot, got {type(robot).__name__}.")
    n_samples = as_count(n_samples, "n_samples")
    check_memory(n_samples * BYTES_PER_SAMPLE, memory_limit,
                 f"a campaign of n_samples = {n_samples} (≈ {BYTES_PER_SAMPLE} bytes each)",
                 fix="lower `n_samples` (or run it in parts with `seed` fixed and "
                     "`resume=True`)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(
            f"`seed` must be a non-negative integer (it seeds numpy's SeedSequence), got "
            f"{seed!r}; pass e.g. seed=0.")
    resume, overwrite = as_bool(resume, "resume"), as_bool(overwrite, "overwrite")
    if resume and overwrite:
        raise ParameterError("`resume=True` keeps the samples in `out_dir` and "
                             "`overwrite=True` deletes them; pass one of them.")
    try:
        t_final = float(t_final)
    except (TypeError, ValueError):
        raise ParameterError(f"`t_final` must be a time [s] > 0, got {t_final!r}.") from None
    if not (math.isfinite(t_final) and t_final > 0):
        raise ParameterError(f"`t_final` must be a finite time [s] > 0, got {t_final}.")
    if design not in ("nominal", "plant"):
        raise ParameterError(f"`design` must be 'nominal' or 'plant', got {design!r}.")
    if resume and out_dir is None:
        raise ParameterError("`resume=True` needs `out_dir=` (the folder of a previous run).")
    if "x0" in simulate_options:
        raise ParameterError(
            "`x0` cannot be set for a campaign: each run starts at the controller's x*(0)."
        )
    run_opts, rest = split_keywords(simulate_options, options, "monte_carlo")
    # the campaign's identity: the options that differ from the defaults, as before
    defaults = SimulationOptions().to_dict()
    identity = {**{k: v for k, v in run_opts.to_dict().items() if v != defaults[k]}, **rest}
    run_kw: dict[str, Any] = {**rest, "options": run_opts}
    if batch_size is not None:
        batch_size = as_count(batch_size, "batch_size")
    params = None if parameters is None else tuple(
        [parameters] if isinstance(parameters, str) else parameters
    )
    robot.perturbed(relative, seed=0, **({} if params is None else {"parameters": params}))

    from fjr_pin.control.base import Controller

    if isinstance(make_controller, Controller):
        if design == "plant":
            raise ParameterError(
                "`design='plant'` builds a controller per plant and needs a factory "
                "`make_controller(robot[, reference])`, not a Controller instance."
            )
        controller: Any = make_controller
    elif callable(make_controller):
        controller = (
            _build_controller(make_controller, robot, reference)
            if design == "nominal"
            else make_controller
        )
        if design == "nominal" and not callable(controller):
            raise ParameterError(
                f"`make_controller(robot)` must return a controller, got "
                f"{type(controller).__name__}."
            )
    else:
        raise ParameterError(
            "`make_controller` must be a Controller or a factory `make_controller(robot"
            f"[, reference]) -> Controller`, got {type(make_controller).__name__}."
        )

    seeds = sample_seeds(int(seed), n_samples)
    keyer = Keyer()
    settings: dict[str, Any] = {
        "robot": robot.model_hash(),
        "relative": float(relative),
        "seed": int(seed),
        "t_final": t_final,
        "design": design,
        "parameters": None if params is None else list(params),
        "controller": keyer(controller, "the controller"),
        "reference": keyer(reference, "`reference`"),
        "simulate_options": keyer(identity, "simulate options"),
    }
    key = campaign_key_of(settings)
    settings["campaign_key"] = key

    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        if os.fspath(out_dir) == "":  # type: ignore[arg-type]
            raise ParameterError("`out_dir` is empty; pass a folder name (e.g. 'mc').")
        if out.exists() and not out.is_dir():
            raise ParameterError(f"`out_dir` '{out}' exists and is not a folder; pass a "
                                 "folder (it is created if missing).")
        if out.is_symlink():
            raise ParameterError(f"`out_dir` '{out}' is a symbolic link; pass the real "
                                 "folder.")
        out.mkdir(parents=True, exist_ok=True)
    lock = contextlib.nullcontext() if out is None else FolderLock(out, key)
    with lock:
        done: dict[int, SampleRecord] = {}
        if out is not None:
            prepare_folder(out, key, bool(resume), bool(overwrite), keyer.unkeyable)
            if resume:
                done = read_done(out, key, seeds)
        todo = [i for i in range(n_samples) if i not in done]
        jobs = [
            _Job(
                index=i, seed=seeds[i], robot=robot, relative=float(relative),
                parameters=params, controller=controller, reference=reference,
                design=design, t_final=t_final, options=dict(run_kw),
            )
            for i in todo
        ]
        size = batch_size or (BATCH_SIZE if executor is None else
                              max(1, min(BATCH_SIZE, math.ceil(len(jobs) / 8))))
        chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
        if jobs and isinstance(executor, ProcessPoolExecutor):
            try:
                pickle.dumps(jobs[0])
            except Exception as exc:
                what = "make_controller" if design == "plant" else "the controller"
                raise ParameterError(
                    f"{what} cannot be pickled for a process pool ({type(exc).__name__}: "
                    f"{exc}); use a module-level function, a class or a functools.partial "
                    f"instead of a lambda or local function, or run with executor=None / a "
                    f"thread pool."
                ) from exc

        def save(_: int, recs: list[SampleRecord]) -> None:
            if out is not None:
                for rec in recs:
                    write_sample_text(
                        sample_path(out, rec.index), json.dumps(rec.to_json(key), indent=1)
                    )

        new = map_samples(
            _run_chunk, chunks, executor, progress=progress,
            label=f"campaign ({len(jobs)} samples, batches of ≤ {size})", on_result=save
        )
    records = list(done.values()) + [rec for recs in new for rec in recs]
    return CampaignResult.from_samples(
        records, settings, wall_time=time.perf_counter() - t_start, n_resumed=len(done)
    )


def load_campaign(out_dir: str | os.PathLike[str]) -> CampaignResult:
    """Read the samples written to ``out_dir`` (complete or not) into a CampaignResult.

    Raises
    ------
    NotFoundError
        No such folder (a ``FileNotFoundError``).
    CampaignError
        A sample file is damaged (named), or the folder mixes samples of two campaigns.
    """
    d = Path(out_dir)
    if not d.is_dir():
        what = "is a file, not a folder" if os.path.lexists(d) else "does not exist"
        raise NotFoundError(f"campaign folder '{os.fspath(out_dir)}' {what}.")
    keys: dict[str, str] = {}
    records = []
    for p in sample_files(d):
        k, rec = read_sample(p)
        keys.setdefault(k, p.name)
        records.append(rec)
    if len(keys) > 1:
        which = ", ".join(f"'{name}' (key {k[:12]}…)" for k, name in keys.items())
        raise CampaignError(
            f"campaign folder '{d}' mixes samples of {len(keys)} campaigns: {which}; keep "
            f"one campaign per folder (delete the others' samples).", out_dir=str(d))
    key = next(iter(keys), None)
    return CampaignResult.from_samples(records, {} if key is None else {"campaign_key": key})


__all__ += ["load_campaign"]
