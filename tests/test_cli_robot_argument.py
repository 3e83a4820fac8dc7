"""`fjr-pin simulate ROBOT`: the argument is recognised by its content.

A URDF (with or without the TOML beside it), the TOML beside a URDF, a robot name and a
design file all work; before, any existing file was read as a design file and a URDF
was refused with "not an fjr_pin design file (... BadZipFile)".
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from fjr_pin.cli import main

URDF = Path(__file__).resolve().parents[1] / "urdf" / "spong_1dof.urdf"
QUICK = ["--reference", "sin:0.3:2", "--t-final", "0.05", "--no-animation", "--quiet"]


def _simulate(target: str, out: Path, *extra: str) -> int:
    return main(["simulate", target, *QUICK, "--out", str(out), *extra])


@pytest.mark.slow
def test_a_urdf_of_ones_own_with_its_parameters_on_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf = tmp_path / "some.urdf"  # no TOML beside it: K and J come from the options
    shutil.copy(URDF, urdf)
    status = _simulate(str(urdf), tmp_path / "out", "--stiffness", "100",
                       "--motor-inertia", "1")
    err = capsys.readouterr().err
    assert status == 0, err
    assert "design file" not in err
    run = json.loads((tmp_path / "out" / "run.json").read_text(encoding="utf-8"))
    assert run["robot"]["stiffness"] == [100.0]
    assert run["robot"]["motor_inertia"] == [1.0]


@pytest.mark.slow
def test_the_toml_beside_a_urdf(tmp_path: Path) -> None:
    shutil.copy(URDF, tmp_path / "arm.urdf")
    shutil.copy(URDF.with_suffix(".toml"), tmp_path / "arm.toml")
    assert _simulate(str(tmp_path / "arm.toml"), tmp_path / "out") == 0


def test_a_file_that_is_neither_is_refused_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "broken.npz"
    bad.write_text("not a zip archive", encoding="utf-8")
    assert _simulate(str(bad), tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "broken.npz" in err
    assert "Traceback" not in err


def test_recognition_is_by_content(tmp_path: Path) -> None:
    from fjr_pin.cli.main import _is_design_file

    urdf = tmp_path / "looks_like.npz.urdf"
    shutil.copy(URDF, urdf)
    assert not _is_design_file(str(urdf))
    zipped = tmp_path / "design_without_suffix"
    zipped.write_bytes(b"PK\x03\x04rest")
    assert _is_design_file(str(zipped))
    assert not _is_design_file("spong_1dof")
    assert not _is_design_file(str(tmp_path / "missing.npz"))
