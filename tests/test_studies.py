"""The paper's studies run end to end at reduced length (`reproduce ... --quick`)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from fjr_pin.cli.main import main


def _claims(report: str) -> list[str]:
    """Rows of the claims table (between its heading and the next heading)."""
    section = report.split("## The paper's claims in this reproduction", 1)[1]
    section = section.split("\n## ", 1)[0]
    return [line for line in section.splitlines() if re.match(r"^\| \d \| ", line)]


VERDICT = r"\*\*(holds|does NOT hold|not tested|tie — not reproduced)\*\*"


@pytest.mark.parametrize("study", ["paper-1dof", "paper-2dof"])
def test_reproduce_quick_writes_report_csv_plots_and_animation(study: str, tmp_path: Path,
                                                               capsys) -> None:  # type: ignore[no-untyped-def]
    """`reproduce STUDY --quick` writes report.md with a verdict for every claim it tests,
    CSV tables whose metric columns parse as numbers, PNG plots and animation.html."""
    out = tmp_path / study
    assert main(["reproduce", study, "--out", str(out), "--quick", "--quiet"]) == 0
    report = (out / "report.md").read_text()
    claims = _claims(report)
    assert claims, "the report has no claims table"
    for line in claims:
        assert re.search(VERDICT, line), line
    if study == "paper-1dof":
        assert len(claims) == 6
    csvs = sorted(out.glob("*.csv"))
    assert csvs
    for path in csvs:
        with path.open() as fh:
            rows = list(csv.DictReader(fh))
        assert rows, path.name
        if "e_l2" in rows[0]:
            for r in rows:
                if r["e_l2"] not in ("", "nan"):
                    float(r["e_l2"])
    pngs = list(out.glob("*.png"))
    assert pngs and all(p.stat().st_size > 5000 for p in pngs)
    # the completion marker lists every file the study wrote, with its size
    from fjr_pin.studies import DONE, study_done

    done = study_done(out)
    assert done is not None and done["study"] == study and done["quick"] is True
    from fjr_pin._io import MARKER

    assert set(done["files"]) == {f.name for f in out.iterdir()} - {DONE, MARKER}
    assert set(json.loads((out / MARKER).read_text())["files"]) == set(done["files"]) | {DONE}
    html = (out / "animation.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000
    # every plot is shown in the report with a caption that explains its title
    for p in pngs:
        assert re.search(rf"^\*{re.escape(p.name)}\*: \S", report, re.M), p.name
    if study == "paper-1dof":
        # effort plots for claims 1, 4 and 6
        for stem in ("table1_small_error", "weights", "table3_sin8t"):
            assert (out / f"{stem}_effort.png").exists(), stem
        # claim 6's evidence is complete, and its tuning notes sit in section 6
        assert "rule: ≤ ½ of every tracking composite law" in claims[5]
        sec6 = report.split("## 6. Table III", 1)[1].split("\n## ", 1)[0]
        assert "composite PID [7]:" in sec6 and "composite H∞ [8]:" in sec6
        sec5 = report.split("## 5. Robustness", 1)[1].split("\n## ", 1)[0]
        assert "composite PID [7]:" not in sec5


def test_completion_marker_only_after_a_finished_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """DONE.json is written last: a run that stops midway (here a study that raises after
    writing a file, like a Ctrl-C) leaves none in a new folder, and leaves the earlier
    finished study untouched; a finished run leaves one whose files, sizes and timings
    match; changing a listed file afterwards makes study_done() refuse the folder, and a
    file the user adds to the folder survives the next run."""
    import fjr_pin.studies as studies

    def fake(out_dir: Path, *, options: object, fail: bool) -> Path:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.csv").write_text("a,b\n1,2\n")
        if fail:
            raise KeyboardInterrupt
        (out / "report.md").write_text("# report\n")
        return out / "report.md"

    out = tmp_path / "study"
    monkeypatch.setitem(studies.STUDIES, "fake", lambda o, options: fake(o, options=options,
                                                                         fail=False))
    studies.run_study("fake", out, quick=True)
    done = studies.study_done(out)
    assert done is not None
    assert done["files"] == {"table.csv": 8, "report.md": 9}
    assert done["study"] == "fake" and done["wall_time_s"] >= 0 and done["cpu_time_s"] >= 0
    assert done["commit"] is None or len(done["commit"]) == 40
    (out / "notes.txt").write_text("the user's notes")
    assert studies.run_study("fake", out, quick=True) == out / "report.md"
    assert (out / "notes.txt").read_text() == "the user's notes"
    done_text = (out / studies.DONE).read_text()
    monkeypatch.setitem(studies.STUDIES, "fake", lambda o, options: fake(o, options=options,
                                                                         fail=True))
    with pytest.raises(KeyboardInterrupt):
        studies.run_study("fake", out, quick=True)
    assert (out / studies.DONE).read_text() == done_text  # the earlier study, untouched
    assert studies.study_done(out) is not None
    with pytest.raises(KeyboardInterrupt):
        studies.run_study("fake", tmp_path / "new", quick=True)
    assert not (tmp_path / "new").exists()
    (out / "report.md").write_text("# edited afterwards\n")
    assert studies.study_done(out) is None
    monkeypatch.setitem(studies.STUDIES, "fake", lambda o, options: fake(o, options=options,
                                                                         fail=False))
    from fjr_pin.exceptions import ParameterError, ResultFolderError

    with pytest.raises(ResultFolderError, match="report.md' was changed after fjr_pin wrote"):
        studies.run_study("fake", out, quick=True)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my report")
    with pytest.raises(ParameterError, match="not an fjr_pin result folder"):
        studies.run_study("fake", mine, quick=True)
    assert studies.study_done(tmp_path / "never-written") is None
