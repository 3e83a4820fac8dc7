r"""Where does the nonlinear H∞ design beat the linear one?  Degree 1 vs 3 vs 5.

Cases (every one on the nominal plant, 1 kHz zero-order hold, the default penalty
``"auto"`` unless the row says ``paper``):

* **large initial error**: x(0) = x*(0) + [e₀·1, 0, e₀·1, 0] (links and motors displaced
  together, rates zero) for e₀ ∈ {0.2, 0.5, 1.0} rad; metric ‖e‖₂ over ``T`` s (a run that
  fails counts as ∞);
* **fast reference**: a sinusoid near the robot's speed limit from x*(0) + 0.05 rad;
  metric ‖e‖₂;
* **region of attraction**: bisection by simulation (``fp.region_of_attraction``) along 16
  seeded directions in the position-error subspace (δq, δθ; rates zero), radius in rad,
  s ≤ ``S_MAX``; metric the mean radius (larger is better).

Robots: the paper's 1-DOF arm (sin 5t, the paper's reference), the 2-DOF Yang–Fu arm
(q_d = [1 − 0.5 sin t, 1.2 − 0.4 sin t]) and a flexible UR5 (k = 5·10⁴ N·m/rad,
J = 0.4 kg·m² on every joint: √(k/J) = 354 rad/s, well below the 1 kHz Nyquist rate
3142 rad/s).  Actuator limits: the UR5's URDF efforts (150/28 N·m); the 1-DOF and 2-DOF
URDFs have none, so their limit is 2× the reference's feedforward peak.  The design and
the simulation use the same limits.

The table prints each degree's metric, the ratios d3/d1 and d5/d1, and "NL wins" where a
nonlinear degree is ≥ 10 % better (‖e‖₂ ≤ 0.9× or radius ≥ 1.1×).  Extra rows try the levers
the theory offers: γ closer to γ* (``gamma_factor = 1.1``, on the paper's unit penalty and on
the auto penalty), the scheduled design, and a **nonlinear penalty** on the auto weights,

.. math::  h(x) = \big[\sqrt{Q_q}\,(\delta q + \delta q^3/\bar e^2),\ \sqrt{Q_{\dot q}}\,
           \delta\dot q,\ \sqrt{Q_\theta}\,\delta\theta,\ \sqrt{Q_{\dot\theta}}\,
           \delta\dot\theta\big],

Q and R those of ``penalty="auto"`` (ρ included), ē = :data:`CUBIC_SCALE` rad: the link
error costs twice its quadratic weight at δq = ē, so only large errors see the cubic term
(a degree-1 design ignores it: its penalty is the linear part).

``--variants "auto;paper;..."`` runs a subset (names as printed in the row labels).

Run: ``python benchmarks/nonlinear_vs_linear.py [--quick] [--robots 1dof,2dof,ur5]``
(the full run takes tens of minutes on a loaded 2-core machine; ``--quick`` uses 4
directions and the 1-DOF arm only).  The pin.aba time of this machine is printed with the
design times for scale.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

import fjr_pin as fp
from fjr_pin.control.auto_penalty import effort_limits

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _util import table  # noqa: E402

S_MAX = 3.0
WIN = 0.10
#: ē [rad] of the nonlinear penalty: the cubic link term equals the linear one at δq = ē
CUBIC_SCALE = 0.3


def _robot(name: str) -> tuple[fp.FlexibleJointRobot, fp.Reference, fp.Reference, float]:
    """(robot, reference, fast reference, T)."""
    from fjr_pin.robot.catalog import load_robot

    if name == "1dof":
        return (load_robot("spong_1dof"), fp.Sinusoid(1.0, 5.0), fp.Sinusoid(1.0, 12.0), 5.0)
    if name == "2dof":
        return (load_robot("yang_fu_2dof"), fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2]),
                fp.Sinusoid([-0.5, -0.4], 4.0, offset=[1.0, 1.2]), 5.0)
    if name != "ur5":
        raise SystemExit(f"unknown robot {name!r}: choose from 1dof, 2dof, ur5")
    robot = fp.FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=5e4, motor_inertia=0.4, motor_damping=0.0, link_damping=0.0)
    q0 = [0.0, -0.8, 0.8, 0.0, 0.0, 0.0]
    return (robot, fp.Sinusoid(0.2, 2.0, offset=q0, n_joints=6),
            fp.Sinusoid(0.2, 6.0, offset=q0, n_joints=6), 3.0)


def _limits(robot: fp.FlexibleJointRobot, ref: fp.Reference) -> np.ndarray:
    """The URDF effort limits, or 2× the reference's feedforward peak where there are none."""
    lim = effort_limits(robot)
    if np.all(np.isfinite(lim)):
        return lim
    c = fp.HinfTrackingController(robot, ref, degree=1, penalty="paper")
    return 2.0 * c.feedforward_peak()


def _design(robot: fp.FlexibleJointRobot, ref: fp.Reference, **kw: Any
            ) -> fp.HinfTrackingController:
    return fp.HinfTrackingController(robot, ref, torque_limit=_limits(robot, ref), **kw)


def _cubic_penalty(robot: fp.FlexibleJointRobot, ref: fp.Reference) -> dict[str, Any]:
    """``output`` and ``input_weight`` of the nonlinear penalty (module docstring)."""
    auto = _design(robot, ref, degree=1).auto
    assert auto is not None
    n = robot.n_joints
    w = [float(x) for x in np.sqrt(auto.state_weight)]
    names = ([f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]
             + [f"th{i + 1}" for i in range(n)] + [f"dth{i + 1}" for i in range(n)])
    out = [f"{w[i]!r}*{v} + {w[i] / CUBIC_SCALE**2!r}*{v}**3" if i < n else f"{w[i]!r}*{v}"
           for i, v in enumerate(names)]
    return {"output": out, "input_weight": auto.input_weight,
            "linear_part": auto.state_weight}


def _e_l2(robot: fp.FlexibleJointRobot, c: fp.HinfTrackingController, T: float,
          e0: float) -> float:
    n = robot.n_joints
    x0 = c.desired(0.0)[0].copy()
    x0[:n] += e0
    x0[2 * n:3 * n] += e0
    r = fp.simulate(robot, c, T, x0=x0,
                    options=fp.SimulationOptions(torque_limit=c.torque_limit, max_wall_time=300))
    return r.metrics["e_l2"] if r.success else math.inf


def _roa(robot: fp.FlexibleJointRobot, c: fp.HinfTrackingController, n_dir: int) -> float:
    n = robot.n_joints
    rng = np.random.default_rng(0)
    d = rng.standard_normal((n_dir, 2 * n))
    D = np.zeros((n_dir, 4 * n))
    D[:, :n], D[:, 2 * n:3 * n] = d[:, :n], d[:, n:]
    roa = fp.region_of_attraction(
        robot, c, directions=D, s_max=S_MAX, rtol=0.05, t_final=2.0, certify=False,
        progress=False,
        options=fp.SimulationOptions(torque_limit=c.torque_limit, max_wall_time=120),
    )
    return float(np.mean(roa.radii))


def _row(label: str, metric: str, values: dict[int, float], better: str) -> dict[str, Any]:
    row: dict[str, Any] = {"case": label, "metric": metric}
    base = values.get(1, math.nan)
    wins = []
    for d, v in values.items():
        row[f"d{d}"] = v
        if d == 1:
            continue
        ratio = v / base if base and math.isfinite(base) else math.nan
        row[f"r{d}"] = ratio
        if (better == "low" and ratio <= 1 - WIN) or (better == "high" and ratio >= 1 + WIN) \
                or (better == "low" and math.isinf(base) and math.isfinite(v)):
            wins.append(f"d={d}")
    row["wins"] = ", ".join(wins) if wins else "no"
    return row


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--robots", default="1dof,2dof,ur5")
    ap.add_argument("--directions", type=int, default=16)
    ap.add_argument("--skip-roa", action="store_true", help="no region-of-attraction rows")
    ap.add_argument("--variants", default=None,
                    help="semicolon-separated subset of auto; paper; paper, γ = 1.1γ*; "
                         "auto, γ = 1.1γ*; auto, cubic h(x); scheduled")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    robots = ["1dof"] if args.quick else args.robots.split(",")
    n_dir = 4 if args.quick else args.directions
    import pinocchio as pin

    r1 = _robot("1dof")[0]
    q, v, tau = np.zeros(1), np.zeros(1), np.zeros(1)
    t0 = time.perf_counter()
    for _ in range(2000):
        pin.aba(r1.model, r1.data, q, v, tau)
    aba = (time.perf_counter() - t0) / 2000
    print(f"pin.aba (1-DOF) on this machine: {aba * 1e6:.2f} µs", flush=True)
    rows: list[dict[str, Any]] = []
    cols = [("case", "case"), ("metric", "metric"), ("d1", "d = 1"), ("d3", "d = 3"),
            ("d5", "d = 5"), ("r3", "d3/d1"), ("r5", "d5/d1"), ("wins", "NL wins ≥ 10 %")]
    for name in robots:
        robot, ref, fast, T = _robot(name)
        degrees = (1, 3) if name == "ur5" else (1, 3, 5)
        variants: list[tuple[str, dict[str, Any]]] = [("auto", {}),
                                                      ("paper", {"penalty": "paper"})]
        if name != "ur5":
            variants += [("paper, γ = 1.1γ*", {"penalty": "paper", "gamma_factor": 1.1})]
        variants += [("auto, γ = 1.1γ*", {"gamma_factor": 1.1}),
                     ("auto, cubic h(x)", _cubic_penalty(robot, ref))]
        chosen = None if args.variants is None else set(args.variants.split(";"))
        for vname, kw in variants:
            if chosen is not None and vname not in chosen:
                continue
            kws = {d: dict(kw) for d in degrees}
            for d in degrees:  # a degree-1 design sees only the linear part of h(x)
                lin = kws[d].pop("linear_part", None)
                if lin is not None and d == 1:
                    kws[d] = {"state_weight": lin, "input_weight": kws[d]["input_weight"]}
            make: dict[int, Callable[[fp.Reference], fp.HinfTrackingController]] = {
                d: functools.partial(_design, robot, degree=d, **kws[d]) for d in degrees
            }
            t0 = time.perf_counter()
            ctrls = {d: make[d](ref) for d in degrees}
            design = time.perf_counter() - t0
            print(f"[{name}, {vname}] designs in {design:.1f} s "
                  f"({design / aba:.3g} pin.aba calls)", flush=True)
            for e0 in (0.2, 0.5, 1.0):
                vals = {d: _e_l2(robot, c, T, e0) for d, c in ctrls.items()}
                rows.append(_row(f"{name} {vname}: e₀ = {e0} rad", "‖e‖₂", vals, "low"))
                print(rows[-1], flush=True)
            if vname in ("auto", "paper"):
                fc = {d: make[d](fast) for d in degrees}
                vals = {d: _e_l2(robot, c, T, 0.05) for d, c in fc.items()}
                rows.append(_row(f"{name} {vname}: fast reference", "‖e‖₂", vals, "low"))
                print(rows[-1], flush=True)
            if args.skip_roa:
                continue
            vals = {d: _roa(robot, c, n_dir) for d, c in ctrls.items()}
            rows.append(_row(f"{name} {vname}: ROA, {n_dir} directions", "mean radius [rad]",
                             vals, "high"))
            print(rows[-1], flush=True)
        if name != "ur5" and (chosen is None or "scheduled" in chosen):
            sch = {d: _design(robot, ref, degree=d, schedule="reference", penalty="paper")
                   for d in (1, 3)}
            vals = {d: _e_l2(robot, c, T, 0.5) for d, c in sch.items()}
            rows.append(_row(f"{name} paper, scheduled: e₀ = 0.5 rad", "‖e‖₂", vals, "low"))
            print(rows[-1], flush=True)
    print()
    print(table(rows, cols))


if __name__ == "__main__":
    main()
