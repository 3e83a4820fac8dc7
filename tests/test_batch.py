"""Tests of fjr_pin.simulate_batch: B closed loops in lockstep agree with one-at-a-time runs."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import pytest

from fjr_pin.control import (
    CompositeHinf,
    CompositePID,
    Controller,
    HinfTrackingController,
    MotorPD,
)
from fjr_pin.exceptions import DimensionError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot
from fjr_pin.robot.reference import Sinusoid
from fjr_pin.sim.batch import simulate_batch
from fjr_pin.sim.laws import group_key_of, group_law_of, shares_loops, takes_positions
from fjr_pin.sim.options import SimulationOptions
from fjr_pin.sim.simulate import simulate

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
T = 0.4


class Unstable(Controller):
    """u = +1e4 θ: drives the motor away exponentially (a loop that diverges)."""

    n_joints = 1

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        return 1e4 * x[2:3]


def _agree(a, b, tol: float = 1e-9) -> None:
    """Same status, times and step sequence; states to the integrator tolerance."""
    assert a.status == b.status and a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    assert (a.n_steps, a.n_rejected) == (b.n_steps, b.n_rejected)
    scale = 1.0 + np.max(np.abs(a.x))
    assert np.max(np.abs(a.x - b.x)) <= tol * scale
    np.testing.assert_allclose(a.u, b.u, rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(np.isnan(a.u_star), np.isnan(b.u_star))
    for k, v in a.metrics.items():
        assert b.metrics[k] == pytest.approx(v, rel=1e-7, abs=1e-12, nan_ok=True), k


def test_batch_of_perturbed_plants_equals_single_runs(spong, spong_hinf):
    """Four ±10 % plants under one shared H∞ controller, from an initial error, with a
    torque limit that is active at the start: each loop of the batch is its
    one-at-a-time run."""
    plants = [spong.perturbed(0.1, seed=s) for s in range(4)]
    x0 = spong_hinf.desired(0.0)[0] + np.array([0.1, 0.0, 0.0, 0.0])
    batch = simulate_batch(plants, spong_hinf, T, x0, options=SimulationOptions(torque_limit=20.0))
    assert max(b.metrics["u_linf"] for b in batch) == pytest.approx(20.0)
    for p, b in zip(plants, batch, strict=True):
        _agree(simulate(p, spong_hinf, T, x0=x0, options=SimulationOptions(torque_limit=20.0)), b)
        assert b.success and b.metrics["e_linf"] > 0.05


def test_mixed_controllers_states_and_a_diverging_loop(spong, ref, spong_hinf):
    """Different controllers (one stateful, shared by two loops: each loop gets its own
    integral), different starts, sparse recording and one loop that diverges: the
    diverging loop ends alone, with the single run's status and time, and the others are
    unchanged."""
    pid = CompositePID(spong, ref)
    pd = MotorPD(spong, ref)
    x_star0 = spong_hinf.desired(0.0)[0]
    ctrls = [spong_hinf, pid, Unstable(), pd, pid]
    x0s = np.array([x_star0 + [0.2, 0, 0, 0], x_star0, np.zeros(4) + 0.01, x_star0 - 0.05,
                    x_star0 + [0.05, 0, 0, 0]])
    kw = {"options": SimulationOptions(record_every=3)}
    batch = simulate_batch(spong, ctrls, T, x0s, **kw)
    assert [r.status for r in batch].count("diverged") == 1
    for c, x0, b in zip(ctrls, x0s, batch, strict=True):
        c1 = CompositePID(spong, ref) if c is pid else c
        _agree(simulate(spong, c1, T, x0=x0, **kw), b)
    assert batch[2].t_fail is not None and batch[2].t_fail < T


@pytest.mark.parametrize("twist", ["zero", "desired"])
def test_composite_hinf_batched_law_equals_single_runs(twist):
    """CompositeHinf's stacked law (one matrix product per sample for the batch) gives each
    loop its one-at-a-time run, on a 2-DOF arm with coupled gains, two plants."""
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    ref2 = Sinusoid([0.5, 0.4], 2.0, offset=[1.0, 1.2])
    c = CompositeHinf(robot, ref2, twist_reference=twist)
    x0 = c.desired(0.0)[0] + 0.05
    plants = [robot, robot.perturbed(0.1, seed=1)]
    batch = simulate_batch(plants, c, T, np.tile(x0, (2, 1)),
                           options=SimulationOptions(torque_limit=60.0),
                           engine="lockstep")
    for p, b in zip(plants, batch, strict=True):
        _agree(simulate(p, c, T, x0=x0, options=SimulationOptions(torque_limit=60.0)), b)


def test_rejected_steps_row_by_row_match_single_runs(spong, spong_hinf):
    """A much stiffer plant (k × 400) among ordinary ones forces sub-steps, rejections and
    a divergence in its row only: every loop keeps its one-at-a-time step sequence."""
    stiff = spong.scaled({"stiffness": 400.0})
    plants = [spong, stiff, spong.perturbed(0.1, seed=2)]
    x0 = spong_hinf.desired(0.0)[0] + np.array([0.3, 0.0, 0.2, 0.0])
    batch = simulate_batch(plants, spong_hinf, T, np.tile(x0, (3, 1)))
    assert batch[1].n_rejected > 0 and batch[0].n_rejected == 0
    for p, b in zip(plants, batch, strict=True):
        _agree(simulate(p, spong_hinf, T, x0=x0), b)


def test_a_loop_does_not_depend_on_its_batch(spong, spong_hinf):
    """The same loop alone and among others gives the same result (to rounding)."""
    x0 = spong_hinf.desired(0.0)[0] + np.array([0.3, 0.0, 0.1, 0.0])
    alone = simulate_batch(spong, spong_hinf, T, x0[None, :])[0]
    others = [spong.perturbed(0.1, seed=s) for s in range(3)]
    among = simulate_batch([spong, *others], spong_hinf, T, np.tile(x0, (4, 1)))[0]
    _agree(alone, among, tol=1e-12)


def test_disturbance_and_worst_case_agree(spong, spong_hinf):
    """A time-varying disturbance (evaluated at every stage) and the held worst case."""
    def w(t: float) -> np.ndarray:
        return np.array([0.5 * np.sin(20 * t), 0.2])

    plants = [spong, spong.perturbed(0.1, seed=3)]
    for dist in (w, "worst_case"):
        batch = simulate_batch(plants, spong_hinf, T, None, disturbance=dist)
        for p, b in zip(plants, batch, strict=True):
            _agree(simulate(p, spong_hinf, T, disturbance=dist), b)
            assert np.any(b.w != 0)


@pytest.mark.parametrize(
    ("args", "exception", "match"),
    [
        ({"plants": "spong", "x0s": None}, ParameterError, "plants"),
        ({"x0s": np.zeros((2, 4)), "controllers": "two"}, DimensionError, "same number"),
        ({"x0s": np.zeros((2, 3))}, DimensionError, "x0"),
        ({"bogus": 1}, TypeError, "bogus"),
    ],
)
def test_bad_arguments(spong, spong_hinf, args, exception, match):
    kw = {"plants": spong, "controllers": spong_hinf, "t_final": 0.01, "x0s": None}
    if args.get("plants") == "spong":
        args = {**args, "plants": ["not a robot"]}
    if args.get("controllers") == "two":
        args = {**args, "controllers": [spong_hinf, spong_hinf, spong_hinf]}
    kw.update(args)
    with pytest.raises(exception, match=match):
        simulate_batch(kw.pop("plants"), kw.pop("controllers"), kw.pop("t_final"),
                       kw.pop("x0s"), **kw)


def test_integral_action_and_torque_limit_of_the_controller_act_in_a_batch(spong, ref):
    """An H∞ controller with integral action and its own torque limit, shared by two
    loops from an initial motor error: ξ advances and u is clipped in each loop of the batch as
    in its one-at-a-time run (the limit is active at the start)."""
    probe = HinfTrackingController(spong, ref, degree=1, progress=False)
    limit = 1.2 * float(probe.feedforward_peak()[0])
    ctrl = HinfTrackingController(spong, ref, degree=1, integral_action=True,
                                  torque_limit=limit, progress=False)
    plants = [spong.perturbed(0.1, seed=s) for s in range(2)]
    x0 = ctrl.desired(0.0)[0] + np.array([0.0, 0.0, 0.3, 0.0])  # a motor offset
    batch = simulate_batch(plants, ctrl, T, x0)
    for p, b in zip(plants, batch, strict=True):
        single = simulate(p, ctrl, T, x0=x0)
        assert single.metrics["u_linf"] == pytest.approx(limit)
        _agree(single, b)
    lim_only = HinfTrackingController(spong, ref, degree=1, torque_limit=limit, progress=False)
    assert shares_loops(lim_only) and not shares_loops(ctrl)
    b = simulate_batch(spong, lim_only, T, x0)[0]
    _agree(simulate(spong, lim_only, T, x0=x0), b)
    assert b.metrics["u_linf"] == pytest.approx(limit)


def test_sampled_law_rows_equal_sampled():
    """simulate() and simulate_batch() call a controller's sampled_law; row by row (and on a
    batch of one) it equals the controller's own sampled(t_k, x, h_k) — the H∞ law with and
    without a finite torque limit, its linear variant, CompositeHinf, MotorPD and the
    row-by-row default of a stateless CompositePID — at random states and samples."""
    from fjr_pin.control import LinearHinf

    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    ref2 = Sinusoid([0.5, 0.4], 2.0, offset=[1.0, 1.2])
    ctrls = [HinfTrackingController(robot, ref2, degree=3, progress=False),
             HinfTrackingController(robot, ref2, degree=3, progress=False, torque_limit=40.0),
             LinearHinf(robot, ref2, progress=False), CompositeHinf(robot, ref2),
             MotorPD(robot, ref2), CompositePID(robot, ref2, integral_gain=0.0)]
    times = np.arange(40) * 1e-3
    periods = np.full(40, 1e-3)
    periods[-1] = 0.4e-3  # a shortened last interval
    rng = np.random.default_rng(5)
    clipped = False
    for c in ctrls:
        law = c.sampled_law(times, periods)
        for k in (0, 17, 39):
            X = c.desired(float(times[k]))[0] + 0.2 * rng.standard_normal((3, 8))
            U = np.asarray(law(k, X))
            rows = [np.asarray(c.sampled(float(times[k]), x, float(periods[k]))) for x in X]
            assert U.shape == (3, 2), c.name
            np.testing.assert_allclose(U, rows, rtol=1e-12, atol=1e-12, err_msg=c.name)
            one = np.asarray(law(k, X[:1])).reshape(2)
            np.testing.assert_allclose(one, rows[0], rtol=1e-12, atol=1e-12, err_msg=c.name)
            if c is ctrls[1]:
                assert np.max(np.abs(U)) <= 40.0
                clipped |= bool(np.any(np.abs(U) == 40.0))
    assert clipped  # the limit was active at some of the states


def test_composite_pid_stacked_law_keeps_one_integral_per_loop(spong, ref):
    """One CompositePID drives four loops through its stacked law (no copies): the first
    loop, on a plant 100× stiffer, hits its step limit early and leaves the batch, so the
    other loops' positions shift; each loop is still its one-at-a-time run with a fresh
    controller (its own integral), and the controller's own ξ followed loop 0."""
    pid = CompositePID(spong, ref)
    assert shares_loops(pid) and takes_positions(pid)
    stiff = spong.scaled({"stiffness": 1e4})
    plants = [stiff, spong, spong.perturbed(0.1, seed=2), spong.perturbed(0.1, seed=3)]
    x0 = pid.desired(0.0)[0] + np.array([0.3, 0.0, 0.2, 0.0])
    kw = {"options": SimulationOptions(max_steps=3000, torque_limit=40.0)}
    batch = simulate_batch(plants, pid, T, x0, **kw)
    assert batch[0].status == "max_steps" and batch[0].t_fail < 0.5 * T
    assert all(b.success for b in batch[1:])
    assert len({round(b.metrics["e_l2"], 9) for b in batch[1:]}) == 3  # different plants
    for p, b in zip(plants, batch, strict=True):
        _agree(simulate(p, CompositePID(spong, ref), T, x0=x0, **kw), b)
    fresh = CompositePID(spong, ref)
    simulate(stiff, fresh, T, x0=x0, **kw)
    np.testing.assert_allclose(pid.integral, fresh.integral, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("twist", ["zero", "desired"])
def test_composite_pid_stacked_law_on_two_joints(twist):
    """On a 2-DOF arm (M(q) and C(q, q̇)q̇ + g(q) from Pinocchio row by row) the stacked
    law gives each loop its one-at-a-time run, two plants, one controller."""
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    ref2 = Sinusoid([0.5, 0.4], 2.0, offset=[1.0, 1.2])
    c = CompositePID(robot, ref2, twist_reference=twist)
    x0 = c.desired(0.0)[0] + 0.05
    plants = [robot, robot.perturbed(0.1, seed=1)]
    batch = simulate_batch(plants, c, T, np.tile(x0, (2, 1)), engine="lockstep")
    for p, b in zip(plants, batch, strict=True):
        _agree(simulate(p, CompositePID(robot, ref2, twist_reference=twist), T, x0=x0), b)
        assert np.max(np.abs(b.e)) > 1e-3


def test_one_joint_closed_form_equals_aba():
    """q̈ = M₀⁻¹(τ − a − b cos q − c sin q) of fjr_pin.robot.stacked against pinocchio.aba
    at random states of the paper's arm and of perturbed copies; the paper's arm is a point
    mass, so M₀ = mL² = 1 kg·m² and g(q) = mgL sin q (a = b = 0, c = 9.8 N·m); a 2-DOF arm
    has no such form."""
    import pinocchio as pin

    from fjr_pin.robot.stacked import StackedRigid, one_joint_terms

    arm = FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    M0, a, b, c = one_joint_terms(arm.model)
    assert (M0, c) == pytest.approx((1.0, 9.8), rel=1e-12)
    assert abs(a) < 1e-12 and abs(b) < 1e-12
    rng = np.random.default_rng(4)
    for plant in (arm, arm.perturbed(0.1, seed=5), arm.perturbed(0.1, seed=6)):
        M0, a, b, c = one_joint_terms(plant.model)
        data = plant.model.createData()
        for q, v, tau in rng.uniform(-1, 1, (50, 3)) * [7.0, 30.0, 200.0]:
            ref = pin.aba(plant.model, data, np.array([q]), np.array([v]), np.array([tau]))[0]
            assert (tau - a - b * np.cos(q) - c * np.sin(q)) / M0 == pytest.approx(
                ref, rel=1e-12, abs=1e-12)
        Q, V = rng.normal(size=(5, 1)), rng.normal(size=(5, 1))
        st = StackedRigid(plant.model)
        nle = [plant.nonlinear_effects(q, v)[0] for q, v in zip(Q, V, strict=True)]
        np.testing.assert_allclose(st.nonlinear_effects(Q, V)[:, 0], nle, rtol=1e-12,
                                   atol=1e-13)
        np.testing.assert_allclose(st.mass_matrix(Q)[:, 0, 0], plant.mass_matrix([0.3])[0, 0],
                                   rtol=1e-12)
    two = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    assert one_joint_terms(two.model) is None


def test_composite_pid_positional_law_equals_fresh_controllers_sampled():
    """The stacked CompositePID law against the plain per-loop path: three loops, each with
    its own fresh controller calling sampled(t_k, x_k, h) (ξ advanced by _advance), at
    random states over 30 samples; loop 1 leaves after sample 9 (positions [0, 2] after),
    and a call that raises (a wrong state width) changes no integral."""
    robot = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    ref2 = Sinusoid([0.5, 0.4], 2.0, offset=[1.0, 1.2])
    gains = {"integral_gain": 40.0, "twist_reference": "desired"}
    stacked = CompositePID(robot, ref2, **gains)
    times, periods = np.arange(30) * 1e-3, np.full(30, 1e-3)
    law = stacked.sampled_law(times, periods)
    fresh = [CompositePID(robot, ref2, **gains) for _ in range(3)]
    for c in fresh:
        c.prepare(times, 1e-3)
    rng = np.random.default_rng(11)
    for k in range(30):
        pos = np.arange(3) if k <= 9 else np.array([0, 2])
        X = np.array([stacked.desired(float(times[k]))[0] + 0.3 * rng.standard_normal(8)
                      for _ in pos])
        if k == 15:
            with pytest.raises(ValueError):
                law(k, X[:, :5], pos)
        U = law(k, X, pos)
        rows = [fresh[p].sampled(float(times[k]), x, 1e-3) for p, x in zip(pos, X, strict=True)]
        np.testing.assert_allclose(U, rows, rtol=1e-11, atol=1e-10)
    assert np.max(np.abs(fresh[2].integral)) > 1e-4
    np.testing.assert_allclose(stacked.integral, fresh[0].integral, rtol=1e-12)


def test_copies_share_the_feedforward_memo_not_the_state(spong, ref, monkeypatch):
    """copy_sharing_feedforward (a campaign's batches, the per-loop copies of a stateful
    controller) keeps the robot, the reference and the feedforward memo but copies ξ: the
    copy's integral advances alone, and it simulates exactly as a full deep copy does; the
    per-loop copies of a batch build no feedforward table of their own."""
    import copy

    from fjr_pin.control.base import copy_sharing_feedforward

    ctrl = HinfTrackingController(spong, ref, degree=1, integral_action=True, progress=False)
    dup = copy_sharing_feedforward(ctrl)
    assert dup._ff is ctrl._ff and dup.robot is ctrl.robot and dup.reference is ctrl.reference
    assert dup.designs[0] is not ctrl.designs[0]  # the rest is copied
    dup._advance(0.0, np.ones(1))
    dup._advance(0.1, np.ones(1))
    assert dup.integral == pytest.approx([0.1]) and np.all(ctrl.integral == 0.0)
    full = copy.deepcopy(ctrl)
    assert full._ff is not ctrl._ff
    x0 = ctrl.desired(0.0)[0] + np.array([0.0, 0.0, 0.3, 0.0])
    a, b = simulate(spong, full, T, x0=x0), simulate(spong, dup, T, x0=x0)
    # to rounding: x*(0) may come from the table in one memo and exactly in the other
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.u, b.u, rtol=1e-12, atol=1e-12)
    assert ctrl._ff.table is not None  # built by dup's run, in the shared memo
    # three loops of a fresh stateful controller: three copies, one feedforward table
    import fjr_pin.control.base as base

    built = []

    class Counted(base.FeedforwardTable):
        def __init__(self, *args, **kwargs):
            built.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(base, "FeedforwardTable", Counted)
    fresh = HinfTrackingController(spong, Sinusoid(1.0, 5.0), degree=1, integral_action=True,
                                   progress=False)
    simulate_batch([spong] * 3, fresh, T, x0)
    assert len(built) == 1


def test_rk4_batch_equals_rk4_single_runs(spong, spong_hinf):
    """method="RK4" in a batch: each loop follows its one-at-a-time RK4 run (same steps,
    states to 1e-9), and differs from the DOPRI5 batch by more than rounding (the method
    is really used) but by less than the tolerance-driven error (rtol = 1e-6)."""
    plants = [spong.perturbed(0.1, seed=s) for s in range(3)]
    batch = simulate_batch(plants, spong_hinf, T,
                           options=SimulationOptions(method="RK4", rtol=1e-6))
    dopri = simulate_batch(plants, spong_hinf, T, options=SimulationOptions(rtol=1e-6))
    for p, b, d in zip(plants, batch, dopri, strict=True):
        _agree(simulate(p, spong_hinf, T, options=SimulationOptions(method="RK4", rtol=1e-6)), b)
        dev = float(np.max(np.abs(b.x - d.x)))
        assert 1e-12 < dev < 1e-4, dev
    with pytest.raises(ParameterError, match="DOPRI5"):
        simulate_batch(plants, spong_hinf, T, options=SimulationOptions(method="RK23"))


def test_gain_candidates_share_one_group_law(spong, ref):
    """Several CompositePID (and CompositeHinf) gain sets of one robot and reference in one
    batch share one stacked group law (per-position gains, one integral per loop): each
    loop is its one-at-a-time run with its own controller; the first candidate (ω = 40, an
    unstable loop) diverges early, which shifts the positions of all later loops."""
    from fjr_pin.control.tuning import BASELINE_SPACES

    for space, gains in (("composite PID", [(40.0, 0.05), (1.0, 0.3), (3.0, 0.7)]),
                         ("composite H∞", [(40.0, 0.05), (1.0, 0.3), (3.0, 0.7)])):
        sp = BASELINE_SPACES[space]
        ctrls = [sp.build(spong, ref, {"omega": w, "zeta_fast": z}, None) for w, z in gains]
        assert len({group_key_of(c) for c in ctrls}) == 1
        plants = [spong, spong.perturbed(0.1, seed=2)]
        runs = [(p, c) for c in ctrls for p in plants]
        x0 = ctrls[0].desired(0.0)[0] + np.array([0.2, 0.0, 0.1, 0.0])
        batch = simulate_batch([p for p, _ in runs], [c for _, c in runs], T, x0)
        assert batch[0].status == "diverged" and all(b.success for b in batch[2:])
        for (p, _), b, (w, z) in zip(runs, batch, [g for g in gains for _ in plants],
                                     strict=True):
            fresh = sp.build(spong, ref, {"omega": w, "zeta_fast": z}, None)
            _agree(simulate(p, fresh, T, x0=x0), b)
        assert len({round(b.metrics["e_l2"], 8) for b in batch[2:]}) == 4


def test_hinf_designs_share_one_group_law(spong, ref):
    """H∞ tracking controllers of one robot and reference — degrees 1, 3, 5 over two γ
    and a scheduled one — share one group law in a batch (one monomial table, one
    product per degree), their loops interleaved in the batch and the first loop
    leaving early (a 3 rad motor error against a 10 rad divergence threshold, which shifts
    the positions of the later loops): each loop is its one-at-a-time run (same steps,
    states to 1e-9), and the designs really differ (their inputs by more than 1e-11, far
    above rounding; degrees 3 and 5 differ by about 5e-10 at these errors)."""
    from fjr_pin.sim.batch_setup import sampled_laws

    ctrls = [HinfTrackingController(spong, ref, penalty="paper", degree=d, gamma=g)
             for d in (1, 3, 5) for g in (3.0, 6.0)]
    ctrls.append(HinfTrackingController(spong, ref, penalty="paper", degree=3,
                                        schedule="reference"))
    assert len({group_key_of(c) for c in ctrls}) == 1
    xs = ctrls[0].desired(0.0)[0]
    starts = [xs + np.array([0.1, 0.0, 0.0, 0.0]), xs + np.array([0.0, 0.0, -0.05, 0.0])]
    runs = [(ctrls[0], xs + np.array([0.0, 0.0, 3.0, 0.0]))]
    runs += [(c, x0) for x0 in starts for c in ctrls]  # each controller's loops apart
    cl = [c for c, _ in runs]
    order = {id(c): (c, [b for b, ci in enumerate(cl) if ci is c]) for c in cl}
    laws = sampled_laws(list(order.values()), np.arange(3) * 1e-3, np.full(3, 1e-3), False)
    assert len(laws) == 1
    opts = {"options": SimulationOptions(divergence_threshold=10.0)}
    batch = simulate_batch(spong, cl, T, np.array([x for _, x in runs]), **opts)
    assert batch[0].status == "diverged" and batch[0].t[-1] < 0.1
    assert all(b.success for b in batch[1:])
    for (c, x0), b in zip(runs, batch, strict=True):
        _agree(simulate(spong, c, T, x0=x0, **opts), b)
    n = len(ctrls)
    for s0 in (1, 1 + n):  # per start, every pair of designs gives other inputs
        u = [batch[s0 + i].u for i in range(n)]
        assert min(np.max(np.abs(u[i] - u[j])) for i in range(n) for j in range(i)) > 1e-11


def test_hinf_group_law_dense_and_per_controller_paths_agree(spong, ref, monkeypatch):
    """The group law's compiled row kernel, its numpy path (COMPILED = False), the numpy
    path in row chunks (above CHUNK_VALUES) and the per-controller path (above
    DENSE_COEFFICIENTS) give the same inputs (to rounding) on random states, with and
    without positions, equal to each controller's own sampled() row by row (fixed designs
    of degrees 1 and 5, a blended schedule)."""
    import fjr_pin.control.hinf_group as hg

    ctrls = [HinfTrackingController(spong, ref, penalty="paper", degree=d) for d in (1, 5)]
    ctrls.append(HinfTrackingController(spong, ref, penalty="paper", degree=3,
                                        schedule="reference"))
    times, periods = np.arange(50) * 1e-3, np.full(50, 1e-3)
    pos_ctrl = [ctrls[i % 3] for i in range(6)]
    compiled = hg.hinf_group_law(pos_ctrl, times, periods)
    monkeypatch.setattr(hg, "COMPILED", False)
    dense = hg.hinf_group_law(pos_ctrl, times, periods)
    monkeypatch.setattr(hg, "CHUNK_VALUES", 200)  # 126 monomials: one row at a time
    chunked = hg.hinf_group_law(pos_ctrl, times, periods)
    monkeypatch.setattr(hg, "DENSE_COEFFICIENTS", 0)
    each = hg.hinf_group_law(pos_ctrl, times, periods)
    rng = np.random.default_rng(3)
    X = ctrls[0].desired(0.0)[0] + 0.3 * rng.standard_normal((6, 4))
    pos = np.array([1, 2, 5])
    for k in (0, 17, 49):
        np.testing.assert_allclose(dense(k, X), each(k, X), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(chunked(k, X), dense(k, X), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(compiled(k, X), dense(k, X), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(compiled(k, X[pos], pos), dense(k, X[pos], pos),
                                   rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dense(k, X[pos], pos), each(k, X[pos], pos), rtol=1e-13,
                                   atol=1e-13)
        own = np.array([pos_ctrl[p].sampled(float(times[k]), X[p], 1e-3) for p in pos])
        np.testing.assert_allclose(dense(k, X[pos], pos), own, rtol=1e-12, atol=1e-12)


def test_hinf_group_law_clips_to_the_torque_limit(spong, ref, monkeypatch):
    """Controllers with one torque limit share a group law whose inputs are clipped to it,
    compiled and numpy path alike, equal to their own (clipped) sampled() row by row, and
    the limit is really active (some inputs sit at ±0.3 N·m, others inside)."""
    import fjr_pin.control.hinf_group as hg

    ctrls = [HinfTrackingController(spong, ref, penalty="paper", degree=d, torque_limit=0.3)
             for d in (1, 3)]
    times, periods = np.arange(20) * 1e-3, np.full(20, 1e-3)
    pos_ctrl = [ctrls[i % 2] for i in range(8)]
    compiled = hg.hinf_group_law(pos_ctrl, times, periods)
    monkeypatch.setattr(hg, "COMPILED", False)
    dense = hg.hinf_group_law(pos_ctrl, times, periods)
    scale = np.geomspace(1e-4, 5.0, 8)[:, None]  # small errors inside, large ones clipped
    X = ctrls[0].desired(0.0)[0] + scale * np.random.default_rng(5).standard_normal((8, 4))
    for k in (0, 11):
        own = np.array([c.sampled(float(times[k]), x, 1e-3)
                        for c, x in zip(pos_ctrl, X, strict=True)])
        np.testing.assert_allclose(compiled(k, X), own, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dense(k, X), own, rtol=1e-12, atol=1e-12)
        assert np.any(np.abs(own) == 0.3) and np.any(np.abs(own) < 0.3)


def test_composite_pid_compiled_rows_equal_the_numpy_law(spong, ref, monkeypatch):
    """The one-joint composite PID group law in one compiled call (composite_kernels) gives
    the inputs of the numpy law, sample after sample (so the integrals ξ it stores agree
    too), with every position and with a subset of positions (loops that ended), and for
    a single controller's own law; the integral really acts (inputs change with ξ)."""
    import fjr_pin.control.baselines as bl
    from fjr_pin.control.tuning import BASELINE_SPACES

    sp = BASELINE_SPACES["composite PID"]
    ctrls = [sp.build(spong, ref, {"omega": w, "zeta_fast": z}, None)
             for w, z in ((1.0, 0.3), (3.0, 0.7), (2.0, 0.5))]
    times, periods = np.arange(40) * 1e-3, np.full(40, 1e-3)
    pos_ctrl = [ctrls[i % 3] for i in range(6)]
    X = ctrls[0].desired(0.0)[0] + 0.2 * np.random.default_rng(7).standard_normal((6, 4))
    laws = [group_law_of(pos_ctrl, times, periods), ctrls[1].sampled_law(times, periods)]
    monkeypatch.setattr(bl, "pid_rows", lambda: None)
    refs = [group_law_of(pos_ctrl, times, periods), ctrls[1].sampled_law(times, periods)]
    sub = np.array([0, 3, 4])
    for k in range(40):
        rows, pos = (X, None) if k < 20 else (X[sub], sub)
        for law, ref_law in zip(laws, refs, strict=True):
            np.testing.assert_allclose(law(k, rows, pos), ref_law(k, rows, pos), rtol=1e-13,
                                       atol=1e-13)
    assert ctrls[0].integral_gain[0] > 0  # ξ enters the law
    xi = ctrls[1].integral
    assert np.all(np.isfinite(xi)) and np.any(xi != 0.0)
