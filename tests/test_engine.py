"""The closed-loop engine against its numpy reference, and against an independent solver.

One parametrised test runs the engine's loop over hold intervals (fjr_pin.sim.engine) on
every method (DOPRI5, RK4: the compiled interval; DOP853: the numpy reference), for one
joint (the closed form) and three joints (the compiled ABA), for B = 1 and for B = 4 rows
with one diverging row, and checks

* the compiled interval against the numpy reference with ``pinocchio.aba`` (same step
  counts, statuses, failure times and messages; states to 1e-9);
* every row against scipy's DOP853 at rtol = 1e-12 on each hold interval, with the
  right-hand side of ``FlexibleJointRobot.dynamics`` (an integrator outside the package):
  the zero-order-hold trajectory to the run's tolerance.

The other tests: the path is decided by the problem (never by what is imported), and
``method`` is honoured by every entry point or refused with a message.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import fjr_pin as fp
from fjr_pin.exceptions import ParameterError
from fjr_pin.sim.engine import run_rows, stepper_for
from fjr_pin.sim.engine.loop import CompiledStepper
from fjr_pin.sim.engine.reference import ReferenceStepper
from fjr_pin.sim.integrators import METHODS
from fjr_pin.sim.options import RunSettings, sample_grid

H = 1e-3
T_FINAL = 0.06
RTOL, ATOL = 1e-8, 1e-10


def _settings(**kw: Any) -> RunSettings:
    base: dict[str, Any] = dict(tf=T_FINAL, rtol=RTOL, atol=ATOL, hmax=np.inf, thr=1e3,
                                wall_limit=None, t_start=0.0, limit=None, dist_fn=None,
                                worst=False, scale=1.0, steps_cap=10**6, record_every=1)
    base.update(kw)
    return RunSettings(**base)


def _problem(joints: int, B: int) -> tuple[list[fp.FlexibleJointRobot], Any, np.ndarray]:
    """B perturbed chains under a held PD law about an equilibrium; with B = 4 the last
    row's gains are 2000 times too large (it diverges)."""
    robot = fp.FlexibleJointRobot.planar_chain(joints, stiffness=100.0, motor_inertia=0.1,
                                               link_damping=0.1, motor_damping=0.05)
    plants = [robot] + [robot.perturbed(0.1, seed=s) for s in range(1, B)]
    x_eq, u_eq = robot.equilibrium(np.linspace(0.3, -0.2, joints))
    n = joints
    gain = np.ones((B, 1))
    if B == 4:
        gain[3] = 2000.0

    def law(k: int, X: np.ndarray) -> np.ndarray:
        th, thd = X[:, 2 * n:3 * n], X[:, 3 * n:]  # the diverging row is the last: X[:3]
        return u_eq - gain[: X.shape[0]] * (40.0 * (th - x_eq[2 * n:3 * n]) + 4.0 * thd)

    X0 = np.tile(x_eq + 0.05, (B, 1))
    return plants, law, X0


def _run(plants: list[fp.FlexibleJointRobot], law: Any, X0: np.ndarray, method: str,
         reference: bool) -> list[Any]:
    from fjr_pin.control.base import Controller

    class Held(Controller):
        n_joints = plants[0].n_joints

        def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
            raise AssertionError("the engine calls the sampled law only")

    times, _ = sample_grid(T_FINAL, H)
    ctrl = Held()
    return run_rows(plants, [(ctrl, law, list(range(len(plants))))], X0, times, H,
                    _settings(), METHODS[method], reference=reference)


def _scipy_row(plant: fp.FlexibleJointRobot, run: Any) -> np.ndarray:
    """The row's recorded inputs held on each interval, integrated by scipy (rtol 1e-12)."""
    x = run.x[0].copy()
    out = [x]
    for k in range(run.t.size - 1):
        sol = solve_ivp(lambda t, y, u=run.u[k]: plant.dynamics(y, u), (run.t[k], run.t[k + 1]),
                        x, method="DOP853", rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("B", [1, 4])
@pytest.mark.parametrize("joints", [1, 3])
@pytest.mark.parametrize("method", ["DOPRI5", "RK4", "DOP853"])
def test_engine_agrees_with_the_numpy_reference(method: str, joints: int, B: int) -> None:
    plants, law, X0 = _problem(joints, B)
    tab = METHODS[method]
    path = stepper_for(plants, tab, _settings(), H)
    assert isinstance(path, ReferenceStepper if method == "DOP853" else CompiledStepper)
    engine = _run(plants, law, X0, method, reference=False)
    oracle = _run(plants, law, X0, method, reference=True)
    for r, (a, b) in enumerate(zip(engine, oracle, strict=True)):
        assert (a.status, a.message) == (b.status, b.message), r
        assert (a.t_fail is None) == (b.t_fail is None)
        if a.t_fail is not None:  # inside an interval: t + hh, to rounding
            assert a.t_fail == pytest.approx(b.t_fail, rel=1e-12)
        assert (a.n_steps, a.n_rejected) == (b.n_steps, b.n_rejected)
        np.testing.assert_array_equal(a.t, b.t)
        assert np.max(np.abs(a.x - b.x)) <= 1e-9 * max(1.0, float(np.max(np.abs(b.x))))
        assert np.max(np.abs(a.u - b.u)) <= 1e-9 * max(1.0, float(np.max(np.abs(b.u))))
    statuses = [a.status for a in engine]
    assert statuses == (["completed"] if B == 1 else ["completed"] * 3 + ["diverged"])
    if B == 4:  # the diverging row ended early, its record cut at its last good sample
        bad = engine[3]
        assert bad.t_fail < T_FINAL and bad.t[-1] <= bad.t_fail
        assert "|x|∞" in bad.message and "divergence_threshold = 1000" in bad.message
    for p, a in zip(plants[:3], engine[:3], strict=True):  # the completed rows, independently
        assert a.t[-1] == pytest.approx(T_FINAL, abs=1e-15)
        exact = _scipy_row(p, a)
        assert np.max(np.abs(a.x - exact)) <= 1e-6 * max(1.0, float(np.max(np.abs(exact))))


def test_the_path_is_decided_by_the_problem(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled interval for DOPRI5 and RK4 without a disturbance function or worst
    case, whatever is imported (numba removed from sys.modules); the numpy reference for
    DOP853, a disturbance function, the worst case and a model the compiled ABA does not
    read (fjr_pin.robot.fastaba.articulated declines it, e.g. a continuous joint)."""
    plants, _, _ = _problem(3, 2)
    o = _settings()
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    for name in ("DOPRI5", "RK4"):
        assert isinstance(stepper_for(plants, METHODS[name], o, H), CompiledStepper)
    assert isinstance(stepper_for(plants, METHODS["DOP853"], o, H), ReferenceStepper)
    dist = _settings(dist_fn=lambda t: np.zeros(6))
    assert isinstance(stepper_for(plants, METHODS["DOPRI5"], dist, H), ReferenceStepper)
    worst = _settings(worst=True)
    assert isinstance(stepper_for(plants, METHODS["DOPRI5"], worst, H), ReferenceStepper)
    from fjr_pin.sim.engine import loop

    monkeypatch.setattr(loop, "articulated", lambda model: None)  # as for a continuous joint
    fresh = [p.perturbed(0.01, seed=9) for p in plants]  # not read before
    assert isinstance(stepper_for(fresh, METHODS["DOPRI5"], o, H), ReferenceStepper)


@pytest.mark.parametrize("method", ["RK4", "DOP853"])
def test_every_entry_point_honours_method(spong: fp.FlexibleJointRobot, method: str) -> None:
    """simulate_batch(method=...) runs the pair asked for: each row is simulate()'s run of
    that pair (same steps, states to 1e-12), not DOPRI5's (whose states differ beyond
    that)."""
    ctrl = fp.control.CompositePID(spong, fp.Sinusoid(1.0, 5.0))
    opts = fp.SimulationOptions(method=method, control_period=0.02, rtol=1e-5)
    plants = [spong, spong.perturbed(0.1, seed=2)]
    batch = fp.simulate_batch(plants, ctrl, 0.2, options=opts)
    dopri = fp.simulate_batch(plants, ctrl, 0.2, options=opts.replace(method="DOPRI5"))
    for p, b, d in zip(plants, batch, dopri, strict=True):
        one = fp.simulate(p, ctrl, 0.2, options=opts)
        assert (b.n_steps, b.n_rejected) == (one.n_steps, one.n_rejected)
        assert np.max(np.abs(b.x - one.x)) <= 1e-12
        assert np.max(np.abs(b.x - d.x)) > 1e-9  # another truncation error: another pair
        assert b.options["method"] == method


def test_an_unknown_method_is_refused(spong: fp.FlexibleJointRobot) -> None:
    ctrl = fp.control.CompositePID(spong, fp.Sinusoid(1.0, 5.0))
    with pytest.raises(ParameterError, match="DOPRI5, RK4, DOP853"):
        fp.simulate_batch(spong, ctrl, 0.1, options=fp.SimulationOptions(method="RK23"))


@pytest.mark.parametrize("reference", [False, True])
def test_a_non_finite_input_ends_its_row_only(reference: bool) -> None:
    """A law that returns NaN for one row from sample 10 on: that row ends with
    "controller_error" at t_10, its last record (t_10, x_10) with the input it held before
    (u_9); the other rows run on unchanged (the same samples as without the NaN)."""
    plants, law, X0 = _problem(3, 3)

    def broken(k: int, X: np.ndarray) -> np.ndarray:
        U = law(k, X)
        if k >= 10 and X.shape[0] == 3:
            U[1] = np.nan
        return U

    good = _run(plants, law, X0, "DOPRI5", reference)
    runs = _run(plants, broken, X0, "DOPRI5", reference)
    bad = runs[1]
    assert bad.status == "controller_error" and "non-finite input" in bad.message
    assert bad.t_fail == pytest.approx(10 * H)
    assert bad.t[-1] == pytest.approx(10 * H) and bad.t.size == 11
    np.testing.assert_array_equal(bad.u[-1], good[1].u[9])
    np.testing.assert_array_equal(bad.x, good[1].x[:11])
    for r in (0, 2):
        assert runs[r].status == "completed"
        np.testing.assert_array_equal(runs[r].x, good[r].x)
