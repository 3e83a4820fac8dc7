"""The compiled articulated-body algorithm and the right-hand side of the engine's interval.

The compiled q̈ = ABA(q, q̇, τ) is compared with ``pinocchio.aba`` (and the compiled Spong
right-hand side with ``robot.dynamics``) on seeded random states of the shipped and
bundled arms and of a hand-built tree with every supported joint kind; unsupported models
are declined (the engine then takes its numpy reference, tests/test_engine.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin.robot.fastaba import articulated, unsupported_reason
from fjr_pin.sim.engine import interval, rhs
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
    fast = interval.aba_of(model)
    assert fast is not None, unsupported_reason(model)
    for armature in (np.zeros(model.nv), np.linspace(0.05, 0.4, model.nv)):
        model.armature = armature
        fast = interval.aba_of(model)
        assert fast is not None
        for q, v, tau in _random_states(model.nv, 50, 1):
            ref = pin.aba(model, data, q, v, tau)
            got = fast(q, v, tau)
            assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, float(np.max(np.abs(ref))))


def test_the_python_aba_is_the_compiled_aba() -> None:
    """The uncompiled rhs.aba (run as Python) gives the compiled q̈ (to rounding)."""
    model = MODELS["tree"]
    arts = articulated(model)
    fast = interval.aba_of(model)
    assert arts is not None and fast is not None
    n = model.nv
    out = np.empty(n)
    rows = (arts.placement[None], arts.axis[None], arts.inertia[None], arts.armature[None],
            arts.gravity[None])
    for q, v, tau in _random_states(n, 5, 2):
        rhs.aba(q, v, tau, 0, arts.parent, arts.kind, *rows, np.zeros((n, 50)),
                np.zeros((n, 36)), out, 0, 0, 0, 0)
        assert np.allclose(out, fast(q, v, tau), rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", list(ARMS))
def test_compiled_spong_rhs_matches_robot_dynamics(name: str) -> None:
    """The compiled right-hand side (springs, both dampings, input, link and motor
    disturbances) equals robot.dynamics(x, u, w) to 1e-12 relative at random states."""
    robot = ARMS[name]
    n = robot.n_joints
    arts = articulated(robot.model)
    compiled = rhs.compiled_spong()
    assert compiled is not None and arts is not None
    plant = Plant(robot)
    P = np.zeros((8, 1, n))
    P[:4, 0] = [np.broadcast_to(a, (n,)) for a in (plant.K, plant.Jinv, plant.Dl, plant.Dm)]
    rows = (arts.placement[None], arts.axis[None], arts.inertia[None], arts.armature[None],
            arts.gravity[None])
    rng = np.random.default_rng(3)
    KY = np.empty((2, 1, 4 * n))
    out = KY[1, 0]
    for _ in range(20):
        x = rng.uniform(-1.0, 1.0, 4 * n) * 2.0
        u, w = rng.standard_normal(n) * 10.0, rng.standard_normal(2 * n) * 5.0
        plant.bias(u, w)
        bias = plant.LTa[4 * n][None].copy()
        compiled(x, KY, 1, 0, bias, P, False, arts.parent, arts.kind, *rows,
                 np.zeros((n, 50)), np.zeros((n, 36)))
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
    assert interval.aba_of(model) is None
