"""`result.save(dir)` writes the folder `fjr-pin simulate --out` writes, `view` opens it,
and a hostile robot name cannot inject script into the page."""

from __future__ import annotations

import json
import re
import shutil
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin import viz
from fjr_pin._io import MARKER
from fjr_pin.cli import close_viewers, main

ROOT = Path(__file__).resolve().parents[1]
HOSTILE = "</script><script>alert(1)</script><!--"


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, fp.SimulationResult]:
    """A Python-made result saved with result.save, and the CLI folder of the same run."""
    d = tmp_path_factory.mktemp("save")
    robot = fp.load_robot("spong_1dof")
    ref = fp.Sinusoid(0.3, 2.0)
    ctrl = fp.HinfTrackingController(robot, ref, degree=1)
    res = fp.simulate(robot, ctrl, 0.3)
    py = res.save(d / "py", value_fn=ctrl.value)
    cli = d / "cli"
    assert main(["simulate", "spong_1dof", "--reference", "sin:0.3:2", "--t-final", "0.3",
                 "--degree", "1", "--out", str(cli), "--quiet"]) == 0
    return py, cli, res


def test_save_writes_the_files_of_simulate_out(saved) -> None:  # type: ignore[no-untyped-def]
    py, cli, res = saved
    assert sorted(p.name for p in py.iterdir()) == sorted(p.name for p in cli.iterdir())
    for name in ("metrics.json", "report.md", "animation.html", "result.npz", "run.json",
                 "tracking_error.png", MARKER):
        assert (py / name).is_file()
    # the same run gives the same numbers through both doors
    a = json.loads((py / "metrics.json").read_text())
    b = json.loads((cli / "metrics.json").read_text())
    for k in ("e_l2", "e_linf", "du_l2", "u_linf"):
        assert a[k] == pytest.approx(b[k], rel=1e-9)
    with np.load(py / "result.npz") as z:
        np.testing.assert_array_equal(z["x"], res.x)
    rec = json.loads((py / "run.json").read_text())
    assert rec["robot"]["name"] == "spong_1dof" and rec["experiment"] is None
    # report.md lists every file of the folder (the marker, written after it, aside)
    listed = re.findall(r"^- `([^`]+)`$", (py / "report.md").read_text().split("## Files")[1],
                        re.M)
    assert sorted(listed) == sorted(p.name for p in py.iterdir() if p.name != MARKER)
    assert rec["controller"]["degree"] == 1 and rec["reference"]["type"] == "sin"


def test_view_opens_a_result_saved_from_python(saved, capsys) -> None:  # type: ignore[no-untyped-def]
    py, _, _ = saved
    try:
        assert main(["view", str(py), "--no-block"]) == 0
        url = re.search(r"viewer at (http://127\.0\.0\.1:\d+/static/)", capsys.readouterr().out)
        assert url
        with urllib.request.urlopen(url.group(1), timeout=10) as resp:
            assert resp.status == 200
    finally:
        close_viewers()


def test_view_refuses_a_damaged_or_unfinished_folder(saved, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    py, _, _ = saved
    bad = tmp_path / "bad"
    shutil.copytree(py, bad)
    data = (bad / "result.npz").read_bytes()
    (bad / "result.npz").write_bytes(data[: len(data) // 2])  # a full disk
    assert main(["view", str(bad), "--no-block"]) == 2
    assert "does not match" in capsys.readouterr().err
    (bad / MARKER).unlink()
    assert main(["view", str(bad), "--no-block"]) == 2
    assert "no completion marker" in capsys.readouterr().err


def test_out_never_follows_a_symlink_or_writes_into_the_cwd(saved, tmp_path, capsys,  # type: ignore[no-untyped-def]
                                                             monkeypatch) -> None:
    """A symlinked metrics.json in an earlier result folder is neither followed nor
    replaced (the save is refused); `--out ""` and `result.save("")` are refused instead
    of writing into the working directory."""
    from fjr_pin.exceptions import ParameterError, ResultFolderError

    _, _, res = saved
    out = tmp_path / "run"
    res.save(out, plots=False, animation=False)
    victim = tmp_path / "victim.json"
    victim.write_text("precious")
    (out / "metrics.json").unlink()
    (out / "metrics.json").symlink_to(victim)
    with pytest.raises(ResultFolderError, match="metrics.json' is a symlink or a folder"):
        res.save(out, plots=False, animation=False)
    assert victim.read_text() == "precious"
    assert (out / "metrics.json").is_symlink()
    with pytest.raises(ParameterError, match="`out` must name a folder to write the result "
                                             "into, got an empty path ''"):
        res.save("", plots=False, animation=False)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["simulate", "spong_1dof", "--reference", "sin:0.1:1", "--t-final", "0.05",
                 "--out", "", "--quiet"]) == 2
    assert "`--out` must be a non-empty path" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_hostile_robot_name_stays_text(tmp_path: Path) -> None:
    """A URDF robot name with a script in it: no second <script> element appears in the
    page, the name is in the escaped JSON, and the JSON parses back to the name."""
    urdf = (ROOT / "urdf" / "spong_1dof.urdf").read_text()
    urdf = re.sub(r'<robot\s+name="[^"]*"',
                  '<robot name="&lt;/script&gt;&lt;script&gt;alert(1)&lt;/script&gt;&lt;!--"',
                  urdf, count=1)
    path = tmp_path / "evil.urdf"
    path.write_text(urdf)
    shutil.copy(ROOT / "urdf" / "spong_1dof.toml", tmp_path / "evil.toml")
    robot = fp.FlexibleJointRobot.from_urdf(path)
    assert robot.name == HOSTILE
    ctrl = fp.HinfTrackingController(robot, fp.Sinusoid(0.2, 1.0), degree=1)
    res = fp.simulate(robot, ctrl, 0.1)
    page = viz.save_html(robot, res, tmp_path / "a.html").read_text(encoding="utf-8")
    assert "alert(1)</script>" not in page and "<!--\"" not in page
    assert page.count("<script>alert") == 0
    blocks = re.findall(r'<script type="application/json" id="fjr-info">(.*?)</script>',
                        page, flags=re.S)
    assert len(blocks) == 1 and json.loads(blocks[0])["robot"] == HOSTILE
    title = re.search(r"<title>(.*?)</title>", page, flags=re.S)
    assert title is not None and "<" not in title.group(1)
    # the name reaches the legend only through textContent
    ours = page.rsplit("new MeshCat.Viewer(", 1)[1]
    assert "textContent" in ours and "innerHTML" not in ours and "insertAdjacentHTML" not in ours
    folder = res.save(tmp_path / "evil_run")
    assert (folder / MARKER).is_file()


@pytest.mark.slow
def test_save_keeps_the_users_files(saved, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """result.save into a folder of the user's images is refused (nothing deleted); a
    file the user adds to a result folder survives the next save, and `view` still opens
    the folder."""
    from fjr_pin.exceptions import ParameterError

    _, _, res = saved
    pics = tmp_path / "pics"
    pics.mkdir()
    (pics / "tracking_error.png").write_bytes(b"my own png")
    (pics / "logo.svg").write_text("<svg/>")
    with pytest.raises(ParameterError, match="not an fjr_pin result folder"):
        res.save(pics, plots=False, animation=False)
    assert sorted(p.name for p in pics.iterdir()) == ["logo.svg", "tracking_error.png"]
    assert (pics / "tracking_error.png").read_bytes() == b"my own png"

    out = tmp_path / "run"
    res.save(out, plots=False, animation=False)
    (out / "my_analysis.ipynb").write_text("{}")
    res.save(out, plots=False, animation=False)
    assert (out / "my_analysis.ipynb").read_text() == "{}"
    assert main(["view", str(out), "--no-block"]) == 0
    close_viewers()
