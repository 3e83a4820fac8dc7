"""Simulation throughput in units of ``pin.aba``: single runs, lockstep batches, campaigns.

Every figure is a ratio to one ``pinocchio.aba`` call on the same robot, measured in the
same run (the machine is shared; the load average is printed and stored):

* ``interval``: CPU time of one 1 ms control interval of a single run with one design
  (``schedule="fixed"``): simulate with the default DOPRI5, with ``method="RK4",
  rtol=1e-6``, with ``pinocchio.aba`` (the engine's numpy reference) instead of its
  compiled interval, or simulate_batch with B = 1, / aba CPU time, the median of
  interleaved rounds — target ≤ 15 for the 7-joint chain, degree 3; also the 7-joint
  chain's default controller (the pose schedule: its law blends eight designs);
* ``batch``: CPU time per loop-interval of a lockstep batch of B perturbed plants / aba;
* ``10 s run``: the CPU time per interval of a 10 s run (a short run takes the same
  compiled interval as a long one) — target ≤ 12 aba for the 7-joint chain, degree 3;
* ``monte_carlo``: 12 UR5 plants × 2 s on one core, sharing one design
  (``schedule="fixed"``), monte_carlo vs 12 simulate() calls
  of the same controller (each with its own copy, as a campaign needs), CPU time, a first
  pass from a fresh controller and the fastest of three with its memo warm; and against 12
  calls that share one warm controller (the fastest of three) — target ≥ 3×;
* ``cold start`` (``--cold-start``): the CPU time of ``fjr-pin simulate ur5 …
  --t-final 2`` in a new process with an empty numba cache (every kernel compiled) less
  that of a second one (the cache warm) — target ≤ 10 s;
* ``memory``: peak traced memory of V(x) over a 20 s, 1 kHz Panda-sized trajectory
  (n = 28, degree 4) evaluated in chunks, against the unchunked size — target ≤ 1 GB,
  flat in the number of samples.

With ``--record`` the run appends one JSON line to ``benchmarks/history.jsonl`` (commit,
machine, load, aba calibration, rows), which the performance page shows.

Run:  python benchmarks/batch_speed.py [--quick] [--interval-only] [--cold-start] [--record]
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import aba_seconds, append_history, machine, table  # noqa: E402

import fjr_pin as fp  # noqa: E402
from fjr_pin.control import HinfTrackingController  # noqa: E402
from fjr_pin.exceptions import ParameterError  # noqa: E402
from fjr_pin.hinf.polynomials import Polynomial, n_monomials  # noqa: E402
from fjr_pin.sim.batch import simulate_batch  # noqa: E402
from fjr_pin.sim.campaign import monte_carlo, sample_seeds  # noqa: E402
from fjr_pin.sim.simulate import simulate  # noqa: E402

URDF = Path(__file__).resolve().parent.parent / "urdf"


def _cpu(run: Any) -> tuple[float, Any]:
    """CPU seconds [s] of ``run()`` less its result's ``prepare`` time, and the result."""
    t0 = time.process_time()
    res = run()
    return time.process_time() - t0 - res.timings.get("prepare", 0.0), res


def _numpy_loop(run: Any) -> Any:
    """``run()`` with the engine's numpy reference (``pinocchio.aba``) instead of its
    compiled interval."""
    from fjr_pin.sim.engine import loop

    real = loop.stepper_for

    def reference(plants: Any, tab: Any, o: Any, h: float, reference: bool = False) -> Any:
        return real(plants, tab, o, h, True)

    loop.stepper_for = reference  # type: ignore[assignment]
    try:
        return run()
    finally:
        loop.stepper_for = real


def interval_cost(label: str, robot: fp.FlexibleJointRobot, ref: fp.Reference,
                  t_final: float, rounds: int = 7, penalty: str = "auto",
                  schedule: str = "fixed") -> dict[str, Any]:
    """CPU time of one 1 ms interval / aba CPU time, median over ``rounds`` interleaved
    rounds (each: an aba calibration, then every case): robust to a varying load.

    ``schedule="fixed"``: one design (the engine's cost); ``"auto"``: the default
    controller (for these robots the pose schedule, its law blending eight designs)."""
    ctrl = HinfTrackingController(robot, ref, degree=3, progress=False, penalty=penalty,
                                  schedule=schedule)  # type: ignore[arg-type]
    if schedule != "fixed":
        label = f"{label}, default schedule ({ctrl.schedule}, {len(ctrl.designs)} designs)"
    simulate(robot, ctrl, t_final)  # warm the caches (feedforward table, memo of x*, u*)
    cases: dict[str, Any] = {
        "simulate [aba]": lambda: simulate(robot, ctrl, t_final),
        "10 s run [aba]": lambda: simulate(robot, ctrl, 10.0),
        "RK4, rtol 1e-6 [aba]": lambda: simulate(
            robot, ctrl, t_final, options=fp.SimulationOptions(method="RK4", rtol=1e-6)),
        "batch B=1 [aba]": lambda: simulate_batch(robot, ctrl, t_final)[0],
    }
    try:  # an older fjr_pin has no engine
        import fjr_pin.sim.engine  # noqa: F401
    except ImportError:
        pass
    else:
        cases["numpy reference [aba]"] = lambda: _numpy_loop(
            lambda: simulate(robot, ctrl, t_final))
    try:  # an older fjr_pin (a "before" run) has no RK4
        cases["RK4, rtol 1e-6 [aba]"]()
    except ParameterError:
        del cases["RK4, rtol 1e-6 [aba]"]
    ratios: dict[str, list[float]] = {name: [] for name in cases}
    abas, res = [], {}
    for _ in range(rounds):
        aba = aba_seconds(robot.model, reps=1000, rounds=3, clock=time.process_time)
        abas.append(aba)
        for name, run in cases.items():
            cpu, res[name] = _cpu(run)
            ratios[name].append(cpu / (res[name].t.size - 1) / aba)
    ref_x = res["simulate [aba]"].x
    return {"case": f"{label}, degree 3, 1 kHz: one interval (CPU)",
            "aba_us": 1e6 * float(np.median(abas)),
            **{name: float(np.median(v)) for name, v in ratios.items()},
            "RK steps / interval": res["simulate [aba]"].n_steps / (ref_x.shape[0] - 1),
            **_rk4_columns(res, ref_x)}


def _rk4_columns(res: dict[str, Any], ref_x: Any) -> dict[str, float]:
    """RK4's steps per interval and its largest state difference to the DOPRI5 run."""
    rk4 = res.get("RK4, rtol 1e-6 [aba]")
    if rk4 is None:
        return {}
    return {"RK4 steps / interval": rk4.n_steps / (ref_x.shape[0] - 1),
            "RK4 max |Δx| vs DOPRI5": float(np.max(np.abs(rk4.x - ref_x)))}


def batch_cost(label: str, robot: fp.FlexibleJointRobot, ref: fp.Reference, t_final: float,
               B: int) -> dict[str, Any]:
    ctrl = HinfTrackingController(robot, ref, degree=3, progress=False)
    plants = [robot.perturbed(0.1, seed=s) for s in range(B)]
    simulate(robot, ctrl, t_final)
    aba = aba_seconds(robot.model, clock=time.process_time)
    t0 = time.process_time()
    single = [simulate(p, ctrl, t_final) for p in plants]
    t_single = time.process_time() - t0
    t0 = time.process_time()
    batch = simulate_batch(plants, ctrl, t_final)
    t_batch = time.process_time() - t0
    k = single[0].t.size - 1
    dev = max(float(np.max(np.abs(a.x - b.x))) for a, b in zip(single, batch, strict=True))
    return {"case": f"{label}: B = {B} loops × {t_final:g} s (CPU)", "aba_us": 1e6 * aba,
            "simulate [aba/loop-interval]": t_single / (B * k) / aba,
            "batch [aba/loop-interval]": t_batch / (B * k) / aba,
            "speed-up": t_single / t_batch, "max |Δx| batch vs single": dev}


def campaign_cost(t_final: float, samples: int, repeats: int = 3) -> dict[str, Any]:
    """CPU time of ``samples`` simulate() calls (each with its own deep copy of the
    controller, as a campaign needs) against monte_carlo on one core: a first pass from a
    fresh controller (every copy, and the campaign, build the feedforward table), then
    ``repeats`` passes reusing the controller (monte_carlo's batches share its memo, now
    warm), the minimum of each.  Also: the same simulate() calls sharing the one (warm)
    controller, the minimum of ``repeats`` rounds interleaved with the campaign's."""
    ur5 = fp.FlexibleJointRobot.from_example_robot_data("ur5", stiffness=500.0,
                                                         motor_inertia=0.5)
    ref = fp.Sinusoid(0.2, 2.0, n_joints=ur5.n_joints)
    ctrl = HinfTrackingController(ur5, ref, degree=3, progress=False, schedule="fixed")
    aba = aba_seconds(ur5.model, clock=time.process_time)
    seeds = sample_seeds(0, samples)

    def campaign() -> Any:
        return monte_carlo(ur5, ctrl, t_final=t_final, n_samples=samples, relative=0.1,
                           seed=0, progress=False)

    def copies() -> None:
        for s in seeds:
            simulate(ur5.perturbed(0.1, seed=s), copy.deepcopy(ctrl), t_final)

    def shared() -> None:
        for s in seeds:
            simulate(ur5.perturbed(0.1, seed=s), ctrl, t_final)

    t_sim, t_mc, t_shared = [], [], []
    for i in range(1 + repeats):
        t_sim.append(_cpu_of(copies))
        t_mc.append(_cpu_of(campaign))
        if i:
            t_shared.append(_cpu_of(shared))
    res = campaign()
    warm_sim, warm_mc, warm_shared = min(t_sim[1:]), min(t_mc[1:]), min(t_shared)
    return {"case": f"monte_carlo, {samples} UR5 plants × {t_final:g} s, one core (CPU)",
            "aba_us": 1e6 * aba, f"{samples} simulate() [s]": t_sim[0],
            "monte_carlo [s]": t_mc[0], "speed-up": t_sim[0] / t_mc[0],
            "2nd pass: simulate() [s]": warm_sim, "2nd pass: monte_carlo [s]": warm_mc,
            "2nd pass speed-up": warm_sim / warm_mc,
            f"{samples} simulate(), one shared controller [s]": warm_shared,
            "speed-up vs shared": warm_shared / warm_mc, "success": res.success_rate}


def _cpu_of(run: Any) -> float:
    """CPU seconds [s] of ``run()``."""
    t0 = time.process_time()
    run()
    return time.process_time() - t0


def cold_start_cost() -> dict[str, Any]:
    """CPU seconds of ``fjr-pin simulate ur5 …`` with an empty numba cache, then warm."""
    import os
    import resource
    import subprocess
    import tempfile

    cmd = [sys.executable, "-c", "import sys, fjr_pin_entry; sys.exit(fjr_pin_entry.main())",
           "simulate", "ur5", "--reference", "sin:0.2:2", "--stiffness", "2e4",
           "--motor-inertia", "0.5", "--t-final", "2", "--quiet"]
    cpu = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        for i in range(2):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([*cmd, "--out", str(Path(tmp) / f"run{i}")], env=env, check=True,
                           stdout=subprocess.DEVNULL)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return {"case": "cold start: fjr-pin simulate ur5 --t-final 2 (CPU)",
            "cold [s]": cpu[0], "warm [s]": cpu[1], "cold − warm [s]": cpu[0] - cpu[1],
            "target": "≤ 10 s", "met": cpu[0] - cpu[1] <= 10.0}


def memory_cost(samples: int) -> dict[str, Any]:
    """V of degree 4 in n = 28 states on ``samples`` trajectory points, chunked."""
    rng = np.random.default_rng(0)
    n = 28
    coeffs = tuple(rng.standard_normal((n_monomials(n, k),)) * 1e-3 for k in range(5))
    V = Polynomial(n, (), coeffs)
    X = rng.standard_normal((samples, n)) * 0.1
    tracemalloc.start()
    V(X)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    unchunked = samples * sum(n_monomials(n, k) for k in range(5)) * 8
    return {"case": f"V(x), n = 28, degree 4, {samples} samples", "peak [MiB]": peak / 2**20,
            "unchunked monomials [MiB]": unchunked / 2**20,
            "input [MiB]": X.nbytes / 2**20}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="shorter runs")
    p.add_argument("--interval-only", action="store_true", help="only the interval rows")
    p.add_argument("--cold-start", action="store_true",
                   help="also the cold start of the command line (two subprocesses)")
    p.add_argument("--record", action="store_true", help="append to benchmarks/history.jsonl")
    a = p.parse_args(argv)
    T = 1.0 if a.quick else 4.0
    spong = fp.FlexibleJointRobot.from_urdf(URDF / "spong_1dof.urdf")
    chain = fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    rows = [
        # the default (automatic) penalty, what a user gets; ``penalty="paper"`` gives the
        # same monomials and about the same steps per interval
        interval_cost("7-joint chain", chain, fp.Sinusoid(0.3, 2.0), T),
        interval_cost("spong_1dof", spong, fp.Sinusoid(1.0, 5.0), T),
        interval_cost("7-joint chain", chain, fp.Sinusoid(0.3, 2.0), T, rounds=3,
                      schedule="auto"),
    ]
    if a.interval_only:
        print(f"machine: {machine()}")
        print(table(rows, [(k, k) for k in rows[0]]))
        if a.record:
            append_history("batch_speed", rows,
                           calibration={r["case"]: r["aba_us"] for r in rows})
        return
    batch_rows = [batch_cost("spong_1dof", spong, fp.Sinusoid(1.0, 5.0), T / 2, 16)]
    mc_rows = [campaign_cost(2.0, 12)]
    mem_rows = [memory_cost(s) for s in (5_000, 20_000)]
    cold_rows = [cold_start_cost()] if a.cold_start else []
    print(f"machine: {machine()}")
    print(table(rows, [(k, k) for k in rows[0]]))
    print()
    print(table(batch_rows, [(k, k) for k in batch_rows[0]]))
    print()
    print(table(mc_rows, [(k, k) for k in mc_rows[0]]))
    print()
    print(table(mem_rows, [(k, k) for k in mem_rows[0]]))
    if cold_rows:
        print()
        print(table(cold_rows, [(k, k) for k in cold_rows[0]]))
    if a.record:
        append_history("batch_speed", rows + batch_rows + mc_rows + mem_rows + cold_rows,
                       calibration={r["case"]: r["aba_us"] for r in rows + batch_rows + mc_rows
                                    if "aba_us" in r})


if __name__ == "__main__":
    main()
