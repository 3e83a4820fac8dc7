"""What keeps the user's data safe: an experiment file writes only inside its own folder,
campaign locks and temporary files never touch what is not ours."""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from fjr_pin.cli import main

Writer = Callable[..., Path]

def _run(*args: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main(list(args))
    return status, err.getvalue()


def test_output_dir_is_relative_to_the_experiment_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, experiment_file: Writer) -> None:
    """Run from another working directory: the result lands beside the TOML."""
    toml = experiment_file(tmp_path / "shared", "results/r1")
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
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, out: str, where: str,
        experiment_file: Writer) -> None:
    target = tmp_path / "abs_target"
    out = str(target) if out == "ABS" else out
    toml = experiment_file(tmp_path / "a" / "b", out)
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
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, experiment_file: Writer) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    toml = experiment_file(tmp_path / "exp", "link/run")
    (tmp_path / "exp" / "link").symlink_to(outside)
    monkeypatch.chdir(tmp_path)
    status, err = _run("run", str(toml), "--quiet")
    assert status == 2 and "leads outside the experiment file's folder" in err
    assert list(outside.iterdir()) == []


def test_out_on_the_command_line_may_go_anywhere(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, experiment_file: Writer) -> None:
    """`--out` is the user's own choice, not the file's: no flag needed."""
    toml = experiment_file(tmp_path / "exp", "../../never")
    monkeypatch.chdir(tmp_path / "exp")
    status, err = _run("run", str(toml), "--quiet", "--out", "../mine")
    assert status == 0, err
    assert (tmp_path / "mine" / "COMPLETE.json").is_file()
    assert not (tmp_path.parent / "never").exists()


# ------------------------------------------------------------ campaign locks and files
def _campaign(out: Path, **kw: object):  # type: ignore[no-untyped-def]
    import fjr_pin as fp
    from fjr_pin.control.baselines import MotorPD

    robot = fp.load_robot("spong_1dof")
    ref = fp.Sinusoid(0.3, 2.0)
    args: dict[str, object] = dict(t_final=0.02, n_samples=2, seed=0, out_dir=out,
                                   progress=False) | kw
    return fp.monte_carlo(robot, MotorPD(robot, ref), **args)  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", ["hardlink", "symlink", "folder", "foreign"])
def test_the_campaign_lock_never_writes_through_what_is_in_its_place(tmp_path: Path,
                                                                     kind: str) -> None:
    from fjr_pin.exceptions import CampaignError
    from fjr_pin.sim.samples import LOCK_NAME

    out = tmp_path / "mc"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data")
    lock = out / LOCK_NAME
    why = {"hardlink": "has other hard links", "symlink": "is a symbolic link",
           "folder": "is a folder", "foreign": "holds something else than an fjr_pin lock"}
    if kind == "hardlink":
        os.link(victim, lock)
    elif kind == "symlink":
        lock.symlink_to(victim)
    elif kind == "folder":
        lock.mkdir()
    else:
        lock.write_text("my own notes")
    with pytest.raises(CampaignError, match=rf"'{LOCK_NAME}' in `out_dir` '.*' {why[kind]}"
                                            r".*; it is not a lock of fjr_pin and was left "
                                            r"untouched: remove it \(or use another "
                                            r"`out_dir`\)\."):
        _campaign(out)
    assert victim.read_text() == "precious data"
    assert os.path.lexists(lock)
    if kind == "foreign":
        assert lock.read_text() == "my own notes"
    assert not list(out.glob("sample_*.json"))


@pytest.mark.slow
def test_a_stale_lock_and_temporary_sample_of_a_killed_campaign_are_cleaned(
        tmp_path: Path) -> None:
    """What a killed campaign leaves (its lock record, a half-written sample) is removed
    by the resume; a user's file with a similar name is not."""
    from fjr_pin.sim.samples import LOCK_NAME

    out = tmp_path / "mc"
    _campaign(out)
    (out / LOCK_NAME).write_text("pid 99999999 on host, started 2020-01-01 00:00:00, "
                                 "campaign key abc123")
    (out / ".sample_00001.k3j_9xq2.tmp.json").write_text('{"index": ')
    (out / "sample_00001.json").unlink()
    (out / ".sample_notes.tmp.json").write_text("mine")
    res = _campaign(out, resume=True)
    assert res.n_resumed == 1
    assert sorted(p.name for p in out.iterdir()) == [".sample_notes.tmp.json",
                                                     "sample_00000.json", "sample_00001.json"]


@pytest.mark.parametrize(("edit", "why"), [
    (lambda d: d | {"status": "completed", "success": False},
     "success = False contradicts status .completed."),
    (lambda d: d | {"status": "flawless"}, "unknown status 'flawless'"),
    (lambda d: d | {"seed": 12}, "seed 12 is not a 64-bit seed written as a string"),
    (lambda d: d | {"seed": str(2**64)}, "seed '18446744073709551616' is not a 64-bit"),
    (lambda d: d | {"wall_time": -1.0}, "wall_time -1.0 is not a duration"),
    (lambda d: d | {"success": 1}, "`success` is not true/false"),
    (lambda d: d | {"metrics": {"e_l2": "tiny"}}, "a metric is not a number"),
    (lambda d: d | {"perturbation": {"stiffness": [-1.0]}}, "a perturbation factor is not"),
    (lambda d: d | {"t_fail": 0.01}, "t_fail 0.01 is not the time of a failure"),
], ids=["success-vs-status", "status", "seed-int", "seed-range", "wall", "success-int",
        "metric-text", "factor-negative", "t_fail-of-success"])
def test_forged_campaign_samples_are_refused(tmp_path: Path, edit, why: str) -> None:  # type: ignore[no-untyped-def]
    import json

    from fjr_pin.exceptions import CampaignError
    from fjr_pin.sim.campaign import load_campaign

    out = tmp_path / "mc"
    _campaign(out)
    p = out / "sample_00001.json"
    p.write_text(json.dumps(edit(json.loads(p.read_text()))))
    with pytest.raises(CampaignError, match=rf"'sample_00001\.json' in '.*' is damaged "
                                            rf"\({why}"):
        load_campaign(out)


def test_a_design_file_replaces_only_a_design_file(tmp_path: Path) -> None:
    import fjr_pin as fp
    from fjr_pin.exceptions import ParameterError
    from fjr_pin.hinf.designio import read_design, write_design

    robot = fp.load_robot("spong_1dof")
    design = fp.HinfTrackingController(robot, fp.Sinusoid(0.2, 1.0), degree=1,
                                       progress=False).designs[0]
    path = tmp_path / "d.npz"
    write_design(design, path)
    write_design(design, path)  # our own file: replaced
    assert read_design(path).degree == 1
    for name, content in (("notes.npz", b"my notes"), ("thesis.txt", b"years of work")):
        mine = tmp_path / name
        mine.write_bytes(content)
        with pytest.raises(ParameterError, match=rf"^'{mine}' exists and is not an fjr_pin "
                                                 r"design file; fjr_pin replaces only files "
                                                 r"it wrote: choose another file name, "
                                                 r"move that file away, or pass "
                                                 r"overwrite=True \(`--overwrite` on the "
                                                 r"command line\) to replace it\.$"):
            write_design(design, mine)
        assert mine.read_bytes() == content
    write_design(design, mine, overwrite=True)  # on purpose
    assert read_design(mine).degree == 1
    link = tmp_path / "link.npz"
    link.symlink_to(path)
    with pytest.raises(ParameterError, match="is not an fjr_pin design file"):
        write_design(design, link)
    before = path.read_bytes()
    write_design(design, link, overwrite=True)  # the link is replaced, not written through
    assert not link.is_symlink() and path.read_bytes() == before


@pytest.mark.slow
def test_design_out_keeps_a_file_of_the_users_unless_overwrite(tmp_path: Path) -> None:
    """`fjr-pin design --out FILE` at a file of the user's: exit 2 naming the file and
    --overwrite, the file kept; with --overwrite the design replaces it."""
    from fjr_pin.hinf.designio import read_design

    mine = tmp_path / "notes.npz"
    mine.write_bytes(b"my notes")
    args = ("design", "spong_1dof", "--degree", "1", "--quiet", "--out", str(mine))
    status, err = _run(*args)
    assert status == 2 and f"'{mine}' exists and is not an fjr_pin design file" in err
    assert "`--overwrite` on the command line" in err and mine.read_bytes() == b"my notes"
    status, err = _run(*args, "--overwrite")
    assert status == 0, err
    assert read_design(mine).degree == 1


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="switching to another user needs root")
def test_another_users_stale_lock_is_refused_not_taken(tmp_path: Path) -> None:
    """A lock record left by root's killed campaign, met by another user (euid nobody) in
    a shared folder: a CampaignError, and the record is neither truncated nor removed."""
    import shutil
    import tempfile

    from fjr_pin.exceptions import CampaignError
    from fjr_pin.sim.samples import LOCK_NAME, FolderLock

    base = Path(tempfile.mkdtemp(prefix="fjr_pin-other-user-"))  # /tmp: reachable by nobody
    try:
        base.chmod(0o777)
        record = "pid 99999999 on host, started 2020-01-01 00:00:00, campaign key abc"
        (base / LOCK_NAME).write_text(record)
        os.chmod(base / LOCK_NAME, 0o644)
        os.setegid(65534)
        os.seteuid(65534)
        try:
            with pytest.raises(CampaignError, match=r"cannot open the lock '.*': Permission "
                                                    r"denied \(another user's campaign\?\); "
                                                    r"use another `out_dir`\."):
                with FolderLock(base, "k1"):
                    pass
        finally:
            os.seteuid(0)
            os.setegid(0)
        assert (base / LOCK_NAME).read_text() == record
    finally:
        shutil.rmtree(base, ignore_errors=True)
