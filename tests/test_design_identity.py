"""A design knows what it was designed for: its robot, penalty and options.

A saved design carries its robot's record and the penalty it was solved with; loading it
onto another robot is refused, also when the record in its header was edited to name the
other robot (the plant polynomials are compared with the robot's own expansion);
``fjr-pin simulate DESIGN.npz`` runs the saved design, and ``fjr-pin design`` and the
library share one default penalty.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.cli.main import main
from fjr_pin.exceptions import DesignMismatchError, ParameterError
from fjr_pin.hinf.designio import load_design, robot_record, save_design
from fjr_pin.robot.reference import Constant


def _linear_design(robot: fp.FlexibleJointRobot) -> fp.HinfDesign:
    x0, u0 = robot.equilibrium(np.zeros(robot.n_joints))
    return fp.solve_hji(fp.HinfProblem(robot.taylor(x0, u0, 1), 50.0), degree=1)


def _edit_header(path: Path, out: Path, edit: dict[str, object]) -> None:
    """Copy the design archive ``path`` to ``out`` with ``edit`` merged into its metadata."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    with np.load(path) as z:
        header = json.loads(str(z["header"]))
    header["metadata"].update(edit)
    import io

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(json.dumps(header)))
    members["header.npy"] = buf.getvalue()
    with zipfile.ZipFile(out, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)


def test_a_design_whose_robot_record_was_edited_is_refused(tmp_path: Path) -> None:
    """A K = 30 design whose header was edited to carry the K = 100 robot's record and
    model hash: refused on the K = 100 robot, naming the plant polynomials; its feedback
    gain there would have had another sign than that robot's own design."""
    soft = fp.load_robot("spong_1dof", stiffness=30.0)
    stiff = fp.load_robot("spong_1dof", stiffness=100.0)
    path = save_design(_linear_design(soft), tmp_path / "soft.npz", soft)
    forged = tmp_path / "forged.npz"
    _edit_header(path, forged, {"robot_record": robot_record(stiff),
                                "model_hash": stiff.model_hash()})
    # the header alone now says K = 100: every field of the record agrees
    assert fp.HinfDesign.load(forged).metadata["robot_record"]["stiffness"] == [100.0]
    with pytest.raises(DesignMismatchError,
                       match=r"plant polynomials differ from 'spong_1dof''s own expansion "
                             r"\(f degree 1: relative difference"):
        load_design(forged, stiff)
    # the unedited file still loads onto its own robot
    assert load_design(path, soft).gamma == 50.0


def test_a_design_for_another_robot_is_refused_by_the_controller(tmp_path: Path) -> None:
    """`HinfTrackingController(design=...)` checks the design against its robot too."""
    soft = fp.load_robot("spong_1dof", stiffness=30.0)
    stiff = fp.load_robot("spong_1dof", stiffness=100.0)
    d = _linear_design(soft)
    with pytest.raises(DesignMismatchError, match=r"does not belong to this robot: model_hash"):
        fp.HinfTrackingController(stiff, Constant(0.0), design=d)
    forged = dataclasses.replace(d, metadata={**d.metadata, "model_hash": stiff.model_hash()})
    with pytest.raises(DesignMismatchError, match=r"plant polynomials differ"):
        fp.HinfTrackingController(stiff, Constant(0.0), design=forged)


def test_a_given_design_refuses_arguments_that_ask_for_another(spong) -> None:  # type: ignore[no-untyped-def]
    """γ, degree and weights that contradict the given design are refused, by name."""
    d = _linear_design(spong)
    with pytest.raises(DesignMismatchError,
                       match=r"state_weight; gamma \(the design's is 50\); degree \(the "
                             r"design's is 1\)"):
        fp.HinfTrackingController(spong, Constant(0.0), design=d, gamma=20.0, degree=5,
                                  state_weight=np.ones(4))


@pytest.mark.parametrize("value", ["no", 1, None, "False"])
def test_integral_action_takes_booleans_only(spong, value) -> None:  # type: ignore[no-untyped-def]
    """`integral_action='no'` (truthy) is refused naming the parameter, not read as True."""
    with pytest.raises(ParameterError, match=r"`integral_action` must be True or False, got "):
        fp.HinfTrackingController(spong, Constant(0.0), integral_action=value, degree=1)


@pytest.mark.slow
def test_simulate_design_file_runs_the_saved_design(tmp_path: Path) -> None:
    """`simulate d.npz` of a paper-penalty design runs that design (no re-solve at the
    library's default penalty): its metrics are those of a fresh paper-penalty solve at the
    file's γ, not those of the auto penalty; run.json records penalty "paper"; the
    controller's feedback is the saved design's."""
    design = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--penalty", "paper", "--quiet",
                 "--out", str(design)]) == 0
    out = tmp_path / "r"
    assert main(["simulate", str(design), "--reference", "sin:1:5", "--t-final", "1",
                 "--x0-offset", "0.1,0,0,0", "--no-animation", "--out", str(out),
                 "--quiet"]) == 0
    saved = fp.HinfDesign.load(design)
    robot = fp.load_robot("spong_1dof")
    rec = json.loads((out / "run.json").read_text())
    assert rec["controller"]["penalty"] == "paper"
    assert "penalty" not in rec["experiment"]["controller"]  # no default stands in for it

    def run(penalty: str) -> dict[str, float]:
        ctrl = fp.HinfTrackingController(
            robot, fp.Sinusoid(1.0, 5.0), gamma=saved.gamma, degree=3, penalty=penalty,
            operating_point=robot.equilibrium([0.0]))
        x0 = ctrl.desired(0.0)[0] + np.array([0.1, 0.0, 0.0, 0.0])
        return fp.simulate(robot, ctrl, 1.0, x0=x0).metrics

    paper, auto = run("paper"), run("auto")
    for k in ("e_l2", "du_l2", "u_linf"):
        assert rec["metrics"][k] == pytest.approx(paper[k], rel=1e-9), k
    assert abs(auto["e_l2"] - paper["e_l2"]) > 1e-3 * paper["e_l2"]  # the two are told apart
    ctrl = fp.HinfTrackingController(robot, fp.Sinusoid(1.0, 5.0),
                                     design=load_design(design, robot))
    x = np.array([0.05, -0.1, 0.02, 0.3])
    np.testing.assert_array_equal(ctrl.designs[0].feedback(x), saved.feedback(x))


@pytest.mark.slow
def test_cli_design_and_the_library_share_the_default_penalty(tmp_path: Path) -> None:
    """`fjr-pin design` without --penalty solves the library's default (auto) penalty:
    the same Q = CᵀC and R as `HinfTrackingController`'s default design at that point."""
    path = tmp_path / "d.npz"
    assert main(["design", "spong_1dof", "--degree", "1", "--q", "0.3", "--quiet",
                 "--out", str(path)]) == 0
    d = fp.HinfDesign.load(path)
    robot = fp.load_robot("spong_1dof")
    lib = fp.HinfTrackingController(robot, Constant(0.3), degree=1,
                                    operating_point=robot.equilibrium([0.3])).designs[0]
    assert d.metadata["penalty"]["name"] == "auto"
    C, C_lib = (np.asarray(x.h.homogeneous(1), dtype=float) for x in (d, lib))
    np.testing.assert_allclose(C @ C.T, C_lib @ C_lib.T, rtol=1e-12)
    np.testing.assert_allclose(d.R, lib.R, rtol=1e-12)
    assert not np.allclose(C @ C.T, np.eye(4))  # not the unit weights of the paper
    assert d.gamma == pytest.approx(lib.gamma, rel=1e-12)
