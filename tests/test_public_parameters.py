"""Every public entry point, every parameter, a bad value of its type: a library error
(FjrPinError) whose message names the parameter, never a builtin exception."""

from __future__ import annotations

import functools
import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin import viz
from fjr_pin.control.baselines import MotorPD
from fjr_pin.exceptions import FjrPinError
from fjr_pin.hinf import HinfProblem, PolynomialSystem, optimal_gamma, solve_hji
from fjr_pin.robot.chains import write_planar_chain


class _Opaque:
    """A value of no type any parameter accepts."""

    def __repr__(self) -> str:
        return "<opaque>"


OPAQUE = _Opaque()


def _robot() -> fp.FlexibleJointRobot:
    return fp.load_robot("spong_1dof")


def _pd() -> MotorPD:
    return MotorPD(_robot(), fp.Sinusoid(0.1, 1.0))


X1, X2 = sp.symbols("x1 x2")


def _pendulum() -> PolynomialSystem:
    """ẋ1 = x2, ẋ2 = −sin x1 + u + w, expanded to degree 3."""
    return PolynomialSystem.from_sympy([X2, -sp.sin(X1)], [0, 1], [0, 1], [X1, X2], 3)


_FILES = tempfile.TemporaryDirectory(prefix="fjr_pin-walk-")  # removed at exit


def _new_file(name: str) -> Path:
    """A path in a new folder of its own (nothing is there to be replaced)."""
    return Path(tempfile.mkdtemp(dir=_FILES.name)) / name


@functools.cache
def _run() -> Any:
    return fp.simulate(_robot(), _pd(), 0.02)


@functools.cache
def _campaign() -> Any:
    return fp.monte_carlo(_robot(), _pd(), t_final=0.01, n_samples=1)


T = np.linspace(0.0, 1.0, 11)
Z = np.zeros((11, 1))

# entry point, its good keyword arguments, and {parameter: kind}; kinds: "real" (a
# number or per-joint numbers), "count" (an integer), "text", "flag", "sympy" (sympy
# expressions: text is refused, never parsed)
ENTRIES: list[tuple[str, Callable[..., Any], Callable[[], dict[str, Any]], dict[str, str]]] = [
    ("Sinusoid", fp.Sinusoid, lambda: dict(amplitude=0.1, omega=1.0, offset=0.0, phase=0.0),
     {"amplitude": "real", "omega": "real", "offset": "real", "phase": "real"}),
    ("PointToPoint", fp.PointToPoint,
     lambda: dict(q_start=0.0, q_goal=0.5, duration=1.0, t_start=0.0),
     {"q_start": "real", "q_goal": "real", "duration": "real", "t_start": "real"}),
    ("Constant", fp.Constant, lambda: dict(q=0.1), {"q": "real"}),
    ("Sensors", fp.Sensors,
     lambda: dict(measure=["q"], noise_std=0.0, resolution=4096.0, seed=0),
     {"measure": "text", "noise_std": "real", "resolution": "real", "seed": "count"}),
    ("load_robot", fp.load_robot,
     lambda: dict(name_or_path="spong_1dof", stiffness=100.0, motor_inertia=1.0,
                  motor_damping=0.0, link_damping=0.0, gravity=(0.0, 0.0, -9.81)),
     {"stiffness": "real", "motor_inertia": "real", "motor_damping": "real",
      "link_damping": "real", "gravity": "real", "name_or_path": "text"}),
    ("simulate", fp.simulate,
     lambda: dict(plant=_robot(), controller=_pd(), t_final=0.01, x0=np.zeros(4),
                  disturbance_scale=1.0, options=fp.SimulationOptions()),
     {"t_final": "real", "x0": "real", "disturbance_scale": "real", "plant": "object",
      "controller": "object", "options": "object"}),
    ("SimulationOptions", fp.SimulationOptions,
     lambda: dict(control_period=1e-3, torque_limit=10.0, rtol=1e-8, atol=1e-10,
                  max_step=1e-3, divergence_threshold=1e3, max_wall_time=60.0,
                  max_steps=10**6, record_every=1, output_period=1e-3, memory_limit=10**9),
     {"control_period": "real", "torque_limit": "real", "rtol": "real", "atol": "real",
      "max_step": "real", "divergence_threshold": "real", "max_wall_time": "real",
      "max_steps": "count", "record_every": "count", "output_period": "real",
      "memory_limit": "real", "method": "text"}),
    ("tracking_metrics", fp.tracking_metrics,
     lambda: dict(t=T, e=Z, du=Z, u=Z, tail=0.2, torque_limit=1.0),
     {"t": "real", "e": "real", "du": "real", "u": "real", "tail": "real",
      "torque_limit": "real"}),
    ("weights", fp.weights, lambda: dict(robot=_robot(), q=1.0, qdot=1.0, theta=1.0,
                                         thetadot=1.0),
     {"q": "real", "qdot": "real", "theta": "real", "thetadot": "real"}),
    ("input_weights", fp.input_weights, lambda: dict(robot=_robot(), u=1.0), {"u": "real"}),
    ("monte_carlo", fp.monte_carlo,
     lambda: dict(robot=_robot(), make_controller=_pd(), t_final=0.01, n_samples=1,
                  relative=0.1, seed=0, memory_limit=10**9, batch_size=1, progress=False),
     {"t_final": "real", "n_samples": "count", "relative": "real", "seed": "count",
      "memory_limit": "real", "batch_size": "count", "resume": "flag", "overwrite": "flag",
      "design": "text", "robot": "object"}),
    ("HinfTrackingController", fp.HinfTrackingController,
     lambda: dict(robot=_robot(), reference=fp.Sinusoid(0.1, 1.0), gamma="auto", degree=1,
                  tracking_tolerance=0.01, design_error=0.05, integral_ratio=8.0,
                  antiwindup_time=0.02, n_points=8, gamma_factor=2.0, control_period=1e-3,
                  torque_limit=10.0, progress=False),
     {"degree": "count", "tracking_tolerance": "real", "design_error": "real",
      "integral_ratio": "real", "antiwindup_time": "real", "gamma_factor": "real",
      "control_period": "real", "torque_limit": "real", "integral_action": "flag",
      "hold": "text", "schedule": "text", "penalty": "text", "robot": "object",
      "reference": "object"}),
    ("simulate_batch", fp.simulate_batch,
     lambda: dict(plants=_robot(), controllers=_pd(), t_final=0.01,
                  options=fp.SimulationOptions(control_period=1e-3), engine="auto"),
     {"t_final": "real", "engine": "text", "plants": "object", "controllers": "object",
      "options": "object"}),
    ("FlexibleJointRobot.perturbed", lambda **kw: _robot().perturbed(**kw),
     lambda: dict(relative=0.1, seed=0), {"relative": "real", "seed": "count"}),
    ("FlexibleJointRobot.equilibrium", lambda **kw: _robot().equilibrium(**kw),
     lambda: dict(q=0.1), {"q": "real"}),
    ("CallableReference", fp.CallableReference,
     lambda: dict(fn=lambda t: np.zeros((9, 1)), n_joints=1),
     {"n_joints": "count", "fn": "object"}),
    ("ObserverBased", fp.ObserverBased,
     lambda: dict(controller=_pd(), sensors=fp.Sensors(["q", "theta"]), observer="auto",
                  process_std="auto", initial_std=(0.1, 1.0), initial_estimate=np.zeros(4),
                  torque_limit=10.0, control_period=1e-3),
     {"controller": "object", "sensors": "object", "observer": "text",
      "process_std": "real", "initial_std": "real", "initial_estimate": "real",
      "torque_limit": "real", "control_period": "real"}),
    ("region_of_attraction", fp.region_of_attraction,
     lambda: dict(plant=_robot(), controller=_pd(), n_directions=2, seed=0, s_max=1.0,
                  rtol=0.5, t_final=0.05, converge_tol=1e-2, certify=False, progress=False,
                  batch_size=1),
     {"n_directions": "count", "seed": "count", "s_max": "real", "rtol": "real",
      "t_final": "real", "converge_tol": "real", "certify": "flag", "batch_size": "count",
      "plant": "object", "controller": "object", "scale": "real", "directions": "real"}),
    ("SimulationResult.save_csv", lambda **kw: _run().save_csv(**kw),
     lambda: dict(path=_new_file("r.csv"), overwrite=False),
     {"path": "text", "overwrite": "flag"}),
    ("CampaignResult.to_csv", lambda **kw: _campaign().to_csv(**kw),
     lambda: dict(path=_new_file("mc.csv"), overwrite=False),
     {"path": "text", "overwrite": "flag"}),
    ("CampaignResult.plot", lambda **kw: _campaign().plot(**kw),
     lambda: dict(path=_new_file("mc.png"), overwrite=False),
     {"path": "text", "overwrite": "flag"}),
    ("viz.save_html", lambda **kw: viz.save_html(_robot(), _run(), **kw),
     lambda: dict(path=_new_file("a.html"), overwrite=False),
     {"path": "text", "overwrite": "flag"}),
    ("viz.plot_effort", lambda **kw: viz.plot_effort(_run(), **kw),
     lambda: dict(path=_new_file("u.png"), svg=False, overwrite=False),
     {"path": "text", "overwrite": "flag"}),
    ("write_planar_chain", write_planar_chain,
     lambda: dict(path=_new_file("c.urdf"), n_links=2, overwrite=False),
     {"path": "text", "overwrite": "flag", "n_links": "count"}),
    ("Polynomial", fp.Polynomial,
     lambda: dict(n_vars=2, shape=(), coeffs=(np.zeros(1), np.zeros(2))),
     {"n_vars": "count", "shape": "object", "coeffs": "object"}),
    ("HinfProblem", HinfProblem,
     lambda: dict(sys=_pendulum(), gamma=5.0, state_weight=None, output=None,
                  input_weight=None),
     {"sys": "object", "gamma": "real", "state_weight": "real", "output": "sympy",
      "input_weight": "real"}),
    ("optimal_gamma", optimal_gamma,
     lambda: dict(sys=_pendulum(), state_weight=None, output=None, input_weight=None),
     {"sys": "object", "state_weight": "real", "output": "sympy", "input_weight": "real"}),
    ("solve_hji", solve_hji,
     lambda: dict(problem=HinfProblem(_pendulum(), 5.0), degree=1, memory_limit=10**9,
                  time_limit=60.0, progress=False, eigenvalue_warning=1e-8),
     {"problem": "object", "degree": "count", "memory_limit": "real", "time_limit": "real",
      "progress": "flag", "eigenvalue_warning": "real"}),
    ("PolynomialSystem", PolynomialSystem,
     lambda: dict(f=_pendulum().f, g_u=_pendulum().g_u, g_w=_pendulum().g_w,
                  state_names=("a", "b"), metadata={}),
     {"f": "object", "g_u": "object", "g_w": "object", "state_names": "text",
      "metadata": "object"}),
    ("PolynomialSystem.from_sympy", PolynomialSystem.from_sympy,
     lambda: dict(f=[X2, -sp.sin(X1)], g_u=[0, 1], g_w=[0, 1], states=[X1, X2], degree=3),
     {"f": "sympy", "g_u": "sympy", "g_w": "sympy", "states": "sympy", "degree": "count"}),
]

BAD = {
    "real": [OPAQUE, "text", math.nan, [[1.0, 2.0], [3.0]]],
    "count": [OPAQUE, "text", math.nan, 2.5, -1, True],
    "text": [OPAQUE, 12345],
    "flag": [OPAQUE, "yes", 2],
    "object": [OPAQUE],
    "sympy": [OPAQUE, "x1**2", ["__import__('os').getcwd()"], 12345, [math.nan]],
}

CASES = [pytest.param(call, good, name, bad, id=f"{entry}-{name}-{bad!r}")
         for entry, call, good, kinds in ENTRIES
         for name, kind in kinds.items()
         for bad in BAD[kind]]


@pytest.mark.slow
@pytest.mark.parametrize(("call", "good", "name", "bad"), CASES)
def test_a_bad_value_is_a_library_error_naming_the_parameter(
        call: Callable[..., Any], good: Callable[[], dict[str, Any]], name: str,
        bad: object) -> None:
    kwargs = good()
    kwargs[name] = bad
    with pytest.raises(FjrPinError) as info:
        call(**kwargs)
    assert name in str(info.value), str(info.value)


def test_text_is_never_parsed_as_sympy(tmp_path: Path) -> None:
    """A string where sympy expressions are expected is refused, never run: sympy's
    Matrix and sympify would evaluate it (here: create a file)."""
    from fjr_pin.exceptions import ArgumentError

    ran = tmp_path / "ran"
    code = f"__import__('pathlib').Path({str(ran)!r}).touch()"
    good = dict(f=[X2, -sp.sin(X1)], g_u=[0, 1], g_w=[0, 1], states=[X1, X2], degree=3)
    for name, bad in (("f", [code, X1]), ("g_u", [code, 1]), ("g_w", [[0], [code]])):
        with pytest.raises(ArgumentError, match=rf"^`{name}` must be a sympy expression, a "
                                                r"sympy Matrix or a \(nested\) list of them "
                                                r"and numbers, got str .*text is not parsed"):
            PolynomialSystem.from_sympy(**{**good, name: bad})
    with pytest.raises(FjrPinError, match="output"):
        HinfProblem(_pendulum(), 5.0, output=[code])
    assert not ran.exists()
