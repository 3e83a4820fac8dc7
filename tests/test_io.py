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
        assert not out.exists()  # nothing at the target while writing
    listed = check_result_folder(out)
    assert set(listed) == {"metrics.json", "result.npz"}
    rec = json.loads((out / MARKER).read_text())
    assert rec["files"]["result.npz"]["size"] == 4
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no hidden leftovers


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
