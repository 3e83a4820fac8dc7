"""The paper's 1-DOF study (Taghirad & Shaterian 2005, Tables I–III, Figures 4–9) and its claims."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from fjr_pin._progress import progress as _progress
from fjr_pin.control import HinfTrackingController
from fjr_pin.control.base import TrackingController
from fjr_pin.exceptions import FjrPinError
from fjr_pin.robot.catalog import load_robot
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Sinusoid
from fjr_pin.sim.simulate import SimulationResult
from fjr_pin.studies.common import (
    METRICS,
    Report,
    StudyOptions,
    animation,
    comparison_figures,
    result_row,
    roa_plots,
    roa_raised,
    run_closed_loops,
    saturated_time,
    settling_time,
    study_entry,
    write_csv,
)
from fjr_pin.studies.verdicts import (
    HOLDS,
    NOT_HOLDS,
    TIE_VERDICT,
    compare,
    verdict_effort_vs_baselines,
    verdict_robustness,
    verdict_tracks_with_less_effort,
)

__all__ = ["paper_1dof"]

_C = TypeVar("_C", bound=TrackingController)


@dataclass
class _Study:
    """What the sections of the 1-DOF study share: the robot, the setup and the report."""

    robot: FlexibleJointRobot
    opt: StudyOptions
    rep: Report
    out: Path
    ref5: Sinusoid = field(default_factory=lambda: Sinusoid(1.0, 5.0))
    ref8: Sinusoid = field(default_factory=lambda: Sinusoid(1.0, 8.0))
    #: Table III's H∞ designs (:func:`_hinf8`)
    hinf8: dict[str, HinfTrackingController] = field(default_factory=dict)
    e_small: np.ndarray = field(default_factory=lambda: np.array([0.1, 0.0, 0.0, 0.0]))
    #: the three z = [x; u] designs of Table I (filled by :func:`_table1`)
    ctrls: dict[str, HinfTrackingController] = field(default_factory=dict)
    #: their runs from x*(0) + e_small
    small: dict[str, SimulationResult] = field(default_factory=dict)
    #: the paper's weighted degree-3 design and its run (filled by Table II, if it builds)
    weighted: tuple[HinfTrackingController, SimulationResult] | None = None
    #: the designs of Tables II and the weights section (a design that fails: its error)
    built2: dict[Any, HinfTrackingController | FjrPinError] = field(default_factory=dict)
    #: the runs of the sections that run T seconds without a torque limit, by section
    ran: dict[str, list[SimulationResult]] = field(default_factory=dict)
    #: section 7: its plants and its (schedule, design) cases
    schedule_plants: list[tuple[str, FlexibleJointRobot]] = field(default_factory=list)
    schedule_cases: list[tuple[str, HinfTrackingController]] = field(default_factory=list)

    @property
    def T(self) -> float:
        """Run length [s]."""
        return self.opt.t_final

    @property
    def x_star0(self) -> np.ndarray:
        """x*(0) of q_d = sin 5t."""
        return self.ctrls["linear H∞ (d=1)"].desired(0.0)[0]

    @property
    def gstar(self) -> float:
        """γ* of z = [x; u] at the hanging equilibrium."""
        return self.ctrls["linear H∞ (d=1)"].gamma_star


@study_entry
def paper_1dof(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """Reproduce the paper's 1-DOF studies (Tables I–III, Figure 6, weights, robustness).

    Every section runs its closed loops as lockstep batches
    (:func:`~fjr_pin.studies.common.run_closed_loops`); the bisections of the regions of
    attraction advance all their rays together, and the gain searches of Table III
    evaluate each sweep as one batch.
    """
    opt = options or StudyOptions()
    out = Path(out_dir)
    t0 = time.perf_counter()
    robot = load_robot("spong_1dof")
    st = _Study(robot, opt, Report(
        "Taghirad & Shaterian (2005) reproduced: the 1-DOF flexible-joint robot", out), out)
    sections = [("runs", _common_runs), ("table1", _table1), ("figure6", _figure6),
                ("table2", _table2_and_weights), ("robustness", _robustness),
                ("table3", _table3), ("schedule", _schedule_section)]
    for _, section in _progress(sections, label="paper-1dof", enabled=opt.progress):
        section(st)
    if opt.animation:
        animation(robot, st.small["nonlinear H∞ (d=3)"], out, st.rep)
    setup = (
        f"Robot `spong_1dof`: m = 1 kg, L = 1 m, I = 1 kg·m², g = 9.8 m/s², k = 100 N·m/rad, "
        f"J = 1 kg·m², hanging at q = 0.  Runs of {st.T:g} s, 1 kHz zero-order hold with the "
        "interval-average feedforward, adaptive Dormand–Prince 5(4) integration "
        "(rtol 1e-8).  Designs at the hanging equilibrium (the reference's mean position), "
        "z = [x; u] unless stated, γ = 2γ* unless stated.  Reading-notes caveats: the text "
        "says sin(8t) for Figures 4–9 but x0 = [0 5 0 4.24] is x*(0) of sin(5t), so sin 5t "
        "is used there and sin 8t only for Table III; table columns ran together in the "
        "extraction, so the paper's numbers are quoted, not matched.  "
        f"Wall time {time.perf_counter() - t0:.1f} s."
    )
    return st.rep.write(setup)


def _common_runs(st: _Study) -> None:
    """Every run of Tables I, II, the weights, the robustness and the schedule sections.

    They all run ``T`` seconds without a torque limit, so they are one lockstep batch (the
    H∞ designs of one reference share one group law), with Table III's unlimited H∞ runs
    (their peak torque sets its budget); ``st.ran[section]`` keeps each section's results
    in the order of its runs.
    """
    plan: dict[str, _Runs] = {
        "table1": _table1_runs(st), "table2": _table2_runs(st),
        "robustness": _robustness_runs(st), "schedule": _schedule_runs(st),
        "table3": [(st.robot, c, None) for c in _hinf8(st).values()]}
    ran = iter(run_closed_loops([r for runs in plan.values() for r in runs], st.T))
    st.ran = {name: [next(ran) for _ in runs] for name, runs in plan.items()}


_Runs = list[tuple[FlexibleJointRobot, TrackingController, np.ndarray | None]]


def _table1_starts(st: _Study) -> dict[str, np.ndarray]:
    """The two starts of Table I: x*(0) and x*(0) + [0.1, 0, 0, 0]."""
    return {"x0 = x*(0)": st.x_star0, "x0 = x*(0) + [0.1, 0, 0, 0]": st.x_star0 + st.e_small}


def _table1_runs(st: _Study) -> _Runs:
    """Build Table I's three designs; its runs (every design from both starts)."""
    robot = st.robot
    st.ctrls.update({
        "linear H∞ (d=1)": HinfTrackingController(robot, st.ref5, penalty="paper", degree=1),
        "nonlinear H∞ (d=3)": HinfTrackingController(robot, st.ref5, penalty="paper",
                                                     degree=3),
        "nonlinear H∞ (d=5)": HinfTrackingController(robot, st.ref5, penalty="paper",
                                                     degree=5),
    })
    return [(robot, c, x0) for x0 in _table1_starts(st).values() for c in st.ctrls.values()]


def _table1(st: _Study) -> None:
    """Table I: the linear and the nonlinear z = [x; u] designs, from x*(0) and a 0.1 rad error."""
    rep, out = st.rep, st.out
    gstar = st.gstar
    pairs = list(itertools.product(_table1_starts(st).items(), st.ctrls.items()))
    ran = st.ran["table1"]
    rows = []
    for ((sname, _), (cname, _)), res in zip(pairs, ran, strict=True):
        rows.append(result_row(cname, res, [sname]))
        if sname != "x0 = x*(0)":
            st.small[cname] = res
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
    rep.files.append(write_csv(out / "table1.csv", ["controller", "start", "success",
                                                      *METRICS], rows))
    comparison_figures(st.small, out, "table1_small_error", rep,
                       "the three designs from x*(0) + [0.1, 0, 0, 0]")
    lin, nl = st.small["linear H∞ (d=1)"], st.small["nonlinear H∞ (d=3)"]
    ce = compare(nl.metrics["e_l2"], lin.metrics["e_l2"])
    cu = compare(nl.metrics["du_l2"], lin.metrics["du_l2"])
    rep.claim(
        "NL H∞ tracks as well or better with less effort than linear H∞",
        verdict_tracks_with_less_effort(ce, cu),
        f"from e0 = 0.1 rad, NL vs linear: ‖e‖₂ {ce.text()}, ‖Δu‖₂ {cu.text()}; total "
        f"effort ‖u‖₂ {nl.metrics['u_l2']:.6g} vs {lin.metrics['u_l2']:.6g}",
    )


def _figure6(st: _Study) -> None:
    """Figure 6 (x0 = 0 over a γ grid) and the random-direction regions of attraction."""
    from fjr_pin.sim.roa import bisect_radii, converges_batch

    robot, opt, rep, out, T = st.robot, st.opt, st.rep, st.out, st.T
    gstar, x_star0 = st.gstar, st.x_star0
    s0 = float(np.linalg.norm(x_star0))
    grid = [(f, deg, HinfTrackingController(robot, st.ref5, penalty="paper", degree=deg,
                                            gamma=f * gstar))
            for f in opt.gamma_grid for deg in (1, 3)]
    # x0 = x*(0) + s·(−x*(0)): s in units of |x*(0)| along the x0 = 0 direction, capped at
    # 2 (s = 1 is x0 = 0 exactly).  Every (γ, degree) is bisected together, one batch per
    # round; the run from x0 = 0 is the bisection's s = 1 trial when it makes one.
    tried: list[tuple[int, float, bool]] = []
    ctrls6 = [c for _, _, c in grid]
    J = len(grid)
    t5 = min(T, 5.0)
    radii6, _ = bisect_radii([robot] * J, ctrls6, np.tile(x_star0, (J, 1)),
                             np.tile(-x_star0, (J, 1)), s_max=2.0, rtol=0.02, t_final=t5,
                             converge_tol=1e-2, options={}, record=tried, lookahead=True)
    conv6 = {j: ok for j, s, ok in tried if s == 1.0}
    missing = [j for j in range(J) if j not in conv6]
    conv6.update(zip(missing, converges_batch(
        [robot] * len(missing), [ctrls6[j] for j in missing], np.zeros((len(missing), 4)),
        t5, 1e-2, {}), strict=True))
    rows6: list[list[Any]] = []
    fails: list[tuple[float, int, bool, float]] = []
    for f in opt.gamma_grid:
        row: list[Any] = [f, f * gstar]
        for j, (fj, deg, _) in enumerate(grid):
            if fj == f:
                row += [conv6[j], float(radii6[j])]
                fails.append((f, deg, conv6[j], float(radii6[j])))
        rows6.append(row)
    rep.h2("2. Figure 6: starting from x0 = 0 (an initial error of |x*(0)| = "
           f"{s0:.3f}) over a grid of γ")
    rep.para("`converges` = the 5 s run from x0 = 0 succeeds and is attracted (the peak state "
             "error ‖x − x*‖ over its last fifth is below half the peak over its first "
             "fifth, or 0.01); `radius` = the largest such initial error along the x0 = 0 "
             "direction, in units of |x*(0)| (1.0 reaches x0 = 0; bisection by simulation, "
             "capped at 2).")
    rep.table(["γ/γ*", "γ", "linear converges", "linear radius", "NL converges",
               "NL radius"], rows6)
    rep.files.append(write_csv(out / "figure6_gamma_grid.csv",
                               ["gamma_factor", "gamma", "linear_converges", "linear_radius",
                                "nl_converges", "nl_radius"], rows6))
    lin_r = {f: r for f, d, _, r in fails if d == 1}
    nl_r = {f: r for f, d, _, r in fails if d == 3}
    # NL larger by more than the 1 % tie band (compare: lower is better, so lin vs NL)
    better = sum(compare(lin_r[f], nl_r[f]).outcome == "better" for f in opt.gamma_grid)
    lin_fail_nl_ok = any(
        (not cl) and cn for (f, d, cl, _), (_, _, cn, _) in
        zip([x for x in fails if x[1] == 1], [x for x in fails if x[1] == 3], strict=True)
    )
    c2 = better > len(opt.gamma_grid) / 2 and lin_fail_nl_ok
    rep.claim(
        "NL H∞ has a larger domain of attraction; from x0 = 0 linear H∞ goes unstable "
        "while NL keeps tracking", c2,
        f"NL radius larger (beyond the 1 % tie band) for {better}/{len(opt.gamma_grid)} γ; a "
        "γ where linear fails and "
        f"NL converges from x0 = 0: {'yes' if lin_fail_nl_ok else 'none'}",
    )
    # random-direction region of attraction at the default γ (with the V certificate)
    pair = [st.ctrls["linear H∞ (d=1)"], st.ctrls["nonlinear H∞ (d=3)"]]
    roas = roa_raised(robot, pair, opt.roa_directions, opt.roa_caps, t5, opt.progress)
    roa_rows = []
    for roa, c in zip(roas, pair, strict=True):
        s = roa.summary()
        n_cap = int(np.sum(roa.radii >= roa.s_max * (1.0 - 1e-12)))
        roa_rows.append([c.name, s["min_radius"], s["mean_radius"], f"{n_cap} (≥ {roa.s_max:g})",
                         s["level"], s["level_min_radius"], roa.n_simulations])
    rep.para(f"Region of attraction at γ = 2γ* along {opt.roa_directions} seeded random "
             "directions (unit vectors in x), the bisection cap raised through "
             f"{list(opt.roa_caps)} for the directions that still converged at a cap, with "
             "the sampled V-sublevel certificate c* (largest sublevel set of V with V̇ < 0 "
             "on samples):")
    rep.table(["controller", "min radius", "mean radius", "directions at the cap", "c*",
               "min radius of {V < c*}", "simulations"], roa_rows)
    for roa, c, deg in zip(roas, pair, (1, 3), strict=True):
        roa_plots(roa, c, out, f"roa_d{deg}", rep)


def _built(make: Mapping[Any, Callable[[], _C]]) -> dict[Any, _C | FjrPinError]:
    """``{key: make[key]()}``, a design that fails recorded as its error."""
    built: dict[Any, _C | FjrPinError] = {}
    for key, fn in make.items():
        try:
            built[key] = fn()
        except FjrPinError as exc:
            built[key] = exc
    return built


_W4 = {"linear weight 5000x1": ["5000*q1", "100*dq1", "100*th1", "100*dth1"],
       "nonlinear weight": ["5000*q1 + 12000*q1**2 + 15000*q1**3", "100*dq1", "100*th1",
                            "100*dth1"]}


def _table2_ok(st: _Study) -> dict[Any, HinfTrackingController]:
    """The designs of Table II and the weights section that built."""
    return {k: c for k, c in st.built2.items() if isinstance(c, HinfTrackingController)}


def _table2_runs(st: _Study) -> _Runs:
    """Build the weighted designs (Table II, weights); their runs from x*(0) + e_small."""
    robot, ref5 = st.robot, st.ref5
    w2 = np.array([10000.0, 100.0, 100.0, 100.0])
    st.built2 = _built({
        **{("t2", deg): partial(HinfTrackingController, robot, ref5, degree=deg,
                                state_weight=w2**2) for deg in (1, 3)},
        **{("w", label): partial(HinfTrackingController, robot, ref5, degree=3, output=outp)
           for label, outp in _W4.items()},
    })
    return [(robot, c, st.x_star0 + st.e_small) for c in _table2_ok(st).values()]


def _table2_and_weights(st: _Study) -> None:
    """Table II (the weighted penalty) and the nonlinear weighting of z1."""
    rep, out, built, w4 = st.rep, st.out, st.built2, _W4
    ran = dict(zip(_table2_ok(st), st.ran["table2"], strict=True))
    rows2: list[list[Any]] = []
    res2: dict[int, tuple[HinfTrackingController, SimulationResult]] = {}
    for deg in (1, 3):
        c = built[("t2", deg)]
        if not isinstance(c, HinfTrackingController):
            rows2.append([f"d={deg}", "failed: " + str(c)[:80]] + [float("nan")] * 7)
            continue
        r = ran[("t2", deg)]
        res2[deg] = (c, r)
        rows2.append([c.name, c.gamma_star, c.gamma, r.success,
                      *(r.metrics[k] for k in METRICS)])
    st.weighted = res2.get(3)
    rep.h2("3. Table II: weighted penalty z = [10000x1, 100x2, 100x3, 100x4, u]")
    rep.para("Paper (reading uncertain): linear H∞ ‖e‖∞ 0.42, ‖e‖₂ 0.137, ‖Δu‖₂ 5375, "
             "‖Δu‖∞ 362; nonlinear H∞ 0.41, 0.132, 4030, 353.  Ours, same start "
             "x*(0) + [0.1, 0, 0, 0]:")
    rep.table(["controller", "γ*", "γ", "success", *METRICS], rows2)
    rep.files.append(write_csv(out / "table2.csv", ["controller", "gamma_star", "gamma",
                                                      "success", *METRICS], rows2))
    if 3 in res2:
        cw, rw = res2[3]
        base = st.small["nonlinear H∞ (d=3)"]
        ts_w, ts_b = settling_time(rw, 0.01), settling_time(base, 0.01)
        c3 = (ts_w < ts_b and rw.metrics["du_l2"] > base.metrics["du_l2"]
              and cw.gamma_star > st.ctrls["nonlinear H∞ (d=3)"].gamma_star)
        rep.claim(
            "heavier weights settle faster at the cost of effort, and need a higher γ", c3,
            f"settling (|e| < 0.01) {ts_w:.3g} s vs {ts_b:.3g} s, ‖Δu‖₂ "
            f"{rw.metrics['du_l2']:.4g} vs {base.metrics['du_l2']:.4g}, γ* "
            f"{cw.gamma_star:.4g} vs {st.ctrls['nonlinear H∞ (d=3)'].gamma_star:.4g}",
        )
    else:
        rep.claim("heavier weights settle faster at the cost of effort", None,
                  "the weighted design failed (see section 3)")

    # ------------------------------------------------------ nonlinear weighting
    rows4: list[list[Any]] = []
    peaks: dict[str, float] = {}
    res4: dict[str, SimulationResult] = {}
    for label in w4:
        c = built[("w", label)]
        if not isinstance(c, HinfTrackingController):
            rows4.append([label, "failed: " + str(c)[:80]] + [float("nan")] * 7)
            continue
        r = ran[("w", label)]
        peaks[label] = r.metrics["u_linf"]
        res4[label] = r
        rows4.append([label, c.gamma, r.success, *(r.metrics[k] for k in METRICS)])
    rep.h2("4. Nonlinear weighting z1 = 5000x1 + 12000x1² + 15000x1³")
    rep.para("Both designs degree 3, other outputs 100x2, 100x3, 100x4, same start. "
             "(For |x1| < 0.1 the quadratic and cubic terms change the weight by < 25 %.)")
    rep.table(["penalty", "γ", "success", *METRICS], rows4)
    rep.files.append(write_csv(out / "weights.csv", ["penalty", "gamma", "success",
                                                       *METRICS], rows4))
    comparison_figures(res4, out, "weights", rep,
                       "the linear and the nonlinear weight on z1 (degree 3, same start)")
    if len(peaks) == 2:
        c4 = compare(peaks["nonlinear weight"], peaks["linear weight 5000x1"])
        rep.claim("nonlinear weights lower the peak effort",
                  {"better": HOLDS, "worse": NOT_HOLDS, "tie": TIE_VERDICT}[c4.outcome],
                  f"‖u‖∞ {c4.text()} (nonlinear vs linear weight)")
    else:
        rep.claim("nonlinear weights lower the peak effort", None, "a design failed")


_KEYS5 = ("mass", "length", "stiffness", "motor_inertia")


def _corners(st: _Study) -> list[tuple[float, ...]]:
    """The sign combinations of the ±10 % corners (all, or the first and the last)."""
    corners = list(itertools.product((-1.0, 1.0), repeat=len(_KEYS5)))
    return corners if st.opt.all_corners else [corners[0], corners[-1]]


def _plants5(st: _Study) -> list[tuple[str, FlexibleJointRobot]]:
    """The perturbed plants of the robustness section: the corners, then Monte Carlo."""
    robot, keys = st.robot, _KEYS5
    plants5 = [("corner " + " ".join(f"{k}{'+' if s_ > 0 else '−'}" for k, s_
                                     in zip(keys, signs, strict=True)),
                robot.scaled({k: 1.0 + 0.1 * s_ for k, s_ in zip(keys, signs, strict=True)}))
               for signs in _corners(st)]
    return plants5 + [(f"random (seed {1000 + i})", robot.perturbed(0.1, seed=1000 + i))
                      for i in range(st.opt.monte_carlo)]


def _designs5(st: _Study) -> list[tuple[str, HinfTrackingController]]:
    """The designs of the robustness section: the paper's z = [x; u] and the weighted one."""
    out = [("paper's z = [x; u] (d=3)", st.ctrls["nonlinear H∞ (d=3)"])]
    weighted = st.built2.get(("t2", 3))
    if isinstance(weighted, HinfTrackingController):
        out.append(("paper's weighted z = [10⁴x1, 100x2, 100x3, 100x4, u] (d=3)", weighted))
    return out


def _robustness_runs(st: _Study) -> _Runs:
    """Every robustness design on every perturbed plant, from x*(0) + e_small."""
    x0 = st.x_star0 + st.e_small
    return [(plant, c5, x0) for _, c5 in _designs5(st) for _, plant in _plants5(st)]


def _robustness(st: _Study) -> None:
    """±10 % corners and Monte Carlo plants for the default and the weighted design."""
    opt, rep, out = st.opt, st.rep, st.out
    corners, plants5 = _corners(st), _plants5(st)
    nominal_of = {"paper's z = [x; u] (d=3)": st.small["nonlinear H∞ (d=3)"]}
    designs5 = [(label, c5, nominal_of[label] if label in nominal_of else
                 st.weighted[1] if st.weighted is not None else None)
                for label, c5 in _designs5(st)]
    ran = iter(st.ran["robustness"])
    rows5: list[list[Any]] = []
    judged = {}
    for label, _, nominal in designs5:
        assert nominal is not None  # the weighted design's run is Table II's
        runs5 = [(pname, next(ran)) for pname, _ in plants5]
        rows5.append([label, "nominal", nominal.success, *(nominal.metrics[k] for k in METRICS)])
        rows5 += [[label, pname, r.success, *(r.metrics[k] for k in METRICS)]
                  for pname, r in runs5]
        worst = {k: max((r.metrics[k] if r.success else math.inf) for _, r in runs5)
                 for k in ("e_l2", "e_linf_tail", "e_linf")}
        judged[label] = (verdict_robustness(nominal.metrics["e_l2"], worst["e_l2"]),
                         nominal.metrics, worst)
    rep.h2("5. Robustness: ±10 % on I, J, m, L, k")
    rep.para("I of the point-mass link is m L², so it follows m and L.  Corners: "
             f"{len(corners)} sign combinations on (m, L, k, J); Monte Carlo: "
             f"{opt.monte_carlo} plants with independent uniform factors in [0.9, 1.1] on "
             "mass, inertia, COM, stiffness and motor inertia (seeds 1000+).  Every run, "
             "nominal and perturbed, starts from x*(0) + [0.1, 0, 0, 0] with the same design "
             "and reference, so the nominal run is the reference of the comparison (its "
             "‖e‖∞ is the 0.1 rad initial error itself, hence the rule uses ‖e‖₂).  The "
             "paper reports ‖e‖₂ rising to 0.17 and ‖e‖∞ to 0.44 for its weighted design.")
    if len(rows5) <= 40:
        rep.table(["design", "plant", "success", *METRICS], rows5)
    else:
        rep.para(f"The {len(rows5)} per-plant rows are in `robustness.csv`.")
    rep.files.append(write_csv(out / "robustness.csv", ["design", "plant", "success",
                                                          *METRICS], rows5))
    summary5 = []
    for label, (v, nom, worst) in judged.items():
        summary5.append([label, nom["e_l2"], worst["e_l2"], worst["e_l2"] / nom["e_l2"],
                         nom["e_linf_tail"], worst["e_linf_tail"], v])
    rep.para("Worst over the perturbed plants against the nominal run:")
    rep.table(["design", "nominal ‖e‖₂", "worst ‖e‖₂", "ratio", "nominal tail ‖e‖∞",
               "worst tail ‖e‖∞", "verdict (≤ 2×)"], summary5)
    main5 = designs5[-1][0]
    v5 = judged[main5][0]
    rep.claim("with ±10 % parameter error tracking degrades only slightly", v5,
              "; ".join(f"{lab}: worst ‖e‖₂ {w['e_l2']:.4g} vs nominal {nom['e_l2']:.4g} "
                        f"(×{w['e_l2'] / nom['e_l2']:.3g}) — {v}"
                        for lab, (v, nom, w) in judged.items())
              + f"; verdict from the {'weighted' if len(designs5) > 1 else 'unweighted'} design "
              "(paper: ‖e‖₂ 0.17, ‖e‖∞ 0.44)")



@dataclass
class _TunedObjective:
    """The fair-tuning objective of several baseline families, over all their requests.

    For each request ``(i, gains)`` (family ``spaces[i]``): the median ‖e‖₂ over ``plants``
    at ``|u| ≤ budget`` (+∞ for a run that fails or a design that cannot be built).  Every
    (request, plant) run of one round of the searches is one lockstep batch; the first
    batch also runs ``extra`` (other runs at the same budget, results in
    ``extra_results``).  The run of each request on ``plants[0]`` is kept in ``first``
    (by family and gains), so the tuned law's run there need not be repeated.
    """

    spaces: Sequence[Any]
    robot: FlexibleJointRobot
    ref: Sinusoid
    plants: Sequence[FlexibleJointRobot]
    T: float
    budget: float
    extra: _Runs = field(default_factory=list)
    extra_results: list[SimulationResult] = field(default_factory=list)
    first: dict[tuple[int, tuple[tuple[str, float], ...]], SimulationResult] = field(
        default_factory=dict)

    def __call__(self, requests: Sequence[tuple[int, Mapping[str, float]]]) -> list[float]:
        """One value per request (the median ‖e‖₂ over the plants)."""
        spaces, plants = self.spaces, self.plants
        built = _built({j: partial(spaces[i].build, self.robot, self.ref, g, None)
                        for j, (i, g) in enumerate(requests)})
        ok = {j: c for j, c in built.items() if not isinstance(c, FjrPinError)}
        extra, self.extra = self.extra, []
        ran = iter(run_closed_loops([(p, c, None) for c in ok.values() for p in plants]
                                    + extra, self.T, torque_limit=self.budget))
        value = dict.fromkeys(range(len(requests)), math.inf)
        for j in ok:
            runs = [next(ran) for _ in plants]
            i, g = requests[j]
            self.first[(i, tuple(sorted(g.items())))] = runs[0]
            value[j] = float(np.median([r.metrics["e_l2"] if r.success else math.inf
                                        for r in runs]))
        self.extra_results += list(ran)
        return [value[j] for j in range(len(requests))]


def _hinf8(st: _Study) -> dict[str, HinfTrackingController]:
    """Table III's H∞ designs for q_d = sin 8t (built once, kept in ``st.hinf8``)."""
    if not st.hinf8:
        robot, ref8 = st.robot, st.ref8
        st.hinf8 = {
            "linear H∞": HinfTrackingController(robot, ref8, penalty="paper", degree=1),
            "nonlinear H∞ (d=3)": HinfTrackingController(robot, ref8, penalty="paper",
                                                         degree=3),
            "nonlinear H∞, schedule=reference": HinfTrackingController(
                robot, ref8, penalty="paper", degree=3, schedule="reference"),
        }
    return st.hinf8


def _table3(st: _Study) -> None:
    """Table III: q_d = sin 8t, the fairly tuned composite laws against the H∞ designs."""
    from fjr_pin.control.tuning import BASELINE_SPACES, tune_gains_together

    robot, opt, rep, out, T = st.robot, st.opt, st.rep, st.out, st.T
    ref8 = st.ref8
    hinf8 = _hinf8(st)
    free = st.ran["table3"]
    budget = 1.5 * max(r.metrics["u_linf"] for r in free)
    tune_plants = [robot] + [robot.perturbed(0.1, seed=s_) for s_ in range(opt.tuning_plants)]
    notes6: list[str] = []
    tracks: dict[str, bool] = {}
    families = {"composite PID [7]": BASELINE_SPACES["composite PID"],
                "composite H∞ [8]": BASELINE_SPACES["composite H∞"]}
    # both searches together: one batch per round of their requests; speculate=True also
    # runs, with each sweep, the points a first widening would try (same search, fewer rounds)
    spaces = list(families.values())
    # same actuators for everybody: |u| ≤ budget (the H∞ runs go with the first round)
    objective = _TunedObjective(spaces, robot, ref8, tune_plants, T, budget,
                                extra=[(robot, c, None) for c in hinf8.values()])
    searches = tune_gains_together(
        objective, [sp.ranges for sp in spaces], points=opt.tuning_points,
        rounds=opt.tuning_rounds, max_widen=2, starts=[sp.defaults for sp in spaces],
        speculate=True)
    if objective.extra:  # no round ran (nothing to tune)
        objective([])
    runs8 = dict(zip(hinf8, objective.extra_results, strict=True))
    tuned: dict[str, Any] = dict(zip(families, searches, strict=True))
    # the tuned law's run on the nominal plant is the search's own (same plant, x0, budget)
    finals = [objective.first.get((i, tuple(sorted(tuned[name].gains.items()))))
              for i, name in enumerate(families)]
    todo = [i for i, r in enumerate(finals) if r is None]
    for i, r in zip(todo, run_closed_loops(
            [(robot, spaces[i].build(robot, ref8, tuned[list(families)[i]].gains, None), None)
             for i in todo], T, torque_limit=budget), strict=True):
        finals[i] = r
    for name, r8 in zip(families, finals, strict=True):
        assert r8 is not None
        search = tuned[name]
        runs8[name] = r8
        tracks[name] = bool(r8.success) and r8.metrics["e_linf_tail"] <= 0.1 * 1.0
        notes6.append(f"{name}: {search.describe()}; median ‖e‖₂ over the tuning plants "
                      f"{search.value:.4g}"
                      + ("" if tracks[name] else
                         f" — **cannot track** sin 8t within the budget (tail ‖e‖∞ "
                         f"{r8.metrics['e_linf_tail']:.3g} rad > 0.1 rad = 10 % of the "
                         "amplitude); not counted as a win"))
    rows3 = []
    for name, r in runs8.items():
        gains = tuned[name].describe() if name in tuned else "defaults (γ = 2γ*)"
        rows3.append([name, gains, r.success, *(r.metrics[k] for k in METRICS),
                      r.metrics["u_l2"], saturated_time(r, budget)])
    rep.h2("6. Table III: q_d = sin 8t, composite controllers vs H∞")
    rep.para(
        "Paper (reading uncertain): composite PID ‖e‖₂ 0.21, ‖e‖∞ 0.152, effort 7.10e5; "
        "composite H∞ 0.52, 0.39, 0.54e5; nonlinear H∞ 0.132, 0.41, 0.04e5.  Ours from "
        f"x*(0).  Same actuators: every controller runs with |u| ≤ {budget:.4g} N·m (1.5× "
        "the largest peak torque of the unconstrained H∞ designs).  Fair tuning "
        "(`fjr_pin.control.tuning`): each composite controller's own gains minimise the "
        f"median ‖e‖₂ over the nominal plant and {opt.tuning_plants} ±10 % plant(s) "
        f"({opt.tuning_points}-point log grids, {opt.tuning_rounds} round(s), ranges "
        "widened until the optimum is interior or reported at the edge).  Effort is the "
        "total torque ‖u‖₂: the composite laws use the rigid-model feedforward (they do "
        "not know q_d⁽⁴⁾), so their Δu = u − u* would count the feedforward they lack."
    )
    for note in notes6:
        rep.para(note)
    rep.table(["controller", "gains", "success", *METRICS, "u_l2", "t_saturated [s]"], rows3)
    rep.files.append(write_csv(out / "table3.csv", ["controller", "gains", "success",
                                                      *METRICS, "u_l2", "t_saturated"], rows3))
    comparison_figures(runs8, out, "table3_sin8t", rep,
                        f"q_d = sin 8t from x*(0), |u| ≤ {budget:.4g} N·m")
    nl_u = runs8["nonlinear H∞ (d=3)"].metrics["u_l2"]
    comp = {k: runs8[k].metrics["u_l2"] for k in tuned}
    v6, untracked = verdict_effort_vs_baselines(nl_u, comp, tracks)
    rep.claim("much less effort than composite PID and composite H∞", v6,
              f"total effort ‖u‖₂ NL {nl_u:.4g} vs "
              + ", ".join(f"{k} {v:.4g}" + (" (does not track)" if k in untracked else "")
                          for k, v in comp.items())
              + f"; rule: ≤ ½ of every tracking composite law at |u| ≤ {budget:.4g} N·m")


def _schedule_runs(st: _Study) -> _Runs:
    """Build the fixed and the scheduled design of section 7; their runs on both plants."""
    robot = st.robot
    ref = Sinusoid(1.0, 2.0, offset=1.2)  # 0.2 … 2.2 rad: through the horizontal
    e0 = np.array([0.2, 0.0, 0.0, 0.0])
    st.schedule_plants = [("nominal", robot),
                          ("perturbed (seed 7)", robot.perturbed(0.1, seed=7))]
    st.schedule_cases = [(label, HinfTrackingController(robot, ref, penalty="paper",
                                                        degree=3, schedule=label))
                         for label in ("fixed", "reference")]
    return [(plant, c, c.desired(0.0)[0] + e0) for _, c in st.schedule_cases
            for _, plant in st.schedule_plants]


def _schedule_section(st: _Study) -> None:
    """schedule="reference" vs "fixed" where the operating point moves a lot."""
    rep = st.rep
    rows = []
    out: dict[str, dict[str, float]] = {}
    plants, cases = st.schedule_plants, st.schedule_cases
    ran = iter(st.ran["schedule"])
    for label, c in cases:
        for plant_label, _ in plants:
            r = next(ran)
            out[f"{label}/{plant_label}"] = r.metrics
            rows.append([f"schedule={label}", plant_label, len(c.designs), r.success,
                         *(r.metrics[k] for k in METRICS)])
    rep.h2("7. schedule=\"reference\" vs \"fixed\"")
    rep.para("q_d = 1.2 + sin 2t swings the link from 0.2 to 2.2 rad, through the horizontal, "
             "so the linearisation of the error system changes sign in its gravity term. "
             "Start error 0.2 rad.  The fixed design sits at the mean position 1.2 rad; the "
             "scheduled one blends 8 designs along the reference.")
    rep.table(["controller", "plant", "designs", "success", *METRICS], rows)
    rep.files.append(write_csv(rep.out / "schedule.csv", ["controller", "plant", "designs",
                                                            "success", *METRICS], rows))
    f_, r_ = out["fixed/nominal"], out["reference/nominal"]
    rep.para(f"Nominal plant: ‖e‖₂ {r_['e_l2']:.4g} (reference) vs {f_['e_l2']:.4g} (fixed), "
             f"ratio {r_['e_l2'] / f_['e_l2']:.3g}.")


