"""A table of hostile inputs, each with its exact outcome: the library's error class and
message (Python), or the exit status and the one line on stderr (command line)."""

from __future__ import annotations

import contextlib
import errno
import io
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.cli import main
from fjr_pin.exceptions import (
    FjrPinError,
    ModelError,
    NotFoundError,
    ParameterError,
    URDFNotFoundError,
)
from fjr_pin.hinf.designio import read_design, write_design
from fjr_pin.sim.campaign import load_campaign

ROOT = Path(__file__).resolve().parents[1]
SPONG = (ROOT / "urdf" / "spong_1dof.urdf").read_text()
INERTIAL = """    <inertial>
      <origin xyz="0 0 -1.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>"""


def _urdf(tmp: Path, *edits: tuple[str, str]) -> str:
    text = SPONG
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    p = tmp / "arm.urdf"
    p.write_text(text)
    return str(p)


def _load(path: str) -> object:
    return fp.load_robot(path, stiffness=100.0, motor_inertia=1.0)


def _design() -> object:
    robot = fp.load_robot("spong_1dof")
    return fp.HinfTrackingController(robot, fp.Sinusoid(0.2, 1.0), degree=1,
                                     progress=False).designs[0]


def _folder(tmp: Path, name: str) -> str:
    (tmp / name).mkdir()
    return str(tmp / name)


# (id, call(tmp_path), error class, exact message; "{tmp}" is replaced by tmp_path)
PYTHON_CASES: list[tuple[str, Callable[[Path], Any], type[Exception], str]] = [
    ("sensor-resolution-below-one-count",
     lambda tp: fp.Sensors(["q"], resolution=0.5), ParameterError,
     "`resolution` = 0.5 counts per revolution is less than one count per revolution (a "
     "step of 720°): every reading would round to 0; pass encoder counts per revolution "
     "(>= 1, e.g. 2**17 for a 17-bit encoder), or None for no quantisation."),
    ("sensor-seed-names-the-sensors",
     lambda tp: fp.Sensors(["q"], seed=-1), ParameterError,
     "the sensor noise seed `Sensors(seed=)` must be a non-negative integer or None, got -1 "
     "(it seeds the measurement noise, not the plant's parameter draw)."),
    ("gravity-1e300",
     lambda tp: fp.load_robot("spong_1dof", gravity=(0.0, 0.0, 1e300)), ParameterError,
     "`gravity` = [0.0, 0.0, 1e+300] has |g| = 1e+300 m/s², more than 1000 m/s² (about "
     "100 g): no robot is modelled there, and the equilibria and torques would be "
     "meaningless; give the acceleration in m/s², e.g. (0, 0, -9.81)"),
    ("gravity-nan",
     lambda tp: fp.load_robot("spong_1dof", gravity=(0.0, math.nan, 0.0)), ParameterError,
     None),  # refused by the finiteness check (its own message)
    ("zero-mass-link-with-inertia",
     lambda tp: _load(_urdf(tp, ('<mass value="1.0"/>', '<mass value="0"/>'),
                            ('iyy="0"', 'iyy="0.1"'))), ModelError,
     "link 'link1' in URDF 'arm.urdf' has zero mass but a non-zero inertia tensor; a body "
     "with rotational inertia has mass: give its <mass>, or set its <inertia> to zero."),
    ("urdf-inertial-without-mass",
     lambda tp: _load(_urdf(tp, ('<mass value="1.0"/>', ''))), ModelError,
     "link 'link1' in URDF 'arm.urdf' has an <inertial> without a <mass>; add "
     "<mass value=\"…\"/> [kg] to it (or remove the <inertial>)."),
    ("urdf-missing-inertial",
     lambda tp: _load(_urdf(tp, (INERTIAL, ""))), ModelError,
     "the mass matrix M(q) of 'spong_1dof' is singular at q = 0 (eigenvalues [0.]): joint "
     "'joint1' moves nothing with mass or inertia about its axis (its link 'link1' and the "
     "links it carries); every moving link needs a positive mass or rotational inertia "
     "about its joint axis: give that link an <inertial> with a positive <mass>."),
    ("urdf-negative-effort",
     lambda tp: _load(_urdf(tp, ('type="continuous"', 'type="revolute"'),
                            ('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><limit effort="-5" '
                             'velocity="1" lower="-1" upper="1"/>'))), ModelError,
     "the <limit> of joint 'joint1' in URDF 'arm.urdf' has effort='-5'; the effort limit "
     "must be >= 0 [N·m or N]."),
    ("urdf-nan-origin",
     lambda tp: _load(_urdf(tp, ('<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis',
                                 '<origin xyz="0 nan 0" rpy="0 0 0"/>\n    <axis'))),
     ModelError,
     "the <origin> of joint 'joint1' in URDF 'arm.urdf' has xyz='0 nan 0'; it must be "
     "three finite numbers (e.g. xyz='0 0 0')."),
    ("urdf-unknown-parent",
     lambda tp: _load(_urdf(tp, ('<parent link="base"/>', '<parent link="nowhere"/>'))),
     ModelError,
     "joint 'joint1' in URDF 'arm.urdf' names the parent link 'nowhere', which is not a "
     "<link> of the file; fix the name, or add <link name=\"nowhere\"/>."),
    ("urdf-lower-above-upper",
     lambda tp: _load(_urdf(tp, ('type="continuous"', 'type="revolute"'),
                            ('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><limit effort="5" '
                             'velocity="1" lower="1" upper="-1"/>'))), ModelError,
     "the <limit> of joint 'joint1' in URDF 'arm.urdf' has lower='1' > upper='-1'; swap "
     "them."),
    ("folder-as-urdf",
     lambda tp: _load(_folder(tp, "arm.urdf")), URDFNotFoundError,
     "URDF file '{tmp}/arm.urdf' is a folder, not a file; check the path, or pass a robot "
     "name (see `fjr-pin robots`)."),
    ("folder-as-design-file",
     lambda tp: read_design(_folder(tp, "d.npz")), NotFoundError,
     "design file '{tmp}/d.npz' is a folder, not a file; check the path."),
    ("folder-as-design-output",
     lambda tp: write_design(_design(), _folder(tp, "out.npz")), ParameterError,
     "'{tmp}/out.npz' is a folder; give a file name to write the design to (e.g. "
     "'{tmp}/out.npz/design.npz')."),
    ("users-file-as-design-output",
     lambda tp: write_design(_design(), (tp / "notes.npz").write_text("mine") and
                             tp / "notes.npz"), ParameterError,
     "'{tmp}/notes.npz' exists and is not an fjr_pin design file; fjr_pin replaces only "
     "files it wrote: choose another file name, move that file away, or pass "
     "overwrite=True (`--overwrite` on the command line) to replace it."),
    ("file-as-campaign-folder",
     lambda tp: load_campaign((tp / "mc").write_text("x") and tp / "mc"), NotFoundError,
     "campaign folder '{tmp}/mc' is a file, not a folder."),
    ("memory-limit-nan",
     lambda tp: fp.simulate(fp.load_robot("spong_1dof"), lambda t, x: np.zeros(1), 0.01,
                            x0=np.zeros(4),
                            options=fp.SimulationOptions(memory_limit=math.nan)), ParameterError,
     "`memory_limit` must be a number of bytes >= 0 (e.g. 8e9 for 8 GB) or None for the "
     "default budget, got nan"),
    ("memory-limit-negative",
     lambda tp: fp.simulate(fp.load_robot("spong_1dof"), lambda t, x: np.zeros(1), 0.01,
                            x0=np.zeros(4),
                            options=fp.SimulationOptions(memory_limit=-1)), ParameterError,
     "`memory_limit` must be a number of bytes >= 0 (e.g. 8e9 for 8 GB) or None for the "
     "default budget, got -1"),
]


@pytest.mark.parametrize(("call", "kind", "message"),
                         [pytest.param(c, k, m, id=i) for i, c, k, m in PYTHON_CASES])
def test_hostile_python_input(tmp_path: Path, call: Callable[[Path], Any],
                              kind: type[Exception], message: str | None) -> None:
    with pytest.raises(FjrPinError) as info:
        call(tmp_path)
    assert type(info.value) is kind
    if message is not None:
        assert str(info.value) == message.replace("{tmp}", str(tmp_path))


def _full_disk(monkeypatch: pytest.MonkeyPatch) -> None:
    def full(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)


# (id, argv(tmp_path), setup(monkeypatch) or None, exit status, exact stderr line)
Writer = Callable[..., Path]
CLI_CASES: list[tuple[str, Callable[[Path, Writer], list[str]],
                      Callable[[pytest.MonkeyPatch], None] | None, int, str]] = [
    ("reproduce-out-is-a-file",
     lambda tp, w: ((tp / "report.txt").write_text("mine") and
                 ["reproduce", "suite", "--out", "report.txt", "--quick"]), None, 2,
     "fjr-pin: error: `--out` = 'report.txt' exists and is not a folder; choose another "
     "folder name"),
    ("toml-control-period-1e-12",
     lambda tp, w: ["run", w(tp, simulation="control_period = 1e-12").name], None, 2,
     None),  # checked below: the fix names the experiment file's keys
    ("toml-sensors-seed",
     lambda tp, w: ["run", w(tp, extra='[sensors]\nmeasure = ["q"]\nseed = -1').name],
     None, 2,
     "fjr-pin: error: `sensors.seed` must be an integer >= 0 (it seeds the measurement "
     "noise, not [plant]), got -1."),
    ("toml-output-dir-escapes",
     lambda tp, w: ["run", w(tp, out="../x").name], None, 2,
     "fjr-pin: error: `output.dir` = '../x' in 'e.toml' leads outside the experiment "
     "file's folder ('{tmp}'): an experiment file writes only into a folder inside its own "
     "folder; use a relative path such as \"out/run1\", give the folder on the command "
     "line with --out DIR, or pass --allow-outside-output to write there anyway"),
    ("folder-as-experiment-file",
     lambda tp, w: ["run", _folder(tp, "exp.toml")], None, 2,
     "fjr-pin: error: experiment file '{tmp}/exp.toml' is a folder, not a file; check the "
     "path"),
    ("disk-full-while-writing-the-result",
     lambda tp, w: ["run", w(tp).name], _full_disk, 2,
     "fjr-pin: error: cannot write 'out': No space left on device; the disk is full: free "
     "some space or write to another disk"),
]


@pytest.mark.parametrize(("argv", "setup", "status", "line"),
                         [pytest.param(a, s, st, ln, id=i) for i, a, s, st, ln in CLI_CASES])
def test_hostile_command_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              experiment_file: Writer,
                              argv: Callable[[Path, Writer], list[str]],
                              setup: Callable[[pytest.MonkeyPatch], None] | None,
                              status: int, line: str | None) -> None:
    monkeypatch.chdir(tmp_path)
    args = argv(tmp_path, experiment_file)
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    if setup is not None:
        setup(monkeypatch)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        got = main(args)
    monkeypatch.undo()
    text = err.getvalue()
    assert got == status and text.count("\n") == 1, text
    if line is not None:
        assert text.strip() == line.replace("{tmp}", str(tmp_path.resolve()))
    else:
        assert text.startswith("fjr-pin: error: not enough memory for this request (")
        assert text.strip().endswith(
            "ask for less (a shorter --t-final, or in the experiment file a longer "
            "[simulation] control_period or output_period, a larger record_every, a lower "
            "[controller] degree)")
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before  # nothing written
