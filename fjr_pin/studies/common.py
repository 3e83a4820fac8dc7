"""Shared pieces of the studies: options, the report, runs, rows, plots and the comparison."""

from __future__ import annotations

import csv
import functools
import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Concatenate, ParamSpec

import numpy as np

from fjr_pin._io import atomic_write_text, writing_folder
from fjr_pin._progress import progress as _progress
from fjr_pin.control import HinfTrackingController
from fjr_pin.control.base import TrackingController
from fjr_pin.exceptions import FjrPinError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Reference
from fjr_pin.sim.options import call_keywords
from fjr_pin.sim.simulate import SimulationResult, simulate
from fjr_pin.studies.verdicts import HOLDS, NOT_HOLDS, NOT_TESTED

__all__ = [
    "METRICS",
    "Report",
    "StudyOptions",
    "comparison",
    "comparison_controllers",
    "run_closed_loop",
]

_P = ParamSpec("_P")


def study_entry(
    study: Callable[Concatenate[Path, _P], Path],
) -> Callable[Concatenate[str | os.PathLike[str], _P], Path]:
    """Make ``study(out_dir, ...)`` write ``out_dir`` as a result folder.

    Called directly, the study writes into the staging folder of
    :func:`fjr_pin._io.result_folder` on ``out_dir``, so it obeys the rules of
    :func:`fjr_pin.studies.run_study`: ``out_dir`` must be new, empty or an earlier
    result folder of fjr_pin's, only files fjr_pin wrote there are replaced, and an
    interrupted study leaves the folder as it was.  Called by :func:`run_study` (which
    owns the folder already) it writes into the folder it is given.  The returned path
    (the report) is the one in ``out_dir``.
    """
    @functools.wraps(study)
    def run(out_dir: str | os.PathLike[str], /, *args: _P.args, **kwargs: _P.kwargs) -> Path:
        with writing_folder(out_dir, "out_dir") as stage:
            path = Path(study(stage, *args, **kwargs))
        return Path(out_dir) / path.relative_to(stage) if path.is_relative_to(stage) else path

    return run


METRICS = ("e_l2", "e_linf", "e_linf_tail", "du_l2", "du_linf", "u_linf")


@dataclass(frozen=True)
class StudyOptions:
    """Lengths of a study (``quick`` is the reduced CI version)."""

    t_final: float = 10.0
    monte_carlo: int = 50
    all_corners: bool = True
    roa_directions: int = 8
    gamma_grid: tuple[float, ...] = (1.2, 1.5, 2.0, 4.0, 8.0)
    tuning_scales: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    roa_caps: tuple[float, ...] = (8.0, 32.0)
    tuning_points: int = 4
    tuning_rounds: int = 2
    tuning_plants: int = 1
    animation: bool = True
    progress: bool | None = None
    reduced: bool = False

    @classmethod
    def quick(cls) -> StudyOptions:
        """The reduced CI version (``fjr-pin reproduce ... --quick``; ``reduced=True``)."""
        return cls(t_final=2.0, monte_carlo=3, all_corners=False, roa_directions=2,
                   gamma_grid=(1.5, 4.0), tuning_scales=(0.5, 2.0), roa_caps=(8.0,),
                   tuning_points=3, tuning_rounds=1, tuning_plants=0, reduced=True)


@dataclass
class Report:
    """A Markdown report being assembled, written by :meth:`write` as ``out/report.md``.

    The claims (with verdicts) come first as a table, then the sections, tables and
    figures in the order they were added, then the list of written files.
    """

    title: str
    out: Path
    lines: list[str] = field(default_factory=list)
    claims: list[tuple[str, str, str]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    def h2(self, text: str) -> None:
        """Start a section titled ``text``."""
        self.lines += ["", f"## {text}", ""]

    def para(self, text: str) -> None:
        """Add a paragraph."""
        self.lines += [text, ""]

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """Add a Markdown table (cells formatted by :func:`fmt`)."""
        self.lines.append("| " + " | ".join(header) + " |")
        self.lines.append("|" + "|".join("---" for _ in header) + "|")
        for r in rows:
            self.lines.append("| " + " | ".join(fmt(v) for v in r) + " |")
        self.lines.append("")

    def claim(self, text: str, holds: bool | None | str, evidence: str) -> None:
        """Record a claim and its verdict.

        ``holds`` is a verdict of :mod:`fjr_pin.studies.verdicts` or a
        bool (True: holds, False: does not hold, None: not tested).
        """
        if isinstance(holds, str):
            verdict = holds
        else:
            verdict = NOT_TESTED if holds is None else (HOLDS if holds else NOT_HOLDS)
        self.claims.append((text, verdict, evidence))

    def figure(self, name: str, caption: str) -> None:
        """Add a written plot and its caption to the report.

        The plot is shown where it is written, with the caption that explains its title.
        """
        self.files.append(name)
        self.lines += [f"![{name}]({name})", "", f"*{name}*: {caption}", ""]

    def write(self, setup: str) -> Path:
        """Write ``report.md`` (title, ``setup``, claims, body, files) and return its path."""
        out = [f"# {self.title}", "", setup, "", "## The paper's claims in this reproduction", ""]
        out.append("| # | claim | verdict | evidence |")
        out.append("|---|---|---|---|")
        for i, (c, v, e) in enumerate(self.claims, 1):
            out.append(f"| {i} | {c} | **{v}** | {e} |")
        out += self.lines
        if self.files:
            out += ["", "## Files", ""] + [f"- `{f}`" for f in sorted(self.files)]
        return atomic_write_text(self.out / "report.md", "\n".join(out) + "\n")


def fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "—" if math.isnan(v) else "∞"
        a = abs(float(v))
        if a != 0 and (a < 1e-3 or a >= 1e5):
            return f"{float(v):.3e}"
        return f"{float(v):.4g}"
    return str(v)


def write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Write a CSV table atomically; returns the file name."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for r in rows:
        w.writerow([(float(v) if isinstance(v, np.floating) else v) for v in r])
    atomic_write_text(path, buf.getvalue())
    return path.name


def run_closed_loop(plant: FlexibleJointRobot, ctrl: TrackingController, t_final: float,
         x0: np.ndarray | None = None, **kw: Any) -> SimulationResult:
    """Simulate ``ctrl`` on ``plant`` for ``t_final`` [s] (wall-time cap 600 s by default)."""
    kw.setdefault("max_wall_time", 600.0)
    return simulate(plant, ctrl, t_final, x0=x0, **call_keywords(kw))


def run_closed_loops(
    runs: Sequence[tuple[FlexibleJointRobot, TrackingController, np.ndarray | None]],
    t_final: float, **kw: Any,
) -> list[SimulationResult]:
    """Simulate every ``(plant, ctrl, x0)`` of ``runs`` for ``t_final`` [s] as one batch.

    ``[run_closed_loop(plant, ctrl, t_final, x0) for plant, ctrl, x0 in runs]``, stepped in
    lockstep by :func:`fjr_pin.sim.batch.simulate_batch` (each result is its
    one-at-a-time run to rounding; ``x0 = None`` is the controller's x*(0)).  The wall-time
    cap is 600 s per run by default.
    """
    from fjr_pin.sim.batch import simulate_batch

    if not runs:
        return []
    kw.setdefault("max_wall_time", 600.0 * len(runs))
    x0s = np.array([c.desired(0.0)[0] if x0 is None else x0 for _, c, x0 in runs])
    return simulate_batch([p for p, _, _ in runs], [c for _, c, _ in runs], t_final, x0s,
                          **call_keywords(kw))


def result_row(name: str, res: SimulationResult, extra: Sequence[Any] = ()) -> list[Any]:
    m = res.metrics
    return [name, *extra, res.success, *(m.get(k, float("nan")) for k in METRICS)]


def settling_time(res: SimulationResult, tol: float) -> float:
    """First time after which every joint's |e| stays below ``tol`` [s] (∞ if never)."""
    err = np.max(np.abs(res.e), axis=1)
    above = np.flatnonzero(err >= tol)
    if above.size == 0:
        return float(res.t[0])
    if above[-1] == err.size - 1:
        return math.inf
    return float(res.t[above[-1] + 1])


def saturated_time(result: SimulationResult, limit: Any) -> float:
    r"""Time [s] during which some joint's input is at its limit: Σ_k h_k [∃j: |u_j| ≥ ū_j].

    ``result.u`` holds the applied (clipped) inputs at the recorded times, each held until
    the next recorded time.  The simulator's ``t_saturated`` metric is used when present.
    """
    m = result.metrics
    if "t_saturated" in m:
        return float(m["t_saturated"])
    t = np.asarray(result.t, dtype=float)
    u = np.asarray(result.u, dtype=float)
    if t.size < 2:
        return 0.0
    lim = np.asarray(limit, dtype=float)
    at = np.any(np.abs(u[:-1]) >= lim * (1.0 - 1e-9), axis=1)
    return float(np.sum(np.diff(t)[at]))


def coincidence(results: dict[str, SimulationResult], field: str, unit: str) -> str:
    """Return a caption sentence on whether the runs' curves differ.

    A caption sentence: whether the runs' ``field`` curves differ visibly, and by how much
    (:func:`fjr_pin.viz.curve_spread`; below 1 % of the peak they coincide).
    """
    from fjr_pin import viz

    spread, peak = viz.curve_spread(results, field)
    if len(results) < 2 or peak == 0:
        return ""
    if spread < 0.01 * peak:
        return (f"The curves coincide: they differ by at most {spread:.2g} {unit} "
                f"({100 * spread / peak:.2g} % of the peak {peak:.3g} {unit}).")
    return f"The curves differ by up to {spread:.3g} {unit} ({spread / peak:.0%} of the peak)."


def comparison_figures(results: dict[str, SimulationResult], out: Path, stem: str,
                       report: Report, what: str, effort: bool = True) -> None:
    """Plot and report the tracking-error and effort comparisons.

    The tracking-error comparison and (``effort``) the effort comparison of ``results``,
    each shown in the report with a caption that explains it.
    """
    from fjr_pin import viz

    if not results:
        return
    for p in viz.plot_comparison(results, out / f"{stem}.png"):
        report.figure(Path(p).name,
                      f"\"Tracking error by controller\": e = q − q_d [rad] over time for "
                      f"{what}; the legend gives each run's ‖e‖∞. "
                      + coincidence(results, "e", "rad"))
    if effort:
        for p in viz.plot_effort_comparison(results, out / f"{stem}_effort.png"):
            report.figure(Path(p).name,
                          "\"Effort by controller\": top, the total torque |u(t)| [N·m] "
                          "(Euclidean norm over the joints; legend ‖u‖₂); bottom, the "
                          "feedback part |u − u*(t)| [N·m] on a log scale (legend ‖Δu‖₂); "
                          f"for {what}. " + coincidence(results, "u", "N·m") + " "
                          + coincidence(results, "du", "N·m"))


def roa_raised(robot: FlexibleJointRobot, ctrls: Sequence[HinfTrackingController],
               n_directions: int, caps: Sequence[float], t_final: float,
               progress: bool | None) -> list[Any]:
    """Estimate the region of attraction of each controller with a rising search cap.

    :func:`~fjr_pin.sim.roa.regions_of_attraction` (every controller's rays bisected
    together, one lockstep batch per round) with the search cap raised: directions that
    still converge at a cap are bisected again under the next cap of ``caps``.  In each
    result, ``s_max`` is the last cap used and radii equal to it are "≥ cap".  The
    bisections look ahead (:func:`~fjr_pin.sim.roa.bisect_radii`): the radii of the plain
    bisection in half the rounds.
    """
    from fjr_pin.sim.roa import RegionOfAttraction, bisect_radii, regions_of_attraction

    roas = regions_of_attraction(robot, list(ctrls), n_directions=n_directions, seed=0,
                                 s_max=float(caps[0]), t_final=t_final, progress=progress,
                                 lookahead=True)
    radii = [np.array(r.radii, dtype=float) for r in roas]
    runs = [r.n_simulations for r in roas]
    cap = float(caps[0])
    for nxt in caps[1:]:
        rays = [(i, j) for i, r in enumerate(radii) for j in np.flatnonzero(
            r >= cap * (1.0 - 1e-12))]
        if not rays:
            break
        starts = np.array([ctrls[i].desired(0.0)[0] for i, _ in rays])
        steps = np.array([roas[i].directions[j] * roas[i].scale for i, j in rays])
        more, counts = bisect_radii(
            [robot] * len(rays), [ctrls[i] for i, _ in rays], starts, steps,
            s_max=float(nxt), rtol=float(roas[0].settings["rtol"]), t_final=t_final,
            converge_tol=float(roas[0].settings["converge_tol"]), options={}, lookahead=True)
        for (i, j), r_, k in zip(rays, more, counts, strict=True):
            radii[i][j] = r_
            runs[i] += int(k)
        cap = float(nxt)
    return [RegionOfAttraction(directions=roa.directions, radii=r, scale=roa.scale, s_max=cap,
                               level=roa.level, level_radii=roa.level_radii, n_simulations=k,
                               settings={**roa.settings, "caps": [float(c) for c in caps]})
            for roa, r, k in zip(roas, radii, runs, strict=True)]


def roa_plots(roa: Any, ctrl: HinfTrackingController, out: Path, stem: str,
              report: Report) -> None:
    """Plot the bisection radii and a sublevel set of V.

    Bisection radii per direction, and a (q, θ) slice of a sublevel set of V: {V ≤ c*}
    if the certificate is non-trivial, else the level V = V(0.1 rad link error); each with
    a caption that explains its title.
    """
    from fjr_pin import viz

    n_cap = int(np.sum(roa.radii >= roa.s_max * (1.0 - 1e-12)))
    caps = roa.settings.get("caps", [roa.s_max])
    for p in viz.plot_roa(roa, out / f"{stem}_radii.png"):
        report.figure(Path(p).name,
                      f"\"Region of attraction\" of {ctrl.name}: for each of "
                      f"{roa.radii.size} seeded random directions d (unit vectors in the "
                      "error state x − x*, rad and rad/s alike) the largest scale s such "
                      "that the run from x*(0) + s·d converges (bisection by simulation), "
                      "sorted; the title gives the smallest and the mean radius.  The "
                      f"search cap was raised through {caps}; {n_cap} bar(s) still converge "
                      f"at the last cap {roa.s_max:g} and are marked \"≥ cap\" (their true "
                      "radius is larger).  Red dots: extent of the sampled certificate "
                      "{V < c*} along the same directions.")
    design = ctrl.designs[0]
    n = ctrl.n_joints
    level = roa.level
    certified = math.isfinite(level) and level > 1e-6
    if not certified:
        e = np.zeros(4 * n)
        e[0] = 0.1
        level = float(design.value(e))
    why = (f"c = c* = {level:.3g} is the sampled certificate (V̇ < 0 on every sample "
           "inside)" if certified else
           f"c = {level:.3g} is V at a 0.1 rad link error (δq1 = 0.1, the other states 0), "
           "because the sampled certificate c* is trivial here: V of a fixed design is not "
           "a Lyapunov function of the time-varying tracking-error system")
    for p in viz.plot_level_slice(design, level, out / f"{stem}_level_slice.png",
                                  dims=(0, 2 * n)):
        report.figure(Path(p).name,
                      f"\"Slice of {{V ≤ {level:.3g}}}\": the sublevel set of the value "
                      f"function V of {ctrl.name} in the plane of the link error δq1 and "
                      f"the motor error δθ1, the other error states at 0 (the centre); "
                      f"{why}.  Grey: the levels c/16 and c/4.")


def animation(robot: FlexibleJointRobot, res: SimulationResult, out: Path,
               report: Report) -> None:
    try:
        from fjr_pin import viz

        written = viz.save_html(robot, res, out / "animation.html")
        report.files.append(Path(str(written)).name)
    except (ImportError, AttributeError, FjrPinError) as exc:  # pragma: no cover
        report.para(f"(animation not written: {exc})")


# ===================================================================== 1-DOF study

def comparison_controllers(robot: FlexibleJointRobot, ref: Reference, horizon: float | None = None,
                 weights: Sequence[float] | None = None
                 ) -> dict[str, Callable[[], TrackingController]]:
    """Factories of the controllers the studies compare, by name.

    The paper's linear and degree-3 H∞ designs (one scheduled on the reference), composite
    PID, composite H∞ and motor PD; with ``weights`` (h for q, q̇, θ, θ̇) also linear and
    degree-3 H∞ designs with the state weight ``Q = diag(h²)``.
    """
    from fjr_pin.control.baselines import CompositeHinf, CompositePID, MotorPD

    extra: dict[str, Callable[[], TrackingController]] = {}
    if weights is not None:
        n = robot.n_joints
        Q = np.concatenate([np.full(n, w**2) for w in weights])
        label = "h = [" + ", ".join(f"{w:g}{v}" for w, v in
                                     zip(weights, ("q", "q̇", "θ", "θ̇"), strict=True)) + "]"
        extra = {
            f"linear H∞, {label}": lambda: HinfTrackingController(
                robot, ref, degree=1, horizon=horizon, state_weight=Q),
            f"nonlinear H∞ (d=3), {label}": lambda: HinfTrackingController(
                robot, ref, degree=3, horizon=horizon, state_weight=Q),
        }
    return {
        "linear H∞": lambda: HinfTrackingController(robot, ref, penalty="paper", degree=1,
                                                    horizon=horizon),
        "nonlinear H∞ (d=3)": lambda: HinfTrackingController(robot, ref, penalty="paper", degree=3,
                                                             horizon=horizon),
        "nonlinear H∞, schedule=reference": lambda: HinfTrackingController(
            robot, ref, penalty="paper", degree=3, schedule="reference", horizon=horizon),
        "composite PID": lambda: CompositePID(robot, ref),
        "composite H∞": lambda: CompositeHinf(robot, ref, horizon=horizon),
        "motor PD": lambda: MotorPD(robot, ref),
        **extra,
    }


def comparison(robot: FlexibleJointRobot, ref: Reference, T: float, rep: Report,
                stem: str, x0_offset: np.ndarray | None = None,
                horizon: float | None = None, show: bool | None = None,
                plant: FlexibleJointRobot | None = None,
                weights: Sequence[float] | None = None
                ) -> dict[str, SimulationResult]:
    """Run every controller of :func:`comparison_controllers` and report the runs.

    Each run is on ``plant`` (default ``robot``) for ``T`` [s], from x*(0) + ``x0_offset``
    (None: the simulator's default initial state).  One row per controller (a failed
    design gets a row saying so) goes into ``rep`` and ``{stem}.csv``, with the comparison
    figures.  Returns the runs by controller name.
    """
    runs: dict[str, SimulationResult] = {}
    rows = []
    n = robot.n_joints
    for name, make in _progress(list(comparison_controllers(robot, ref, horizon, weights).items()),
                                label=stem, enabled=show):
        try:
            c = make()
        except FjrPinError as exc:
            rows.append([name, "design failed: " + str(exc)[:60]] + [float("nan")] * 7)
            continue
        x_star0, _ = c.desired(0.0)
        x0 = None if x0_offset is None else x_star0 + x0_offset
        r = run_closed_loop(robot if plant is None else plant, c, T, x0)
        runs[name] = r
        per = r.metrics_per_joint
        rows.append([name, r.success, *(r.metrics[k] for k in METRICS),
                     *(float(per["e_linf"][j]) for j in range(n))])
    header = ["controller", "success", *METRICS, *(f"e_linf joint {j + 1}" for j in range(n))]
    rep.table(header, rows)
    rep.files.append(write_csv(rep.out / f"{stem}.csv", header, rows))
    comparison_figures(runs, rep.out, stem, rep, f"the runs of `{stem}.csv`", effort=False)
    return runs


