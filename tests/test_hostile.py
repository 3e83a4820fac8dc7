"""Hostile inputs: every bad input gets a clear error of the library's hierarchy.

Table-driven (``parametrize(build, exception, match)``).  Each case

* raises the documented exception (a subclass of :class:`fjr_pin.FjrPinError` and of the
  matching builtin) whose message names the parameter and says what to do,
* within seconds, and
* leaves no partial output: the case runs in an empty working directory and writes its
  outputs (if it would write any) under ``out/``; both stay empty.

Cases the library does not handle well yet are ``xfail(strict=True)`` with the reason (so
they turn into failures, to be moved into the table, once they are fixed).

Note: the unknown-key / wrong-type checks are exercised here on the robot parameter TOML
that ``from_urdf`` reads beside a URDF (``<stem>.toml``).  The experiment TOML of
``fjr-pin run experiment.toml`` landed while this suite was written; its schema cases
belong in this table too (not added yet).
"""

from __future__ import annotations

import functools
import importlib.resources
import math
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.control import HinfTrackingController
from fjr_pin.exceptions import (
    ConfigError,
    DegreeError,
    DesignMismatchError,
    DimensionError,
    FjrPinError,
    GammaError,
    MemoryBudgetError,
    ModelError,
    ParameterError,
    StabilizabilityError,
    UnsupportedJointError,
    URDFNotFoundError,
)
from fjr_pin.hinf.designio import load_design, save_design
from fjr_pin.sim.campaign import monte_carlo
from fjr_pin.sim.simulate import simulate

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
SECONDS = 10.0  # "within seconds"

LINK = """<link name="{name}"><inertial><mass value="1"/><origin xyz="0 0 -1"/>
  <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"""
JOINT = """<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>
  <axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="10"/></joint>"""


def urdf(joints=(("j1", "revolute", "0 1 0"),), links=None, masses=True) -> str:
    """A serial chain base → l1 → l2 ... with the given (name, type, axis) joints."""
    links = links or [f"l{i + 1}" for i in range(len(joints))]
    body = ['<?xml version="1.0"?>', '<robot name="hostile">', '<link name="base"/>']
    body += [LINK.format(name=name) if masses else f'<link name="{name}"/>' for name in links]
    parent = "base"
    for (name, jtype, axis), child in zip(joints, [f"l{i + 1}" for i in range(len(joints))],
                                          strict=True):
        body.append(JOINT.format(name=name, jtype=jtype, parent=parent, child=child, axis=axis))
        parent = child
    body.append("</robot>")
    return "\n".join(body)


def write(tp: Path, name: str, text: str) -> Path:
    p = tp / "in" / name
    p.parent.mkdir(exist_ok=True)
    p.write_text(text)
    return p


def write_bytes(tp: Path, name: str, data: bytes) -> Path:
    p = tp / "in" / name
    p.parent.mkdir(exist_ok=True)
    p.write_bytes(data)
    return p


def load(tp: Path, text: str, **kw):
    args = {"stiffness": 100.0, "motor_inertia": 1.0} | kw
    return fp.FlexibleJointRobot.from_urdf(write(tp, "arm.urdf", text), **args)


def with_toml(tp: Path, toml: str):
    write(tp, "arm.toml", toml)
    return fp.FlexibleJointRobot.from_urdf(write(tp, "arm.urdf", urdf()))


@functools.cache
def spong() -> fp.FlexibleJointRobot:
    return fp.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")


def spong_with(**kw):
    return fp.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf", **kw)


@functools.cache
def system(degree: int = 3) -> fp.PolynomialSystem:
    x0, u0 = spong().equilibrium([0.0])
    return spong().taylor(x0, u0, degree)


@functools.cache
def design() -> fp.HinfDesign:
    return fp.solve_hji(fp.HinfProblem(system(), 5.0), 3)


@functools.cache
def controller() -> HinfTrackingController:
    return HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0), degree=3, progress=False)


def gamma_star() -> float:
    return fp.optimal_gamma(system())


def unstabilisable() -> fp.PolynomialSystem:
    """ẋ1 = x1 + x1² (unstable, no input), ẋ2 = −x2 + x1 x2 + u."""
    x1, x2 = sp.symbols("x1 x2")
    return fp.PolynomialSystem.from_sympy(
        [x1 + x1**2, -x2 + x1 * x2], [[0], [1]], [[1], [0]], [x1, x2], 3
    )


def saved_design(tp: Path) -> Path:
    return save_design(design(), tp / "in" / "design.npz", spong())


def xfail(reason: str):
    return pytest.mark.xfail(strict=True, reason=reason)


NAN, INF = float("nan"), float("inf")
Z4 = np.zeros(4)

CASES = [
    # ------------------------------------------------------------ URDF
    pytest.param(lambda tp: fp.FlexibleJointRobot.from_urdf(tp / "in" / "nope.urdf", 1.0, 1.0),
                 URDFNotFoundError, r"'.*nope\.urdf' does not exist; check the path",
                 id="urdf-missing"),
    pytest.param(lambda tp: load(tp, "<robot><link name='a'>"),
                 ModelError, r"URDF 'arm\.urdf' is not valid XML", id="urdf-malformed-xml"),
    pytest.param(lambda tp: load(tp, "<robit/>"),
                 ModelError, r"not a URDF: the root element is <robit>", id="urdf-not-robot"),
    pytest.param(lambda tp: load(tp, urdf((("j1", "floating", "0 1 0"),))),
                 UnsupportedJointError, r"joint 'j1'.*'floating'.*Make it 'fixed' or remove it",
                 id="urdf-floating"),
    pytest.param(lambda tp: load(tp, urdf((("j1", "planar", "0 1 0"),))),
                 UnsupportedJointError, r"joint 'j1'.*'planar'", id="urdf-planar"),
    pytest.param(lambda tp: load(tp, urdf((("j1", "spherical", "0 1 0"),))),
                 UnsupportedJointError, r"joint 'j1'.*'spherical'", id="urdf-spherical"),
    pytest.param(lambda tp: load(tp, urdf(masses=False)),
                 ModelError, r"singular.*positive mass or rotational inertia",
                 id="urdf-zero-mass"),
    pytest.param(lambda tp: load(tp, urdf((("j1", "revolute", "0 0 0"),))),
                 ModelError, r"joint 'j1'.*axis.*(zero|0 0 0)", id="urdf-zero-axis"),
    pytest.param(lambda tp: load(tp, urdf((("j1", "revolute", "0 1 0"),
                                           ("j1", "revolute", "0 1 0")))),
                 ModelError, r"two <joint> elements named 'j1'; URDF names must be unique: "
                 r"rename one", id="urdf-duplicate-joint"),
    pytest.param(lambda tp: load(tp, urdf(links=["l1", "l1"])
                                 .replace('<link name="l1">', '<link name="l1">', 2)),
                 ModelError, r"two <link> elements named 'l1'; URDF names must be unique",
                 id="urdf-duplicate-link"),
    # ------------------------------------------------------------ parameters
    pytest.param(lambda tp: spong_with(stiffness=0.0), ParameterError,
                 r"`stiffness` must be > 0 for every joint; joint 'joint1' has 0",
                 id="stiffness-zero"),
    pytest.param(lambda tp: spong_with(stiffness=-3.0), ParameterError,
                 r"`stiffness` must be > 0.*-3", id="stiffness-negative"),
    pytest.param(lambda tp: spong_with(stiffness=NAN), ParameterError,
                 r"`stiffness` must be finite.*nan", id="stiffness-nan"),
    pytest.param(lambda tp: spong_with(motor_inertia=0.0), ParameterError,
                 r"`motor_inertia` must be > 0", id="inertia-zero"),
    pytest.param(lambda tp: spong_with(motor_inertia=-1.0), ParameterError,
                 r"`motor_inertia` must be > 0", id="inertia-negative"),
    pytest.param(lambda tp: spong_with(motor_inertia=NAN), ParameterError,
                 r"`motor_inertia` must be finite", id="inertia-nan"),
    pytest.param(lambda tp: spong_with(stiffness=[100.0, 100.0]), DimensionError,
                 r"`stiffness` must be a scalar or have one entry per joint \(1\).*length 1",
                 id="stiffness-wrong-length"),
    pytest.param(lambda tp: fp.FlexibleJointRobot.planar_chain(2, motor_inertia=[1.0, 1, 1]),
                 DimensionError, r"`motor_inertia`.*\(2\)", id="inertia-wrong-length"),
    pytest.param(lambda tp: spong().with_parameters(link_damping=-1.0), ParameterError,
                 r"`link_damping` must be >= 0", id="damping-negative"),
    pytest.param(lambda tp: spong_with(gravity=[0.0, NAN, -9.8]), ParameterError,
                 r"`gravity` must be finite", id="gravity-nan"),
    # ------------------------------------------------------------ states and inputs
    pytest.param(lambda tp: spong().dynamics([0.0, NAN, 0.0, 0.0], [0.0]), ParameterError,
                 r"`x` contains NaN or inf", id="dynamics-x-nan"),
    pytest.param(lambda tp: spong().dynamics([INF, 0.0, 0.0, 0.0], [0.0]), ParameterError,
                 r"`x` contains NaN or inf", id="dynamics-x-inf"),
    pytest.param(lambda tp: spong().dynamics(np.zeros(5), [0.0]), DimensionError,
                 r"`x` must have shape \(4,\) or \(N, 4\) but has shape \(5,\)",
                 id="dynamics-x-shape"),
    pytest.param(lambda tp: spong().dynamics(np.zeros((2, 2, 4)), [0.0]), DimensionError,
                 r"`x` must have shape", id="dynamics-x-3d"),
    pytest.param(lambda tp: spong().dynamics(Z4, [NAN]), ParameterError,
                 r"`u` must be finite", id="dynamics-u-nan"),
    pytest.param(lambda tp: spong().dynamics(Z4, [0.0, 0.0]), DimensionError,
                 r"`u` must have shape \(1,\)", id="dynamics-u-shape"),
    pytest.param(lambda tp: spong().dynamics(Z4, [0.0], w=[0.0]), DimensionError,
                 r"`w` must have shape \(2,\)", id="dynamics-w-shape"),
    pytest.param(lambda tp: design().feedback(np.array([NAN, 0.0, 0.0, 0.0])), ParameterError,
                 r"`x` contains NaN or inf", id="feedback-nan"),
    pytest.param(lambda tp: design().feedback([0.0, INF, 0.0, 0.0]), ParameterError,
                 r"`x` contains NaN or inf", id="feedback-inf"),
    pytest.param(lambda tp: design().feedback(np.zeros(3)), DimensionError,
                 r"`x` must have shape \(4,\) or \(N, 4\)", id="feedback-shape"),
    pytest.param(lambda tp: design().feedback(np.zeros((2, 5))), DimensionError,
                 r"`x` must have shape", id="feedback-batch-shape"),
    pytest.param(lambda tp: simulate(spong(), controller(), 0.1, x0=[NAN, 0, 0, 0]),
                 ParameterError, r"`x0` must be finite", id="simulate-x0-nan"),
    pytest.param(lambda tp: simulate(spong(), controller(), 0.1, x0=[0, 0, INF, 0]),
                 ParameterError, r"`x0` must be finite", id="simulate-x0-inf"),
    pytest.param(lambda tp: simulate(spong(), controller(), 0.1, x0=[0, 0, 0]),
                 DimensionError, r"`x0` must have shape \(4,\)", id="simulate-x0-shape"),
    pytest.param(lambda tp: simulate(spong(), controller(), -1.0), ParameterError,
                 r"`t_final` must be", id="simulate-t-final"),
    # ------------------------------------------------------------ design
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 0.5 * gamma_star()), 3),
                 GammaError, r"at or below γ\* = 1\.45.*choose γ > 1\.45.*optimal_gamma",
                 id="gamma-below-star"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), gamma_star()), 3),
                 GammaError, r"γ\*", id="gamma-equal-star"),
    pytest.param(lambda tp: fp.HinfProblem(system(), -1.0), GammaError,
                 r"`gamma` must be > 0 \(or inf", id="gamma-negative"),
    pytest.param(lambda tp: fp.HinfProblem(system(), NAN), GammaError,
                 r"`gamma` must be > 0", id="gamma-nan"),
    pytest.param(lambda tp: HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0), gamma=0.1),
                 GammaError, r"γ = 0\.1 is at or below γ\*", id="controller-gamma-below"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), 0), DegreeError,
                 r"`degree` must be an integer >= 1", id="degree-zero"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), 2.5), DegreeError,
                 r"`degree` must be an integer >= 1", id="degree-fraction"),
    pytest.param(lambda tp: HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0), degree=0),
                 (DegreeError, ParameterError), r"`degree` must be an integer >= 1",
                 id="controller-degree-zero"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(3), 5.0), 4), DegreeError,
                 r"needs a system of degree >= 4.*degree=4", id="degree-above-system"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), 3, memory_limit=10**6),
                 MemoryBudgetError, r"needs about .* GiB.*lower `degree` or raise `memory_limit`",
                 id="memory-budget"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(unstabilisable(), 10.0), 3),
                 StabilizabilityError, r"not stabilisable.*λ = 1.*'x1'.*add an actuator",
                 id="unstabilisable"),
    pytest.param(lambda tp: fp.HinfProblem("sys", 2.0), TypeError,
                 r"`sys` must be a PolynomialSystem", id="problem-not-a-system"),
    # ------------------------------------------------------------ parameter TOML
    pytest.param(lambda tp: with_toml(tp, "stifness = 100.0\nmotor_inertia = 1.0\n"),
                 ConfigError, r"unknown key 'stifness'.*Did you mean 'stiffness'",
                 id="toml-unknown-key"),
    pytest.param(lambda tp: with_toml(tp, "stiffness = 'soft'\nmotor_inertia = 1.0\n"),
                 ConfigError, r"`stiffness` in 'arm\.toml' must be a number", id="toml-string"),
    pytest.param(lambda tp: with_toml(tp, "stiffness = true\nmotor_inertia = 1.0\n"),
                 ConfigError, r"`stiffness`.*must be a number", id="toml-bool"),
    pytest.param(lambda tp: with_toml(tp, "stiffness = 1.0\nmotor_inertia = 1.0\njoints = 'j1'"),
                 ConfigError, r"`joints`.*must be a list of joint names", id="toml-joints"),
    pytest.param(lambda tp: with_toml(tp, "stiffness = = 1\n"), ConfigError,
                 r"'arm\.toml' is not valid TOML", id="toml-syntax"),
    pytest.param(lambda tp: with_toml(tp, "stiffness = -1.0\nmotor_inertia = 1.0\n"),
                 ParameterError, r"`stiffness` must be > 0", id="toml-negative"),
    # ------------------------------------------------------------ saved designs
    pytest.param(lambda tp: load_design(saved_design(tp), spong().with_parameters(stiffness=90)),
                 DesignMismatchError, r"(?s)different robot.*stiffness\[joint1\]: file 100, "
                 r"robot 90.*model_hash", id="design-other-robot"),
    pytest.param(lambda tp: load_design(saved_design(tp), spong().perturbed(0.1, seed=1)),
                 DesignMismatchError, r"link_mass\[joint1\]", id="design-perturbed-robot"),
    pytest.param(lambda tp: load_design(saved_design(tp), fp.FlexibleJointRobot.planar_chain(2)),
                 DesignMismatchError, r"n \(joints\): file 1, robot 2", id="design-other-n"),
    pytest.param(lambda tp: load_design(tp / "in" / "none.npz", spong()), FileNotFoundError,
                 r"does not exist", id="design-missing"),
    pytest.param(lambda tp: load_design(write(tp, "junk.npz", "not a zip"), spong()),
                 DesignMismatchError, r"not an fjr_pin design file", id="design-junk-file"),
    pytest.param(lambda tp: fp.HinfDesign.load(write(tp, "junk.npz", "not a zip")),
                 DesignMismatchError, r"not an fjr_pin design file", id="hinfdesign-junk"),
    pytest.param(lambda tp: save_design(design(), tp / "out" / "d.npz",
                                        spong().with_parameters(stiffness=90.0)),
                 DesignMismatchError, r"computed for another robot", id="save-design-other-robot"),
    # ------------------------------------------------------------ campaigns
    pytest.param(lambda tp: monte_carlo(spong(), controller(), t_final=0.1, n_samples=0,
                                        out_dir=tp / "out" / "mc"),
                 ParameterError, r"`n_samples` must be an integer >= 1", id="campaign-n"),
    pytest.param(lambda tp: monte_carlo(spong(), "pid", t_final=0.1, n_samples=2,
                                        out_dir=tp / "out" / "mc"),
                 ParameterError, r"`make_controller` must be a Controller or a factory",
                 id="campaign-controller"),
]


@pytest.mark.parametrize(("build", "exception", "match"), CASES)
def test_hostile_input(build, exception, match, tmp_path, monkeypatch):
    """The bad input raises ``exception`` with a message matching ``match``, from the
    library's hierarchy, within seconds, and writes nothing."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    t0 = time.perf_counter()
    with pytest.raises(exception, match=match) as info:
        build(tmp_path)
    assert time.perf_counter() - t0 < SECONDS
    if exception not in (TypeError, FileNotFoundError):
        assert isinstance(info.value, FjrPinError)
    assert list(cwd.iterdir()) == []
    out = tmp_path / "out"
    assert not out.exists() or list(out.rglob("*")) == []


def test_library_errors_are_also_builtins():
    """Callers that catch builtins keep working."""
    assert issubclass(URDFNotFoundError, FileNotFoundError)
    for exc in (ModelError, ParameterError, DimensionError, DegreeError, GammaError,
                StabilizabilityError, DesignMismatchError, ConfigError):
        assert issubclass(exc, ValueError)
    assert issubclass(MemoryBudgetError, MemoryError)


def test_degree_8_on_a_7_joint_chain_is_refused_quickly():
    """The memory estimate refuses degree 8 on a 7-joint chain before allocating (run in
    a subprocess with a 4 GiB address-space limit and a timeout, so a failure cannot
    take the test run down with it)."""
    code = textwrap.dedent(
        """
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))
        import fjr_pin as fp
        from fjr_pin.control import HinfTrackingController
        robot = fp.FlexibleJointRobot.planar_chain(7)
        try:
            HinfTrackingController(robot, fp.Sinusoid(0.1, 1.0), degree=8, progress=False)
        except fp.MemoryBudgetError as exc:
            print("MemoryBudgetError:", exc)
            sys.exit(0)
        sys.exit(3)
        """
    )
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=15)
    except subprocess.TimeoutExpired:
        pytest.fail("no MemoryBudgetError within 15 s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "degree" in proc.stdout


# ------------------------------------------------------------------ simulation failures


class _Push:
    """A controller function u = 1e6 N·m: the motor runs away."""

    def __call__(self, t, x):
        return np.array([1e6])


@pytest.fixture(scope="module")
def engine_compiled() -> None:
    """The engine's compiled interval, loaded (or compiled once, on a cold numba cache)."""
    from fjr_pin.sim.engine.interval import compiled_interval

    compiled_interval()


@pytest.mark.parametrize(
    ("controller_fn", "options", "status", "match"),
    [
        (_Push(), {}, "diverged", r"diverged at t = .*divergence_threshold"),
        (lambda t, x: np.array([NAN]), {}, "controller_error", r"non-finite input"),
        (lambda t, x: 1e3 * x[:1], {}, "diverged", r"diverged at t ="),
        (lambda t, x: np.zeros(1), {"max_wall_time": 0.3}, "timeout", r"max_wall_time"),
    ],
    ids=["runaway-torque", "nan-input", "unstable-feedback", "wall-time"],
)
def test_failing_runs_are_results_not_crashes(controller_fn, options, status, match, tmp_path,
                                              monkeypatch, engine_compiled):
    """A plant that diverges (or a run that cannot finish) returns success=False with the
    reason, quickly, with no exception and no hang (the engine's one-off compile, on a cold
    cache, before the clock starts)."""
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    res = simulate(spong(), controller_fn, 60.0, x0=np.full(4, 0.1),
                   options=fp.SimulationOptions(**options))
    assert time.perf_counter() - t0 < SECONDS
    assert res.success is False
    assert res.status == status
    assert res.t_fail is not None and res.t_fail < 60.0
    assert pytest.approx(res.t_fail) == res.t_fail and math.isfinite(res.t_fail)
    import re

    assert re.search(match, res.message), res.message
    assert list(tmp_path.iterdir()) == []


def test_a_diverging_campaign_sample_is_recorded(tmp_path):
    """In a campaign a diverging plant is a sample with success=False and its reason, and
    the other samples are unaffected."""
    res = monte_carlo(spong(), controller(), t_final=0.2, n_samples=2, seed=0,
                      out_dir=tmp_path / "mc",
                      options=fp.SimulationOptions(divergence_threshold=1.5))
    assert set(res.status) == {"diverged"} and not res.success.any()
    assert all("diverged at t =" in m for m in res.message)
    assert sorted(p.name for p in (tmp_path / "mc").iterdir()) == [
        "sample_00000.json", "sample_00001.json"]


def test_saved_design_loads_against_the_same_robot(tmp_path):
    """The counterpart of the mismatch cases: a design saved with its robot loads back
    against an independently loaded copy of that robot, with identical feedback."""
    path = save_design(design(), tmp_path / "d.npz", spong())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]  # no temporary files
    again = load_design(path, fp.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf"))
    x = np.array([0.1, -0.2, 0.05, 0.3])
    np.testing.assert_array_equal(again.feedback(x), design().feedback(x))
    rec = again.metadata["robot_record"]
    assert rec["format_version"] == 1 and rec["joint_names"] == ["joint1"]
    assert rec["model_hash"] == spong().model_hash()


# ================================================================== issue 15 (security)
# Each class of the issue's hostile inputs, with its exact outcome.

import io  # noqa: E402
import json  # noqa: E402
import zipfile  # noqa: E402

from fjr_pin.exceptions import CampaignError, DesignFileError, ExpressionError  # noqa: E402
from fjr_pin.sim.campaign import load_campaign  # noqa: E402

STATES = ["q1", "dq1", "th1", "dth1"]


# ------------------------------------------------------------------ 1. code from data
PAYLOADS = [
    # (text, column, message)
    ("__import__('os').system('touch X')", 1, "unknown name '__import__'"),
    ("lambda: open('X', 'w')", 1, "unknown name 'lambda'"),
    ("q1.__class__", 3, "unexpected '.'"),
    ("().__class__.__bases__[0].__subclasses__()", 2, r"unexpected '\)'"),
    ("open('X', 'w').write('1')", 1, "unknown name 'open'"),
    ("q1 if q1 else dq1", 4, "unexpected 'i'"),
    ("q1; import os", 3, "unexpected ';'"),
    ("[q1 for q1 in ()]", 1, "unexpected '\\['"),
    ("x1 + q1", 1, "unknown name 'x1'"),
    ("q1**1000000", 1, r"degree 1·1000000 = 1000000, above the limit 3"),
    ("(q1 + dq1)**2 * th1**2", 15, r"the product has degree 4, above the limit 3"),
    ("q1**99999999999", 5, "the exponent is too large"),
    ("q1**-1", 5, "the exponent must be a non-negative integer, found '-1'"),
    ("q1**0.5", 5, "the exponent must be a non-negative integer, found '0.5'"),
    ("(" * 60 + "q1" + ")" * 60, 52, "nesting deeper than 50 levels"),
    ("-" * 60 + "q1", 52, "nesting deeper than 50 levels"),
    ("q1 / dq1", 4, "division by a non-constant"),
    ("q1 / (1 - 1)", 4, "division by zero"),
    ("1e999 * q1", 1, "the number overflows"),
    ("2q1", 2, "write `\\*` between a number and a state"),
    ("(q1 + dq1", 10, r"'\(' at column 1 is not closed"),
    ("", 1, "empty expression"),
]


@pytest.mark.parametrize(("text", "column", "match"), PAYLOADS,
                         ids=[f"output-{i}" for i in range(len(PAYLOADS))])
def test_output_strings_are_parsed_not_evaluated(text, column, match, tmp_path, monkeypatch):
    """`HinfProblem(output=[str])` parses with the restricted grammar: each payload is
    refused with ExpressionError at the offending column, and nothing is written."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ExpressionError, match=match) as info:
        fp.HinfProblem(system(), 5.0, output=[text, "dq1", "th1", "dth1"])
    assert info.value.column == column
    assert "allowed: numbers, the state names" in str(info.value)
    assert "`output[0]`" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_output_grammar_agrees_with_sympy():
    """Strings printed by sympy from random polynomial expressions (built with sympy
    operators, never parsed) give the same coefficients as sympy's own expansion."""
    from fjr_pin.hinf.polyparse import parse_polynomial

    syms = sp.symbols(STATES)
    rng = np.random.default_rng(3)
    for _ in range(30):
        e = sp.Integer(0)
        for _ in range(4):
            c = sp.Rational(int(rng.integers(-9, 10)), int(rng.integers(1, 5)))
            a, b = (syms[int(i)] for i in rng.integers(0, 4, size=2))
            e += c * (a - 2 * b) ** int(rng.integers(0, 2)) * (b + sp.Rational(1, 3)) ** int(
                rng.integers(0, 3)) * a
        got = parse_polynomial(str(e), STATES, max_degree=4)
        want = {m: float(c) for m, c in sp.Poly(sp.expand(e), *syms).terms()}
        assert set(got) == set(want), str(e)
        for m, c in want.items():
            assert got[m] == pytest.approx(c, rel=1e-14, abs=1e-14), str(e)


def test_output_strings_give_the_same_design_as_sympy_objects():
    """The paper's nonlinear weight as text and as sympy objects: identical penalties."""
    q1, dq1, th1, dth1 = sp.symbols(STATES)
    a = fp.HinfProblem(system(), 5.0, output=["5000*q1 + 12000*q1**2 + 15000*q1**3",
                                              "100*dq1", "100*th1", "100*dth1"])
    b = fp.HinfProblem(system(), 5.0, output=[5000 * q1 + 12000 * q1**2 + 15000 * q1**3,
                                              100 * dq1, 100 * th1, 100 * dth1])
    for ca, cb in zip(a.h.coeffs, b.h.coeffs, strict=True):
        np.testing.assert_array_equal(ca, cb)


# ------------------------------------------------------------------ 5. campaign folders
def _mc(out, **kw):
    args = dict(t_final=0.05, n_samples=2, seed=0, out_dir=out, progress=False) | kw
    return monte_carlo(spong(), controller(), **args)


def _push(a):
    """A disturbance whose value lives in its closure."""
    return lambda t, x: np.array([0.0, a])


class _Slotted:
    """A disturbance object that cannot be keyed (no __dict__, no describe())."""

    __slots__ = ("a",)

    def __init__(self, a):
        self.a = a

    def __call__(self, t, x):
        return np.array([0.0, self.a])


def test_a_second_campaign_on_a_locked_folder_is_refused(tmp_path):
    """While a campaign holds `out_dir` (another process: a child holding the flock), a
    second one is refused naming the holder, and writes nothing."""
    out = tmp_path / "mc"
    out.mkdir()
    code = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        from fjr_pin.sim.samples import FolderLock
        with FolderLock(Path({str(out)!r}), "k0"):
            print("locked", flush=True)
            sys.stdin.readline()
        """)
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "locked"
        with pytest.raises(CampaignError, match=rf"is in use by another campaign \(pid "
                                                rf"{child.pid} on .*campaign key k0\)"):
            _mc(out)
        assert [p.name for p in out.iterdir()] == [".campaign.lock"]
    finally:
        child.communicate("done\n", timeout=30)
    _mc(out)  # released: now it runs
    assert sorted(p.name for p in out.iterdir()) == ["sample_00000.json", "sample_00001.json"]


def test_a_fresh_campaign_refuses_a_folder_with_samples_unless_overwrite(tmp_path):
    out = tmp_path / "mc"
    _mc(out, seed=1, n_samples=3)
    with pytest.raises(CampaignError, match=r"already holds 3 campaign sample\(s\).*"
                                            r"`overwrite=True` to delete them"):
        _mc(out, seed=2)
    res = _mc(out, seed=2, overwrite=True)
    again = load_campaign(out)
    assert again.n_samples == 2 and again.seeds == res.seeds  # the stale third is gone


def test_load_campaign_refuses_mixed_keys(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _mc(a, seed=1, n_samples=1)
    _mc(b, seed=2, n_samples=2)
    (b / "sample_00000.json").replace(a / "sample_00001.json")  # b's sample 1 → a's folder
    (a / "sample_00001.json").write_text(
        (a / "sample_00001.json").read_text().replace('"index": 0', '"index": 1'))
    with pytest.raises(CampaignError, match=r"mixes samples of 2 campaigns"):
        load_campaign(a)


def test_resume_keys_functions_by_code_and_closure(tmp_path):
    """The same disturbance code with another closure value is another campaign; the
    same value resumes; a value that cannot be keyed refuses to resume."""
    out = tmp_path / "mc"
    _mc(out, disturbance=_push(0.1))
    assert _mc(out, disturbance=_push(0.1), resume=True).n_resumed == 2
    with pytest.raises(CampaignError, match="different campaign"):
        _mc(out, disturbance=_push(0.2), resume=True)
    with pytest.raises(CampaignError, match="different campaign"):
        _mc(out, disturbance=lambda t, x: np.array([0.0, 0.1]), resume=True)
    with pytest.raises(CampaignError, match=r"cannot resume.*simulate options\['disturbance'\]"
                                            r" \(.*_Slotted\)"):
        _mc(out, disturbance=_Slotted(0.1), resume=True)


@pytest.mark.parametrize(("content", "why"), [
    (b"\xff\xfe{", "not UTF-8 text"),
    (b"{\"index\": ", "not JSON"),
    (b"[1, 2]", "not an fjr_pin campaign sample"),
    (b'{"format": "fjr_pin.campaign.sample", "format_version": 1}',
     "field 'index' is missing or of the wrong type"),
], ids=["not-utf8", "not-json", "not-a-sample", "missing-fields"])
def test_damaged_campaign_samples_are_named(content, why, tmp_path):
    """A damaged sample of ours is run again by a resume; a file named like a sample that
    fjr_pin did not write (not even tagged as a sample) is refused and kept."""
    out = tmp_path / "mc"
    _mc(out)
    (out / "sample_00001.json").write_bytes(content)
    with pytest.raises(CampaignError, match=rf"'sample_00001\.json' .* is damaged \({why}"):
        load_campaign(out)
    if b"fjr_pin.campaign.sample" not in content:
        with pytest.raises(CampaignError, match=r"holds 'sample_00001\.json', which is not a "
                                                r"campaign sample written by fjr_pin; resuming "
                                                r"would replace it: move it away"):
            _mc(out, resume=True)
        assert (out / "sample_00001.json").read_bytes() == content
        with pytest.raises(CampaignError, match="`overwrite=True` would delete it"):
            _mc(out, overwrite=True)
        assert (out / "sample_00001.json").read_bytes() == content
        return
    res = _mc(out, resume=True)  # resuming runs the damaged sample again
    assert res.n_resumed == 1 and load_campaign(out).n_samples == 2


def _factory_raising_for_soft_springs(robot):
    if robot.stiffness[0] < 100.0:
        raise RuntimeError("the factory failed")
    return HinfTrackingController(robot, fp.Sinusoid(1.0, 5.0), degree=1, progress=False)


def test_a_failing_sample_factory_is_a_failed_sample():
    res = monte_carlo(spong(), _factory_raising_for_soft_springs, design="plant",
                      t_final=0.05, n_samples=6, seed=0, progress=False)
    soft = res.table["stiffness"][:, 0] < 1.0
    assert soft.any() and (~soft).any()
    for i in range(6):
        if soft[i]:
            assert res.status[i] == "error"
            assert res.message[i] == "RuntimeError: the factory failed"
        else:
            assert res.status[i] == "completed" and res.success[i]


# ------------------------------------------------------------------ 8. design files
def _members(path):
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
    return buf.getvalue()


def _rewrite(tp, *, header=None, raw_header=None, **arrays) -> Path:
    """A copy of a valid design file with some members replaced (hand-edited)."""
    src = tp / "in" / "valid.npz"
    if not src.exists():
        design().save(src)
    members = _members(src)
    if header is not None:
        h = json.loads(str(np.lib.format.read_array(io.BytesIO(members["header.npy"]))))
        h.update(header)
        members["header.npy"] = _npy(np.asarray(json.dumps(h)))
    if raw_header is not None:
        members["header.npy"] = raw_header
    for name, value in arrays.items():
        if value is None:
            members.pop(f"{name}.npy")
        else:
            members[f"{name}.npy"] = value if isinstance(value, bytes) else _npy(value)
    out = tp / "in" / "edited.npz"
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return out


def _declared_bomb(tp) -> Path:
    """A valid file whose P member *declares* 2.4 GB uncompressed (central directory
    patched): the check must refuse it before inflating anything."""
    path = _rewrite(tp)
    raw = bytearray(path.read_bytes())
    name = b"P.npy"
    i = raw.index(b"PK\x01\x02")
    while True:  # the central-directory entry of P.npy
        nlen = int.from_bytes(raw[i + 28:i + 30], "little")
        if raw[i + 46:i + 46 + nlen] == name:
            break
        i = raw.index(b"PK\x01\x02", i + 4)
    raw[i + 24:i + 28] = (2_400_000_000).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    return path


def _pickled_member() -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    return buf.getvalue()


def _p_scaled():
    return np.asarray(design().P) * 1.01


DESIGN_FILES = [
    (lambda tp: write(tp, "junk.npz", "not a zip"),
     r"'junk\.npz' is not an fjr_pin design file \(it cannot be read as the \.npz archive"),
    (_declared_bomb, r"declare 24\d{8} bytes uncompressed, more than the limit 1073741824 "
                     r"\(`max_bytes`\); refused before inflating"),
    (lambda tp: _rewrite(tp, evil=np.zeros(1)),
     r"unexpected member 'evil\.npy'"),
    (lambda tp: _rewrite(tp, header={"gamma": 1.0}),
     r"γ = 1 is not above γ\* = 1\.45\d+ of the recorded linearisation"),
    (lambda tp: _rewrite(tp, header={"gamma": 6.0}),
     r"P does not solve the game Riccati equation \(relative residual"),
    (lambda tp: _rewrite(tp, header={"gamma": True}),
     r"header field 'gamma' must be a finite number, is True"),
    (lambda tp: _rewrite(tp, header={"degree": 2}),
     r"polynomial 'V' has degree 4, but the header's design degree implies 3"),
    (lambda tp: _rewrite(tp, header={"n_states": 3}),
     r"header field 'state_names' must be a list of 3 names"),
    (lambda tp: _rewrite(tp, P=np.eye(3)), r"member 'P' has shape \(3, 3\), expected \(4, 4\)"),
    (lambda tp: _rewrite(tp, P=_p_scaled()), r"P does not solve the game Riccati equation"),
    (lambda tp: _rewrite(tp, u_1=np.full((4, 1), np.nan)), r"member 'u_1' contains NaN or inf"),
    (lambda tp: _rewrite(tp, V_3=np.zeros((20, 2))),
     r"member 'V_3' has shape \(20, 2\), expected \(20,\)"),
    (lambda tp: _rewrite(tp, u_2=None), r"member 'u_2' is missing"),
    (lambda tp: _rewrite(tp, u_1=np.asarray(design().u_poly.coeffs[1]) * 2),
     r"u's linear part is not −R⁻¹B_uᵀPx"),
    (lambda tp: _rewrite(tp, header={"state_names": ["a"]}),
     r"'state_names' must be a list of 4 names"),
    (lambda tp: _rewrite(tp, R=_pickled_member()), r"member 'R' is damaged \(ValueError"),
    (lambda tp: _rewrite(tp, raw_header=_npy(np.asarray("{"))),
     r"the header is not JSON"),
    (lambda tp: _rewrite(tp, header={"format_version": 99}),
     r"format version 99, newer than this fjr_pin \(1\); upgrade fjr_pin"),
]


@pytest.mark.parametrize(("make", "match"), DESIGN_FILES,
                         ids=["junk", "declared-2.4GB", "extra-member", "gamma-below-star",
                              "gamma-edited", "gamma-bool", "degree-header", "n-header",
                              "P-shape", "P-edited", "nan", "coeff-shape", "missing-member",
                              "u-edited", "state-names", "pickle", "header-json",
                              "newer-version"])
@pytest.mark.parametrize("loader", ["HinfDesign.load", "load_design"])
def test_design_files_are_validated(make, match, loader, tmp_path):
    """Every damaged or hand-edited design file is one DesignFileError (a
    DesignMismatchError and a ValueError) naming the file and the rule, through both
    load paths; no BadZipFile / JSONDecodeError / bare ValueError escapes."""
    path = make(tmp_path)
    t0 = time.perf_counter()
    with pytest.raises(DesignFileError, match=match) as info:
        if loader == "HinfDesign.load":
            fp.HinfDesign.load(path)
        else:
            load_design(path, spong())
    assert time.perf_counter() - t0 < SECONDS
    assert isinstance(info.value, DesignMismatchError) and isinstance(info.value, ValueError)
    assert info.value.path == str(path)


def test_an_unedited_rewrite_loads_identically(tmp_path):
    """The counterpart: the same members rewritten unchanged load, with equal feedback."""
    again = fp.HinfDesign.load(_rewrite(tmp_path))
    x = np.array([0.1, -0.2, 0.05, 0.3])
    np.testing.assert_array_equal(again.feedback(x), design().feedback(x))
    assert again.gamma == design().gamma and again.degree == design().degree


def test_design_member_sizes_are_checked_before_inflating(tmp_path):
    """A 60 MB member deflated to a small file is refused under a 10 MB `max_bytes`
    without being inflated (peak memory stays far below 60 MB)."""
    import tracemalloc

    from fjr_pin.hinf.designio import read_design

    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("header.npy", _npy(np.asarray("{}")))
        zf.writestr("P.npy", _npy(np.zeros(60 * 2**20 // 8)))
    assert path.stat().st_size < 2**20
    tracemalloc.start()
    with pytest.raises(DesignFileError, match=r"more than the limit 10485760"):
        read_design(path, max_bytes=10 * 2**20)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2**20


# ------------------------------------------------------------------ 6. silent wrong results
MIMIC = """<?xml version="1.0"?>
<robot name="mimic"><link name="base"/>""" + "".join(
    LINK.format(name=f"l{i}") for i in (1, 2)) + """
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
  <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>
  <limit lower="-3" upper="3" effort="10" velocity="10"/><mimic joint="j1" multiplier="2"/>
</joint></robot>"""


def _inertia(ixx, iyy, izz, ixy=0.0):
    return urdf().replace('ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"',
                          f'ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"')


SILENT = [
    pytest.param(lambda tp: load(tp, MIMIC), UnsupportedJointError,
                 r"joint 'j2' in URDF 'arm\.urdf' mimics joint 'j1' \(<mimic>\); the "
                 r"flexible-joint model would make it an independent actuated joint",
                 id="mimic-actuated"),
    pytest.param(lambda tp: load(tp, MIMIC, joints=["j1"]), UnsupportedJointError,
                 r"joint 'j2' .* mimics the actuated joint 'j1', but is locked",
                 id="mimic-locked-leader-moves"),
    pytest.param(lambda tp: load(tp, _inertia(1.0, 0.1, 0.1)), ModelError,
                 r"link 'l1' in URDF 'arm\.urdf' has a physically impossible inertia tensor: "
                 r"its largest principal moment 1 exceeds the sum of the other two \(0\.1 \+ "
                 r"0\.1\)", id="inertia-triangle"),
    pytest.param(lambda tp: load(tp, _inertia(0.01, 0.01, -0.01)), ModelError,
                 r"link 'l1' .* not positive semidefinite \(principal moments -0\.01, 0\.01, "
                 r"0\.01 kg·m²\)", id="inertia-negative"),
    pytest.param(lambda tp: load(tp, _inertia(0.01, 0.01, 0.01, ixy=0.05)), ModelError,
                 r"link 'l1' .* not positive semidefinite", id="inertia-product-too-large"),
    pytest.param(lambda tp: load(tp, _inertia(0.01, "nan", 0.01)), ModelError,
                 r"the <inertia> of link 'l1' .* has iyy='nan'; it must be a finite number",
                 id="inertia-nan"),
    pytest.param(lambda tp: spong_with(stiffness=100 + 1j), ParameterError,
                 r"`stiffness` must be real, got the complex number \(100\+1j\)",
                 id="stiffness-complex"),
    pytest.param(lambda tp: spong_with(stiffness=np.array([100 + 0j])), ParameterError,
                 r"`stiffness` must hold real numbers, but is a complex array",
                 id="stiffness-complex-array"),
    pytest.param(lambda tp: spong_with(stiffness=True), ParameterError,
                 r"`stiffness` must be a number, got True", id="stiffness-bool"),
    pytest.param(lambda tp: simulate(spong(), controller(), 0.1, x0=[0.1j, 0, 0, 0]),
                 ParameterError, r"`x0` must be real, got the complex number 0\.1j",
                 id="x0-complex"),
    pytest.param(lambda tp: design().feedback(np.array([0.1 + 0j, 0, 0, 0])), ParameterError,
                 r"`x` must hold real numbers, but is a complex array", id="feedback-complex"),
    pytest.param(lambda tp: spong().dynamics(Z4, [1j]), ParameterError,
                 r"`u` must be real", id="dynamics-u-complex"),
    pytest.param(lambda tp: fp.HinfProblem(system(), True), ParameterError,
                 r"`gamma` must be a positive number or inf, got True", id="gamma-true"),
    pytest.param(lambda tp: fp.HinfProblem(system(), 5 + 0j), ParameterError,
                 r"`gamma` must be a positive number or inf, got \(5\+0j\)", id="gamma-complex"),
    pytest.param(lambda tp: HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0), gamma=True,
                                                   progress=False),
                 ParameterError, r"`gamma` must be a number, got True", id="controller-gamma-true"),
    pytest.param(lambda tp: fp.HinfProblem(system(), 5.0, state_weight=[1, 1, True, 1]),
                 ParameterError, r"`state_weight` must be a number, got True",
                 id="state-weight-bool"),
    # ------------------------------------------------------------ 7. unbounded requests
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), 10**6), DegreeError,
                 r"`degree` must be an integer >= 1 and <= 64 \(1 = linear H∞\), got 1000000",
                 id="degree-1e6"),
    pytest.param(lambda tp: HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0), degree=10**6),
                 DegreeError, r"<= 64", id="controller-degree-1e6"),
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), 3, memory_limit=10**8),
                 MemoryBudgetError, r"a degree-3 design with n = 4 states needs about 0\.2\d GiB, "
                 r"more than the 0\.09 GiB allowed; lower `degree`",
                 id="memory-estimate-and-limit"),
    pytest.param(lambda tp: HinfTrackingController(spong(), fp.Sinusoid(1.0, 5.0),
                                                   schedule="reference", n_points=10**6),
                 ParameterError, r"`n_points` must be an integer in \[2, 1000\] \(each point is "
                 r"one HJI design\), got 1000000", id="n-points-1e6"),
    pytest.param(lambda tp: monte_carlo(spong(), controller(), t_final=0.1, n_samples=10**8),
                 MemoryBudgetError, r"a campaign of n_samples = 100000000 \(≈ 4096 bytes each\) "
                 r"needs about 381\.47 GiB, more than the .* GiB allowed; lower `n_samples`",
                 id="n-samples-1e8"),
    pytest.param(lambda tp: simulate(spong(), controller(), 1e9), MemoryBudgetError,
                 r"a simulation of t_final = 1e\+09 s in 1e\+12 hold intervals needs about "
                 r"1\.\d+e\+06 GiB", id="t-final-1e9"),
    pytest.param(lambda tp: simulate(spong(), controller(), 1.0,
                                     options=fp.SimulationOptions(control_period=1e-9)),
                 MemoryBudgetError, r"in 1e\+09 hold intervals needs about 10\d\d\.\d\d GiB",
                 id="control-period-1e-9"),
    # ------------------------------------------------------------ 9. raw errors
    pytest.param(lambda tp: fp.solve_hji(fp.HinfProblem(system(), 5.0), NAN), DegreeError,
                 r"`degree` must be an integer >= 1.*got nan", id="degree-nan"),
    pytest.param(lambda tp: spong().taylor(Z4, [0.0], NAN),
                 DegreeError, r"got nan", id="taylor-degree-nan"),
    pytest.param(lambda tp: fp.HinfProblem(system(), 5.0, state_weight=[[1, 0], [0, 1, 2]]),
                 ParameterError, r"`state_weight` must be a number or a rectangular array of "
                 r"numbers.*every row must have the same length", id="state-weight-ragged"),
    pytest.param(lambda tp: monte_carlo(spong(), controller(), t_final=0.1, n_samples=2,
                                        seed=-1),
                 ParameterError, r"`seed` must be a non-negative integer", id="campaign-seed"),
    pytest.param(lambda tp: spong().perturbed(0.1, seed=-1), ParameterError,
                 r"`seed` must be an integer >= 0 \(it seeds numpy's default_rng\), got -1",
                 id="perturbed-seed"),
    pytest.param(lambda tp: __import__("fjr_pin.cli.experiment").cli.experiment.load_experiment(
                     write_bytes(tp, "e.toml", b'[robot]\nname = "caf\xe9"\n')),
                 ConfigError, r"experiment file 'e\.toml' is not UTF-8 text \(invalid "
                 r"continuation byte at byte 19\); save it as UTF-8", id="experiment-not-utf8"),
    pytest.param(lambda tp: fp.FlexibleJointRobot.from_urdf(
                     write_bytes(tp, "arm.urdf", urdf().encode().replace(b"hostile", b"\xff")),
                     stiffness=100.0, motor_inertia=1.0),
                 ModelError, r"URDF file 'arm\.urdf' is not UTF-8 text", id="urdf-not-utf8"),
    pytest.param(lambda tp: monte_carlo(spong(), controller(), t_final=0.1, n_samples=NAN),
                 ParameterError, r"`n_samples` must be an integer >= 1, got nan",
                 id="campaign-n-nan"),
]


@pytest.mark.parametrize(("build", "exception", "match"), SILENT)
def test_issue15_hostile_input(build, exception, match, tmp_path, monkeypatch):
    """Classes 6, 7 and 9: the exact library error, within seconds, nothing written."""
    test_hostile_input(build, exception, match, tmp_path, monkeypatch)


def test_the_degree_estimate_is_closed_form():
    """The HJI memory estimate is O(1) in the degree (degree 10⁶ on 28 states in well under
    a millisecond) and agrees with the term-by-term sum it replaces (independent loop)."""
    from math import comb

    from fjr_pin.hinf.hji import estimate_memory

    t0 = time.perf_counter()
    for n in (1, 4, 28, 800):
        assert estimate_memory(n, 10**6, 7, 14) > 2**40  # ≥ 9 TiB, even for n = 1
    assert time.perf_counter() - t0 < 0.05

    def loop(n, d, m, p):  # the previous O(d³) form, written out
        N = [comb(n + k - 1, k) for k in range(d + 3)]
        peak = 0
        for k in range(3, d + 2):
            sub = max(N[j] * n * N[k - j - 1] for j in range(k)) * 64
            pairs = max(N[a] * N[k - a] for a in range(1, k)) * 40
            gmat = max(N[a] * N[b] for a in range(k) for b in range(k) if a + b <= k - 1)
            peak = max(peak, sub, pairs, gmat * max(m, p, 1) * 16) + N[k] * (2 * n + 8 * k) \
                + N[k - 1] * n * 8
        cached = sum(N[a] * N[c - a] * 24 for c in range(2, d + 2) for a in range(1, c // 2 + 1))
        return peak + cached + 300 * 2**20 + sum(N[k] * 32 for k in range(d + 2))

    for n, d in ((1, 7), (4, 5), (12, 6), (28, 4), (28, 6)):
        ref, est = loop(n, d, 7, 14), estimate_memory(n, d, 7, 14)
        assert ref <= est <= 1.02 * ref, (n, d, ref, est)


def test_gamma_star_bisection_shows_progress(capsys):
    """The γ* bisection (minutes on a 200-link arm) draws its progress on request."""
    from fjr_pin.hinf.riccati import gamma_star

    s = system(1)
    g = gamma_star(s.A, s.B_u, s.B_w, np.eye(4), np.eye(1), progress=True)
    err = capsys.readouterr().err
    assert g == pytest.approx(gamma_star(s.A, s.B_u, s.B_w, np.eye(4), np.eye(1)), rel=0)
    assert "γ* bisection [" in err and err.endswith("\n")
    assert err.count("\r") >= 20  # one update per Riccati test


def test_ctrl_c_in_the_cli_exits_130_with_one_line(tmp_path):
    """SIGINT during a long `fjr-pin simulate` (a real process): exit status 130, one line
    on stderr, no traceback."""
    import signal

    code = ("import sys; from fjr_pin.cli import main; print('ready', flush=True); "
            "sys.exit(main(sys.argv[1:]))")
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "simulate", "spong_1dof", "--controller", "motor-pd",
         "--reference", "sin:0.5:1", "--t-final", "500", "--out", "out", "--quiet"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "fjr-pin: interrupted"


@pytest.mark.parametrize("command", ["run", "view"])
def test_an_experiment_file_cannot_run_code(command, tmp_path, monkeypatch):
    """The issue's payload in `[controller] output`: `fjr-pin run` / `view` refuse it with
    one line naming `output[0]` and its column, exit 2, and write nothing (no file X)."""
    from fjr_pin.cli import main

    monkeypatch.chdir(tmp_path)
    toml = textwrap.dedent("""
        [robot]
        name = "spong_1dof"
        [controller]
        type = "hinf"
        degree = 3
        output = ["__import__('os').system('touch X')", "dq1", "th1", "dth1"]
        [reference]
        type = "sin"
        amplitude = 1.0
        omega = 5.0
        [simulation]
        t_final = 0.1
        [output]
        dir = "out"
        """)
    (tmp_path / "e.toml").write_text(toml, encoding="utf-8")
    args = ["run", "e.toml"] if command == "run" else ["view", "e.toml", "--no-block"]
    import contextlib
    import io as _io

    err = _io.StringIO()
    with contextlib.redirect_stderr(err):
        status = main(args)
    assert status == 2
    line = err.getvalue().strip()
    assert "\n" not in line
    assert line.startswith("fjr-pin: error: `output[0]`: unknown name '__import__' (only "
                           "state names are allowed) at column 1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]
