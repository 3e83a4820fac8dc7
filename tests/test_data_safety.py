"""What keeps the user's data safe: an experiment file writes only inside its own folder,
campaign locks and temporary files never touch what is not ours."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from fjr_pin.cli import main

EXPERIMENT = """
[robot]
name = "spong_1dof"
[controller]
type = "motor-pd"
[reference]
type = "sin"
amplitude = 0.5
omega = 2.0
[simulation]
t_final = 0.02
[output]
dir = {out!r}
animation = false
plots = false
"""


def _run(*args: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(list(args))
    return status, err.getvalue()


def _toml(folder: Path, out: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "e.toml"
    p.write_text(EXPERIMENT.format(out=out), encoding="utf-8")
    return p


def test_output_dir_is_relative_to_the_experiment_file(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Run from another working directory: the result lands beside the TOML."""
    toml = _toml(tmp_path / "shared", "results/r1")
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    status, err = _run("run", str(toml), "--quiet")
    assert status == 0, err
    assert (tmp_path / "shared" / "results" / "r1" / "COMPLETE.json").is_file()
    assert list(cwd.iterdir()) == []


@pytest.mark.parametrize(("out", "where"), [
    ("../../escaped", "leads outside the experiment file's folder"),
    ("sub/../../escaped", "leads outside the experiment file's folder"),
    ("ABS", "is an absolute path"),
    (".", "is the experiment file's own folder"),
])
def test_output_dir_outside_the_experiment_folder_needs_the_flag(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, out: str, where: str) -> None:
    target = tmp_path / "abs_target"
    out = str(target) if out == "ABS" else out
    toml = _toml(tmp_path / "a" / "b", out)
    monkeypatch.chdir(tmp_path)
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    status, err = _run("run", str(toml), "--quiet")
    assert status == 2
    base = (tmp_path / "a" / "b").resolve()
    assert err.strip() == (
        f"fjr-pin: error: `output.dir` = {out!r} in 'e.toml' {where} ('{base}'): an "
        "experiment file writes only into a folder inside its own folder; use a relative "
        "path such as \"out/run1\", give the folder on the command line with --out DIR, or "
        "pass --allow-outside-output to write there anyway")
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before  # nothing written
    if out != ".":
        status, err = _run("run", str(toml), "--quiet", "--allow-outside-output")
        assert status == 0, err
        written = target if out.startswith("/") else (tmp_path / "a" / "b" / out).resolve()
        assert (written / "COMPLETE.json").is_file()


def test_a_symlink_inside_the_folder_that_leads_out_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    toml = _toml(tmp_path / "exp", "link/run")
    (tmp_path / "exp" / "link").symlink_to(outside)
    monkeypatch.chdir(tmp_path)
    status, err = _run("run", str(toml), "--quiet")
    assert status == 2 and "leads outside the experiment file's folder" in err
    assert list(outside.iterdir()) == []


def test_out_on_the_command_line_may_go_anywhere(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """`--out` is the user's own choice, not the file's: no flag needed."""
    toml = _toml(tmp_path / "exp", "../../never")
    monkeypatch.chdir(tmp_path / "exp")
    status, err = _run("run", str(toml), "--quiet", "--out", "../mine")
    assert status == 0, err
    assert (tmp_path / "mine" / "COMPLETE.json").is_file()
    assert not (tmp_path.parent / "never").exists()
