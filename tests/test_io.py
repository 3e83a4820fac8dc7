"""Atomic files and result folders (fjr_pin._io): what an interruption, a symlink or a bad
path may and may not leave behind."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from fjr_pin._io import (
    MARKER,
    atomic_path,
    atomic_write_text,
    check_output_path,
    check_result_folder,
    result_folder,
    script_json,
)
from fjr_pin.exceptions import ParameterError, ResultFolderError


def _write(d: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        atomic_write_text(d / name, text)


def test_files_get_the_umask_mode_not_0600(tmp_path: Path) -> None:
    """An atomic write ends with mode 0o666 & ~umask, as open(path, 'w') would give."""
    old = os.umask(0o022)
    try:
        p = atomic_write_text(tmp_path / "a.txt", "x")
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o644
    assert stat.S_IMODE(p.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)


def test_atomic_write_replaces_a_symlink_not_its_target(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "metrics.json"
    link.symlink_to(victim)
    atomic_write_text(link, "{}")
    assert victim.read_text() == "precious"
    assert not link.is_symlink() and link.read_text() == "{}"


def test_interrupted_atomic_write_leaves_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "f.txt"
    p.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_path(p) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f.txt"]


def test_result_folder_appears_complete_with_its_marker(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with result_folder(out) as d:
        _write(d, {"metrics.json": "{}", "result.npz": "data"})
        with pytest.raises(ResultFolderError, match="no completion marker"):
            check_result_folder(out)  # not readable while writing
    listed = check_result_folder(out)
    assert set(listed) == {"metrics.json", "result.npz"}
    rec = json.loads((out / MARKER).read_text())
    assert rec["files"]["result.npz"]["size"] == 4
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no hidden leftovers
    assert sorted(p.name for p in out.iterdir()) == ["COMPLETE.json", "metrics.json",
                                                      "result.npz"]


def test_ctrl_c_leaves_no_folder_and_keeps_the_old_one(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt), result_folder(out) as d:
        _write(d, {"metrics.json": "{}"})
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with result_folder(out) as d:
        _write(d, {"metrics.json": '{"v": 1}'})
    with pytest.raises(KeyboardInterrupt), result_folder(out) as d:
        _write(d, {"metrics.json": '{"v": 2}'})
        raise KeyboardInterrupt
    assert (out / "metrics.json").read_text() == '{"v": 1}'
    check_result_folder(out)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_rewriting_replaces_the_whole_folder(tmp_path: Path) -> None:
    """No stale file of an earlier result survives (e.g. value.png of another controller)."""
    out = tmp_path / "run"
    with result_folder(out) as d:
        _write(d, {"a.png": "1", "b.png": "2"})
    with result_folder(out) as d:
        _write(d, {"a.png": "3"})
    assert sorted(p.name for p in out.iterdir()) == ["COMPLETE.json", "a.png"]


@pytest.mark.parametrize("bad", ["", "   "])
def test_empty_output_path_is_refused(bad: str) -> None:
    with pytest.raises(ParameterError, match="empty path"):
        check_output_path(bad)


def test_file_or_foreign_folder_as_output_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ParameterError, match="not a folder"):
        check_output_path(f)
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("years of work")
    with pytest.raises(ParameterError, match="not an fjr_pin result folder"):
        with result_folder(foreign):
            pass
    assert (foreign / "thesis.tex").read_text() == "years of work"


def test_reader_refuses_unmarked_damaged_and_symlinked_folders(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "run.json").write_text("{}")
    with pytest.raises(ResultFolderError, match="no completion marker"):
        check_result_folder(raw)

    out = tmp_path / "run"
    with result_folder(out) as d:
        _write(d, {"result.npz": "0123456789"})
    (out / "result.npz").write_text("01234")  # truncated after the fact (full disk)
    with pytest.raises(ResultFolderError, match="does not match"):
        check_result_folder(out)

    with result_folder(out) as d:
        _write(d, {"metrics.json": "{}"})
    victim = tmp_path / "victim"
    victim.write_text("{}")
    (out / "metrics.json").unlink()
    (out / "metrics.json").symlink_to(victim)
    with pytest.raises(ResultFolderError, match="symlink"):
        check_result_folder(out)


@pytest.mark.parametrize(
    "name",
    ["</script><script>alert(1)</script>", "<!-- x", "a\u2028b\u2029c", "&amp; <b>"],
)
def test_script_json_cannot_close_or_comment_the_script(name: str) -> None:
    text = script_json({"robot": name})
    low = text.lower()
    assert "</" not in low and "<!--" not in low and "<" not in text and ">" not in text
    assert "\u2028" not in text and "\u2029" not in text
    assert json.loads(text) == {"robot": name}


# ------------------------------------------------------------ ownership: never touch theirs


def _snapshot(d: Path) -> dict[str, str]:
    """Every entry under ``d`` (recursively, hidden ones too) with its content."""
    out = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        out[rel] = ("link:" + os.readlink(p)) if p.is_symlink() else (
            "dir" if p.is_dir() else p.read_text())
    return out


def _result(d: Path, files: dict[str, str]) -> None:
    with result_folder(d) as tmp:
        _write(tmp, files)


@pytest.mark.parametrize("user_files", [
    {"figure.png": "my plot", "diagram.svg": "<svg/>"},     # only images, like ours
    {".git/HEAD": "ref: refs/heads/main", ".env": "TOKEN=1"},  # only hidden entries
    {".keep": ""},
])
def test_a_folder_without_our_marker_is_never_written(tmp_path: Path,
                                                      user_files: dict[str, str]) -> None:
    d = tmp_path / "mine"
    for rel, text in user_files.items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_text(text)
    before = _snapshot(d)
    with pytest.raises(ParameterError, match=r"is a non-empty folder .* that is not an "
                                             r"fjr_pin result folder \(no COMPLETE.json\)"):
        _result(d, {"metrics.json": "{}", "figure.png": "ours"})
    assert _snapshot(d) == before


def test_a_symlinked_marker_does_not_make_a_folder_ours(tmp_path: Path) -> None:
    ours = tmp_path / "ours"
    _result(ours, {"metrics.json": "{}"})
    d = tmp_path / "mine"
    d.mkdir()
    (d / "metrics.json").write_text("my metrics")
    (d / "notes.txt").write_text("notes")
    (d / MARKER).symlink_to(ours / MARKER)
    before = _snapshot(d)
    with pytest.raises(ParameterError, match="its COMPLETE.json is not a regular file"):
        _result(d, {"metrics.json": "{}"})
    assert _snapshot(d) == before
    with pytest.raises(ResultFolderError, match="no completion marker"):
        check_result_folder(d)


def test_a_forged_marker_is_not_ours(tmp_path: Path) -> None:
    d = tmp_path / "mine"
    d.mkdir()
    (d / "report.md").write_text("my report")
    (d / MARKER).write_text('{"format": "something.else", "files": {}}')
    before = _snapshot(d)
    with pytest.raises(ParameterError, match="its COMPLETE.json was not written by fjr_pin"):
        _result(d, {"report.md": "ours"})
    assert _snapshot(d) == before


@pytest.mark.parametrize("name", ["report.md", "metrics.json"])
def test_the_users_own_file_in_a_result_folder_is_not_replaced(tmp_path: Path,
                                                               name: str) -> None:
    """A result folder that did not have report.md / metrics.json, into which the user
    put their own: the next save that writes that name is refused, nothing changes."""
    d = tmp_path / "run"
    _result(d, {"result.npz": "data"})
    (d / name).write_text("the user's own")
    before = _snapshot(d)
    with pytest.raises(ResultFolderError, match=rf"'{d / name}' was not written by "
                                                r"fjr_pin; saving would replace it: move "
                                                r"or rename it, or save to another folder"):
        _result(d, {"result.npz": "new", name: "ours"})
    assert _snapshot(d) == before
    check_result_folder(d)  # still the complete earlier result


def test_a_file_we_wrote_and_the_user_edited_is_not_replaced(tmp_path: Path) -> None:
    d = tmp_path / "run"
    _result(d, {"report.md": "ours", "result.npz": "data"})
    (d / "report.md").write_text("ours, with the user's notes")
    before = _snapshot(d)
    with pytest.raises(ResultFolderError, match="was changed after fjr_pin wrote it"):
        _result(d, {"report.md": "new", "result.npz": "new"})
    assert _snapshot(d) == before
    # a result that no longer writes the edited file keeps it, and does not fail
    _result(d, {"result.npz": "new"})
    assert (d / "report.md").read_text() == "ours, with the user's notes"
    assert set(check_result_folder(d)) == {"result.npz"}


def test_a_symlink_the_user_put_at_one_of_our_names_is_kept(tmp_path: Path) -> None:
    d = tmp_path / "run"
    _result(d, {"metrics.json": "{}"})
    victim = tmp_path / "victim.json"
    victim.write_text("precious")
    (d / "metrics.json").unlink()
    (d / "metrics.json").symlink_to(victim)
    with pytest.raises(ResultFolderError, match="is a symlink or a folder where fjr_pin "
                                                "wrote a file"):
        _result(d, {"metrics.json": "new"})
    assert victim.read_text() == "precious" and (d / "metrics.json").is_symlink()


def test_a_file_added_to_a_result_folder_survives_the_next_save(tmp_path: Path) -> None:
    d = tmp_path / "run"
    _result(d, {"metrics.json": "1", "old.png": "1"})
    (d / "my_notes.md").write_text("notes")
    (d / ".hidden").mkdir()
    (d / ".hidden" / "x").write_text("x")
    _result(d, {"metrics.json": "2"})
    assert _snapshot(d) == {".hidden": "dir", ".hidden/x": "x", MARKER: (d / MARKER).read_text(),
                            "metrics.json": "2", "my_notes.md": "notes"}
    assert set(check_result_folder(d)) == {"metrics.json"}  # old.png (ours) is gone


def test_a_symlink_as_the_output_folder_is_refused(tmp_path: Path) -> None:
    real = tmp_path / "real"
    _result(real, {"metrics.json": "1"})
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(ParameterError, match="is a symbolic link; give the folder it "
                                             "points to"):
        _result(link, {"metrics.json": "2"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]  # no .link.old-*
    assert (real / "metrics.json").read_text() == "1"


def test_an_interrupted_move_is_finished_by_the_next_save(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    """Killed between moving two files: the marker says "writing" (readers refuse), and
    the next save still knows both the old and the new files as ours."""
    d = tmp_path / "run"
    _result(d, {"a.png": "1", "b.png": "1"})
    real_replace = os.replace

    def dying(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        if Path(dst) == d / "b.png":
            raise KeyboardInterrupt
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", dying)
    with pytest.raises(KeyboardInterrupt):
        _result(d, {"a.png": "2", "b.png": "2"})
    monkeypatch.setattr(os, "replace", real_replace)
    assert (d / "a.png").read_text() == "2" and (d / "b.png").read_text() == "1"
    with pytest.raises(ResultFolderError, match="was interrupted"):
        check_result_folder(d)
    _result(d, {"a.png": "3", "b.png": "3"})
    assert set(check_result_folder(d)) == {"a.png", "b.png"}
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "a.png", "b.png"]


def test_a_staging_folder_of_a_dead_writer_is_removed(tmp_path: Path) -> None:
    import socket
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    d = tmp_path / "run"
    _result(d, {"a.png": "1"})
    stale = d / f".fjr_pin-writing-{proc.pid}-abc123"
    stale.mkdir()
    (stale / ".owner").write_text(json.dumps({"pid": proc.pid, "host": socket.gethostname()}))
    (stale / "a.png").write_text("half")
    live = d / f".fjr_pin-writing-{os.getpid()}-zzz"  # a writer still running: kept
    live.mkdir()
    (live / ".owner").write_text(json.dumps({"pid": os.getpid(),
                                             "host": socket.gethostname()}))
    _result(d, {"a.png": "2"})
    assert sorted(p.name for p in d.iterdir()) == [live.name, MARKER, "a.png"]


def test_a_full_disk_is_an_output_error_and_keeps_the_old_result(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from fjr_pin.exceptions import OutputError

    d = tmp_path / "run"
    _result(d, {"a.png": "1"})

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OutputError, match=r"cannot write '.*run': No space left on device; "
                                          r"the disk is full: free some space or write to "
                                          r"another disk"):
        _result(d, {"a.png": "2"})
    monkeypatch.undo()
    assert (d / "a.png").read_text() == "1"
    check_result_folder(d)
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "a.png"]


def test_a_folder_where_a_file_is_expected_is_an_output_error(tmp_path: Path) -> None:
    from fjr_pin.exceptions import OutputError

    (tmp_path / "x.json").mkdir()
    with pytest.raises(OutputError, match="is a folder; give a file name to write to"):
        atomic_write_text(tmp_path / "x.json", "{}")
    with pytest.raises(ParameterError, match="the file name to write is empty"):
        atomic_write_text("", "{}")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="switching to another user needs root")
def test_a_save_as_another_user_changes_nothing_it_may_not_and_leaves_nothing(
        tmp_path: Path) -> None:
    """Root's result folder, saved into by another user (euid nobody): in root's 0755
    folder the save is an OutputError and nothing changes (no hidden `.old-*` left); in a
    folder the other user may write, the save succeeds and leaves no leftovers."""
    import shutil
    import tempfile

    from fjr_pin.exceptions import OutputError

    base = Path(tempfile.mkdtemp(prefix="fjr_pin-other-user-"))  # /tmp: reachable by nobody
    try:
        base.chmod(0o755)
        run = base / "run"
        _result(run, {"a.png": "1", "b.png": "1"})
        before = _snapshot(base)

        def as_nobody(fn: object) -> BaseException | None:
            os.setegid(65534)
            os.seteuid(65534)
            try:
                fn()  # type: ignore[operator]
            except BaseException as exc:  # noqa: BLE001 - returned to the test
                return exc
            finally:
                os.seteuid(0)
                os.setegid(0)
            return None

        err = as_nobody(lambda: _result(run, {"a.png": "2"}))
        assert isinstance(err, OutputError), err
        assert str(err) == (f"cannot write '{run}': Permission denied; permission denied: "
                            "choose a folder you can write to")
        err = as_nobody(lambda: _result(base / "new", {"a.png": "2"}))
        assert isinstance(err, OutputError) and "Permission denied" in str(err)
        assert _snapshot(base) == before

        run.chmod(0o777)  # a shared folder: the other user may replace our files
        assert as_nobody(lambda: _result(run, {"a.png": "2"})) is None
        assert sorted(p.name for p in base.iterdir()) == ["run"]
        assert sorted(p.name for p in run.iterdir()) == [MARKER, "a.png"]
        assert set(check_result_folder(run)) == {"a.png"}
        assert (run / "a.png").stat().st_uid == 65534
    finally:
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.parametrize("name", ["../victim.txt", "/abs/victim.txt", "..", "sub/x.png",
                                  MARKER])
def test_a_forged_marker_cannot_claim_a_file_outside_the_folder(tmp_path: Path,
                                                                name: str) -> None:
    """A marker listing "../victim.txt" with that file's true SHA-256: the save is refused
    and the file outside the folder is not deleted."""
    import hashlib

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    d = tmp_path / "run"
    d.mkdir()
    meta = {"size": victim.stat().st_size,
            "sha256": hashlib.sha256(victim.read_bytes()).hexdigest()}
    (d / MARKER).write_text(json.dumps({"format": "fjr_pin.result_folder",
                                        "format_version": 1, "files": {name: meta}}))
    with pytest.raises(ParameterError, match=r"is not an fjr_pin result folder: its "
                                             r"COMPLETE.json lists .*, which is not a file "
                                             r"name in the folder"):
        _result(d, {"a.png": "1"})
    assert victim.read_text() == "precious"
    with pytest.raises(ResultFolderError, match="is not a valid completion marker"):
        check_result_folder(d)
