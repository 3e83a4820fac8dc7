"""The singular-perturbation composite law (SPComposite) against closed forms.

- its value at any state equals the literature's formula, with τ_d(t) and its second
  derivative differentiated by sympy from the arm's rigid model (an independent route to
  J K⁻¹τ̈_d from the controller's exact inverse dynamics);
- with no motor damping the law equals u*(t) on the reference, so on the exact plant it
  tracks x*(t) to the integrator's tolerance, for one and two joints;
- with motor damping, the error it leaves is first order in the spring compliance 1/k
  (it omits D_m K⁻¹τ̇_d), as is the error of the law without the flexible feedforward;
- its batched (lockstep) law gives each loop its single run;
- the tuning protocol knows it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.control import BASELINE_SPACES, CompositePID, SPComposite
from fjr_pin.sim.batch import simulate_batch


def _one_joint_rigid(robot: fp.FlexibleJointRobot) -> tuple[float, float, float]:
    """M₀ and the gravity torque g(q) = A sin q + B cos q of a one-joint arm (exact for a
    single revolute joint), read off the rigid model at three poses."""
    m0 = float(robot.mass_matrix(np.zeros(1))[0, 0])
    b = float(robot.nonlinear_effects(np.zeros(1), np.zeros(1))[0])
    a = float(robot.nonlinear_effects(np.array([math.pi / 2]), np.zeros(1))[0])
    mid = float(robot.nonlinear_effects(np.array([0.7]), np.zeros(1))[0])
    assert mid == pytest.approx(a * math.sin(0.7) + b * math.cos(0.7), rel=1e-12)
    return m0, a, b


@pytest.mark.parametrize("t", [0.0, 0.37, 1.9])
def test_law_equals_the_closed_form_with_sympy_derivatives(t: float) -> None:
    """u(t, x) = (M₀ + J)(q̈_d − K_d ė − K_p e) + g(q) + (D_l + D_m)q̇ + J K⁻¹τ̈_d
    + K_v(K⁻¹τ̇_d − (θ̇ − q̇)), τ_d = M₀q̈_d + g(q_d) + D_l q̇_d, by sympy, at a state off the
    reference."""
    robot = fp.load_robot("spong_1dof", motor_damping=0.3, link_damping=0.1)
    amp, omega, off = 0.5, 2.0, 0.3
    ref = fp.Sinusoid(amp, omega, offset=off)
    ctrl = SPComposite(robot, ref, proportional_gain=16.0, derivative_gain=7.0,
                       fast_damping=11.0)
    m0, a, b = _one_joint_rigid(robot)
    k, J = float(robot.stiffness[0]), float(robot.motor_inertia[0])
    dl, dm = float(robot.link_damping[0]), float(robot.motor_damping[0])
    s = sp.Symbol("s")
    qd = off + amp * sp.sin(omega * s)
    tau = m0 * sp.diff(qd, s, 2) + a * sp.sin(qd) + b * sp.cos(qd) + dl * sp.diff(qd, s)
    val = {name: float(expr.subs(s, t)) for name, expr in
           (("qd", qd), ("vd", sp.diff(qd, s)), ("ad", sp.diff(qd, s, 2)),
            ("tau1", sp.diff(tau, s)), ("tau2", sp.diff(tau, s, 2)))}
    x = np.array([val["qd"] + 0.04, val["vd"] - 0.3, val["qd"] + 0.07, val["vd"] + 0.5])
    q, v, th, thd = x
    e, ed = q - val["qd"], v - val["vd"]
    expected = ((m0 + J) * (val["ad"] - 7.0 * ed - 16.0 * e)
                + a * math.sin(q) + b * math.cos(q) + (dl + dm) * v
                + J * val["tau2"] / k + 11.0 * (val["tau1"] / k - (thd - v)))
    assert float(ctrl(t, x)[0]) == pytest.approx(expected, rel=1e-9, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["spong_1dof", "yang_fu_2dof"])
def test_without_motor_damping_the_law_is_exact_on_the_reference(name: str) -> None:
    """D_m = 0: the law at x*(t) is u*(t), so on the exact plant from x*(0) under
    continuous control the link error stays at the integrator's tolerance, while the
    composite law without the flexible feedforward errs by the neglected J K⁻¹τ̈_d."""
    robot = fp.load_robot(name, motor_damping=0.0)
    n = robot.n_joints
    ref = fp.Sinusoid(np.full(n, 0.4), 2.0, offset=np.linspace(0.3, 0.6, n))
    ctrl = SPComposite(robot, ref)
    for t in (0.0, 0.8, 2.3):
        x_star, u_star = ctrl.desired(t)
        np.testing.assert_allclose(ctrl(t, x_star), u_star, rtol=1e-9,
                                   atol=1e-9 * (1 + np.max(np.abs(u_star))))
    sp_run = fp.simulate(robot, ctrl, 1.0, options=fp.SimulationOptions(control_period=None))
    plain = CompositePID(robot, ref, proportional_gain=9.0, derivative_gain=6.0,
                         integral_gain=0.0, twist_reference="desired")
    pid_run = fp.simulate(robot, plain, 1.0, options=fp.SimulationOptions(control_period=None))
    assert sp_run.success and pid_run.success
    assert sp_run.metrics["e_linf"] < 1e-6
    assert pid_run.metrics["e_linf"] > 1e3 * sp_run.metrics["e_linf"]


@pytest.mark.slow
def test_with_motor_damping_the_error_is_first_order_in_the_compliance() -> None:
    """D_m > 0: the omitted D_m K⁻¹τ̇_d leaves an error ∝ 1/k; over k × 1, 2, 4 the
    fitted slope of log ‖e‖₂ against log k is −1 (± 0.15)."""
    ks, errs = [], []
    for scale in (1.0, 2.0, 4.0):
        robot = fp.load_robot("spong_1dof", motor_damping=0.5)
        robot = robot.scaled({"stiffness": scale})
        run = fp.simulate(robot, SPComposite(robot, fp.Sinusoid(0.5, 2.0)), 1.5,
                          options=fp.SimulationOptions(control_period=None))
        assert run.success
        ks.append(float(robot.stiffness[0]))
        errs.append(run.metrics["e_l2"])
    slope = np.polyfit(np.log(ks), np.log(errs), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.15)


@pytest.mark.slow
def test_batched_law_equals_single_runs() -> None:
    """The lockstep batch (its stacked law adds the held J K⁻¹τ̈_d rows) gives each loop
    its single run, on the 2-DOF arm with two plants and a torque limit."""
    robot = fp.load_robot("yang_fu_2dof", motor_damping=0.2)
    ref = fp.Sinusoid([0.5, 0.4], 2.0, offset=[1.0, 1.2])
    c = SPComposite(robot, ref, proportional_gain=25.0, derivative_gain=10.0)
    x0 = c.desired(0.0)[0] + 0.05
    plants = [robot, robot.perturbed(0.1, seed=1)]
    batch = simulate_batch(plants, c, 0.4, np.tile(x0, (2, 1)), engine="lockstep",
                           options=fp.SimulationOptions(torque_limit=60.0))
    for p, b in zip(plants, batch, strict=True):
        single = fp.simulate(p, c, 0.4, x0=x0, options=fp.SimulationOptions(torque_limit=60.0))
        assert single.status == b.status and single.n_steps == b.n_steps
        np.testing.assert_allclose(b.x, single.x, rtol=0, atol=1e-9 * (1 + np.abs(single.x).max()))
        np.testing.assert_allclose(b.u, single.u, rtol=1e-7, atol=1e-9)


def test_the_tuning_protocol_builds_it_with_its_gains() -> None:
    """BASELINE_SPACES["SP composite"] maps ω to the double pole K_p = ω², K_d = 2ω."""
    robot = fp.load_robot("spong_1dof")
    space = BASELINE_SPACES["SP composite"]
    c = space.build(robot, fp.Sinusoid(0.5, 2.0), {"omega": 5.0, "zeta_fast": 0.7}, None)
    assert isinstance(c, SPComposite)
    np.testing.assert_allclose(c.proportional_gain, [25.0])
    np.testing.assert_allclose(c.derivative_gain, [10.0])
    assert c.describe()["name"] == "SP composite"


@pytest.mark.slow
def test_the_command_line_runs_it(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`fjr-pin simulate ROBOT --controller sp-composite` runs the law: its metrics equal a
    direct simulation of SPComposite with default gains."""
    import json

    from fjr_pin.cli.main import main

    out = tmp_path / "run"
    assert main(["simulate", "yang_fu_2dof", "--controller", "sp-composite", "--reference",
                 "sin:0.3:2:1.0,1.2", "--t-final", "0.3", "--out", str(out), "--quiet",
                 "--no-animation"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    robot = fp.load_robot("yang_fu_2dof")
    ref = fp.Sinusoid([0.3, 0.3], 2.0, offset=[1.0, 1.2])
    direct = fp.simulate(robot, SPComposite(robot, ref), 0.3)
    assert metrics["e_l2"] == pytest.approx(direct.metrics["e_l2"], rel=1e-9)
