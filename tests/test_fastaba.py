"""The compiled articulated-body algorithm and the compiled hold interval of ``simulate``.

The compiled q̈ = ABA(q, q̇, τ) is compared with ``pinocchio.aba`` (and the compiled Spong
right-hand side with ``robot.dynamics``) on seeded random states of the shipped and
bundled arms and of a hand-built tree with every supported joint kind; the compiled
interval's closed-loop trajectory with the numpy loop's; unsupported models and runs keep
the numpy loop with ``pinocchio.aba``.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin.control import HinfTrackingController
from fjr_pin.robot.fastaba import articulated, unsupported_reason
from fjr_pin.sim import kernels_n
from fjr_pin.sim.kernels_n import CompiledInterval, FastABA
from fjr_pin.sim.plant import Plant


def _arms() -> dict[str, fp.FlexibleJointRobot]:
    return {
        "chain7": fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1,
                                                     link_damping=0.2, motor_damping=0.05),
        "ur5": fp.FlexibleJointRobot.from_example_robot_data(
            "ur5", stiffness=500.0, motor_inertia=0.5, link_damping=0.1, motor_damping=0.3),
        "panda": fp.FlexibleJointRobot.from_example_robot_data(
            "panda", stiffness=500.0, motor_inertia=0.5, link_damping=0.1,
            motor_damping=0.3),
    }


ARMS = _arms()


def _tree() -> pin.Model:
    """A branched tree with RX, RevoluteUnaligned, PY, PrismaticUnaligned and RZ joints,
    rotated placements and off-axis centres of mass, gravity along a skew direction."""
    rng = np.random.default_rng(5)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([1.0, -2.0, -9.0]), np.zeros(3))

    def placement() -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-1.0, 1.0, 3)), rng.uniform(-0.5, 0.5, 3))

    def body(j: int) -> None:
        A = rng.standard_normal((3, 3))
        model.appendBodyToJoint(j, pin.Inertia(float(rng.uniform(0.5, 2.0)),
                                               rng.uniform(-0.3, 0.3, 3), A @ A.T + np.eye(3)),
                                pin.SE3.Identity())

    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    joints = [(0, pin.JointModelRX()), (1, pin.JointModelRevoluteUnaligned(*axis)),
              (1, pin.JointModelPY()), (3, pin.JointModelPrismaticUnaligned(*axis[::-1])),
              (2, pin.JointModelRZ())]
    for k, (parent, joint) in enumerate(joints):
        j = model.addJoint(parent, joint, placement(), f"j{k}")
        body(j)
    return model


MODELS = {name: robot.model for name, robot in ARMS.items()} | {"tree": _tree()}


def _random_states(n: int, count: int, seed: int) -> Any:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, (count, 3, n)) * np.array([[3.0], [4.0], [30.0]])


@pytest.mark.parametrize("name", list(MODELS))
def test_compiled_aba_matches_pinocchio(name: str) -> None:
    """q̈ of the compiled ABA equals pinocchio.aba's to 1e-12 relative (gravity included)
    at 50 random states, and with a non-zero armature (which pinocchio.aba adds to D_i)."""
    model = pin.Model(MODELS[name])
    data = model.createData()
    fast = FastABA.make(model)
    assert fast is not None, unsupported_reason(model)
    for armature in (np.zeros(model.nv), np.linspace(0.05, 0.4, model.nv)):
        model.armature = armature
        fast = FastABA.make(model)
        assert fast is not None
        for q, v, tau in _random_states(model.nv, 50, 1):
            ref = pin.aba(model, data, q, v, tau)
            got = fast(q, v, tau)
            assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, float(np.max(np.abs(ref))))


def test_the_python_reference_is_the_compiled_aba() -> None:
    """The uncompiled aba_reference (run as Python) gives the compiled q̈ (to rounding)."""
    model = MODELS["tree"]
    arts = articulated(model)
    fast = FastABA.make(model)
    assert arts is not None and fast is not None
    n = model.nv
    out = np.empty(n)
    for q, v, tau in _random_states(n, 5, 2):
        kernels_n.aba_reference(q, v, tau, *arts.arrays(), np.zeros((n, 50)),
                                np.zeros((n, 36)), out)
        assert np.allclose(out, fast(q, v, tau), rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", list(ARMS))
def test_compiled_spong_rhs_matches_robot_dynamics(name: str) -> None:
    """The compiled right-hand side (springs, both dampings, input, link and motor
    disturbances) equals robot.dynamics(x, u, w) to 1e-12 relative at random states."""
    robot = ARMS[name]
    n = robot.n_joints
    fast = FastABA.make(robot.model)
    assert kernels_n.compiled_interval() is not None and fast is not None
    plant = Plant(robot)
    P = np.array([np.broadcast_to(a, (n,)) for a in (plant.K, plant.Jinv, plant.Dl, plant.Dm)])
    rng = np.random.default_rng(3)
    out = np.empty(4 * n + 1)
    for _ in range(20):
        x = rng.uniform(-1.0, 1.0, 4 * n) * 2.0
        u, w = rng.standard_normal(n) * 10.0, rng.standard_normal(2 * n) * 5.0
        plant.bias(u, w)
        kernels_n._rhs_impl(x, plant.LTa[4 * n], P, fast.args, fast.work, fast.inertia_work,
                            out)
        ref = robot.dynamics(x, u, w)
        assert np.max(np.abs(out[: 4 * n] - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("joint, why", [
    (pin.JointModelRUBZ(), "nq = 2"),
    (pin.JointModelSpherical(), "nq = 4"),
    (pin.JointModelFreeFlyer(), "nq = 7"),
    (pin.JointModelHZ(0.1), "not a revolute or prismatic"),
])
def test_unsupported_joints_are_declined(joint: Any, why: str) -> None:
    """Models with a continuous, spherical, free-flyer or helical joint are not read:
    the reason names the joint, and no compiled ABA is made (pinocchio.aba stays)."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "first")
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    j = model.addJoint(j, joint, pin.SE3.Random(), "odd")
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    reason = unsupported_reason(model)
    assert why in reason and "'odd'" in reason and joint.shortname() in reason
    assert articulated(model) is None
    assert FastABA.make(model) is None


@pytest.fixture(scope="module")
def chain_run() -> tuple[fp.FlexibleJointRobot, HinfTrackingController]:
    assert kernels_n.compiled_interval() is not None  # numba loaded: short runs use it
    chain = fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    ctrl = HinfTrackingController(chain, fp.Sinusoid(0.3, 2.0), degree=3, progress=False,
                                  penalty="paper")
    return chain, ctrl


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[CompiledInterval | None]:
    made: list[CompiledInterval | None] = []
    make = CompiledInterval.make

    def spy(*args: Any, **kw: Any) -> CompiledInterval | None:
        made.append(make(*args, **kw))
        return made[-1]

    monkeypatch.setattr(CompiledInterval, "make", spy)
    return made


@pytest.mark.parametrize("method", ["DOPRI5", "RK4"])
def test_compiled_interval_gives_the_numpy_trajectory(
        chain_run: tuple[fp.FlexibleJointRobot, HinfTrackingController],
        monkeypatch: pytest.MonkeyPatch, method: str) -> None:
    """0.2 s of the 7-joint chain under the degree-3 H∞ tracking controller at 1 kHz, from
    an offset start: the compiled interval (taken: the spy sees a kernel) and the numpy
    loop with pinocchio.aba (MIN_JOINTS raised) give the same samples, inputs and step
    counts, to 1e-9."""
    chain, ctrl = chain_run
    x0 = ctrl.desired(0.0)[0] + 0.02
    made = _spy(monkeypatch)
    fast = fp.simulate(chain, ctrl, 0.2, x0=x0, options=fp.SimulationOptions(method=method))
    assert made and made[-1] is not None
    monkeypatch.setattr(kernels_n, "MIN_JOINTS", 10**6)
    slow = fp.simulate(chain, ctrl, 0.2, x0=x0, options=fp.SimulationOptions(method=method))
    assert made[-1] is None
    assert fast.success and slow.success
    assert (fast.n_steps, fast.n_rejected) == (slow.n_steps, slow.n_rejected)
    assert np.max(np.abs(fast.x - slow.x)) <= 1e-9
    assert np.max(np.abs(fast.u - slow.u)) <= 1e-9 * max(1.0, float(np.max(np.abs(slow.u))))


def test_compiled_interval_reports_divergence_like_the_numpy_loop(
        chain_run: tuple[fp.FlexibleJointRobot, HinfTrackingController],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """An unstable loop (inputs 500× too large) ends "diverged" at the same time, with the
    same message, in both loops; a loop that exhausts max_steps too."""
    chain, ctrl = chain_run

    def wild(t: float, x: Any) -> Any:
        return 500.0 * ctrl(t, x)

    runs = {}
    for key, min_joints in (("fast", kernels_n.MIN_JOINTS), ("slow", 10**6)):
        monkeypatch.setattr(kernels_n, "MIN_JOINTS", min_joints)
        runs[key] = (fp.simulate(chain, wild, 0.2, x0=ctrl.desired(0.0)[0]),
                     fp.simulate(chain, ctrl, 0.05, options=fp.SimulationOptions(max_steps=20)))
    for a, b in zip(runs["fast"], runs["slow"], strict=True):
        assert not a.success and a.status == b.status and a.t_fail == b.t_fail
        assert a.message == b.message
        assert np.allclose(a.x, b.x, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("case", ["one joint", "disturbance", "DOP853", "no kernel"])
def test_the_numpy_loop_is_kept(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """No compiled interval for a one-joint plant, a disturbance function of time, DOP853,
    or when the compiled ABA declines the model (as without numba): the run goes through
    the numpy loop and still completes."""
    made = _spy(monkeypatch)
    robot = fp.FlexibleJointRobot.planar_chain(1 if case == "one joint" else 3)
    kw: dict[str, Any] = {}
    if case == "disturbance":
        kw["disturbance"] = lambda t: np.full(2 * robot.n_joints, 0.1 * np.sin(t))
    elif case == "DOP853":
        kw["options"] = fp.SimulationOptions(method="DOP853")
    elif case == "no kernel":
        monkeypatch.setattr(FastABA, "make", classmethod(lambda cls, model: None))
    res = fp.simulate(robot, lambda t, x: np.zeros(robot.n_joints), 0.02,
                      x0=np.full(robot.nx, 0.1), **kw)
    assert res.success and made == [None]


def test_a_short_run_without_numba_loaded_keeps_the_numpy_loop(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """In a process that has not imported numba, the kernel is made only for a run of at
    least MIN_WORK hold intervals (numba's start would not be repaid by a short one)."""
    robot = fp.FlexibleJointRobot.planar_chain(3)
    plant = Plant(robot)
    KY = np.zeros((8, 13))
    from fjr_pin.sim.integrators import METHODS

    args = (plant, KY, plant.LTa[12], METHODS["DOPRI5"].coefficient_table(), True, True)
    rest = ((1.0, 1e-15, 1e3, 10**6, -0.2), 1e-8, 1e-10, 1e-3)
    monkeypatch.delitem(sys.modules, "numba")
    assert CompiledInterval.make(*args, kernels_n.MIN_WORK - 1, *rest) is None
    assert CompiledInterval.make(*args, kernels_n.MIN_WORK, *rest) is not None
