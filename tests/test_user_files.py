"""Single files the user names (CSV tables, figures, pages, URDFs) and study folders:
fjr_pin replaces only what it wrote, never through a link, and says what to do."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from fjr_pin._io import MARKER, signed_by_us, write_user_file
from fjr_pin.exceptions import ParameterError

MINE = b"years of work\n"


def _refusal(path: Path, why: str = "exists and was not written by fjr_pin, or was "
             "changed since (it does not end with fjr_pin's matching signature)") -> str:
    return re.escape(f"`path` = '{path}' {why}; fjr_pin does not replace a file it did not "
                     "write: choose another file name, move that file away, or pass "
                     "overwrite=True to replace it")


# ------------------------------------------------------------------ the signature


def test_the_signature_is_the_sha256_of_the_rest(tmp_path: Path) -> None:
    """A signed text file ends with '# written by fjr_pin, sha256 <hex>' where <hex> is the
    SHA-256 (hashlib, independently) of everything before that line; one changed byte, a
    forged digest or a missing signature make the file not ours."""
    p = write_user_file(tmp_path / "t.csv", "a,b\n1,2\n")
    raw = p.read_bytes()
    body, last = raw.rsplit(b"# ", 1)
    assert body == b"a,b\n1,2\n"
    assert last == b"written by fjr_pin, sha256 " + hashlib.sha256(body).hexdigest().encode() \
        + b"\n"
    assert signed_by_us(p)
    p.write_bytes(raw.replace(b"1,2", b"1,3"))
    assert not signed_by_us(p)
    p.write_bytes(b"a,b\n1,3\n# written by fjr_pin, sha256 " + b"0" * 64 + b"\n")
    assert not signed_by_us(p)
    p.write_bytes(b"a,b\n")
    assert not signed_by_us(p)
    assert not signed_by_us(tmp_path / "missing.csv")
    assert not signed_by_us(tmp_path)
    with pytest.raises(ParameterError, match=rf"^`path` = '{tmp_path}' is a folder; give a "
                                             r"file name to write to"):
        write_user_file(tmp_path, "x")
    with pytest.raises(ParameterError, match=r"^`path` is empty \(''\); give a file name$"):
        write_user_file("", "x")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # not a regular file: never opened for a blocking read, not ours
    assert not signed_by_us(fifo)
    with pytest.raises(ParameterError, match="exists and is not a regular file"):
        write_user_file(fifo, "x")


@pytest.mark.slow
def test_a_signed_png_is_a_valid_png(tmp_path: Path) -> None:
    """The PNG signature is a private chunk fjRP before IEND whose CRC is right: Pillow
    reads and verifies the image; the pixels are those of the unsigned figure."""
    import io

    import matplotlib
    import numpy as np
    from matplotlib.figure import Figure
    from PIL import Image

    from fjr_pin._io import save_user_figure

    matplotlib.use("Agg", force=False)
    fig = Figure(figsize=(2, 2))
    fig.subplots().plot([0, 1], [1, 0])
    p = save_user_figure(fig, tmp_path / "f.png")
    assert signed_by_us(p)
    with Image.open(p) as im:
        im.verify()
    plain = io.BytesIO()
    fig.savefig(plain, format="png")
    with Image.open(p) as a, Image.open(plain) as b:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    svg = save_user_figure(fig, tmp_path / "f.svg")
    assert signed_by_us(svg) and svg.read_text().rstrip().endswith("-->")
    pdf = save_user_figure(fig, tmp_path / "f.pdf")  # PDF cannot carry the signature
    assert not signed_by_us(pdf)
    with pytest.raises(ParameterError, match=_refusal(pdf)):
        save_user_figure(fig, pdf)
    save_user_figure(fig, pdf, overwrite=True)
    with pytest.raises(ParameterError, match=r"^`path` = '.*f\.nosuchformat': matplotlib "
                                             r"cannot write the format 'nosuchformat'"):
        save_user_figure(fig, tmp_path / "f.nosuchformat")


# ------------------------------------------------------------------ every writer


@pytest.fixture(scope="module")
def made() -> dict[str, Any]:
    import fjr_pin as fp
    from fjr_pin.control import MotorPD

    robot = fp.load_robot("spong_1dof")
    ctrl = MotorPD(robot, fp.Sinusoid(0.2, 1.0))
    return {"robot": robot, "result": fp.simulate(robot, ctrl, 0.05),
            "campaign": fp.monte_carlo(robot, ctrl, t_final=0.02, n_samples=2, seed=1)}


def _writers() -> dict[str, tuple[str, Callable[..., Any]]]:
    from fjr_pin import viz
    from fjr_pin.robot.chains import write_planar_chain

    return {
        "save_csv": ("run.csv", lambda m, p, **kw: m["result"].save_csv(p, **kw)),
        "to_csv": ("mc.csv", lambda m, p, **kw: m["campaign"].to_csv(p, **kw)),
        "plot-png": ("mc.png", lambda m, p, **kw: m["campaign"].plot(path=p, **kw)),
        "plot-svg": ("mc.svg", lambda m, p, **kw: m["campaign"].plot(path=p, **kw)),
        "save_html": ("a.html", lambda m, p, **kw: viz.save_html(m["robot"], m["result"], p,
                                                                   **kw)),
        "plot_tracking_error": ("e.png", lambda m, p, **kw: viz.plot_tracking_error(
            m["result"], p, **kw)),
        "plot_effort-svg": ("u.png", lambda m, p, **kw: viz.plot_effort(
            m["result"], p, svg=True, **kw)),
        "write_planar_chain": ("c.urdf", lambda m, p, **kw: write_planar_chain(p, 2, **kw)),
    }


@pytest.mark.slow
@pytest.mark.parametrize("writer", list(_writers()))
def test_a_single_file_writer_replaces_only_its_own_file(
        writer: str, made: dict[str, Any], tmp_path: Path) -> None:
    """Each writer: a new file is written and signed, and written again; a file of the
    user's, our file edited afterwards, or a symlink (to the user's file) at the path is
    refused with the exact message and left as it was; overwrite=True replaces the
    entry itself: the link's target and another hard link of the file keep their
    content."""
    name, write = _writers()[writer]
    p = tmp_path / name
    write(made, p)
    assert signed_by_us(p)
    write(made, p)  # ours, unchanged: replaced
    assert signed_by_us(p)
    with open(p, "ab") as fh:  # ours, but edited afterwards
        fh.write(b"\n")
    edited = p.read_bytes()
    with pytest.raises(ParameterError, match=_refusal(p)):
        write(made, p)
    assert p.read_bytes() == edited
    p.write_bytes(MINE)  # the user's own file
    with pytest.raises(ParameterError, match=_refusal(p)):
        write(made, p)
    assert p.read_bytes() == MINE
    other = tmp_path / "elsewhere"
    other.mkdir()
    target = other / "thesis.txt"
    target.write_bytes(MINE)
    p.unlink()
    p.symlink_to(target)
    with pytest.raises(ParameterError, match=_refusal(p, "is a symbolic link")):
        write(made, p)
    write(made, p, overwrite=True)  # replaces the link, never writes through it
    assert not p.is_symlink() and signed_by_us(p) and target.read_bytes() == MINE
    p.unlink()
    os.link(target, p)  # a hard link of the user's file
    with pytest.raises(ParameterError, match=_refusal(p)):
        write(made, p)
    write(made, p, overwrite=True)
    assert target.read_bytes() == MINE and signed_by_us(p)
    assert sorted(x.name for x in other.iterdir()) == ["thesis.txt"]


@pytest.mark.slow
def test_save_all_plots_passes_overwrite_on(tmp_path: Path) -> None:
    """save_all_plots(overwrite=True) replaces a file of the user's of one of its names
    (the user asked for it); without it the folder is refused, untouched."""
    from fjr_pin import viz

    class Run:  # the fields save_all_plots draws, analytic
        import numpy as np

        t = np.linspace(0.0, 1.0, 11)
        e = np.sin(t)[:, None]
        x = np.hstack([e, e, e, e])
        u = np.cos(t)[:, None]
        du = u
        u_star = u
        q_d = e
        success = True

    (tmp_path / "effort.png").write_bytes(MINE)
    with pytest.raises(ParameterError, match="already holds effort.png"):
        viz.save_all_plots(Run(), tmp_path)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["effort.png"]
    paths = viz.save_all_plots(Run(), tmp_path, overwrite=True)
    assert [p.name for p in paths] == ["tracking_error.png", "effort.png", "spring_twist.png"]
    assert all(signed_by_us(p) for p in paths)


# ------------------------------------------------------------------ study folders


def test_a_study_called_directly_obeys_the_result_folder_rules(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """paper_1dof, paper_2dof, arm_study, suite_study and write_report called directly
    refuse a folder of the user's before running anything; a study writes a result
    folder (COMPLETE.json), keeps a file the user added, refuses to replace a file the
    user put at one of its names, and returns the report's path in the folder."""
    import fjr_pin.studies as studies
    from fjr_pin.exceptions import ResultFolderError
    from fjr_pin.studies import suite
    from fjr_pin.studies.common import study_entry

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_bytes(MINE)
    ran: list[str] = []
    monkeypatch.setattr(suite, "run_suite", lambda *a, **k: ran.append("suite") or [])
    for study in (studies.paper_1dof, studies.paper_2dof, studies.arm_study,
                  studies.suite_study):
        with pytest.raises(ParameterError, match=rf"^`out_dir` = '{mine}' is a non-empty "
                                                 r"folder \(report\.md\) that is not an "
                                                 r"fjr_pin result folder"):
            study(mine)
    with pytest.raises(ParameterError, match="is a non-empty folder"):
        suite.write_report(mine, suite.SuiteOptions.quick())
    with pytest.raises(ParameterError, match=r"^`out_dir` must be a folder name \(text or a "
                                             r"path\), got int; give e\.g\. out/run1$"):
        studies.paper_1dof(12345)  # type: ignore[arg-type]
    assert ran == [] and os.listdir(mine) == ["report.md"]
    assert (mine / "report.md").read_bytes() == MINE

    @study_entry
    def fake(out_dir: Path, *, text: str) -> Path:
        (out_dir / "table.csv").write_text("a,b\n")
        (out_dir / "report.md").write_text(text)
        return out_dir / "report.md"

    out = tmp_path / "study"
    assert fake(out, text="# one\n") == out / "report.md"
    assert sorted(os.listdir(out)) == [MARKER, "report.md", "table.csv"]
    (out / "notes.txt").write_bytes(MINE)
    assert fake(out, text="# two\n") == out / "report.md"
    assert (out / "report.md").read_text() == "# two\n" and (out / "notes.txt").read_bytes() \
        == MINE
    (out / "table.csv").write_bytes(MINE)  # the user's edit of one of our files
    with pytest.raises(ResultFolderError, match="table.csv' was changed after fjr_pin wrote"):
        fake(out, text="# three\n")
    assert (out / "table.csv").read_bytes() == MINE
    assert (out / "report.md").read_text() == "# two\n"


def test_run_study_writes_the_folder_once(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """run_study around a study_entry study: one result folder, no nested staging."""
    import fjr_pin.studies as studies
    from fjr_pin.studies.common import study_entry

    @study_entry
    def fake(out_dir: Path, *, options: object) -> Path:
        assert out_dir.name.startswith(".fjr_pin-writing-")  # run_study's staging folder
        (out_dir / "report.md").write_text("# r\n")
        return out_dir / "report.md"

    monkeypatch.setitem(studies.STUDIES, "fake", fake)
    out = tmp_path / "s"
    assert studies.run_study("fake", out, quick=True) == out / "report.md"
    assert sorted(os.listdir(out)) == [MARKER, studies.DONE, "report.md"]


# ------------------------------------------------------------------ as another user


@contextmanager
def _as_nobody() -> Iterator[None]:
    os.setegid(65534)
    os.seteuid(65534)
    try:
        yield
    finally:
        os.seteuid(0)
        os.setegid(0)


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="switching to another user needs root")
def test_another_user_cannot_replace_a_file_of_roots(made: dict[str, Any]) -> None:
    """In a folder everyone may write to, another user (euid nobody) running save_csv,
    save_html or write_design at root's own files is refused and the files are kept;
    root's symlink there is not followed; a new file is written."""
    import fjr_pin as fp
    from fjr_pin import viz
    from fjr_pin.hinf.designio import write_design

    design = fp.HinfTrackingController(made["robot"], fp.Sinusoid(0.2, 1.0), degree=1,
                                       progress=False).designs[0]
    base = Path(tempfile.mkdtemp(prefix="fjr_pin-other-user-"))  # /tmp: reachable by nobody
    try:
        base.chmod(0o777)
        files = {n: base / n for n in ("run.csv", "a.html", "d.npz")}
        for p in files.values():
            p.write_bytes(MINE)
            p.chmod(0o644)
        secret = base / "secret.txt"
        secret.write_bytes(MINE)
        (base / "link.csv").symlink_to(secret)
        with _as_nobody():
            with pytest.raises(ParameterError, match=_refusal(files["run.csv"])):
                made["result"].save_csv(files["run.csv"])
            with pytest.raises(ParameterError, match=_refusal(files["a.html"])):
                viz.save_html(made["robot"], made["result"], files["a.html"])
            with pytest.raises(ParameterError, match="is not an fjr_pin design file"):
                write_design(design, files["d.npz"])
            with pytest.raises(ParameterError, match=_refusal(base / "link.csv",
                                                              "is a symbolic link")):
                made["result"].save_csv(base / "link.csv")
            new = made["result"].save_csv(base / "new.csv")
        assert all(p.read_bytes() == MINE for p in (*files.values(), secret))
        assert signed_by_us(new) and new.stat().st_uid == 65534
    finally:
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="switching to another user needs root")
@pytest.mark.parametrize("mode", [0o777, 0o1777])
def test_another_user_saving_into_roots_result_folder(mode: int) -> None:
    """Root's result folder, writable by everyone (mode 777, or 1777 like /tmp): another
    user's save keeps root's own file; in the sticky folder it cannot replace root's
    result files, which is an OutputError naming the folder, and it leaves nothing
    behind (no staging folder, root's files unchanged)."""
    from fjr_pin._io import result_folder
    from fjr_pin.exceptions import OutputError

    base = Path(tempfile.mkdtemp(prefix="fjr_pin-other-user-"))
    try:
        base.chmod(0o755)
        out = base / "run"
        with result_folder(out) as stage:
            (stage / "a.txt").write_text("root's result\n")
        (out / "notes.txt").write_bytes(MINE)
        for p in (out / "a.txt", out / MARKER, out / "notes.txt"):
            p.chmod(0o644)
        out.chmod(mode)
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        with _as_nobody():
            if mode & 0o1000:
                with pytest.raises(OutputError, match=rf"^cannot write '{out}': "):
                    with result_folder(out) as stage:
                        (stage / "a.txt").write_text("nobody's result\n")
            else:
                with result_folder(out) as stage:
                    (stage / "a.txt").write_text("nobody's result\n")
        after = {p.name: p.read_bytes() for p in out.iterdir()}
        assert sorted(after) == sorted(before) == [MARKER, "a.txt", "notes.txt"]
        assert after["notes.txt"] == MINE
        if mode & 0o1000:
            assert after == before
        else:
            assert after["a.txt"] == b"nobody's result\n"
    finally:
        shutil.rmtree(base, ignore_errors=True)
