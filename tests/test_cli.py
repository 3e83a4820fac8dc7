"""The `fjr-pin` command line: subcommands run through `main([...])`."""

from __future__ import annotations

import re

import numpy as np
import pytest
from spectra import assert_same_spectrum

import fjr_pin as fp
from fjr_pin.cli.main import main


def test_robots_lists_the_shipped_robots(capsys: pytest.CaptureFixture[str]) -> None:
    """`robots` lists both shipped robots with their joint counts and exits 0."""
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1] for line in out.splitlines()[1:]}
    assert rows["spong_1dof"] == "1"
    assert rows["yang_fu_2dof"] == "2"


def test_design_writes_a_loadable_design(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`design --penalty paper --out` prints γ* and writes a design whose γ is twice the
    printed γ*, and whose feedback equals a design computed through the Python API."""
    out = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--degree", "3", "--penalty", "paper", "--quiet",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    gstar = float(next(line.split()[1] for line in text.splitlines()
                       if line.startswith("gamma*")))
    d = fp.HinfDesign.load(out)
    assert d.gamma == pytest.approx(2 * gstar, rel=1e-5)
    robot = fp.load_robot("spong_1dof")
    x0, u0 = robot.equilibrium(np.zeros(1))
    sys_ = robot.taylor(x0, u0, 3)
    ref = fp.solve_hji(fp.HinfProblem(sys_, d.gamma), degree=3)
    x = np.array([0.05, -0.1, 0.02, 0.3])
    np.testing.assert_allclose(d.feedback(x), ref.feedback(x), rtol=1e-10)


def test_design_output_has_no_negative_zeros(capsys) -> None:  # type: ignore[no-untyped-def]
    """`design` at q = -0.0 (and its real eigenvalues, imaginary part ±0) prints no "-0"."""
    assert main(["design", "spong_1dof", "--degree", "1", "--q", "-0.0", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "q = [0.]" in text
    assert re.search(r"-0(?:\.0*)?(?![0-9.])", text) is None, text


def test_design_prints_the_spectrum_in_an_order_round_off_cannot_flip(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`design` prints the closed loop's eigenvalues (the saved design's, matched as a set),
    ordered by real part with each conjugate pair together, +imag first."""
    out = tmp_path / "d.npz"
    assert main(["design", "yang_fu_2dof", "--degree", "1", "--quiet", "--out", str(out)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.startswith("eigenvalues"))
    printed = [complex(tok.strip().replace("+-", "-")) for tok in line.split(None, 1)[1].split(",")]
    assert_same_spectrum(printed, fp.HinfDesign.load(out).closed_loop_eigenvalues, rtol=1e-3)
    pairs = 0
    for a, b in zip(printed, printed[1:], strict=False):
        if abs(a.imag) > 0 and abs(a.conjugate() - b) <= 1e-3 * abs(a):
            assert a.imag > 0, line
            pairs += 1
    assert pairs >= 1, line  # the 2-DOF arm's closed loop has complex modes
    assert all(printed[i + 1].real >= printed[i].real - 1e-3 * abs(printed[i])
               for i in range(len(printed) - 1)), line


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["design", "no_such_robot"], "unknown robot"),
        (["design", "spong_1dof", "--gamma", "0.5", "--quiet"], r"γ\* = .*`--gamma auto`"),
        (["design", "spong_1dof", "--stiffness", "-3", "--quiet"], "`--stiffness` must be"),
        (["design", "spong_1dof", "--q", "0,0", "--quiet"], "--q"),
        # options in the words of the command line, the TOML key as a key
        (["simulate", "panda", "--reference", "sin:0.1:1", "--t-final", "1", "--out", "x"],
         r"pass `--stiffness` or write a file 'panda\.toml' beside the URDF with the key "
         r"`stiffness`"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(argv, match, capsys) -> None:  # type: ignore[no-untyped-def]
    """A user error prints one line on stderr naming the problem, with no traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "Traceback" not in err
    import re

    assert re.search(match, err)


# ------------------------------------------------------------------ simulate
import json  # noqa: E402
import tomllib  # noqa: E402
import urllib.request  # noqa: E402
from pathlib import Path  # noqa: E402

from fjr_pin import control  # noqa: E402
from fjr_pin.cli.main import close_viewers  # noqa: E402

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
METRIC_KEYS = ("e_l2", "e_linf", "du_l2", "du_linf", "u_linf")


def _one_line_error(capsys: pytest.CaptureFixture[str], match: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert re.search(match, err), err


@pytest.fixture(scope="module")
def design_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A degree-3 design of spong_1dof at weights ≠ I, and a `simulate` folder of it
    (plant ±10 %, seed 3, initial link error 0.1 rad)."""
    d = tmp_path_factory.mktemp("cli")
    design = d / "d.npz"
    assert main(["design", "spong_1dof", "--quiet", "--weights", "1,1,2,1",
                 "--out", str(design)]) == 0
    out = d / "res"
    assert main(["simulate", str(design), "--reference", "sin:1:5", "--t-final", "1",
                 "--plant-error", "0.1", "--seed", "3", "--x0-offset", "0.1,0,0,0",
                 "--out", str(out), "--quiet"]) == 0
    return design, out


def test_simulate_writes_metrics_equal_to_a_direct_simulation(design_run) -> None:  # type: ignore[no-untyped-def]
    """`simulate DESIGN` writes metrics.json equal to `fp.simulate` of the controller built
    from the design's γ, degree, weights and operating point on the same perturbed plant,
    plus report.md, PNG plots, animation.html and a result.npz with the same trajectory."""
    design_path, out = design_run
    d = fp.HinfDesign.load(design_path)
    robot = fp.load_robot("spong_1dof")
    ctrl = fp.HinfTrackingController(
        robot, fp.Sinusoid(1.0, 5.0), gamma=d.gamma, degree=d.degree,
        state_weight=np.array([1.0, 1.0, 4.0, 1.0]), operating_point=robot.equilibrium([0.0]),
    )
    x0 = ctrl.desired(0.0)[0] + np.array([0.1, 0.0, 0.0, 0.0])
    ref = fp.simulate(robot.perturbed(0.1, 3), ctrl, 1.0, x0=x0)
    m = json.loads((out / "metrics.json").read_text())
    for k in METRIC_KEYS:
        assert m[k] == pytest.approx(ref.metrics[k], rel=1e-9, abs=1e-12), k
    assert m["success"] is True
    assert m["e_linf"] == pytest.approx(0.1, rel=1e-6)  # the initial error is the peak
    with np.load(out / "result.npz") as z:
        np.testing.assert_allclose(z["x"], ref.x, rtol=1e-10, atol=1e-12)
    assert "e_l2" in (out / "report.md").read_text()
    assert {"tracking_error.png", "effort.png", "value.png"} <= {p.name for p in out.glob("*.png")}
    assert (out / "animation.html").read_text().lstrip().lower().startswith("<!doctype html")


def test_value_plot_lookup_equals_the_controller_value(design_run) -> None:  # type: ignore[no-untyped-def]
    """The batched V used for value.png equals ctrl.value(t, x) at recorded samples."""
    from fjr_pin.cli.experiment import _value_fn, load_run, run_experiment

    _, out = design_run
    exp, _ = load_run(out)
    run = run_experiment(exp.with_overrides(simulation={"t_final": 0.2}), write=False,
                         progress=False)
    fn = _value_fn(run)
    assert fn is not None
    for k in (0, 50, run.result.t.size - 1):
        t, x = float(run.result.t[k]), run.result.x[k]
        assert fn(t, x) == pytest.approx(run.controller.value(t, x), rel=1e-12)


def test_run_json_rebuilds_the_robot_of_the_design(design_run) -> None:  # type: ignore[no-untyped-def]
    """run.json names the robot and its parameters, the design file the controller ran,
    and the design's γ, degree and penalty."""
    design_path, out = design_run
    rec = json.loads((out / "run.json").read_text())
    assert rec["format"] == "fjr_pin.run"
    exp = rec["experiment"]
    assert exp["robot"]["name"] == "spong_1dof"
    assert exp["robot"]["stiffness"] == [100.0]
    d = fp.HinfDesign.load(design_path)
    assert exp["controller"]["design"] == str(design_path.resolve())
    assert rec["controller"]["gamma"] == d.gamma and rec["controller"]["degree"] == 3
    assert rec["controller"]["penalty"] == "explicit"  # --weights 1,1,2,1
    assert exp["plant"] == {"relative_error": 0.1, "seed": 3}


@pytest.mark.parametrize(
    ("controller", "spec", "make_ref", "build"),
    [
        ("composite-pid", "sin:0.5:2", lambda: fp.Sinusoid(0.5, 2.0, n_joints=1),
         lambda r, q: control.CompositePID(r, q)),
        ("motor-pd", "sin:0.5:2:0.2", lambda: fp.Sinusoid(0.5, 2.0, 0.2, n_joints=1),
         lambda r, q: control.MotorPD(r, q)),
        ("linear", "p2p:0:0.5:0.5", lambda: fp.PointToPoint([0.0], [0.5], 0.5),
         lambda r, q: control.LinearHinf(r, q, horizon=0.6)),
        ("composite-hinf", "p2p:0:0.5:0.5", lambda: fp.PointToPoint([0.0], [0.5], 0.5),
         lambda r, q: control.CompositeHinf(r, q)),
    ],
)
def test_simulate_baselines_on_a_robot_name(controller, spec, make_ref, build, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """DESIGN may be a robot name: each baseline's metrics equal a direct simulation."""
    out = tmp_path / "r"
    assert main(["simulate", "spong_1dof", "--controller", controller, "--reference", spec,
                 "--t-final", "0.6", "--no-animation", "--out", str(out), "--quiet"]) == 0
    robot = fp.load_robot("spong_1dof")
    ref = fp.simulate(robot, build(robot, make_ref()), 0.6)
    m = json.loads((out / "metrics.json").read_text())
    for k in METRIC_KEYS:
        assert m[k] == pytest.approx(ref.metrics[k], rel=1e-9, abs=1e-12), k
    assert not (out / "animation.html").exists()


def test_simulate_rebuilds_a_robot_at_non_default_parameters(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A design made at K = 150 is simulated on a robot with K = 150 (from the file), and a
    conflicting --stiffness is refused in one line listing the difference."""
    design = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--stiffness", "150", "--degree", "1", "--quiet",
                 "--out", str(design)]) == 0
    out = tmp_path / "r"
    assert main(["simulate", str(design), "--reference", "sin:0.3:1", "--t-final", "0.3",
                 "--no-animation", "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "run.json").read_text())
    assert rec["experiment"]["robot"]["stiffness"] == [150.0]


def test_simulate_refuses_a_design_for_another_robot(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """--stiffness that contradicts the design file: exit 2, one line naming stiffness."""
    design = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--degree", "1", "--quiet", "--out", str(design)]) == 0
    capsys.readouterr()
    assert main(["simulate", str(design), "--stiffness", "120", "--reference", "sin:0.3:1",
                 "--t-final", "0.3", "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, r"stiffness\[joint1\]: file 100, robot 120")


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--reference", "cos:1:2"], r"--reference.*sin:AMP:OMEGA"),
        (["--reference", "sin:1:x"], r"OMEGA must be a number"),
        (["--reference", "sin:1,2:1"], r"`--reference`.*n = 1 joints"),
        (["--x0-offset", "0.1"], r"`--x0-offset`.*4n = 4"),
        (["--plant-error", "1.5"], r"`--plant-error` must be in \[0, 1\)"),
    ],
)
def test_simulate_user_errors(argv, match, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Bad simulate arguments: exit 2 with one line naming the argument."""
    base = {"--reference": "sin:1:5", "--t-final": "0.2"}
    for k, v in zip(argv[::2], argv[1::2], strict=True):
        base[k] = v
    flat = [a for kv in base.items() for a in kv]
    assert main(["simulate", "spong_1dof", *flat, "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, match)


def test_simulate_missing_design_file(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A DESIGN ending in .npz that does not exist is a one-line error, not a robot lookup."""
    assert main(["simulate", str(tmp_path / "nope.npz"), "--reference", "sin:1:5",
                 "--t-final", "1", "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, r"does not exist.*fjr-pin design")


# ------------------------------------------------------------------ run
@pytest.mark.parametrize("name", ["paper_1dof_table1", "paper_2dof", "ur5_p2p"])
def test_run_shipped_experiments(name, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Every shipped experiment runs (shortened with --t-final), writes its files, records
    the TOML's tables in run.json, and prints no progress bar when not on a terminal."""
    path = EXPERIMENTS / f"{name}.toml"
    out = tmp_path / name
    assert main(["run", str(path), "--t-final", "0.3", "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""
    m = json.loads((out / "metrics.json").read_text())
    assert m["success"] and all(np.isfinite(m[k]) for k in METRIC_KEYS)
    assert (out / "report.md").is_file() and (out / "animation.html").is_file()
    assert list(out.glob("*.png"))
    toml = tomllib.loads(path.read_text())
    rec = json.loads((out / "run.json").read_text())["experiment"]
    for table, values in toml.items():
        for key, value in values.items():
            if (table, key) not in (("simulation", "t_final"), ("output", "dir")):
                assert rec[table][key] == value, (table, key)
    assert rec["simulation"]["t_final"] == 0.3
    with np.load(out / "result.npz") as z:
        assert z["t"][-1] == pytest.approx(0.3)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "exp.toml"
    p.write_text(text)
    return p


_GOOD = """
[robot]
name = "spong_1dof"
[controller]
type = "hinf"
degree = 1
[reference]
type = "sin"
amplitude = 0.5
omega = 2.0
[simulation]
t_final = 0.2
"""


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("degree = 1", "degre = 1"), r"unknown key `controller\.degre` in 'exp\.toml'; "
                                      r"did you mean `degree`\?"),
        (("[simulation]", "[simulaton]"), r"unknown table \[simulaton\].*did you mean "
                                          r"`simulation`"),
        (("t_final = 0.2", "t_final = \"ten\""), r"`simulation\.t_final` in 'exp\.toml' must "
                                                 r"be a number, got 'ten' \(str\)"),
        (("t_final = 0.2", "t_final = true"), r"`simulation\.t_final`.*must be a number, "
                                              r"got True \(bool\)"),
        (("degree = 1", "degree = 1.5"),
         r"`controller\.degree`.*must be an integer or one of \"auto\", got 1\.5"),
        (("type = \"hinf\"", "type = \"hinff\""), r"`controller\.type`.*must be one of "
                                                  r"\"hinf\""),
        (("amplitude = 0.5", "amplitude = [0.5, \"a\"]"), r"`reference\.amplitude`.*a number "
                                                          r"or a list of numbers"),
        (("type = \"hinf\"\ndegree = 1", "type = \"motor-pd\"\ndegree = 1"),
         r"`controller\.degree`.*does not apply to type \"motor-pd\""),
        (("omega = 2.0", ""), r"`reference\.omega`.*is required"),
        (("name = \"spong_1dof\"", "name = \"spong_1dof\"\npath = \"a.urdf\""),
         r"exactly one of `name`.*both"),
        (("[robot]\nname = \"spong_1dof\"", ""), r"has no \[robot\] table"),
        (("t_final = 0.2", "t_final = = 0.2"), r"'exp\.toml' is not valid TOML"),
        (("name = \"spong_1dof\"", "name = \"spong_1dfo\""), r"unknown robot"),
        (("degree = 1", "degree = 1\ngamma = 0.01"), r"γ"),
    ],
)
def test_run_rejects_bad_experiment_files(edit, match, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A bad experiment file: exit 2, one line naming the table.key, the rule and the fix."""
    old, new = edit
    assert old in _GOOD
    path = _write(tmp_path, _GOOD.replace(old, new))
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, match)


def test_run_missing_file(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A missing experiment file is one line, exit 2."""
    assert main(["run", str(tmp_path / "none.toml")]) == 2
    _one_line_error(capsys, r"none\.toml' does not exist")


def test_run_robot_path_is_relative_to_the_toml(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`path` in [robot] is resolved against the experiment file's folder."""
    from fjr_pin.robot.catalog import resolve_robot

    urdf = Path(resolve_robot("spong_1dof").path)
    sub = tmp_path / "cfg"
    sub.mkdir()
    (sub / "arm.urdf").write_text(urdf.read_text())
    text = _GOOD.replace('name = "spong_1dof"',
                         'path = "arm.urdf"\nstiffness = 100.0\nmotor_inertia = 1.0')
    (sub / "exp.toml").write_text(text)
    out = tmp_path / "o"
    assert main(["run", str(sub / "exp.toml"), "--out", str(out), "--no-animation"]) == 0
    rec = json.loads((out / "run.json").read_text())["experiment"]["robot"]
    assert Path(rec["path"]) == (sub / "arm.urdf").resolve()


# ------------------------------------------------------------------ view
def test_view_serves_a_result_folder_on_loopback(design_run, capsys) -> None:  # type: ignore[no-untyped-def]
    """`view DIR --no-block` returns 0 after printing a loopback URL that answers HTTP."""
    _, out = design_run
    try:
        assert main(["view", str(out), "--no-block"]) == 0
        urls = re.findall(r"http://127\.0\.0\.1:\d+/static/", capsys.readouterr().out)
        assert urls
        with urllib.request.urlopen(urls[-1], timeout=10) as resp:
            assert resp.status == 200
    finally:
        close_viewers()


def test_view_an_experiment_file_writes_nothing(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`view EXPERIMENT.toml` runs the experiment in memory and serves it."""
    path = _write(tmp_path, _GOOD.replace("[simulation]", "[output]\ndir = \"o\"\n[simulation]"))
    try:
        assert main(["view", str(path), "--no-block", "--t-final", "0.1"]) == 0
        assert re.search(r"http://127\.0\.0\.1:\d+/static/", capsys.readouterr().out)
    finally:
        close_viewers()
    assert not (tmp_path / "o").exists()


def test_view_of_a_folder_without_a_run_is_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A folder that is not a complete result folder: exit 2, one line saying what to do."""
    assert main(["view", str(tmp_path), "--no-block"]) == 2
    _one_line_error(capsys, r"has no completion marker COMPLETE\.json.*write it again")


def test_view_on_a_chosen_port_and_a_busy_port(design_run, capsys) -> None:  # type: ignore[no-untyped-def]
    """`--port P` serves on 127.0.0.1:P; asking for the same port again is a one-line error."""
    import socket

    _, out = design_run
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    try:
        assert main(["view", str(out), "--no-block", "--port", str(port)]) == 0
        url = f"http://127.0.0.1:{port}/static/"
        assert url in capsys.readouterr().out
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200
        assert main(["view", str(out), "--no-block", "--port", str(port)]) == 2
        _one_line_error(capsys, rf"cannot serve on port {port}.*choose another `--port`")
    finally:
        close_viewers()
