"""HJI designs on stiff drives: solved to their own residual, or refused for the true reason.

Oracles: the HJI residual of the finished design along a random line, which must vanish
to order d + 2 in the deviation s (V of degree d + 1 solves the truncated equation through degree
d + 1), and the zero-order-hold check of the linear loop.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.hinf.hji import SOLVE_TOLERANCE, HinfProblem, solve_hji
from fjr_pin.robot.model import FlexibleJointRobot


def residual_slope(design, rng) -> float:
    """Log-log slope of |H(V)(s δx)| for s from 3e-3 to 3e-2 (above round-off)."""
    dx = rng.standard_normal(design.n_states)
    dx /= np.linalg.norm(dx)
    S = np.logspace(np.log10(3e-3), np.log10(3e-2), 5)
    res = np.array([abs(float(design.hji_residual(s * dx))) for s in S])
    return float(np.polyfit(np.log(S), np.log(res), 1)[0])


@pytest.mark.slow
def test_stiff_ur5_solves_at_degree_5_at_the_zero_and_a_random_pose():
    """UR5, k = 5e4, J = 0.5, γ = 2γ*, degree 5, at q = 0 and at a random equilibrium: every
    degree 3..6 of V meets the solver tolerance and the HJI residual vanishes to order
    (at least) 7 = d + 2: its log-log slope is ≥ 6.7 (a wrong V_k of degree ≤ 6 would leave
    a term of order ≤ 6)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = FlexibleJointRobot.from_example_robot_data("ur5", stiffness=5e4,
                                                         motor_inertia=0.5)
    rng = np.random.default_rng(0)
    for q in (np.zeros(6), rng.uniform(-1.5, 1.5, 6)):
        x0, u0 = ur5.equilibrium(q)
        sys_ = ur5.taylor(x0, u0, 5)
        gamma = 2 * HinfProblem(sys_, np.inf).gamma_star
        design = solve_hji(HinfProblem(sys_, gamma), degree=5, progress=False)
        assert set(design.metadata["hji_residuals"]) == {3, 4, 5, 6}
        assert max(design.metadata["hji_residuals"].values()) <= SOLVE_TOLERANCE
        slope = residual_slope(design, rng)
        assert slope >= 7 - 0.3, f"q = {q}: residual order {slope:.2f}"


def test_three_link_chain_with_k_over_j_1e9_solves_at_degree_3():
    """A 3-link planar chain with k = 1e6, J = 1e-3 (k/J = 1e9 s⁻²), at a bent equilibrium:
    the degree-3 design meets the solver tolerance and its residual vanishes to order 5
    (slope ≥ 4.7)."""
    chain = FlexibleJointRobot.planar_chain(3, stiffness=1e6, motor_inertia=1e-3)
    x0, u0 = chain.equilibrium([0.3, -0.5, 0.4])
    sys_ = chain.taylor(x0, u0, 3)
    gamma = 2 * HinfProblem(sys_, np.inf).gamma_star
    design = solve_hji(HinfProblem(sys_, gamma), degree=3, progress=False)
    assert max(design.metadata["hji_residuals"].values()) <= SOLVE_TOLERANCE
    slope = residual_slope(design, np.random.default_rng(1))
    assert slope >= 5 - 0.3, f"residual order {slope:.2f}"


@pytest.mark.slow
def test_unsampleable_stiff_ur5_is_refused_by_the_sampling_check_first(monkeypatch):
    """UR5 with k = 1e5, J = 1e-3 (motor mode 1e4 rad/s) at the default 1 ms period: the
    tracking controller refuses it with SamplingError naming the period, before any
    degree above 2 is solved (solve_hji is never called)."""
    import fjr_pin.control.hinf_design as design_mod

    def no_solve(*args, **kwargs):
        raise AssertionError("solve_hji ran before the sampling check")

    monkeypatch.setattr(design_mod, "solve_hji", no_solve)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = FlexibleJointRobot.from_example_robot_data("ur5", stiffness=1e5,
                                                         motor_inertia=1e-3)
    with pytest.raises(fp.SamplingError) as info:
        fp.HinfTrackingController(ur5, fp.Sinusoid(0.2, 1.0), degree=3, progress=False,
                                  schedule="fixed")
    msg = str(info.value)
    assert msg.startswith("the nonlinear H∞ (d=3) design is unstable at control_period = "
                          "0.001 s (zero-order hold)")
    assert "a shorter control_period" in msg
    assert info.value.period == 0.001


@pytest.mark.slow
def test_where_the_schur_solve_loses_accuracy_refinement_restores_it(monkeypatch):
    """The same stiff UR5 with the sampling checks switched off: its degree-4 Schur solve
    leaves a relative residual of about 2e-7 (the change of variables of a closed loop
    whose eigenvalues span 1e-2..1e4 rad/s loses digits); iterative refinement brings both
    degrees below the tolerance, and the finished design's own coefficient residuals agree."""
    import fjr_pin.control.hinf as ctrl_mod
    import fjr_pin.control.hinf_design as design_mod

    monkeypatch.setattr(design_mod, "check_riccati_sampling", lambda *args: None)
    monkeypatch.setattr(ctrl_mod, "check_designs", lambda *args, **kwargs: [])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = FlexibleJointRobot.from_example_robot_data("ur5", stiffness=1e5,
                                                         motor_inertia=1e-3)
    ctrl = fp.HinfTrackingController(ur5, fp.Sinusoid(0.2, 1.0), degree=3, progress=False,
                                     schedule="fixed")
    design = ctrl.designs[0]
    assert design.metadata["hji_solves"][4] == "refined"
    assert max(design.metadata["hji_residuals"].values()) <= SOLVE_TOLERANCE
    res = design.coefficient_residuals()
    assert max(res["V_3"], res["V_4"]) <= SOLVE_TOLERANCE
