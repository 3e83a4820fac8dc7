"""The design file format is a record type the solver produces: no registry, one direction.

:mod:`fjr_pin.hinf.designfile` reads and writes :class:`DesignRecord`; the solver's
:class:`HinfDesign` is a record, and :mod:`fjr_pin.hinf.designio` (the robot-aware layer)
sits above both.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.hinf import designfile, designio
from fjr_pin.hinf.designfile import DesignRecord, read_record, write_record

PKG = Path(fp.__file__).parent


def _imports(module: Path) -> set[str]:
    """Every module named in an import of ``module`` (function-level imports too)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_the_file_format_does_not_know_the_solver():
    """designfile imports neither hji nor designio (at any depth of the file), and
    designio keeps no class registry: the dependency points designfile <- hji <- designio."""
    assert not {"fjr_pin.hinf.hji", "fjr_pin.hinf.designio"} & _imports(
        PKG / "hinf" / "designfile.py")
    assert "fjr_pin.hinf.designfile" in _imports(PKG / "hinf" / "hji.py")
    assert "fjr_pin.hinf.designio" not in _imports(PKG / "hinf" / "hji.py")
    assert not hasattr(designio, "register_design_class")
    assert issubclass(fp.HinfDesign, DesignRecord)


def _design() -> fp.HinfDesign:
    robot = fp.load_robot("spong_1dof")
    x0, u0 = robot.equilibrium([0.2])
    return fp.solve_hji(fp.HinfProblem(robot.taylor(x0, u0, 2), 20.0), degree=2)


def test_a_record_read_back_is_a_plain_record_and_builds_the_same_design(tmp_path):
    """write_record / read_record round trip exactly; read_record gives a DesignRecord
    (not an HinfDesign), and HinfDesign.from_record of it evaluates the same feedback."""
    design = _design()
    path = write_record(design, tmp_path / "d.npz")
    record = read_record(path)
    assert type(record) is DesignRecord
    for f in dataclasses.fields(DesignRecord):
        a, b = getattr(design, f.name), getattr(record, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        elif isinstance(a, fp.Polynomial):
            for ca, cb in zip(a.coeffs, b.coeffs, strict=True):
                np.testing.assert_array_equal(ca, cb)
    again = fp.HinfDesign.from_record(record)
    x = np.array([[0.01, -0.02, 0.005, 0.03], [0.0, 0.1, -0.1, 0.0]])
    np.testing.assert_array_equal(again.feedback(x), design.feedback(x))
    assert fp.HinfDesign.load(path).gamma == design.gamma == 20.0
    assert max(record.coefficient_residuals().values()) < designfile.HJI_TOLERANCE


def test_a_record_with_an_edited_coefficient_is_refused_by_the_format_alone(tmp_path):
    """The format's own checks (no solver involved): a V₃ coefficient scaled by 2 fails
    the degree-3 HJI residual, naming the member."""
    design = _design()
    v = design.V
    coeffs = list(v.coeffs)
    coeffs[3] = 2.0 * coeffs[3]
    forged = dataclasses.replace(design, V=fp.Polynomial(v.n_vars, v.shape, tuple(coeffs)))
    path = write_record(forged, tmp_path / "forged.npz")
    with pytest.raises(fp.exceptions.DesignFileError, match=r"member 'V_3' is not the one"):
        read_record(path)
