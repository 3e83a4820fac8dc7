"""Output feedback: tracking from encoders through an observer, against full-state feedback.

For each robot, plant and sensor set the same tracking controller runs twice: on the full
state (the reference run) and as ``fp.ObserverBased(ctrl, sensors, observer)`` on the
sampled measurements, 1 kHz zero-order hold.  The table gives ‖e‖₂ and its ratio to the
full-state run, and the estimation error after the transient (RMS over the second half of
the run, the largest joint, for positions and rates).

Targets, on the ratio of the median ‖e‖₂ over the plants to the full-state median:

* q and θ with 1e-4 rad noise, each observer: ≤ 1.3;
* motor encoders only (θ with 1e-5 rad noise; θ̇, q and q̇ estimated): ≤ 2, every run
  completed;
* q and θ quantised to 2^17 counts/rev, no noise: reported.

Robots: the 2-DOF Yang–Fu arm (k = 100 N·m/rad, J = 0.1 kg·m²; q_d = [1 − 0.5 sin t,
1.2 − 0.4 sin t], 0.1 rad initial error on both links, nonlinear H∞ of degree 3 with the
default penalty) and a flexible UR5 (example-robot-data; harmonic-drive-like
k = [6e4, 6e4, 3e4, 1e4, 1e4, 1e4] N·m/rad and reflected J = [0.4, 0.4, 0.2, 0.1, 0.1,
0.1] kg·m², so √(k/J) = 316–387 rad/s, well below the 3142 rad/s Nyquist rate of 1 kHz;
q_d = 0.2 sin 2t on every joint, 0.05 rad initial link error, nonlinear H∞ of degree 3
with h = [100q, 10q̇, 100θ, 10θ̇]).  Plants: nominal and ``--plants`` ±10 % plants
(``robot.perturbed(0.1, seed)``, seeds 0, 1, …; default 2).  A second table runs every
controller of the library on the 2-DOF arm from q and θ (1e-4 rad) with
``observer="auto"``.

The controller's cost per sample is quoted as a ratio to one ``pinocchio.aba`` call on the
same arm measured in the same run.

Run: ``python benchmarks/output_feedback.py [--t-final 5] [--plants 2] [--quick]``
(about 6 min of CPU at the defaults).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin.control import CompositeHinf, CompositePID, LinearHinf, MotorPD, TrackingController

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import table  # noqa: E402

SENSOR_SETS: list[tuple[str, dict[str, Any]]] = [
    ("q, θ; 1e-4 rad", {"measure": ("q", "theta"), "noise_std": 1e-4}),
    ("θ; 1e-5 rad", {"measure": ("theta",), "noise_std": 1e-5}),
    ("q, θ; 2^17 counts/rev", {"measure": ("q", "theta"), "resolution": 2**17}),
]
TARGETS = {"q, θ; 1e-4 rad": 1.3, "θ; 1e-5 rad": 2.0}
UR5_K = [6e4, 6e4, 3e4, 1e4, 1e4, 1e4]
UR5_J = [0.4, 0.4, 0.2, 0.1, 0.1, 0.1]


def _aba_time(robot: fp.FlexibleJointRobot, reps: int = 2000) -> float:
    model, data = robot.model, robot.model.createData()
    q, v, tau = np.zeros(robot.n_joints), np.zeros(robot.n_joints), np.zeros(robot.n_joints)
    pin.aba(model, data, q, v, tau)
    t0 = time.perf_counter()
    for _ in range(reps):
        pin.aba(model, data, q, v, tau)
    return (time.perf_counter() - t0) / reps


def robots() -> list[dict[str, Any]]:
    """The two set-ups: robot, reference, controller factory, initial offset."""
    arm = fp.load_robot("yang_fu_2dof")
    ref2 = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    off2 = np.zeros(8)
    off2[:2] = 0.1
    ur5 = fp.FlexibleJointRobot.from_example_robot_data("ur5", stiffness=UR5_K,
                                                        motor_inertia=UR5_J)
    n = ur5.n_joints
    ref6 = fp.Sinusoid(0.2, 2.0, n_joints=n)
    Q = np.concatenate([np.full(n, w**2) for w in (100.0, 10.0, 100.0, 10.0)])
    off6 = np.zeros(4 * n)
    off6[:n] = 0.05
    return [
        {"name": "2-DOF arm", "robot": arm, "offset": off2,
         "make": lambda: fp.HinfTrackingController(arm, ref2, degree=3)},
        {"name": "UR5", "robot": ur5, "offset": off6,
         "make": lambda: fp.HinfTrackingController(ur5, ref6, degree=3, state_weight=Q)},
    ]


def _estimation_tail(res: fp.SimulationResult) -> tuple[float, float]:
    """RMS over the second half of the run of the estimation error, worst joint:
    (positions q and θ [rad], rates q̇ and θ̇ [rad/s])."""
    assert res.estimation_error is not None
    n = res.n_joints
    ee = res.estimation_error[:-1]
    ee = ee[ee.shape[0] // 2:]
    rms = np.sqrt(np.nanmean(ee**2, axis=0))
    pos = np.concatenate([rms[:n], rms[2 * n:3 * n]])
    rate = np.concatenate([rms[n:2 * n], rms[3 * n:]])
    return float(pos.max()), float(rate.max())


def run_case(ctrl: TrackingController, plant: fp.FlexibleJointRobot, t_final: float,
             x0: np.ndarray, sensors: fp.Sensors | None, observer: str | None) -> dict[str, Any]:
    """One simulation; the row's figures."""
    t0 = time.perf_counter()
    if sensors is None:
        res = fp.simulate(plant, ctrl, t_final, x0=x0)
        tail: tuple[float, float] = (float("nan"), float("nan"))
    else:
        ob = fp.ObserverBased(ctrl, sensors, observer or "auto")
        res = fp.simulate(plant, ob, t_final, x0=x0, sensors=sensors)
        tail = _estimation_tail(res)
    steps = max(1, res.t.size - 1)
    return {"status": res.status, "e_l2": res.metrics["e_l2"],
            "e_linf_tail": res.metrics["e_linf_tail"], "pos_err": tail[0], "rate_err": tail[1],
            "ctrl_us": 1e6 * res.timings.get("controller", float("nan")) / steps,
            "wall": time.perf_counter() - t0}


def motor_encoders_only(t_final: float, plants: int) -> bool:
    """The default ``HinfTrackingController(robot, ref)`` of each set-up from θ alone
    (1e-5 rad noise, ``observer="auto"``) against the same design on the full state, on
    the nominal plant and ``plants`` ±10 % plants (seeds 100, 101, …), from x*(0) plus
    0.05 rad on every link.  Prints each run and the ratio of the medians of ‖e‖₂ over
    the plants; returns whether it is ≤ 2 on every robot with every run completed."""
    print(f"Motor encoders only, default H∞ design, {t_final:g} s, nominal + {plants} "
          "±10 % plants (target: median ‖e‖₂ within 2x of full-state feedback)")
    ok = True
    for setup in robots():
        robot = setup["robot"]
        n = robot.n_joints
        ref = setup["make"]().reference
        ctrl = fp.HinfTrackingController(robot, ref, progress=False)
        full_e, of_e = [], []
        for seed in [None, *range(100, 100 + plants)]:
            plant = robot if seed is None else robot.perturbed(0.1, seed=seed)
            x0 = np.array(ctrl.desired(0.0)[0])
            x0[:n] += 0.05
            full = run_case(ctrl, plant, t_final, x0, None, None)
            sensors = fp.Sensors(("theta",), noise_std=1e-5, seed=7)
            r = run_case(ctrl, plant, t_final, x0, sensors, "auto")
            full_e.append(full["e_l2"])
            of_e.append(r["e_l2"] if r["status"] == "completed" else np.inf)
            print(f"  {setup['name']:9s} plant {seed or 'nominal'}: full state "
                  f"{full['e_l2']:.4g}, θ only {r['e_l2']:.4g} ({r['status']}), ratio "
                  f"{of_e[-1] / full_e[-1]:.3g}", flush=True)
        ratio = float(np.median(of_e) / np.median(full_e))
        met = ratio <= 2.0 and all(np.isfinite(of_e))
        ok &= met
        print(f"{setup['name']}: median ratio {ratio:.3g}, worst plant "
              f"{max(o / f for o, f in zip(of_e, full_e, strict=True)):.3g}: "
              f"{'PASS' if met else 'FAIL'}", flush=True)
    return ok


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--plants", type=int, default=2, help="±10 %% plants besides nominal")
    ap.add_argument("--quick", action="store_true", help="1 s runs, nominal plant only")
    ap.add_argument("--motor-only", action="store_true",
                    help="only the motor-encoder check of the default design")
    args = ap.parse_args(argv)
    T = 1.0 if args.quick else args.t_final
    motor_encoders_only(T, 0 if args.quick else max(args.plants, 5))
    if args.motor_only:
        return
    rows: list[dict[str, Any]] = []
    for setup in robots():
        robot = setup["robot"]
        aba = _aba_time(robot)
        ctrl = setup["make"]()
        seeds: list[int | None] = [None] if args.quick else [None, *range(args.plants)]
        for seed in seeds:
            plant = robot if seed is None else robot.perturbed(0.1, seed=seed)
            label = "nominal" if seed is None else f"±10 % (seed {seed})"
            x0 = ctrl.desired(0.0)[0] + setup["offset"]
            full = run_case(ctrl, plant, T, x0, None, None)
            rows.append({"robot": setup["name"], "plant": label, "sensors": "full state",
                         "observer": "—", **full, "ratio": 1.0,
                         "ctrl_aba": full["ctrl_us"] / (1e6 * aba)})
            for sname, kw in SENSOR_SETS:
                sensors = fp.Sensors(seed=7, **kw)
                for obs in ("ekf", "hinf"):
                    r = run_case(ctrl, plant, T, x0, sensors, obs)
                    ratio = r["e_l2"] / full["e_l2"]
                    rows.append({"robot": setup["name"], "plant": label, "sensors": sname,
                                 "observer": "EKF" if obs == "ekf" else "H∞ filter", **r,
                                 "full": full["e_l2"], "ratio": ratio,
                                 "ctrl_aba": r["ctrl_us"] / (1e6 * aba)})
                    print(f"{setup['name']:9s} {label:18s} {sname:22s} {obs:4s} "
                          f"{r['status']} ratio {ratio:.3f} ({r['wall']:.0f} s)", flush=True)
    cols = [("robot", "robot"), ("plant", "plant"), ("sensors", "sensors"),
            ("observer", "observer"), ("status", "status"), ("e_l2", "‖e‖₂"),
            ("ratio", "vs full state"),
            ("e_linf_tail", "tail ‖e‖∞"), ("pos_err", "x̂ err pos [rad]"),
            ("rate_err", "x̂ err rate [rad/s]"), ("ctrl_aba", "controller / pin.aba")]
    print()
    print(f"Output feedback, {T:g} s runs, 1 kHz (x̂ errors: RMS over the second half, "
          "worst joint)")
    print(table(rows, cols))
    print()
    print("Ratio of the median ‖e‖₂ over the plants to the full-state median (a run that "
          "did not complete counts as ∞)")
    summary = []
    for key in dict.fromkeys((r["robot"], r["sensors"], r["observer"]) for r in rows
                             if r["sensors"] != "full state"):
        sel = [r for r in rows if (r["robot"], r["sensors"], r["observer"]) == key]
        of = np.median([r["e_l2"] if r["status"] == "completed" else np.inf for r in sel])
        ratio = float(of / np.median([r["full"] for r in sel]))
        target = TARGETS.get(key[1])
        met = "—" if target is None else "yes" if ratio <= target else "NO"
        summary.append({"robot": key[0], "sensors": key[1], "observer": key[2],
                        "ratio": ratio, "target": target or "report", "met": met})
    print(table(summary, [("robot", "robot"), ("sensors", "sensors"),
                          ("observer", "observer"), ("ratio", "median ratio"),
                          ("target", "target"), ("met", "met")]))

    # every controller of the library through the observer, 2-DOF arm, q and θ
    arm = fp.load_robot("yang_fu_2dof")
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    makers: dict[str, Callable[[], TrackingController]] = {
        "nonlinear H∞ (d=3)": lambda: fp.HinfTrackingController(arm, ref, degree=3),
        "linear H∞": lambda: LinearHinf(arm, ref),
        "composite PID": lambda: CompositePID(arm, ref),
        "composite H∞": lambda: CompositeHinf(arm, ref),
        "motor PD": lambda: MotorPD(arm, ref),
    }
    sensors = fp.Sensors(("q", "theta"), noise_std=1e-4, seed=7)
    rows2 = []
    for name, make in makers.items():
        ctrl = make()
        x0 = np.array(ctrl.desired(0.0)[0])  # a copy: desired() returns the memo
        x0[:2] += 0.1
        full = run_case(ctrl, arm, T, x0, None, None)
        r = run_case(ctrl, arm, T, x0, sensors, "auto")
        rows2.append({"controller": name, "full": full["e_l2"], "of": r["e_l2"],
                      "status": r["status"], "ratio": r["e_l2"] / full["e_l2"]})
    print()
    print("Every controller from q and θ (1e-4 rad), observer='auto', 2-DOF arm, nominal")
    print(table(rows2, [("controller", "controller"), ("full", "‖e‖₂ full state"),
                        ("of", "‖e‖₂ output feedback"), ("status", "status"),
                        ("ratio", "ratio")]))


if __name__ == "__main__":
    main()
