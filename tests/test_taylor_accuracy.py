"""The accuracy policy of the robot Taylor expansions: estimates, refusal and capping.

Oracle: the 1-DOF arm (M = 1, g(q) = 9.8 sin q, k = 100, J = 1, no damping) has the exact
link acceleration q̈ = K(θ − q) − 9.8 sin q, so the δq^m coefficient of the q̈ row is
−9.8 sin^{(m)}(q0)/m!, computed here with sympy in 30-digit arithmetic.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.hinf.polynomials import basis
from fjr_pin.robot import taylor as taylor_mod
from fjr_pin.robot.taylor import DEFAULT_RHO, TaylorAccuracyWarning, robot_taylor


def true_abs_errors(sys_, q0, degree):
    """|computed − exact| of the δq^m coefficient of q̈, m = 2..degree."""
    q = sp.Symbol("q")
    bas = basis(4)
    out = {}
    for m in range(2, degree + 1):
        exact = float(sp.diff(-9.8 * sp.sin(q), q, m).subs(q, sp.Float(q0, 30))) / math.factorial(m)
        got = sys_.f.homogeneous(m)[bas.index_of([[m, 0, 0, 0]])[0], 1]
        out[m] = abs(got - exact)
    return out


@pytest.mark.parametrize("q0", [0.0, 0.7, 2.0])
def test_error_estimate_bounds_the_true_error(spong, q0):
    """Up to degree 12, each degree's estimate (relative to the size S of the dynamics on
    the region |δx| ≤ ρ) is at least ρ^m |true error| / S̄, with S̄ ≥ S the bound
    2ρ(2K + 1) + 9.8(e^ρ − 1) of the q̈ deviation on that region; and the true errors are
    at round-off (≤ 1e-14 relative to 9.8/m!)."""
    x0 = np.array([q0, 0.0, q0, 0.0])
    sys_ = robot_taylor(spong, x0, np.zeros(1), 12)
    est = sys_.metadata["relative_error"]
    rho, K = DEFAULT_RHO, 100.0
    bound = 2 * rho * (2 * K + 1) + 9.8 * math.expm1(rho)
    for m, e in true_abs_errors(sys_, q0, 12).items():
        assert est[m] >= rho**m * e / bound, f"degree {m}: estimate {est[m]:.2e}"
        assert e <= 1e-14 * 9.8 / math.factorial(m) + 1e-300, f"degree {m}: error {e:.2e}"


def test_an_inaccurate_degree_is_refused_with_the_reason(spong, monkeypatch):
    """With a tolerance below round-off every degree ≥ 2 is inaccurate: DegreeError names
    the degree, the tolerance, the design region, the estimates and the degree to ask for."""
    monkeypatch.setattr(taylor_mod, "MAX_RELATIVE_ERROR", 1e-30)
    x0 = np.array([2.0, 0.0, 2.0, 0.0])
    with pytest.raises(fp.DegreeError) as info:
        spong.taylor(x0, np.zeros(1), 4)
    msg = str(info.value)
    assert msg.startswith(
        "the degree-4 Taylor expansion of 'spong_1dof' is not accurate to "
        "`max_relative_error` = 1e-30 on its design region (±0.15 about the expansion "
        "point): the estimated errors by degree, relative to the size of the dynamics "
        "there, are 2: ")
    assert msg.endswith(
        "; the highest degree within tolerance is 1. Ask for `degree` <= 1 (try "
        "`fp.robot.taylor.robot_taylor(..., on_inaccurate='cap')`)")


def test_the_refusal_speaks_the_command_line_on_the_command_line(spong, monkeypatch):
    """The CLI's wording of the same refusal names `--degree` and no Python keyword."""
    from fjr_pin.cli.main import cli_words

    monkeypatch.setattr(taylor_mod, "MAX_RELATIVE_ERROR", 1e-30)
    with pytest.raises(fp.DegreeError) as info:
        spong.taylor(np.array([2.0, 0.0, 2.0, 0.0]), np.zeros(1), 4)
    text = cli_words(info.value, "simulate")
    assert text.endswith("the highest degree within tolerance is 1. Ask for `--degree` <= 1")
    assert "on_inaccurate" not in text and "fp." not in text
    toml = cli_words(info.value, "run")
    assert toml.endswith("Ask for `degree` <= 1 in [controller]")
    assert "on_inaccurate" not in toml


def test_capped_expansion_keeps_its_promise(spong):
    """on_inaccurate='cap' warns and returns the highest degree whose summed estimates are
    within the tolerance (chosen between the estimates of degree 2 and 2 + 3)."""
    x0 = np.array([2.0, 0.0, 2.0, 0.0])
    est = robot_taylor(spong, x0, np.zeros(1), 6).metadata["relative_error"]
    tol = est[2] + 0.5 * est[3]
    with pytest.warns(TaylorAccuracyWarning, match="returning degree 2"):
        sys_ = robot_taylor(spong, x0, np.zeros(1), 6, on_inaccurate="cap",
                            max_relative_error=tol)
    assert sys_.degree == 2 and sys_.metadata["requested_degree"] == 6
    assert sys_.g_w.degree == 1 and sys_.metadata["achievable_degree"] == 2


def test_accurate_degree_passes_silently(yang_fu):
    """The 2-DOF arm at degree 5 raises nothing and records estimates at round-off."""
    x0, u0 = yang_fu.equilibrium([0.3, -0.4])
    with warnings.catch_warnings():
        warnings.simplefilter("error", TaylorAccuracyWarning)
        sys_ = yang_fu.taylor(x0, u0, 5)
    est = sys_.metadata["relative_error"]
    assert set(est) == {1, 2, 3, 4, 5} and max(est.values()) < 1e-10
    assert sys_.metadata["achievable_degree"] == 5


@pytest.mark.parametrize("kw,match", [
    ({"on_inaccurate": "ignore"}, "`on_inaccurate` must be 'raise' or 'cap', got 'ignore'"),
    ({"max_relative_error": 0.0}, "`max_relative_error` must be > 0, got 0.0"),
    ({"method": "fit"}, "`method` must be 'jets' or 'chebyshev', got 'fit'"),
    ({"rho": -1.0}, r"`rho` must be a finite number > 0 \[rad\], got -1.0"),
])
def test_bad_policy_arguments(spong, kw, match):
    with pytest.raises(fp.ParameterError, match=match):
        robot_taylor(spong, np.zeros(4), np.zeros(1), 3, **kw)


def test_zero_odd_degree_below_the_first_resolved_one_is_judged_against_the_constant():
    """relative_errors (the Chebyshev fit's per-degree rule, kept for that method's
    diagnostics): a degree zero by symmetry is judged against the resolved constant term."""
    from fjr_pin.robot.taylor import relative_errors

    sizes = [5.82, 3.4e-13, 25.5]
    errors = [8.7e-9, 2.0e-7, 1.6e-5]
    rel = relative_errors(sizes, errors)
    assert rel[1] == pytest.approx(2.0e-7 / 5.82)
    assert rel[2] == pytest.approx(1.6e-5 / 25.5)
    assert relative_errors([1e-20, 3.4e-13, 25.5], [1e-18, 2.0e-7, 1.6e-5])[1] > 1e3


def test_planar_chain_degree_3_design_at_the_symmetric_point():
    """The 7-joint planar chain at q = 0 (odd terms of M⁻¹ zero by symmetry) expands to
    degree 3 within the default tolerance."""
    chain = fp.FlexibleJointRobot.planar_chain(7, stiffness=100.0, motor_inertia=0.1)
    sys_ = robot_taylor(chain, np.zeros(28), np.zeros(7), 3)
    assert sys_.degree == 3


CATALOGUE = ["spong_1dof", "yang_fu_2dof", "ur3", "ur5", "ur10", "panda", "kinova",
             "xarm7", "z1", "double_pendulum"]


@pytest.mark.slow
@pytest.mark.parametrize("name", CATALOGUE)
def test_no_catalogue_robot_is_refused_at_the_poses_people_use(name):
    """Every catalogue robot, at its zero pose and at a random state, degrees 1..6 (the
    highest one, which covers the others' directions, for 6-7 joints), k/J from 1e2 to 1e9:
    the summed estimates stay below the default tolerance 1e-3 (by a wide margin)."""
    from fjr_pin.robot.catalog import load_robot
    from fjr_pin.robot.taylor import MAX_RELATIVE_ERROR, jet_coefficients, region_errors

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = load_robot(name, stiffness=100.0, motor_inertia=0.5)
    n = base.n_joints
    rng = np.random.default_rng(len(name))
    poses = [(np.zeros(n), np.zeros(n)), (rng.uniform(-1.5, 1.5, n), rng.uniform(-1, 1, n))]
    degrees = range(1, 7) if n <= 2 else (3, 6)
    worst = 0.0
    for q0, v0 in poses:
        tau_c = rng.uniform(-10, 10, n)  # K (θ0 − q0) − D_l v0 of a random state
        for d in degrees:
            # the coefficients do not depend on K and J; the estimates do
            parts, errs = jet_coefficients(base, q0, v0, tau_c, d)
            for kj in (1e2, 1e5, 1e9):
                robot = base.with_parameters(stiffness=kj * 0.5, motor_inertia=0.5)
                est = region_errors(parts, errs, robot, v0, DEFAULT_RHO, d)
                total = sum(est.values())
                worst = max(worst, total)
                assert total <= MAX_RELATIVE_ERROR, f"{name} k/J={kj:g} d={d}: {est}"
    print(f"\n{name}: largest summed estimate {worst:.1e}")


def test_the_panda_of_the_command_line_defaults_is_not_refused():
    """The Panda with k = 500, J = 0.5 at its zero pose, degree 3 (the expansion behind
    `fjr-pin simulate panda --stiffness 500 --motor-inertia 0.5`), is accepted: its
    degree-2 part is nearly zero by symmetry, which the fit's per-degree rule refused."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        panda = fp.FlexibleJointRobot.from_example_robot_data("panda", stiffness=500.0,
                                                              motor_inertia=0.5)
    x0, u0 = panda.equilibrium(np.zeros(7))
    sys_ = panda.taylor(x0, u0, 3)
    assert sys_.degree == 3 and max(sys_.metadata["relative_error"].values()) < 1e-10


@pytest.mark.slow
def test_the_command_line_panda_simulation_runs(tmp_path, capsys):
    """`fjr-pin simulate panda --stiffness 500 --motor-inertia 0.5 --reference sin:0.2:1`
    (here 0.05 s of it) runs to completion and writes its result folder: the expansion is
    no longer refused (about 8 s, half of it the design, a third the plots)."""
    from fjr_pin.cli import main

    out = tmp_path / "panda"
    rc = main(["simulate", "panda", "--stiffness", "500", "--motor-inertia", "0.5",
               "--reference", "sin:0.2:1", "--t-final", "0.05", "--quiet", "--no-animation",
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "error" not in err
    assert (out / "COMPLETE.json").is_file() and (out / "result.npz").is_file()
