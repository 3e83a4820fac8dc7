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
                                              monkeypatch):
    """A plant that diverges (or a run that cannot finish) returns success=False with the
    reason, quickly, with no exception and no hang."""
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    res = simulate(spong(), controller_fn, 60.0, x0=np.full(4, 0.1), **options)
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
                      divergence_threshold=1.5, out_dir=tmp_path / "mc")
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
