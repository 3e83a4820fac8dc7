"""The paper's 1-DOF study (Taghirad & Shaterian 2005, Tables I–III, Figures 4–9) and its claims."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from fjr_pin._progress import progress as _progress
from fjr_pin.control import HinfTrackingController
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
    result_row,
    roa_plots,
    run_closed_loop,
    save_plots,
    settling_time,
    write_csv,
)

__all__ = ["paper_1dof"]


def paper_1dof(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """Reproduce the paper's 1-DOF studies (Tables I–III, Figure 6, weights, robustness)."""
    opt = options or StudyOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    robot = load_robot("spong_1dof")
    T = opt.t_final
    ref5 = Sinusoid(1.0, 5.0)
    rep = Report("Taghirad & Shaterian (2005) reproduced: the 1-DOF flexible-joint robot", out)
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
        res = run_closed_loop(robot, c, T, x0)
        rows.append(result_row(cname, res, [sname]))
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
    rep.files.append(write_csv(out / "table1.csv", ["controller", "start", "success",
                                                      *METRICS], rows))
    save_plots(results_small, out, "table1_small_error", rep)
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
    from fjr_pin.sim.roa import _converges, region_of_attraction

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
    rep.files.append(write_csv(out / "figure6_gamma_grid.csv",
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
        roa_plots(roa, c, out, f"roa_d{deg}", rep)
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
        r = run_closed_loop(robot, c, T, x_star0 + e_small)
        res2[deg] = (c, r)
        rows2.append([c.name, c.gamma_star, c.gamma, r.success,
                      *(r.metrics[k] for k in METRICS)])
    rep.h2("3. Table II: weighted penalty z = [10000x1, 100x2, 100x3, 100x4, u]")
    rep.para("Paper (reading uncertain): linear H∞ ‖e‖∞ 0.42, ‖e‖₂ 0.137, ‖Δu‖₂ 5375, "
             "‖Δu‖∞ 362; nonlinear H∞ 0.41, 0.132, 4030, 353.  Ours, same start "
             "x*(0) + [0.1, 0, 0, 0]:")
    rep.table(["controller", "γ*", "γ", "success", *METRICS], rows2)
    rep.files.append(write_csv(out / "table2.csv", ["controller", "gamma_star", "gamma",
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
            r = run_closed_loop(robot, c, T, x_star0 + e_small)
            peaks[label] = r.metrics["u_linf"]
            rows4.append([label, c.gamma, r.success, *(r.metrics[k] for k in METRICS)])
        except FjrPinError as exc:
            rows4.append([label, "failed: " + str(exc)[:80]] + [float("nan")] * 7)
    rep.h2("4. Nonlinear weighting z1 = 5000x1 + 12000x1² + 15000x1³")
    rep.para("Both designs degree 3, other outputs 100x2, 100x3, 100x4, same start. "
             "(For |x1| < 0.1 the quadratic and cubic terms change the weight by < 25 %.)")
    rep.table(["penalty", "γ", "success", *METRICS], rows4)
    rep.files.append(write_csv(out / "weights.csv", ["penalty", "gamma", "success",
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
        r = run_closed_loop(plant, c_nl, T, x_star0 + e_small)
        worst = max(worst, r.metrics["e_linf"] if r.success else math.inf)
        rows5.append(["corner " + " ".join(f"{k}{'+' if s > 0 else '−'}" for k, s
                                           in zip(keys, signs, strict=True)), r.success,
                      *(r.metrics[k] for k in METRICS)])
    mc = []
    for i in range(opt.monte_carlo):
        plant = robot.perturbed(0.1, seed=1000 + i)
        r = run_closed_loop(plant, c_nl, T, x_star0 + e_small)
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
        rep.files.append(write_csv(out / "robustness_monte_carlo.csv",
                                    ["seed", "success", *METRICS],
                                    [[1000 + i, r.success, *(r.metrics[k] for k in METRICS)]
                                     for i, r in enumerate(mc)]))
    rep.files.append(write_csv(out / "robustness_corners.csv", ["plant", "success",
                                                                  *METRICS], rows5))
    ratio = worst / nominal.metrics["e_linf"]
    rep.claim("with ±10 % parameter error tracking degrades only slightly", ratio <= 2.0,
              f"worst ‖e‖∞ {worst:.4g} vs nominal {nominal.metrics['e_linf']:.4g} "
              f"(ratio {ratio:.3g}; paper: ‖e‖₂ 0.17, ‖e‖∞ 0.44)")

    # ---------------------------------------------------------------- Table III
    next(bar)
    from fjr_pin.control.baselines import CompositeHinf, CompositePID
    from fjr_pin.control.tuning import tune_gain_scale

    ref8 = Sinusoid(1.0, 8.0)
    nl8 = HinfTrackingController(robot, ref8, degree=3)
    runs8: dict[str, SimulationResult] = {}
    runs8["linear H∞"] = run_closed_loop(robot, HinfTrackingController(robot, ref8, degree=1), T)
    runs8["nonlinear H∞ (d=3)"] = run_closed_loop(robot, nl8, T)
    runs8["nonlinear H∞, schedule=reference"] = run_closed_loop(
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
            r = run_closed_loop(robot, c, T)
            return {**r.metrics, "success": float(r.success)}

        try:
            tr = tune_gain_scale(make, evaluate, budget=budget,
                                 scales=opt.tuning_scales, effort="u_linf")
            tuned[name] = tr
            runs8[name] = run_closed_loop(robot, tr.controller, T)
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
    rep.files.append(write_csv(out / "table3.csv", ["controller", "gain_scale", "success",
                                                      *METRICS, "u_l2"], rows3))
    save_plots(runs8, out, "table3_sin8t", rep)
    nl_du = runs8["nonlinear H∞ (d=3)"].metrics["du_l2"]
    comp = {k: v.metrics["du_l2"] for k, v in runs8.items() if k.startswith("composite")}
    c6 = bool(comp) and all(nl_du <= 0.5 * v for v in comp.values())
    rep.claim("much less effort than composite PID and composite H∞", c6 if comp else None,
              f"‖Δu‖₂ NL {nl_du:.4g} vs " + ", ".join(f"{k} {v:.4g}" for k, v in comp.items()))
    _schedule_section(robot, opt, rep)
    for _ in bar:
        pass
    if opt.animation:
        animation(robot, results_small["nonlinear H∞ (d=3)"], out, rep)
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


def _schedule_section(robot: FlexibleJointRobot, opt: StudyOptions, rep: Report) -> None:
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
            r = run_closed_loop(plant, c, opt.t_final, x0)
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


