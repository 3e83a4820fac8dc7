r"""The paper's studies, reproduced: ``fjr-pin reproduce paper-1dof | paper-2dof --out DIR``.

Each study writes ``report.md`` (our numbers beside the paper's, the caveats of the reading
notes, and a verdict with numbers for each of the paper's six claims), CSV tables, PNG
plots and a meshcat ``animation.html``.

Common setup (stated in every report): 1 kHz zero-order-hold control with the
interval-average feedforward, the adaptive Dormand–Prince integrator of
:func:`fjr_pin.sim.simulate` (rtol 1e-8), penalty z = [x; u] unless stated, and
``gamma = 2·γ*`` ("auto") because the paper does not give γ.

The paper's claims (reading notes) and the rule used to judge each:

1. NL H∞ tracks as well or better with less effort than linear H∞ — holds if, from the
   same small initial error, ‖e‖₂(NL) ≤ 1.02·‖e‖₂(lin) and ‖Δu‖₂(NL) < ‖Δu‖₂(lin).
2. Larger domain of attraction; from x0 = 0 the linear design goes unstable — holds if
   the NL radius along the x0 = 0 direction exceeds the linear one for most γ on the grid
   and the linear design fails from x0 = 0 for some γ where NL converges.
3. Heavier output weights settle faster at the cost of effort, and need a higher γ —
   holds if the weighted design settles faster, with more effort, and has a larger γ*.
4. Nonlinear weights lower the peak effort — holds if ‖u‖∞ with the polynomial weight
   is below that of the linear weight with the same first-order coefficient.
5. With ±10 % parameter error tracking degrades only slightly — holds if the worst
   ‖e‖∞ over the corners and the Monte Carlo is within 2× the nominal run's (same start).
6. Much less effort than composite PID and composite H∞ — holds if ‖Δu‖₂(NL) is at
   most half of each composite controller's at their fairly tuned gains.
"""

from __future__ import annotations

import csv
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._progress import progress as _progress
from .control import HinfTrackingController
from .control.base import TrackingController
from .exceptions import FjrPinError, ParameterError
from .model import FlexibleJointRobot
from .reference import Reference, Sinusoid
from .robots import load_robot
from .sim import SimulationResult, simulate

__all__ = ["StudyOptions", "paper_1dof", "paper_2dof", "arm_study", "STUDIES"]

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
class _Report:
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
            self.lines.append("| " + " | ".join(_fmt(v) for v in r) + " |")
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


def _fmt(v: Any) -> str:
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


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([(float(v) if isinstance(v, np.floating) else v) for v in r])
    return path.name


def _run(plant: FlexibleJointRobot, ctrl: TrackingController, t_final: float,
         x0: np.ndarray | None = None, **kw: Any) -> SimulationResult:
    kw.setdefault("max_wall_time", 600.0)
    return simulate(plant, ctrl, t_final, x0=x0, **kw)


def _row(name: str, res: SimulationResult, extra: Sequence[Any] = ()) -> list[Any]:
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


def _save_plots(results: dict[str, SimulationResult], out: Path, stem: str,
                report: _Report) -> None:
    try:
        from . import viz
    except ImportError:  # pragma: no cover - viz ships with the package
        return
    fn = getattr(viz, "plot_comparison", None)
    if fn is not None:
        written = fn(results, out / f"{stem}.png")
        for p in written if isinstance(written, (list, tuple)) else [written]:
            report.files.append(Path(p).name)


def _roa_plots(roa: Any, ctrl: HinfTrackingController, out: Path, stem: str,
               report: _Report) -> None:
    """Bisection radii per direction, and a (q, θ) slice of a sublevel set of V: {V ≤ c*}
    if the certificate is non-trivial, else the level V = V(0.1 rad link error)."""
    from . import viz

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


def _animation(robot: FlexibleJointRobot, res: SimulationResult, out: Path,
               report: _Report) -> None:
    try:
        from . import viz

        written = viz.save_html(robot, res, out / "animation.html")
        report.files.append(Path(str(written)).name)
    except (ImportError, AttributeError, FjrPinError) as exc:  # pragma: no cover
        report.para(f"(animation not written: {exc})")


# ===================================================================== 1-DOF study
def paper_1dof(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """Reproduce the paper's 1-DOF studies (Tables I–III, Figure 6, weights, robustness)."""
    opt = options or StudyOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    robot = load_robot("spong_1dof")
    T = opt.t_final
    ref5 = Sinusoid(1.0, 5.0)
    rep = _Report("Taghirad & Shaterian (2005) reproduced: the 1-DOF flexible-joint robot", out)
    steps = ["table1", "figure6", "table2", "weights", "robustness", "table3"]
    bar = iter(_progress(steps, label="paper-1dof", enabled=opt.progress))

    # ---------------------------------------------------------------- Table I
    next(bar)
    ctrls = {
        "linear H∞ (d=1)": HinfTrackingController(robot, ref5, degree=1),
        "nonlinear H∞ (d=3)": HinfTrackingController(robot, ref5, degree=3),
        "nonlinear H∞ (d=5)": HinfTrackingController(robot, ref5, degree=5),
    }
    gstar = ctrls["linear H∞ (d=1)"].gamma_star
    x_star0, _ = ctrls["linear H∞ (d=1)"].desired(0.0)
    e_small = np.array([0.1, 0.0, 0.0, 0.0])
    starts = {"x0 = x*(0)": x_star0, "x0 = x*(0) + [0.1, 0, 0, 0]": x_star0 + e_small}
    rows, results_small = [], {}
    for (sname, x0), (cname, c) in itertools.product(starts.items(), ctrls.items()):
        res = _run(robot, c, T, x0)
        rows.append(_row(cname, res, [sname]))
        if sname != "x0 = x*(0)":
            results_small[cname] = res
    rep.h2("1. Table I analogue: z = [x; u], q_d = sin 5t")
    rep.para(
        f"γ* = {gstar:.6g} for z = [x; u] at the hanging equilibrium; every design uses "
        f"γ = 2γ* = {2 * gstar:.6g}.  The paper prints four numbers per row, "
        "\"1.52 27.74 1.79 25.86\" (linear H∞) and \"1.44 24.03 1.63 23.02\" (nonlinear H∞); "
        "their column order and the run length are not recoverable (reading notes), so they "
        "are quoted, not matched.  From x0 = x*(0) the exact feedforward leaves only the "
        "hold/integration error; the small-error start is the informative comparison."
    )
    rep.table(["controller", "start", "success", *METRICS], rows)
    rep.files.append(_write_csv(out / "table1.csv", ["controller", "start", "success",
                                                      *METRICS], rows))
    _save_plots(results_small, out, "table1_small_error", rep)
    lin, nl = results_small["linear H∞ (d=1)"], results_small["nonlinear H∞ (d=3)"]
    c1 = (nl.metrics["e_l2"] <= 1.02 * lin.metrics["e_l2"]
          and nl.metrics["du_l2"] < lin.metrics["du_l2"])
    rep.claim(
        "NL H∞ tracks as well or better with less effort than linear H∞", c1,
        f"from e0 = 0.1 rad: ‖e‖₂ {nl.metrics['e_l2']:.4g} vs {lin.metrics['e_l2']:.4g}, "
        f"‖Δu‖₂ {nl.metrics['du_l2']:.4g} vs {lin.metrics['du_l2']:.4g} (NL vs linear)",
    )

    # --------------------------------------------------------------- Figure 6
    next(bar)
    from .roa import _converges, region_of_attraction

    d0 = -x_star0 / np.linalg.norm(x_star0)  # the direction of x0 = 0
    s0 = float(np.linalg.norm(x_star0))
    rows6, fails = [], []
    for f in opt.gamma_grid:
        row: list[Any] = [f, f * gstar]
        for deg in (1, 3):
            c = HinfTrackingController(robot, ref5, degree=deg, gamma=f * gstar)
            conv = _converges(robot, c, np.zeros(4), min(T, 5.0), 1e-2, {})
            roa = region_of_attraction(robot, c, directions=d0[None, :], s_max=2.0 * s0,
                                       rtol=0.02, t_final=min(T, 5.0), certify=False)
            row += [conv, roa.radii[0] / s0]
            fails.append((f, deg, conv, roa.radii[0] / s0))
        rows6.append(row)
    rep.h2("2. Figure 6: starting from x0 = 0 (an initial error of |x*(0)| = "
           f"{s0:.3f}) over a grid of γ")
    rep.para("`converges` = the 5 s run from x0 = 0 succeeds and is attracted (the peak state "
             "error ‖x − x*‖ over its last second is below half the peak over its first "
             "second, or 0.01); `radius` = the largest such initial error along the x0 = 0 "
             "direction, in units of |x*(0)| (1.0 reaches x0 = 0; bisection by simulation, "
             "capped at 2).")
    rep.table(["γ/γ*", "γ", "linear converges", "linear radius", "NL converges",
               "NL radius"], rows6)
    rep.files.append(_write_csv(out / "figure6_gamma_grid.csv",
                                ["gamma_factor", "gamma", "linear_converges", "linear_radius",
                                 "nl_converges", "nl_radius"], rows6))
    lin_r = {f: r for f, d, _, r in fails if d == 1}
    nl_r = {f: r for f, d, _, r in fails if d == 3}
    better = sum(nl_r[f] > lin_r[f] * 1.001 for f in opt.gamma_grid)
    lin_fail_nl_ok = any(
        (not cl) and cn for (f, d, cl, _), (_, _, cn, _) in
        zip([x for x in fails if x[1] == 1], [x for x in fails if x[1] == 3], strict=True)
    )
    c2 = better > len(opt.gamma_grid) / 2 and lin_fail_nl_ok
    rep.claim(
        "NL H∞ has a larger domain of attraction; from x0 = 0 linear H∞ goes unstable "
        "while NL keeps tracking", c2,
        f"NL radius larger for {better}/{len(opt.gamma_grid)} γ; a γ where linear fails and "
        f"NL converges from x0 = 0: {'yes' if lin_fail_nl_ok else 'none'}",
    )
    # random-direction region of attraction at the default γ (with the V certificate)
    roa_rows = []
    for deg in (1, 3):
        c = ctrls["linear H∞ (d=1)" if deg == 1 else "nonlinear H∞ (d=3)"]
        roa = region_of_attraction(robot, c, n_directions=opt.roa_directions, seed=0,
                                   s_max=8.0, t_final=min(T, 5.0), progress=opt.progress)
        _roa_plots(roa, c, out, f"roa_d{deg}", rep)
        s = roa.summary()
        roa_rows.append([c.name, s["min_radius"], s["mean_radius"], s["level"],
                         s["level_min_radius"], roa.n_simulations])
    rep.para(f"Region of attraction at γ = 2γ* along {opt.roa_directions} seeded random "
             "directions (unit vectors in x; radius capped at 8), with the sampled "
             "V-sublevel certificate c* (largest sublevel set of V with V̇ < 0 on samples):")
    rep.table(["controller", "min radius", "mean radius", "c*", "min radius of {V < c*}",
               "simulations"], roa_rows)

    # ---------------------------------------------------------------- Table II
    next(bar)
    w2 = np.array([10000.0, 100.0, 100.0, 100.0])
    rows2, res2 = [], {}
    for deg in (1, 3):
        try:
            c = HinfTrackingController(robot, ref5, degree=deg, state_weight=w2**2)
        except FjrPinError as exc:
            rows2.append([f"d={deg}", "failed: " + str(exc)[:80]] + [float("nan")] * 7)
            continue
        r = _run(robot, c, T, x_star0 + e_small)
        res2[deg] = (c, r)
        rows2.append([c.name, c.gamma_star, c.gamma, r.success,
                      *(r.metrics[k] for k in METRICS)])
    rep.h2("3. Table II: weighted penalty z = [10000x1, 100x2, 100x3, 100x4, u]")
    rep.para("Paper (reading uncertain): linear H∞ ‖e‖∞ 0.42, ‖e‖₂ 0.137, ‖Δu‖₂ 5375, "
             "‖Δu‖∞ 362; nonlinear H∞ 0.41, 0.132, 4030, 353.  Ours, same start "
             "x*(0) + [0.1, 0, 0, 0]:")
    rep.table(["controller", "γ*", "γ", "success", *METRICS], rows2)
    rep.files.append(_write_csv(out / "table2.csv", ["controller", "gamma_star", "gamma",
                                                      "success", *METRICS], rows2))
    if 3 in res2:
        cw, rw = res2[3]
        base = results_small["nonlinear H∞ (d=3)"]
        ts_w, ts_b = settling_time(rw, 0.01), settling_time(base, 0.01)
        c3 = (ts_w < ts_b and rw.metrics["du_l2"] > base.metrics["du_l2"]
              and cw.gamma_star > ctrls["nonlinear H∞ (d=3)"].gamma_star)
        rep.claim(
            "heavier weights settle faster at the cost of effort, and need a higher γ", c3,
            f"settling (|e| < 0.01) {ts_w:.3g} s vs {ts_b:.3g} s, ‖Δu‖₂ "
            f"{rw.metrics['du_l2']:.4g} vs {base.metrics['du_l2']:.4g}, γ* "
            f"{cw.gamma_star:.4g} vs {ctrls['nonlinear H∞ (d=3)'].gamma_star:.4g}",
        )
    else:
        rep.claim("heavier weights settle faster at the cost of effort", None,
                  "the weighted design failed (see section 3)")

    # ------------------------------------------------------ nonlinear weighting
    next(bar)
    rows4, peaks = [], {}
    lin_w = ["5000*q1", "100*dq1", "100*th1", "100*dth1"]
    nl_w = ["5000*q1 + 12000*q1**2 + 15000*q1**3", "100*dq1", "100*th1", "100*dth1"]
    for label, outp in (("linear weight 5000x1", lin_w), ("nonlinear weight", nl_w)):
        try:
            c = HinfTrackingController(robot, ref5, degree=3, output=outp)
            r = _run(robot, c, T, x_star0 + e_small)
            peaks[label] = r.metrics["u_linf"]
            rows4.append([label, c.gamma, r.success, *(r.metrics[k] for k in METRICS)])
        except FjrPinError as exc:
            rows4.append([label, "failed: " + str(exc)[:80]] + [float("nan")] * 7)
    rep.h2("4. Nonlinear weighting z1 = 5000x1 + 12000x1² + 15000x1³")
    rep.para("Both designs degree 3, other outputs 100x2, 100x3, 100x4, same start. "
             "(For |x1| < 0.1 the quadratic and cubic terms change the weight by < 25 %.)")
    rep.table(["penalty", "γ", "success", *METRICS], rows4)
    rep.files.append(_write_csv(out / "weights.csv", ["penalty", "gamma", "success",
                                                       *METRICS], rows4))
    if len(peaks) == 2:
        c4 = peaks["nonlinear weight"] < peaks["linear weight 5000x1"]
        rep.claim("nonlinear weights lower the peak effort", c4,
                  f"‖u‖∞ {peaks['nonlinear weight']:.4g} vs "
                  f"{peaks['linear weight 5000x1']:.4g} (nonlinear vs linear weight)")
    else:
        rep.claim("nonlinear weights lower the peak effort", None, "a design failed")

    # --------------------------------------------------------------- robustness
    next(bar)
    c_nl = ctrls["nonlinear H∞ (d=3)"]
    nominal = results_small["nonlinear H∞ (d=3)"]
    keys = ("mass", "length", "stiffness", "motor_inertia")
    rows5 = []
    worst = 0.0
    corners = list(itertools.product((-1.0, 1.0), repeat=len(keys)))
    if not opt.all_corners:
        corners = [corners[0], corners[-1]]
    for signs in corners:
        fac = {k: 1.0 + 0.1 * s for k, s in zip(keys, signs, strict=True)}
        plant = robot.scaled(fac)
        r = _run(plant, c_nl, T, x_star0 + e_small)
        worst = max(worst, r.metrics["e_linf"] if r.success else math.inf)
        rows5.append(["corner " + " ".join(f"{k}{'+' if s > 0 else '−'}" for k, s
                                           in zip(keys, signs, strict=True)), r.success,
                      *(r.metrics[k] for k in METRICS)])
    mc = []
    for i in range(opt.monte_carlo):
        plant = robot.perturbed(0.1, seed=1000 + i)
        r = _run(plant, c_nl, T, x_star0 + e_small)
        mc.append(r)
        worst = max(worst, r.metrics["e_linf"] if r.success else math.inf)
    rep.h2("5. Robustness: ±10 % on I, J, m, L, k")
    rep.para("I of the point-mass link is m L², so it follows m and L.  Corners: "
             f"{len(corners)} sign combinations on (m, L, k, J); Monte Carlo: "
             f"{opt.monte_carlo} plants with "
             "independent uniform factors in [0.9, 1.1] on mass, inertia, COM, stiffness and "
             "motor inertia (seeds 1000+).  Same start x*(0) + [0.1, 0, 0, 0].  The paper "
             "reports ‖e‖₂ rising to 0.17 and ‖e‖∞ to 0.44.")
    rep.table(["plant", "success", *METRICS], rows5)
    if mc:
        arr = {k: np.array([r.metrics[k] for r in mc]) for k in METRICS}
        stats = [[k, float(np.mean(v)), float(np.std(v)), float(np.min(v)),
                  float(np.percentile(v, 95)), float(np.max(v))] for k, v in arr.items()]
        rep.para(f"Monte Carlo over {len(mc)} plants "
                 f"({sum(r.success for r in mc)} succeeded):")
        rep.table(["metric", "mean", "std", "min", "95 %", "max"], stats)
        rep.files.append(_write_csv(out / "robustness_monte_carlo.csv",
                                    ["seed", "success", *METRICS],
                                    [[1000 + i, r.success, *(r.metrics[k] for k in METRICS)]
                                     for i, r in enumerate(mc)]))
    rep.files.append(_write_csv(out / "robustness_corners.csv", ["plant", "success",
                                                                  *METRICS], rows5))
    ratio = worst / nominal.metrics["e_linf"]
    rep.claim("with ±10 % parameter error tracking degrades only slightly", ratio <= 2.0,
              f"worst ‖e‖∞ {worst:.4g} vs nominal {nominal.metrics['e_linf']:.4g} "
              f"(ratio {ratio:.3g}; paper: ‖e‖₂ 0.17, ‖e‖∞ 0.44)")

    # ---------------------------------------------------------------- Table III
    next(bar)
    from .control.baselines import CompositeHinf, CompositePID, tune_gain_scale

    ref8 = Sinusoid(1.0, 8.0)
    nl8 = HinfTrackingController(robot, ref8, degree=3)
    runs8: dict[str, SimulationResult] = {}
    runs8["linear H∞"] = _run(robot, HinfTrackingController(robot, ref8, degree=1), T)
    runs8["nonlinear H∞ (d=3)"] = _run(robot, nl8, T)
    runs8["nonlinear H∞, schedule=reference"] = _run(
        robot, HinfTrackingController(robot, ref8, degree=3, schedule="reference"), T)
    x8, _ = nl8.desired(0.0)
    budget = 1.5 * max(r.metrics["u_linf"] for r in runs8.values())
    tuned: dict[str, Any] = {}
    for name, cls, kw in (
        ("composite PID [7]", CompositePID, ("proportional_gain", "derivative_gain",
                                            "integral_gain")),
        ("composite H∞ [8]", CompositeHinf, ()),
    ):
        defaults = cls(robot, ref8)

        def make(s: float, cls: Any = cls, kw: tuple[str, ...] = kw,
                 defaults: Any = defaults) -> Any:
            if kw:
                return cls(robot, ref8, **{k: s * np.asarray(getattr(defaults, k))
                                           for k in kw})
            return cls(robot, ref8, input_weight=1.0 / s)

        def evaluate(c: Any) -> dict[str, float]:
            r = _run(robot, c, T)
            return {**r.metrics, "success": float(r.success)}

        try:
            tr = tune_gain_scale(make, evaluate, budget=budget,
                                 scales=opt.tuning_scales, effort="u_linf")
            tuned[name] = tr
            runs8[name] = _run(robot, tr.controller, T)
        except FjrPinError as exc:
            rep.para(f"{name}: no gain within the budget ({exc})")
    rows3 = []
    for name, r in runs8.items():
        scale = tuned[name].scale if name in tuned else ""
        rows3.append([name, scale, r.success, *(r.metrics[k] for k in METRICS),
                      r.metrics["u_l2"]])
    rep.h2("6. Table III: q_d = sin 8t, composite controllers vs H∞")
    rep.para(
        "Paper (reading uncertain): composite PID ‖e‖₂ 0.21, ‖e‖∞ 0.152, effort 7.10e5; "
        "composite H∞ 0.52, 0.39, 0.54e5; nonlinear H∞ 0.132, 0.41, 0.04e5.  Ours from "
        f"x0 = x*(0).  Fair tuning: each composite controller's gains are scaled by the "
        f"multiplier in {list(opt.tuning_scales)} with the smallest ‖e‖₂ among those whose "
        f"peak torque ‖u‖∞ stays within the same budget, {budget:.4g} N·m (1.5× the largest "
        "peak of the H∞ designs).  The composite laws use the rigid-model feedforward (they "
        "do not know q_d⁽⁴⁾), so their Δu = u − u* includes the feedforward they lack."
    )
    rep.table(["controller", "gain scale", "success", *METRICS, "u_l2"], rows3)
    rep.files.append(_write_csv(out / "table3.csv", ["controller", "gain_scale", "success",
                                                      *METRICS, "u_l2"], rows3))
    _save_plots(runs8, out, "table3_sin8t", rep)
    nl_du = runs8["nonlinear H∞ (d=3)"].metrics["du_l2"]
    comp = {k: v.metrics["du_l2"] for k, v in runs8.items() if k.startswith("composite")}
    c6 = bool(comp) and all(nl_du <= 0.5 * v for v in comp.values())
    rep.claim("much less effort than composite PID and composite H∞", c6 if comp else None,
              f"‖Δu‖₂ NL {nl_du:.4g} vs " + ", ".join(f"{k} {v:.4g}" for k, v in comp.items()))
    _schedule_section(robot, opt, rep)
    for _ in bar:
        pass
    if opt.animation:
        _animation(robot, results_small["nonlinear H∞ (d=3)"], out, rep)
    setup = (
        f"Robot `spong_1dof`: m = 1 kg, L = 1 m, I = 1 kg·m², g = 9.8 m/s², k = 100 N·m/rad, "
        f"J = 1 kg·m², hanging at q = 0.  Runs of {T:g} s, 1 kHz zero-order hold with the "
        "interval-average feedforward, adaptive Dormand–Prince 5(4) integration "
        "(rtol 1e-8).  Designs at the hanging equilibrium (the reference's mean position), "
        "z = [x; u] unless stated, γ = 2γ* unless stated.  Reading-notes caveats: the text "
        "says sin(8t) for Figures 4–9 but x0 = [0 5 0 4.24] is x*(0) of sin(5t), so sin 5t "
        "is used there and sin 8t only for Table III; table columns ran together in the "
        "extraction, so the paper's numbers are quoted, not matched.  "
        f"Wall time {time.perf_counter() - t0:.1f} s."
    )
    return rep.write(setup)


def _schedule_section(robot: FlexibleJointRobot, opt: StudyOptions, rep: _Report) -> None:
    """schedule="reference" vs "fixed" where the operating point moves a lot."""
    ref = Sinusoid(1.0, 2.0, offset=1.2)  # 0.2 … 2.2 rad: through the horizontal
    e0 = np.array([0.2, 0.0, 0.0, 0.0])
    rows = []
    out: dict[str, dict[str, float]] = {}
    for label in ("fixed", "reference"):
        c = HinfTrackingController(robot, ref, degree=3,
                                   schedule="reference" if label == "reference" else "fixed")
        x0 = c.desired(0.0)[0] + e0
        for plant_label, plant in (("nominal", robot),
                                   ("perturbed (seed 7)", robot.perturbed(0.1, seed=7))):
            r = _run(plant, c, opt.t_final, x0)
            out[f"{label}/{plant_label}"] = r.metrics
            rows.append([f"schedule={label}", plant_label, len(c.designs), r.success,
                         *(r.metrics[k] for k in METRICS)])
    rep.h2("7. schedule=\"reference\" vs \"fixed\"")
    rep.para("q_d = 1.2 + sin 2t swings the link from 0.2 to 2.2 rad, through the horizontal, "
             "so the linearisation of the error system changes sign in its gravity term. "
             "Start error 0.2 rad.  The fixed design sits at the mean position 1.2 rad; the "
             "scheduled one blends 8 designs along the reference.")
    rep.table(["controller", "plant", "designs", "success", *METRICS], rows)
    rep.files.append(_write_csv(rep.out / "schedule.csv", ["controller", "plant", "designs",
                                                            "success", *METRICS], rows))
    f_, r_ = out["fixed/nominal"], out["reference/nominal"]
    rep.para(f"Nominal plant: ‖e‖₂ {r_['e_l2']:.4g} (reference) vs {f_['e_l2']:.4g} (fixed), "
             f"ratio {r_['e_l2'] / f_['e_l2']:.3g}.")


# ===================================================================== 2-DOF study
def _controllers(robot: FlexibleJointRobot, ref: Reference, horizon: float | None = None,
                 weights: Sequence[float] | None = None
                 ) -> dict[str, Callable[[], TrackingController]]:
    from .control.baselines import CompositeHinf, CompositePID, MotorPD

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


def _comparison(robot: FlexibleJointRobot, ref: Reference, T: float, rep: _Report,
                stem: str, x0_offset: np.ndarray | None = None,
                horizon: float | None = None, show: bool | None = None,
                plant: FlexibleJointRobot | None = None,
                weights: Sequence[float] | None = None
                ) -> dict[str, SimulationResult]:
    runs: dict[str, SimulationResult] = {}
    rows = []
    n = robot.n_joints
    for name, make in _progress(list(_controllers(robot, ref, horizon, weights).items()),
                                label=stem, enabled=show):
        try:
            c = make()
        except FjrPinError as exc:
            rows.append([name, "design failed: " + str(exc)[:60]] + [float("nan")] * 7)
            continue
        x_star0, _ = c.desired(0.0)
        x0 = None if x0_offset is None else x_star0 + x0_offset
        r = _run(robot if plant is None else plant, c, T, x0)
        runs[name] = r
        per = r.metrics_per_joint
        rows.append([name, r.success, *(r.metrics[k] for k in METRICS),
                     *(float(per["e_linf"][j]) for j in range(n))])
    header = ["controller", "success", *METRICS, *(f"e_linf joint {j + 1}" for j in range(n))]
    rep.table(header, rows)
    rep.files.append(_write_csv(rep.out / f"{stem}.csv", header, rows))
    _save_plots(runs, rep.out, stem, rep)
    return runs


def paper_2dof(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """The paper's 2-DOF case (Yang–Fu arm): tracking errors of both joints per controller."""
    opt = options or StudyOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    robot = load_robot("yang_fu_2dof")
    ref = Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    rep = _Report("Taghirad & Shaterian (2005) reproduced: the 2-DOF Yang–Fu arm", out)
    rep.h2("Tracking q_d1 = 1 − 0.5 sin t, q_d2 = 1.2 − 0.4 sin t from x*(0)")
    _comparison(robot, ref, opt.t_final, rep, "tracking_2dof", show=opt.progress)
    rep.h2("The same from an initial error of 0.1 rad on both links")
    off = np.zeros(8)
    off[:2] = 0.1
    runs_e = _comparison(robot, ref, opt.t_final, rep, "tracking_2dof_error", off,
                         show=opt.progress)
    rep.h2("The same initial error on a plant with ±10 % parameter errors (seed 0)")
    _comparison(robot, ref, opt.t_final, rep, "tracking_2dof_perturbed", off,
                show=opt.progress, plant=robot.perturbed(0.1, seed=0))
    if "nonlinear H∞ (d=3)" in runs_e and "linear H∞" in runs_e:
        nl, lin = runs_e["nonlinear H∞ (d=3)"].metrics, runs_e["linear H∞"].metrics
        rep.claim("NL H∞ tracks as well or better with less effort than linear H∞ (2-DOF)",
                  nl["e_l2"] <= 1.02 * lin["e_l2"] and nl["du_l2"] < lin["du_l2"],
                  f"‖e‖₂ {nl['e_l2']:.4g} vs {lin['e_l2']:.4g}, ‖Δu‖₂ {nl['du_l2']:.4g} vs "
                  f"{lin['du_l2']:.4g}")
    comp = {k: v.metrics["du_l2"] for k, v in runs_e.items() if k.startswith("composite")}
    if comp and "nonlinear H∞ (d=3)" in runs_e:
        nl_du = runs_e["nonlinear H∞ (d=3)"].metrics["du_l2"]
        rep.claim("much less effort than the composite controllers (2-DOF, default gains)",
                  all(nl_du <= 0.5 * v for v in comp.values()),
                  f"‖Δu‖₂ NL {nl_du:.4g} vs " + ", ".join(f"{k} {v:.4g}"
                                                         for k, v in comp.items()))
    if opt.animation and "nonlinear H∞ (d=3)" in runs_e:
        _animation(robot, runs_e["nonlinear H∞ (d=3)"], out, rep)
    setup = (
        "Robot `yang_fu_2dof`: point masses m1 = m2 = 1 kg at the ends of l1 = l2 = 1 m links "
        "in a vertical plane, J = 0.1 kg·m², k = 100 N·m/rad, no damping, q = 0 hanging "
        "down.  Reference as read from the extraction (most likely reading; the other "
        "candidate is q_d1 = −0.5 sin t).  Baselines at their documented default gains (the "
        "1-DOF study does the fair-effort tuning).  "
        f"Runs of {opt.t_final:g} s, 1 kHz ZOH.  Wall time {time.perf_counter() - t0:.1f} s."
    )
    return rep.write(setup)


# ===================================================================== real arm
def arm_study(out_dir: str | Path, *, name: str = "ur5", stiffness: float = 500.0,
              motor_inertia: float = 0.5, options: StudyOptions | None = None) -> Path:
    """The same comparison on an example-robot-data arm: point-to-point and sinusoid."""
    from .reference import PointToPoint

    opt = options or StudyOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    robot = FlexibleJointRobot.from_example_robot_data(name, stiffness=stiffness,
                                                       motor_inertia=motor_inertia)
    n = robot.n_joints
    rep = _Report(f"Flexible-joint {name}: controller comparison", out)
    q0 = np.zeros(n)
    q1 = np.full(n, 0.3) * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    T = opt.t_final
    ref_p2p = PointToPoint(q0, q1, duration=0.6 * T)
    plant = robot.perturbed(0.1, seed=0)
    off = np.zeros(4 * n)
    off[:n] = 0.05
    rep.h2(f"Point-to-point: 0 → ±0.3 rad on every joint in {0.6 * T:g} s")
    w = (100.0, 10.0, 100.0, 10.0)
    rep.para("Plant with ±10 % parameter errors (seed 0), initial link error 0.05 rad on "
             "every joint.  The H∞ designs are shown with the default penalty z = [x; u] "
             "and with the weighted penalty h = [100q, 10q̇, 100θ, 10θ̇] (the form of the "
             "paper's Table II): with unit weights the feedback is weak against the "
             "UR5's gravity torques.")
    runs = _comparison(robot, ref_p2p, T, rep, f"{name}_p2p", off, horizon=T,
                       show=opt.progress, plant=plant, weights=w)
    rep.h2("Sinusoid: q_d = 0.2 sin(2t) on every joint")
    rep.para("Same perturbed plant and initial error.")
    _comparison(robot, Sinusoid(0.2, 2.0, n_joints=n), T, rep, f"{name}_sin", off,
                show=opt.progress, plant=plant, weights=w)
    if opt.animation and "nonlinear H∞ (d=3)" in runs:
        _animation(robot, runs["nonlinear H∞ (d=3)"], out, rep)
    setup = (f"Robot `{name}` from example-robot-data with k = {stiffness:g} N·m/rad and "
             f"J = {motor_inertia:g} kg·m² on every joint.  Runs of {T:g} s, 1 kHz ZOH.  "
             f"Wall time {time.perf_counter() - t0:.1f} s.")
    return rep.write(setup)


STUDIES: dict[str, Callable[..., Path]] = {
    "paper-1dof": paper_1dof,
    "paper-2dof": paper_2dof,
    "ur5": arm_study,
}


def run_study(name: str, out_dir: str | Path, *, quick: bool = False,
              progress: bool | None = None) -> Path:
    """Run a study by name (``paper-1dof``, ``paper-2dof``, ``ur5``)."""
    if name not in STUDIES:
        raise ParameterError(f"unknown study {name!r}; choose one of {sorted(STUDIES)}")
    base = StudyOptions.quick() if quick else StudyOptions()
    opt = StudyOptions(**{**base.__dict__, "progress": progress})
    return STUDIES[name](out_dir, options=opt)
