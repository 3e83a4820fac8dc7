"""Shared pieces of the studies: options, the report, runs, rows, plots and the comparison."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fjr_pin._progress import progress as _progress
from fjr_pin.control import HinfTrackingController
from fjr_pin.control.base import TrackingController
from fjr_pin.exceptions import FjrPinError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Reference
from fjr_pin.sim.simulate import SimulationResult, simulate

__all__ = [
    "METRICS",
    "Report",
    "StudyOptions",
    "comparison",
    "comparison_controllers",
    "run_closed_loop",
]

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
    animation: bool = True
    progress: bool | None = None

    @classmethod
    def quick(cls) -> StudyOptions:
        return cls(t_final=2.0, monte_carlo=3, all_corners=False, roa_directions=2,
                   gamma_grid=(1.5, 4.0), tuning_scales=(0.5, 2.0))


@dataclass
class Report:
    title: str
    out: Path
    lines: list[str] = field(default_factory=list)
    claims: list[tuple[str, str, str]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    def h2(self, text: str) -> None:
        self.lines += ["", f"## {text}", ""]

    def para(self, text: str) -> None:
        self.lines += [text, ""]

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        self.lines.append("| " + " | ".join(header) + " |")
        self.lines.append("|" + "|".join("---" for _ in header) + "|")
        for r in rows:
            self.lines.append("| " + " | ".join(fmt(v) for v in r) + " |")
        self.lines.append("")

    def claim(self, text: str, holds: bool | None, evidence: str) -> None:
        verdict = "not tested" if holds is None else ("holds" if holds else "does NOT hold")
        self.claims.append((text, verdict, evidence))

    def write(self, setup: str) -> Path:
        out = [f"# {self.title}", "", setup, "", "## The paper's claims in this reproduction", ""]
        out.append("| # | claim | verdict | evidence |")
        out.append("|---|---|---|---|")
        for i, (c, v, e) in enumerate(self.claims, 1):
            out.append(f"| {i} | {c} | **{v}** | {e} |")
        out += self.lines
        if self.files:
            out += ["", "## Files", ""] + [f"- `{f}`" for f in sorted(self.files)]
        path = self.out / "report.md"
        path.write_text("\n".join(out) + "\n")
        return path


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
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([(float(v) if isinstance(v, np.floating) else v) for v in r])
    return path.name


def run_closed_loop(plant: FlexibleJointRobot, ctrl: TrackingController, t_final: float,
         x0: np.ndarray | None = None, **kw: Any) -> SimulationResult:
    kw.setdefault("max_wall_time", 600.0)
    return simulate(plant, ctrl, t_final, x0=x0, **kw)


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


def save_plots(results: dict[str, SimulationResult], out: Path, stem: str,
                report: Report) -> None:
    try:
        from fjr_pin import viz
    except ImportError:  # pragma: no cover - viz ships with the package
        return
    fn = getattr(viz, "plot_comparison", None)
    if fn is not None:
        written = fn(results, out / f"{stem}.png")
        for p in written if isinstance(written, (list, tuple)) else [written]:
            report.files.append(Path(p).name)


def roa_plots(roa: Any, ctrl: HinfTrackingController, out: Path, stem: str,
               report: Report) -> None:
    """Bisection radii per direction, and a (q, θ) slice of a sublevel set of V: {V ≤ c*}
    if the certificate is non-trivial, else the level V = V(0.1 rad link error)."""
    from fjr_pin import viz

    for p in viz.plot_roa(roa, out / f"{stem}_radii.png"):
        report.files.append(Path(p).name)
    design = ctrl.designs[0]
    n = ctrl.n_joints
    level = roa.level
    if not (math.isfinite(level) and level > 1e-6):
        e = np.zeros(4 * n)
        e[0] = 0.1
        level = float(design.value(e))
    for p in viz.plot_level_slice(design, level, out / f"{stem}_level_slice.png",
                                  dims=(0, 2 * n)):
        report.files.append(Path(p).name)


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
        "linear H∞": lambda: HinfTrackingController(robot, ref, degree=1, horizon=horizon),
        "nonlinear H∞ (d=3)": lambda: HinfTrackingController(robot, ref, degree=3,
                                                             horizon=horizon),
        "nonlinear H∞, schedule=reference": lambda: HinfTrackingController(
            robot, ref, degree=3, schedule="reference", horizon=horizon),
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
    save_plots(runs, rep.out, stem, rep)
    return runs


