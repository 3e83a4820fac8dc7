"""Hostile inputs, second part (issue 15): the gaps the first suite left open.

* Ctrl-C during the console script's start (while Pinocchio imports): status 130, one line.
* Requests sized before work starts: a Riccati / γ* solve on hundreds of states is refused
  by an O(1) time estimate that gives the estimate, the limit and the way to raise it.
* Design files: the higher-degree coefficients must be the ones the recorded problem
  gives (a hand-edited V₃, u or w is refused, naming the member).
* Result folders of `fjr-pin run`: an interrupted write leaves no folder at all.
"""

from __future__ import annotations

import functools
import io
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fjr_pin
from fjr_pin.exceptions import MemoryBudgetError, ParameterError, TimeBudgetError

ROOT = Path(fjr_pin.__file__).resolve().parent.parent
URDF_DIR = ROOT / "urdf"


def _console_script() -> tuple[str, str]:
    """``module, function`` of the ``fjr-pin`` console script declared in pyproject.toml."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        spec = tomllib.load(fh)["project"]["scripts"]["fjr-pin"]
    module, func = spec.split(":")
    return module, func


# the child blocks inside `import pinocchio` (a meta-path finder that announces itself and
# sleeps), so SIGINT always arrives during the package import, never before or after it
_BLOCK_IN_IMPORT = """
import sys, time
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "pinocchio":
            print("importing pinocchio", flush=True)
            time.sleep(60)
        return None
sys.meta_path.insert(0, Block())
sys.argv = ["fjr-pin", *sys.argv[1:]]
from {module} import {func}
sys.exit({func}())
"""


def test_ctrl_c_while_the_console_script_imports_the_package_exits_130(tmp_path):
    """SIGINT while `fjr-pin` imports Pinocchio (the console script's own entry point, as
    pyproject.toml declares it): status 130 and exactly one line on stderr."""
    module, func = _console_script()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.Popen(
        [sys.executable, "-c", _BLOCK_IN_IMPORT.format(module=module, func=func), "robots"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "importing pinocchio"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err == "fjr-pin: interrupted\n"
    assert out == ""


def test_the_console_script_entry_imports_nothing_heavy():
    """The entry module is light: importing it loads neither fjr_pin nor numpy."""
    module, _ = _console_script()
    code = (f"import sys; import {module}; "
            "print(sorted(m for m in ('fjr_pin', 'numpy', 'pinocchio') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"


# ------------------------------------------------------------ requests sized in O(1)
def _spong_problem(gamma=5.0):
    robot = fjr_pin.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    x0, u0 = robot.equilibrium([0.0])
    return fjr_pin.HinfProblem(robot.taylor(x0, u0, 1), gamma)


def test_the_gamma_star_bisection_of_800_states_is_refused_under_a_time_limit():
    """n = 800 (a 200-link arm) under `time_limit=600`: refused at once with the estimate
    (40 tests of 3.3e-8·1600³ s = 90 min), the limit (10 min) and how to raise it."""
    from fjr_pin.hinf.riccati import gamma_star

    n = 800
    A, B = np.zeros((n, n)), np.zeros((n, 200))
    t0 = time.perf_counter()
    with pytest.raises(TimeBudgetError) as info:
        gamma_star(A, B, B, np.eye(n), np.eye(200), time_limit=600)
    assert time.perf_counter() - t0 < 0.5
    assert str(info.value) == (
        "the γ* bisection on n = 800 states (40 Schur factorisations of the 1600 × 1600 "
        "Hamiltonian) would take about 90.1 min (an estimate made before starting), more than "
        "the 10 min allowed; design on a smaller model (lock joints with `joints=[...]`, or "
        "fewer links), or raise `time_limit`")
    assert info.value.estimated_seconds == pytest.approx(40 * 3.3e-8 * 1600**3)
    assert info.value.limit_seconds == 600.0
    assert isinstance(info.value, ValueError)


def test_without_a_time_limit_long_work_is_announced_and_done(monkeypatch, capsys):
    """No `time_limit` and no FJR_PIN_TIME_LIMIT: no refusal however long the estimate.
    With the per-test cost raised to 1 s, the γ* bisection of the 1-DOF arm is estimated
    at 40·1·8³ s = 5.69 h: one line on stderr gives the estimate, the progress bar is
    drawn, and γ* is the one computed at the true cost."""
    from fjr_pin.hinf import riccati

    monkeypatch.delenv("FJR_PIN_TIME_LIMIT", raising=False)
    expected = _spong_problem().gamma_star
    capsys.readouterr()
    monkeypatch.setattr(riccati, "RICCATI_TEST_SECONDS", 1.0)
    assert _spong_problem().gamma_star == expected
    err = capsys.readouterr().err
    assert err.startswith(
        "[fjr_pin] the γ* bisection on n = 4 states (40 Schur factorisations of the 8 × 8 "
        "Hamiltonian) will take about 5.69 h (an estimate made before starting); set a time "
        "limit to refuse such work instead (`time_limit=SECONDS`, `--time-limit SECONDS` on "
        "the command line)\n")
    assert "γ* bisection [" in err  # the progress bar, drawn although stderr is no terminal
    with pytest.raises(TimeBudgetError, match=r"5\.69 h .* more than the 60 min allowed"):
        riccati.gamma_star(*_linear_data(), time_limit=3600.0)


def _linear_data():
    p = _spong_problem()
    C = np.asarray(p.h.homogeneous(1).T, dtype=float)
    return p.sys.A, p.sys.B_u, p.sys.B_w, C.T @ C, p.R


def test_the_riccati_step_of_a_design_is_sized_and_the_limit_can_be_raised(monkeypatch):
    """solve_hji sizes its Riccati step (4 factorisations of the 8 × 8 Hamiltonian of the
    1-DOF arm: 4·3.3e-8·8³ s); `time_limit=` and FJR_PIN_TIME_LIMIT set the budget."""
    monkeypatch.delenv("FJR_PIN_TIME_LIMIT", raising=False)
    with pytest.raises(TimeBudgetError, match=r"^a degree-1 design \(its Riccati step\) on n "
                       r"= 4 states \(4 Schur factorisations of the 8 × 8 Hamiltonian\) would "
                       r"take about 6\.76e-05 s .* more than the 1e-06 s allowed"):
        fjr_pin.solve_hji(_spong_problem(), 1, time_limit=1e-6)
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "1e-6")
    with pytest.raises(TimeBudgetError, match=r"the γ\* bisection on n = 4 states"):
        _spong_problem().gamma_star  # noqa: B018 - the property does the work
    with pytest.raises(TimeBudgetError, match=r"the game Riccati equation on n = 4 states"):
        _spong_problem().riccati()
    design = fjr_pin.solve_hji(_spong_problem(), 1, time_limit=1.0)  # the argument wins
    assert np.max(design.closed_loop_eigenvalues.real) < 0
    with pytest.raises(TimeBudgetError, match=r"more than the 1e-06 s allowed; design on a "
                       r"smaller model .*, or raise the environment variable "
                       r"FJR_PIN_TIME_LIMIT that set the limit \(or pass `time_limit`; inf "
                       r"for none\)$"):
        _spong_problem().riccati()
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "inf")
    assert _spong_problem().gamma_star > 0
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "1e-6")
    assert _spong_problem().riccati(time_limit=math.inf).P.shape == (4, 4)  # argument wins


@pytest.mark.parametrize(("value", "match"), [
    ("abc", r"FJR_PIN_TIME_LIMIT must be a number > 0 \(seconds; inf for no limit\), got 'abc'"),
    ("-5", r"FJR_PIN_TIME_LIMIT must be a number > 0 .* got '-5'"),
    ("nan", r"FJR_PIN_TIME_LIMIT must be a number > 0 .* got 'nan'"),
])
def test_a_bad_time_limit_variable_is_named(value, match, monkeypatch):
    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", value)
    with pytest.raises(ParameterError, match=match):
        _spong_problem().gamma_star  # noqa: B018


@pytest.mark.parametrize("limit", [True, "10", -1.0, 0.0, math.nan])
def test_a_bad_time_limit_argument_is_refused(limit):
    with pytest.raises(ParameterError, match=r"`time_limit` must be a number of seconds > 0"):
        fjr_pin.solve_hji(_spong_problem(), 1, time_limit=limit)


def test_the_memory_limit_variable_sets_the_budget(monkeypatch):
    """FJR_PIN_MEMORY_LIMIT (bytes) is the budget when no `memory_limit` is passed."""
    monkeypatch.setenv("FJR_PIN_MEMORY_LIMIT", "1e8")
    with pytest.raises(MemoryBudgetError, match=r"more than the 0\.09 GiB allowed; lower "
                       r"`degree` or raise `memory_limit` \(or set the environment variable "
                       r"FJR_PIN_MEMORY_LIMIT=BYTES\)"):
        fjr_pin.solve_hji(_spong_problem(), 1)


def test_a_200_link_design_on_the_command_line_is_refused_before_the_expansion(tmp_path):
    """`fjr-pin design --time-limit 600` of a 200-link URDF at degree 1: exit 2 within
    seconds, one line with the estimate (44 tests: γ* and the Riccati solve), the limit
    and the fix."""
    import contextlib
    import io

    from fjr_pin.cli import main
    from fjr_pin.robot.chains import write_planar_chain

    path = write_planar_chain(tmp_path / "long.urdf", 200)
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        status = main(["design", path, "--degree", "1", "--stiffness", "100",
                       "--motor-inertia", "1", "--quiet", "--time-limit", "600"])
    elapsed = time.perf_counter() - t0
    assert status == 2
    line = err.getvalue()
    assert line.count("\n") == 1
    assert re.fullmatch(
        r"fjr-pin: error: a design for \S+ \(γ\* bisection and Riccati solve\) on n = 800 "
        r"states \(44 Schur factorisations of the 1600 × 1600 Hamiltonian\) would take about "
        r"99\.1 min \(an estimate made before starting\), more than the 10 min allowed; design "
        r"on a smaller model \(lock joints with `joints=\[\.\.\.\]`, or fewer links\), or raise "
        r"`--time-limit`\n",
        line), line
    assert elapsed < 10.0


# ------------------------------------------------------------ design files: higher degrees
def _members(path):
    with zipfile.ZipFile(path) as zf:
        return {i.filename[:-4]: np.lib.format.read_array(io.BytesIO(zf.read(i)))
                for i in zf.infolist()}


def _write_members(path, members):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, arr in members.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            zf.writestr(f"{name}.npy", buf.getvalue())
    return path


@functools.cache
def _robot_design(q: float = 0.3):
    """A degree-3 design of the 1-DOF arm away from q = 0 (V₃, u₂ and w₂ nonzero)."""
    robot = fjr_pin.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    x0, u0 = robot.equilibrium([q])
    return robot, fjr_pin.solve_hji(fjr_pin.HinfProblem(robot.taylor(x0, u0, 3), 5.0), 3)


def _bump(arr, rel=1e-4, index=0):
    out = np.array(arr, dtype=float)
    out.flat[index] += rel * max(float(np.max(np.abs(out))), 1.0)
    return out


def _edited(tmp_path, q=0.3, **changes):
    from fjr_pin.hinf.designio import save_design

    robot, design = _robot_design(q)
    path = save_design(design, tmp_path / "valid.npz", robot)
    members = _members(path)
    for name, fn in changes.items():
        members[name] = fn(members[name])
    return _write_members(tmp_path / "edited.npz", members)


EDITS = [
    pytest.param({"V_3": lambda a: a * 1.001}, r"member 'V_3' is not the one the recorded "
                 r"problem gives \(relative residual 0\.000999 of its HJI equation > "
                 r"1e-07\); solve the design again \(`solve_hji`, `fjr-pin design`\)",
                 id="V3-scaled"),
    pytest.param({"V_4": lambda a: _bump(a, 1e-5, 3)}, r"member 'V_4' is not the one .* of "
                 r"its HJI equation", id="V4-one-coefficient"),
    pytest.param({"u_2": lambda a: a * 1.01}, r"member 'u_2' is not the one the recorded "
                 r"problem gives \(relative residual 0\.0099\d* of its saddle-point formula",
                 id="u2-scaled"),
    pytest.param({"u_3": lambda a: _bump(a, 1e-3, 1)}, r"member 'u_3' is not the one",
                 id="u3-one-coefficient"),
    pytest.param({"w_1": lambda a: a * 1.5}, r"member 'w_1' is not the one", id="w1"),
    pytest.param({"w_3": lambda a: _bump(a, 1e-3, 2)}, r"member 'w_3' is not the one",
                 id="w3"),
    pytest.param({"V_0": lambda a: a + 1.0}, r"member 'V_0' is not zero", id="V0"),
    pytest.param({"u_0": lambda a: a + 0.1}, r"member 'u_0' is not zero", id="u0"),
]


@pytest.mark.parametrize(("changes", "match"), EDITS)
@pytest.mark.parametrize("loader", ["HinfDesign.load", "load_design"])
def test_hand_edited_higher_degree_coefficients_are_refused(changes, match, loader,
                                                             tmp_path):
    """A design file whose V₃.., u or w was edited by hand is one DesignFileError naming
    the member (the degree-k HJI equations and the saddle-point formulas are re-checked)."""
    from fjr_pin.exceptions import DesignFileError
    from fjr_pin.hinf.designio import load_design

    path = _edited(tmp_path, **changes)
    with pytest.raises(DesignFileError, match=match) as info:
        if loader == "HinfDesign.load":
            fjr_pin.HinfDesign.load(path)
        else:
            load_design(path, _robot_design()[0])
    assert str(info.value).startswith("design file 'edited.npz' cannot be used: member ")
    assert info.value.path == str(path)


def test_an_edit_of_a_zero_part_is_refused_too(tmp_path):
    """At q = 0 the odd-degree part V₃ vanishes (a symmetric arm); adding 1e-6 to it is not
    hidden by the zero scale of its equation."""
    from fjr_pin.exceptions import DesignFileError

    robot, design = _robot_design(0.0)
    assert float(np.max(np.abs(design.V.coeffs[3]))) < 1e-9
    path = _edited(tmp_path, q=0.0, V_3=lambda a: a + 1e-6)
    with pytest.raises(DesignFileError, match=r"member 'V_3' is not the one"):
        fjr_pin.HinfDesign.load(path)


def test_solved_designs_satisfy_their_coefficient_equations_and_the_edit_is_real(tmp_path):
    """The check measures something real: a solved design's residuals are round-off, and
    its HJI residual H(V)(ρv) falls like ρ^{d+2} = ρ⁵ (ratio 32 per halving of ρ), while
    the V₃ × 1.001 edit the loader refuses leaves a ρ³ term (ratio 8)."""
    robot, design = _robot_design()
    res = design.coefficient_residuals()
    assert set(res) == {"V_3", "V_4", "u_1", "u_2", "u_3", "w_1", "w_2", "w_3"}
    assert max(res.values()) < 1e-12
    t0 = time.perf_counter()
    loaded = fjr_pin.HinfDesign.load(_edited(tmp_path))  # no change: loads
    assert time.perf_counter() - t0 < 2.0
    x = np.array([0.1, -0.2, 0.05, 0.3])
    np.testing.assert_array_equal(loaded.feedback(x), design.feedback(x))
    import dataclasses

    V = list(design.V.coeffs)
    V[3] = np.asarray(V[3]) * 1.001
    edited = dataclasses.replace(design, V=type(design.V)(4, (), tuple(V)), _grad=None)
    v = np.array([0.3, -0.5, 0.2, 0.4])

    def ratio(d):
        return float(d.hji_residual(0.05 * v) / d.hji_residual(0.025 * v))

    assert ratio(design) == pytest.approx(32.0, rel=0.05)
    assert ratio(edited) == pytest.approx(8.0, rel=0.05)
    assert max(edited.coefficient_residuals()[k] for k in ("V_3", "V_4")) > 1e-4


# ------------------------------------------------------------ robots sized before allocating
def _chain_text(n: int) -> str:
    link = ('<link name="l{i}"><inertial><mass value="1"/><origin xyz="0 0 -0.5"/><inertia '
            'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>')
    joint = ('<joint name="j{i}" type="revolute"><parent link="{p}"/><child link="l{i}"/>'
             '<origin xyz="0 0 -1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" '
             'velocity="10"/></joint>')
    body = ['<robot name="long"><link name="base"/>']
    for i in range(n):
        body += [link.format(i=i), joint.format(i=i, p="base" if i == 0 else f"l{i - 1}")]
    return "\n".join([*body, "</robot>"])


@pytest.mark.parametrize(("make", "n"), [
    pytest.param(lambda tp: fjr_pin.FlexibleJointRobot.planar_chain(2000), 2000, id="chain-2000"),
    pytest.param(lambda tp: fjr_pin.FlexibleJointRobot.planar_chain(10**6), 10**6,
                 id="chain-1e6"),
    pytest.param(lambda tp: fjr_pin.FlexibleJointRobot.from_urdf(
        _write(tp / "long.urdf", _chain_text(2000)), stiffness=100.0, motor_inertia=1.0),
        2000, id="urdf-2000"),
])
def test_a_robot_too_large_for_pinocchio_data_is_refused_before_allocating(make, n, tmp_path,
                                                                           monkeypatch):
    """Pinocchio's data hold n × n × n tensors (64·n³ bytes: 477 GiB for 2000 joints, which
    used to end in a bare MemoryError after seconds, and 10⁶ links, which hung building
    the URDF text): refused at once with the estimate, the limit and the fix."""
    monkeypatch.setenv("FJR_PIN_MEMORY_LIMIT", str(4 * 2**30))
    t0 = time.perf_counter()
    with pytest.raises(MemoryBudgetError) as info:
        make(tmp_path)
    assert time.perf_counter() - t0 < 5.0
    gib = (64 * n**3 + 2**20) / 2**30
    assert re.fullmatch(
        rf"the Pinocchio model data of the {n}-joint robot '\w+' \(≈ 64·n³ bytes a copy\) "
        rf"needs about {re.escape(f'{gib:.2f}' if gib < 1e6 else f'{gib:.3g}')} GiB, more "
        r"than the 4\.00 GiB allowed; use fewer joints \(lock joints with `joints=\[\.\.\.\]`, "
        r"or a shorter chain\) \(or set the environment variable FJR_PIN_MEMORY_LIMIT=BYTES\)",
        str(info.value)), str(info.value)


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_the_pinocchio_data_estimate_follows_the_real_allocation(tmp_path):
    """Pinocchio's Data grows like n³ (its nv³ tensors are not numpy arrays, so the resident
    memory of a fresh process is measured): from 60 to 150 joints faster than n² would
    (6.25×; n³ gives 15.6×, a fixed overhead lowers it), and 64·n³ bytes bounds it while
    staying within 4× of it at 150 joints (measured 0.6 of it resident, 1.1 of it at the
    allocation peak)."""
    code = textwrap.dedent("""
        import sys
        import pinocchio as pin
        def rss():
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * PAGE
        model = pin.buildModelFromUrdf(sys.argv[1])
        before = rss()
        data = model.createData()
        print(rss() - before)
        """).replace("PAGE", str(os.sysconf("SC_PAGE_SIZE")))
    grew = {}
    for n in (60, 150):
        urdf = _write(tmp_path / f"c{n}.urdf", _chain_text(n))
        grew[n] = int(subprocess.run([sys.executable, "-c", code, str(urdf)],
                                     capture_output=True, text=True, check=True).stdout)
        assert grew[n] <= 1.1 * 64 * n**3, (n, grew[n])
    assert grew[150] >= 0.25 * 64 * 150**3, grew
    assert 6.25 < grew[150] / grew[60] <= 16.0, grew


# ------------------------------------------------------------ re-probed classes 4, 6 and 9
EXPERIMENT = """
[robot]
name = "spong_1dof"
[controller]
type = "{ctype}"
{ctrl}
[reference]
type = "sin"
amplitude = 0.5
omega = 2.0
[simulation]
t_final = 0.05
[plant]
{plant}
[output]
dir = {out}
animation = {animation}
plots = false
"""


def _cli(tmp_path, monkeypatch, *args):
    import contextlib

    from fjr_pin.cli import main

    monkeypatch.chdir(tmp_path)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(list(args))
    return status, err.getvalue()


def _experiment(tmp_path, ctype="motor-pd", ctrl="", plant="", out='"out"', animation="false"):
    (tmp_path / "e.toml").write_text(EXPERIMENT.format(
        ctype=ctype, ctrl=ctrl, plant=plant, out=out, animation=animation), encoding="utf-8")
    return "e.toml"


CLI_CASES = [
    pytest.param(lambda tp: ["run", _experiment(tp, plant="seed = -1")],
                 "fjr-pin: error: `plant.seed` must be an integer >= 0 (it seeds the plant's "
                 "parameter draw, not [sensors]), got -1.",
                 id="toml-seed-negative-without-plant-error"),
    pytest.param(lambda tp: ["run", _experiment(tp, ctype="hinf",
                                                ctrl="degree = 1\nstate_weight = [[1, 0], [0]]")],
                 "fjr-pin: error: `controller.state_weight` must be a number or a rectangular "
                 "array of numbers, got [[1, 0], [0]] (", id="toml-state-weight-ragged"),
    pytest.param(lambda tp: ["run", _experiment(tp, out='""')],
                 "fjr-pin: error: `output.dir` must name a folder to write the result into, got "
                 "an empty path ''; give e.g. out/run1", id="toml-dir-empty"),
    pytest.param(lambda tp: ["design", _non_utf8_urdf(tp), "--stiffness", "100",
                             "--motor-inertia", "1"],
                 "fjr-pin: error: URDF file 'arm.urdf' is not UTF-8 text (invalid start byte at "
                 "byte 5); save it as UTF-8.", id="design-urdf-not-utf8"),
]


def _non_utf8_urdf(tp: Path) -> str:
    text = (URDF_DIR / "spong_1dof.urdf").read_bytes()
    (tp / "arm.urdf").write_bytes(b"<!-- \xff -->" + text[text.index(b"<robot"):])
    return "arm.urdf"


@pytest.mark.parametrize(("args", "line"), CLI_CASES)
def test_cli_mistakes_are_one_line_and_write_nothing(args, line, tmp_path, monkeypatch):
    """Each mistake: exit 2, exactly one line (the rule, the value, the fix), no file
    written (the working directory holds only the inputs)."""
    argv = args(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    status, err = _cli(tmp_path, monkeypatch, *argv)
    assert status == 2, err
    assert err.count("\n") == 1 and err.startswith(line), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize(("build", "match"), [
    (lambda: fjr_pin.Sinusoid(1 + 1j, 5.0),
     r"^`amplitude` must be real, got the complex number \(1\+1j\); pass a float\.$"),
    (lambda: fjr_pin.Sinusoid(1.0, True),
     r"^`omega` must be a number, got True \(a boolean is not read as 1/0\); pass a number\.$"),
    (lambda: fjr_pin.PointToPoint(0.0, 1.0, True),
     r"^`duration` must be a positive number \[s\], got True\.$"),
    (lambda: fjr_pin.PointToPoint(0.0, 1.0, 2 + 0j),
     r"^`duration` must be a positive number \[s\], got \(2\+0j\)\.$"),
    (lambda: fjr_pin.PointToPoint(0.0, 1.0, 2.0, math.nan),
     r"^`t_start` must be finite, got nan; pass a finite number\.$"),
])
def test_references_refuse_complex_and_boolean_parameters(build, match):
    with pytest.raises(ParameterError, match=match):
        build()


def test_ctrl_c_while_run_writes_its_folder_leaves_no_folder(tmp_path, monkeypatch):
    """Ctrl-C while `fjr-pin run` writes its result folder (in the animation): exit 130,
    one line, and neither the folder nor a hidden partial one is left."""
    from fjr_pin import viz

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(viz, "save_html", interrupted)
    status, err = _cli(tmp_path, monkeypatch, "run", _experiment(tmp_path, animation="true"))
    assert (status, err) == (130, "fjr-pin: interrupted\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]


def test_the_higher_degrees_of_a_design_are_sized_in_time(monkeypatch):
    """solve_hji sizes its degrees 3..d+1 (5e-7 s per unit of Σ_k n·M_{k−1} + M_k) before
    the Riccati step: the 1-DOF arm at degree 5 (2164 units) under a 1e-4 s limit."""
    monkeypatch.delenv("FJR_PIN_TIME_LIMIT", raising=False)
    robot = fjr_pin.FlexibleJointRobot.from_urdf(URDF_DIR / "spong_1dof.urdf")
    x0, u0 = robot.equilibrium([0.3])
    problem = fjr_pin.HinfProblem(robot.taylor(x0, u0, 5), 5.0)
    with pytest.raises(TimeBudgetError, match=r"^the degrees 3\.\.6 of a degree-5 design with "
                       r"n = 4 states would take about 0\.00108 s \(an estimate made before "
                       r"starting\), more than the 0\.0001 s allowed; lower `degree` or design "
                       r"on a smaller model, or raise `time_limit`$"):
        fjr_pin.solve_hji(problem, 5, time_limit=1e-4)
    assert problem._riccati is None  # refused before any work


def test_the_hji_time_estimate_is_closed_form_and_agrees_with_exact_counts():
    """estimate_seconds against the same count in exact integers (math.comb), and O(1):
    n = 10⁵ at degree 64 in milliseconds per call (63 terms in floating point)."""
    from math import comb

    from fjr_pin.hinf.hji import estimate_seconds

    def exact(n, d):
        def N(k):
            return comb(n + k - 1, k)

        def M(s):
            return N(s // 2) * N(s - s // 2)
        return 5e-7 * sum(n * M(k - 1) + M(k) for k in range(3, d + 2))

    for n, d in ((4, 5), (24, 3), (28, 4), (28, 5), (64, 3), (96, 3), (7, 12)):
        assert estimate_seconds(n, d) == pytest.approx(exact(n, d), rel=1e-9)
    assert estimate_seconds(800, 1) == 0.0
    t0 = time.perf_counter()
    for _ in range(100):
        estimate_seconds(10**5, 64)
    assert time.perf_counter() - t0 < 1.0
    # a 10-minute limit: n = 28 at degree 6 (≈ 5.5 min) passes, degree 8 does not
    assert estimate_seconds(28, 6) < 600.0 < estimate_seconds(28, 8)


def test_a_high_degree_design_on_the_command_line_is_refused_before_the_expansion(
        tmp_path, monkeypatch):
    """`fjr-pin design` of a 7-link chain (n = 28) at degree 8 under FJR_PIN_TIME_LIMIT=600:
    exit 2 in seconds, before the (minutes-long) Taylor expansion, with the estimate
    (about 5.46 h) and the fix; `--time-limit` wins over the variable."""
    from fjr_pin.robot.chains import write_planar_chain

    monkeypatch.setenv("FJR_PIN_TIME_LIMIT", "600")
    write_planar_chain(tmp_path / "seven.urdf", 7)
    t0 = time.perf_counter()
    status, err = _cli(tmp_path, monkeypatch, "design", "seven.urdf", "--degree", "8",
                       "--stiffness", "100", "--motor-inertia", "0.1", "--quiet")
    assert time.perf_counter() - t0 < 10.0
    assert status == 2
    assert err == (
        "fjr-pin: error: the degrees 3..9 of a degree-8 design with n = 28 states would take "
        "about 5.46 h (an estimate made before starting), more than the 10 min allowed; lower "
        "`--degree`, or raise the environment variable FJR_PIN_TIME_LIMIT that set the limit "
        "(or pass `--time-limit`; inf for none)\n")
    status, err = _cli(tmp_path, monkeypatch, "design", "seven.urdf", "--degree", "8",
                       "--stiffness", "100", "--motor-inertia", "0.1", "--quiet",
                       "--time-limit", "60")
    assert status == 2
    assert err.endswith("more than the 60 s allowed; lower `--degree`, or raise "
                        "`--time-limit`\n")
