"""Tests of fjr_pin.model (FlexibleJointRobot), fjr_pin.robots and fjr_pin.chains."""

from __future__ import annotations

import importlib.resources
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from fjr_pin.exceptions import (
    ConfigError,
    DimensionError,
    ModelError,
    ParameterError,
    UnsupportedJointError,
    URDFNotFoundError,
)
from fjr_pin.robot.catalog import available_robots, load_robot, resolve_robot
from fjr_pin.robot.chains import planar_chain_urdf, write_planar_chain
from fjr_pin.robot.model import FlexibleJointRobot

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
G = 9.8


# ----------------------------------------------------------------- closed forms written by hand


def two_link_closed_form(q, v, m1=1.0, m2=1.0, l1=1.0, l2=1.0, g=G):
    """M(q), C(q, q̇) q̇ and g(q) of two point masses at the link ends, q = 0 hanging down."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array(
        [
            [m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m2 * (l2**2 + l1 * l2 * c2)],
            [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2],
        ]
    )
    h = m2 * l1 * l2 * s2
    Cv = np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    gq = np.array([(m1 + m2) * g * l1 * s1 + m2 * g * l2 * s12, m2 * g * l2 * s12])
    return M, Cv, gq


def random_states(rng, n, N, scale=1.0):
    return scale * rng.normal(size=(N, 4 * n))


def fd_jacobian(f, x0, h=1e-6):
    f0 = f(x0)
    J = np.empty((f0.shape[0], x0.shape[0]))
    for i in range(x0.shape[0]):
        e = np.zeros_like(x0)
        e[i] = h
        J[:, i] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    return J


# ----------------------------------------------------------------- 1-DOF


def test_spong_mass_is_exactly_one_and_gravity_is_9_8_sin(spong):
    """The 1-DOF link has M(q) = m L² = 1 exactly and g(q) = m g L sin q = 9.8 sin q."""
    rng = np.random.default_rng(0)
    assert spong.n_joints == 1 and spong.nx == 4
    assert spong.model.nq == spong.model.nv == 1
    for q in rng.uniform(-np.pi, np.pi, 10):
        assert spong.mass_matrix([q])[0, 0] == 1.0
        np.testing.assert_allclose(spong.gravity_torque([q]), [G * np.sin(q)], rtol=1e-14)
    np.testing.assert_array_equal(spong.stiffness, [100.0])
    np.testing.assert_array_equal(spong.motor_inertia, [1.0])


def test_spong_dynamics_closed_form(spong):
    """ẋ = [q̇, k(θ−q) − 9.8 sin q + w_l, θ̇, (u + w_m − k(θ−q))/J] at random states (I = J = 1)."""
    rng = np.random.default_rng(1)
    X = random_states(rng, 1, 20, 2.0)
    U = rng.normal(size=(20, 1)) * 10
    W = rng.normal(size=(20, 2))
    q, v, th, thd = X.T
    k = 100.0
    expected = np.stack(
        [v, k * (th - q) - G * np.sin(q) + W[:, 0], thd, U[:, 0] + W[:, 1] - k * (th - q)], axis=1
    )
    np.testing.assert_allclose(spong.dynamics(X, U, W), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(spong.dynamics(X[3], U[3], W[3]), expected[3], rtol=1e-12)


# ----------------------------------------------------------------- 2-DOF


def test_two_dof_matches_hand_written_model(yang_fu):
    """M, C q̇ + g, g and q̈ of the 2-DOF arm equal the two-point-mass closed form."""
    rng = np.random.default_rng(2)
    for _ in range(10):
        q, v = rng.uniform(-3, 3, 2), rng.normal(size=2) * 2
        M, Cv, gq = two_link_closed_form(q, v)
        np.testing.assert_allclose(yang_fu.mass_matrix(q), M, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(yang_fu.minverse(q), np.linalg.inv(M), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(yang_fu.gravity_torque(q), gq, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(yang_fu.nonlinear_effects(q, v), Cv + gq, rtol=1e-12, atol=1e-12)
        th, thd, u = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        x = np.concatenate([q, v, th, thd])
        K, J = 100.0, 0.1
        qdd = np.linalg.solve(M, K * (th - q) - Cv - gq)
        thdd = (u - K * (th - q)) / J
        np.testing.assert_allclose(
            yang_fu.dynamics(x, u), np.concatenate([v, qdd, thd, thdd]), rtol=1e-10, atol=1e-10
        )


def test_planar_chain_of_two_matches_yang_fu(yang_fu):
    """planar_chain(2) with negligible rotational inertia has the mass matrix of yang_fu_2dof."""
    chain = FlexibleJointRobot.planar_chain(
        2, link_inertia=1e-12, stiffness=100.0, motor_inertia=0.1
    )
    rng = np.random.default_rng(3)
    for q in rng.uniform(-3, 3, (5, 2)):
        np.testing.assert_allclose(chain.mass_matrix(q), yang_fu.mass_matrix(q), atol=1e-10)
        np.testing.assert_allclose(chain.gravity_torque(q), yang_fu.gravity_torque(q), atol=1e-12)


def test_planar_chain_large_n_is_positive_definite(tmp_path):
    """A 24-link chain loads with nq = nv = 24 and M(q) > 0; the written file round-trips."""
    chain = FlexibleJointRobot.planar_chain(24)
    assert chain.n_joints == 24 and chain.model.nq == 24
    q = np.random.default_rng(4).uniform(-1, 1, 24)
    assert np.linalg.eigvalsh(chain.mass_matrix(q))[0] > 0
    path = write_planar_chain(tmp_path / "c3.urdf", 3)
    robot = FlexibleJointRobot.from_urdf(path, stiffness=10.0, motor_inertia=0.1)
    assert robot.joint_names == ("joint1", "joint2", "joint3")
    text = Path(path).read_text()
    assert text.startswith(planar_chain_urdf(3))
    assert text[len(planar_chain_urdf(3)):].startswith("<!-- written by fjr_pin, sha256 ")


# ----------------------------------------------------------------- derivatives, matrices


@pytest.mark.parametrize("which", ["yang_fu", "ur5"])
def test_linearize_matches_central_differences(which, request):
    """A, B_u, B_w of linearize() equal central differences of dynamics (rtol 1e-6)."""
    robot = request.getfixturevalue(which)
    if which == "yang_fu":
        robot = robot.with_parameters(motor_damping=[0.2, 0.5], link_damping=[0.1, 0.3])
    n = robot.n_joints
    rng = np.random.default_rng(5)
    x0, u0 = rng.normal(size=4 * n), rng.normal(size=n)
    lin = robot.linearize(x0, u0)
    A_fd = fd_jacobian(lambda x: robot.dynamics(x, u0), x0)
    Bu_fd = fd_jacobian(lambda u: robot.dynamics(x0, u), u0)
    Bw_fd = fd_jacobian(lambda w: robot.dynamics(x0, u0, w), np.zeros(2 * n))
    for got, ref in ((lin.A, A_fd), (lin.B_u, Bu_fd), (lin.B_w, Bw_fd)):
        np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())
    A, Bu, Bw = lin
    assert A.shape == (4 * n, 4 * n) and Bu.shape == (4 * n, n) and Bw.shape == (4 * n, 2 * n)
    assert not A.flags.writeable


def test_input_and_disturbance_matrices_are_the_affine_parts(ur5):
    """f(x, u, w) − f(x, 0, 0) = G_u u + G_w(x) w, and G_w(x) = [0; M⁻¹; 0; J⁻¹] blocks."""
    rng = np.random.default_rng(6)
    n = ur5.n_joints
    x, u, w = rng.normal(size=4 * n), rng.normal(size=n), rng.normal(size=2 * n)
    diff = ur5.dynamics(x, u, w) - ur5.dynamics(x, np.zeros(n))
    Gw = ur5.disturbance_matrix(x)
    np.testing.assert_allclose(diff, ur5.input_matrix() @ u + Gw @ w, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(Gw[n : 2 * n, :n] @ ur5.mass_matrix(x[:n]), np.eye(n), atol=1e-9)
    np.testing.assert_allclose(ur5.minverse(x[:n]), ur5.minverse(x[:n]).T, rtol=0, atol=0)


def test_batch_dynamics_equals_rows(ur5):
    """dynamics on an (N, 4n) batch equals row-by-row calls; a single u broadcasts over rows."""
    rng = np.random.default_rng(7)
    X, u = random_states(rng, 6, 5), rng.normal(size=6)
    batch = ur5.dynamics(X, u)
    assert batch.shape == (5, 24)
    for i in range(5):
        np.testing.assert_array_equal(batch[i], ur5.dynamics(X[i], u))


def test_equilibrium_is_a_rest_point(ur5):
    """At (x_eq, u_eq) = equilibrium(q) the state does not move and u_eq = g(q)."""
    q = np.random.default_rng(8).uniform(-2, 2, 6)
    x_eq, u_eq = ur5.equilibrium(q)
    np.testing.assert_allclose(ur5.dynamics(x_eq, u_eq), 0.0, atol=1e-9)
    np.testing.assert_allclose(u_eq, ur5.gravity_torque(q), rtol=1e-14)


# ----------------------------------------------------------------- energy


def test_power_balance(ur5):
    """dE/dt along the dynamics = θ̇ᵀu + q̇ᵀw_l + θ̇ᵀw_m − q̇ᵀD_l q̇ − θ̇ᵀD_m θ̇."""
    rng = np.random.default_rng(9)
    n = 6
    x, u, w = rng.normal(size=24), rng.normal(size=n), rng.normal(size=2 * n)
    xdot = ur5.dynamics(x, u, w)
    h = 1e-4

    def E(s):
        return ur5.energy(x + s * xdot)

    dE = (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h)  # 4th-order central difference
    v, thd = x[n : 2 * n], x[3 * n :]
    dissipated = v @ (ur5.link_damping * v) + thd @ (ur5.motor_damping * thd)
    power = thd @ (u + w[n:]) + v @ w[:n] - dissipated
    assert dE == pytest.approx(power, rel=1e-7, abs=1e-9)


def test_energy_conserved_unforced_undamped(yang_fu):
    """The unforced undamped 2-DOF FJR keeps its energy along a tight solve_ivp run (rtol 1e-10)."""
    x0 = np.array([0.8, -0.5, 1.0, -0.2, 0.1, 0.3, -0.4, 0.2])
    sol = solve_ivp(
        lambda t, x: yang_fu.dynamics(x, np.zeros(2)), (0.0, 2.0), x0,
        method="DOP853", rtol=1e-10, atol=1e-12, dense_output=False,
    )
    assert sol.success
    E = np.array([yang_fu.energy(x) for x in sol.y.T])
    assert np.ptp(E) < 1e-7 * abs(E[0]) + 1e-9
    # and the motion is not trivial: the springs exchange energy with the links
    assert np.ptp(sol.y[0]) > 0.1


# ----------------------------------------------------------------- perturbations


def test_perturbed_zero_is_identical(ur5):
    """perturbed(relative=0) gives the same dynamics and model hash."""
    plant = ur5.perturbed(relative=0.0, seed=3)
    X = random_states(np.random.default_rng(10), 6, 4)
    np.testing.assert_array_equal(plant.dynamics(X, np.ones(6)), ur5.dynamics(X, np.ones(6)))
    assert plant.model_hash() == ur5.model_hash()


def test_perturbed_factors_bounded_reproducible_and_seed_dependent(ur5):
    """Factors lie in [0.9, 1.1], the same seed reproduces them, another seed differs."""
    a, b, c = ur5.perturbed(0.1, seed=1), ur5.perturbed(0.1, seed=1), ur5.perturbed(0.1, seed=2)
    for key in ("mass", "inertia", "com", "stiffness", "motor_inertia"):
        f = a.perturbation[key]
        assert f.shape == (6,) and np.all((f >= 0.9) & (f <= 1.1))
        np.testing.assert_array_equal(f, b.perturbation[key])
        assert not np.array_equal(f, c.perturbation[key])
    np.testing.assert_array_equal(a.perturbation["length"], np.ones(6))
    np.testing.assert_allclose(a.stiffness, ur5.stiffness * a.perturbation["stiffness"])
    masses = [a.model.inertias[j].mass / ur5.model.inertias[j].mass for j in range(1, 7)]
    np.testing.assert_allclose(masses, a.perturbation["mass"], rtol=1e-12)
    x = random_states(np.random.default_rng(11), 6, 1)[0]
    assert not np.allclose(a.dynamics(x, np.zeros(6)), ur5.dynamics(x, np.zeros(6)))
    assert a.model_hash() != ur5.model_hash()


def test_scaled_corners_on_the_single_link(spong):
    """Scaling the 1-DOF mass by a and length by b gives M = a b² and g(q) = 9.8 a b sin q."""
    a, b = 1.1, 0.9
    r = spong.scaled({"mass": a, "length": b, "stiffness": 1.1, "motor_inertia": 0.9})
    q = 0.7
    assert r.mass_matrix([q])[0, 0] == pytest.approx(a * b**2, rel=1e-14)
    assert r.gravity_torque([q])[0] == pytest.approx(G * a * b * np.sin(q), rel=1e-14)
    assert r.stiffness[0] == pytest.approx(110.0) and r.motor_inertia[0] == pytest.approx(0.9)


# ----------------------------------------------------------------- loading


def test_toml_is_read_and_arguments_override(spong):
    """Without arguments the TOML beside the URDF is used; explicit arguments win."""
    r = FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf", stiffness=50.0)
    assert r.stiffness[0] == 50.0 and r.motor_inertia[0] == 1.0
    np.testing.assert_array_equal(r.gravity, [0, 0, -9.8])
    yf = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    np.testing.assert_array_equal(yf.motor_inertia, [0.1, 0.1])


@pytest.mark.parametrize(("name", "n", "first"), [("ur5", 6, "shoulder_pan_joint"),
                                                  ("panda", 7, "panda_joint1")])
def test_example_robot_data_arms(name, n, first):
    """ur5 and panda (fingers locked) load from example-robot-data with 6 and 7 joints."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # their URDFs have no armature: no warning expected
        r = FlexibleJointRobot.from_example_robot_data(name, stiffness=100.0, motor_inertia=0.1)
    assert r.n_joints == n and r.nx == 4 * n and r.joint_names[0] == first
    assert r.model.nq == r.model.nv == n
    assert np.all(np.asarray(r.model.armature) == 0.0)
    assert not any("finger" in j for j in r.joint_names)


def test_continuous_joints_become_revolute():
    """kinova has continuous joints (RUBZ, nq = 2): they load as revolute joints with nq = nv."""
    r = load_robot("kinova", stiffness=100.0, motor_inertia=0.1)
    assert r.model.nq == r.model.nv == r.n_joints == 6
    shortnames = {r.model.joints[j].shortname() for j in range(1, 7)}
    assert not any("RUB" in s for s in shortnames)


def test_armature_is_zeroed_with_a_warning(yang_fu):
    """A model with armature warns and the robot's model has armature 0 (J is the rotor)."""
    model = pin.Model(yang_fu.model)
    model.armature = np.array([0.3, 0.2])
    with pytest.warns(UserWarning, match="armature"):
        r = FlexibleJointRobot.from_model(model, 100.0, 0.1, gravity=[0, 0, -9.8])
    assert np.all(np.asarray(r.model.armature) == 0.0)
    np.testing.assert_allclose(r.mass_matrix([0.2, 0.3]), yang_fu.mass_matrix([0.2, 0.3]))


def test_joint_selection_locks_the_others(yang_fu):
    """joints=['joint2'] of the 2-DOF arm leaves a 1-DOF arm: M = m2 l2² = 1 at q1 = 0 locked."""
    r = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf", joints=["joint2"],
                                     stiffness=100.0, motor_inertia=0.1)
    assert r.joint_names == ("joint2",)
    assert r.mass_matrix([0.4])[0, 0] == pytest.approx(1.0)
    assert r.gravity_torque([0.4])[0] == pytest.approx(G * np.sin(0.4))


def test_robot_registry():
    """available_robots lists the shipped robots and ur5/panda with the right joint counts."""
    infos = {i.name: i for i in available_robots()}
    assert infos["spong_1dof"].n_joints == 1 and infos["spong_1dof"].source == "fjr_pin"
    assert infos["yang_fu_2dof"].n_joints == 2
    assert infos["ur5"].n_joints == 6 and infos["panda"].n_joints == 7
    assert infos["ur5"].source == "example-robot-data"
    by_toml = resolve_robot(str(URDF_DIR / "spong_1dof.toml"))
    assert Path(by_toml.path).name == "spong_1dof.urdf"
    assert load_robot("yang_fu_2dof").n_joints == 2


def test_model_hash_is_stable(yang_fu):
    """Two loads of one robot hash equally; changing a stiffness changes the hash."""
    again = FlexibleJointRobot.from_urdf(URDF_DIR / "yang_fu_2dof.urdf")
    assert again.model_hash() == yang_fu.model_hash()
    assert yang_fu.with_parameters(stiffness=[100.0, 101.0]).model_hash() != yang_fu.model_hash()
    assert "yang_fu_2dof" in repr(yang_fu) and "n=2" in repr(yang_fu)


# ----------------------------------------------------------------- errors

BAD_JOINT = """<?xml version="1.0"?>
<robot name="bad">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0"
    izz="1"/></inertial></link>
  <joint name="j1" type="{jtype}"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/></joint>
</robot>
"""

ZERO_MASS = """<?xml version="1.0"?>
<robot name="ghost">
  <link name="base"/>
  <link name="l1"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def _spong_copy_with_toml(tmp_path, toml_text):
    p = _write(tmp_path, "arm.urdf", (URDF_DIR / "spong_1dof.urdf").read_text())
    _write(tmp_path, "arm.toml", toml_text)
    return FlexibleJointRobot.from_urdf(p)


def _spong(**kw):
    args = {"stiffness": 100.0, "motor_inertia": 1.0} | kw
    return FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf", **args)


def _free_flyer(tmp_path):
    model = pin.buildModelFromXML(BAD_JOINT.format(jtype="revolute").replace(
        "<axis", '<limit lower="-1" upper="1" effort="1" velocity="1"/><axis'),
        pin.JointModelFreeFlyer())
    return FlexibleJointRobot.from_model(model, 1.0, 1.0)


ERROR_CASES = [
    (lambda tp: FlexibleJointRobot.from_urdf(tp / "nope.urdf", 1.0, 1.0),
     URDFNotFoundError, "does not exist"),
    (lambda tp: FlexibleJointRobot.from_urdf(_write(tp, "bad.urdf", "<robot><link"), 1.0, 1.0),
     ModelError, "not valid XML"),
    (lambda tp: FlexibleJointRobot.from_urdf(
        _write(tp, "f.urdf", BAD_JOINT.format(jtype="floating")), 1.0, 1.0),
     UnsupportedJointError, "joint 'j1'.*'floating'"),
    (lambda tp: FlexibleJointRobot.from_urdf(
        _write(tp, "p.urdf", BAD_JOINT.format(jtype="planar")), 1.0, 1.0),
     UnsupportedJointError, "'planar'"),
    (_free_flyer, UnsupportedJointError, "free-flyer"),
    (lambda tp: FlexibleJointRobot.from_urdf(_write(tp, "z.urdf", ZERO_MASS), 1.0, 1.0),
     ModelError, "singular"),
    (lambda tp: _spong(stiffness=0.0), ParameterError, r"`stiffness` must be > 0.*'joint1' has 0"),
    (lambda tp: _spong(stiffness=-3.0), ParameterError, r"`stiffness` must be > 0"),
    (lambda tp: _spong(stiffness=float("nan")), ParameterError, r"`stiffness` must be finite"),
    (lambda tp: _spong(motor_inertia=-1.0), ParameterError, r"`motor_inertia` must be > 0"),
    (lambda tp: _spong(link_damping=-0.1), ParameterError, r"`link_damping` must be >= 0"),
    (lambda tp: _spong(stiffness=[1.0, 2.0]), DimensionError, r"`stiffness`.*\(2,\)"),
    (lambda tp: _spong(gravity=[0.0, -9.8]), DimensionError, r"`gravity` must have shape \(3,\)"),
    (lambda tp: _spong().dynamics([0.0, np.nan, 0.0, 0.0], [0.0]), ParameterError, "`x`.*NaN"),
    (lambda tp: _spong().dynamics(np.zeros(3), [0.0]), DimensionError, r"`x` must have shape"),
    (lambda tp: _spong().dynamics(np.zeros(4), [0.0, 1.0]), DimensionError, r"`u` must have"),
    (lambda tp: _spong().mass_matrix([0.0, 0.0]), DimensionError, r"`q` must have shape \(1,\)"),
    (lambda tp: _spong_copy_with_toml(tp, "stifness = 100.0\nmotor_inertia = 1.0\n"),
     ConfigError, "unknown key 'stifness'.*Did you mean 'stiffness'"),
    (lambda tp: _spong_copy_with_toml(tp, "stiffness = 'soft'\nmotor_inertia = 1.0\n"),
     ConfigError, "`stiffness`.*number"),
    (lambda tp: FlexibleJointRobot.from_urdf(
        _write(tp, "c.urdf", planar_chain_urdf(2)), motor_inertia=1.0),
     ParameterError, r"`stiffness` is required.*stiffness="),
    (lambda tp: resolve_robot("ur55"), URDFNotFoundError, "unknown robot 'ur55'.*Did you mean"),
    (lambda tp: FlexibleJointRobot.from_example_robot_data("pandaa", 1.0, 1.0),
     URDFNotFoundError, "Did you mean 'panda'"),
    (lambda tp: _spong(joints=["joint_1"]), ModelError, "unknown joint 'joint_1'.*joint1"),
    (lambda tp: _spong().perturbed(0.1, parameters=("mas",)),
     ParameterError, "Did you mean 'mass'"),
    (lambda tp: _spong().perturbed(1.5), ParameterError, r"`relative` must be in \[0, 1\)"),
    (lambda tp: planar_chain_urdf(0), ParameterError, "`n_links` must be an integer >= 1"),
]


@pytest.mark.parametrize(("build", "exception", "match"), ERROR_CASES)
def test_errors(build, exception, match, tmp_path):
    """Each bad input raises the documented error with a message naming the problem."""
    with pytest.raises(exception, match=match):
        build(tmp_path)


def test_errors_subclass_builtins():
    """Library errors are also the matching builtins (FileNotFoundError, ValueError)."""
    with pytest.raises(FileNotFoundError):
        resolve_robot("no_such_robot")
    with pytest.raises(ValueError):
        _spong(stiffness=-1.0)
