"""The paper's 2-DOF study (Yang & Fu arm): controllers on nominal and perturbed plants."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fjr_pin.robot.catalog import load_robot
from fjr_pin.robot.reference import Sinusoid
from fjr_pin.studies.common import (
    Report,
    StudyOptions,
    animation,
    comparison,
    study_entry,
)
from fjr_pin.studies.verdicts import (
    NOT_TESTED,
    compare,
    verdict_effort_vs_baselines,
    verdict_tracks_with_less_effort,
)

__all__ = ["paper_2dof"]


@study_entry
def paper_2dof(out_dir: str | Path, *, options: StudyOptions | None = None) -> Path:
    """The paper's 2-DOF case (Yang–Fu arm): tracking errors of both joints per controller."""
    opt = options or StudyOptions()
    out = Path(out_dir)
    t0 = time.perf_counter()
    robot = load_robot("yang_fu_2dof")
    ref = Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    rep = Report("Taghirad & Shaterian (2005) reproduced: the 2-DOF Yang–Fu arm", out)
    rep.h2("Tracking q_d1 = 1 − 0.5 sin t, q_d2 = 1.2 − 0.4 sin t from x*(0)")
    comparison(robot, ref, opt.t_final, rep, "tracking_2dof", show=opt.progress)
    rep.h2("The same from an initial error of 0.1 rad on both links")
    off = np.zeros(8)
    off[:2] = 0.1
    runs_e = comparison(robot, ref, opt.t_final, rep, "tracking_2dof_error", off,
                         show=opt.progress)
    rep.h2("The same initial error on a plant with ±10 % parameter errors (seed 0)")
    comparison(robot, ref, opt.t_final, rep, "tracking_2dof_perturbed", off,
                show=opt.progress, plant=robot.perturbed(0.1, seed=0))
    if "nonlinear H∞ (d=3)" in runs_e and "linear H∞" in runs_e:
        nl, lin = runs_e["nonlinear H∞ (d=3)"].metrics, runs_e["linear H∞"].metrics
        ce, cu = compare(nl["e_l2"], lin["e_l2"]), compare(nl["du_l2"], lin["du_l2"])
        rep.claim("NL H∞ tracks as well or better with less effort than linear H∞ (2-DOF)",
                  verdict_tracks_with_less_effort(ce, cu),
                  f"NL vs linear: ‖e‖₂ {ce.text()}, ‖Δu‖₂ {cu.text()}")
    comp = {k: v.metrics["u_l2"] for k, v in runs_e.items() if k.startswith("composite")}
    if comp and "nonlinear H∞ (d=3)" in runs_e:
        nl_u = runs_e["nonlinear H∞ (d=3)"].metrics["u_l2"]
        amp = 0.4  # the smaller reference amplitude [rad]
        tr = {k: bool(runs_e[k].success) and runs_e[k].metrics["e_linf_tail"] <= 0.1 * amp
              for k in comp}
        v, untracked = verdict_effort_vs_baselines(nl_u, comp, tr)
        # the rule needs fairly tuned baselines; these run at their default gains, so the
        # claim is not tested here (the tuned comparison is `reproduce suite`)
        rep.claim("much less effort than the composite controllers (2-DOF, default gains)",
                  NOT_TESTED,
                  f"total effort ‖u‖₂ NL {nl_u:.4g} vs "
                  + ", ".join(f"{k} {x:.4g}" + (" (does not track)" if k in untracked else "")
                              for k, x in comp.items())
                  + f"; the composite laws run at their default gains, not fairly tuned, so "
                  f"the rule (which would say \"{v}\") is not applied; the tuned comparison "
                  "is `fjr-pin reproduce suite`")
    if opt.animation and "nonlinear H∞ (d=3)" in runs_e:
        animation(robot, runs_e["nonlinear H∞ (d=3)"], out, rep)
    setup = (
        "Robot `yang_fu_2dof`: point masses m1 = m2 = 1 kg at the ends of l1 = l2 = 1 m links "
        "in a vertical plane, J = 0.1 kg·m², k = 100 N·m/rad, no damping, q = 0 hanging "
        "down.  Reference as read from the extraction (most likely reading; the other "
        "candidate is q_d1 = −0.5 sin t).  Baselines at their documented default gains (the "
        "1-DOF study does the fair-effort tuning).  "
        f"Runs of {opt.t_final:g} s, 1 kHz ZOH.  Wall time {time.perf_counter() - t0:.1f} s."
    )
    return rep.write(setup)


