"""γ* and the Riccati solution at realistic (stiff) scales, against an independent oracle.

The oracle is written here, not taken from the library: a geometric bisection on whether
scipy's *balanced* extended-pencil CARE (``solve_continuous_are`` with
``R_ext = blkdiag(R, −γ²I)``, a QZ method, not the library's Hamiltonian Schur route)
returns an X that is

* positive semidefinite after the diagonal congruence X → SXS, S = diag(X_ii)^{-1/2}
  (a scale-free test),
* a solution: normwise residual of the same congruence ≤ 1e-8,
* stabilising: every eigenvalue of A + (γ⁻²B_wB_wᵀ − B_uR⁻¹B_uᵀ)X has Re λ < −1e-8·|λ|.

Cases: the flexible Panda and UR5 of example-robot-data with harmonic-drive stiffness,
the 3-link chain of the issue and 2-link chains with k/J from 1e2 to 1e9 s⁻².
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from fjr_pin.exceptions import GammaError
from fjr_pin.hinf.riccati import game_riccati, gamma_star, hinf_norm
from fjr_pin.robot.model import FlexibleJointRobot


def scipy_solvable(A, B_u, B_w, Q, R, gamma):
    """Independent solvability test on scipy's balanced CARE (see the module docstring)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if math.isinf(gamma):
                X = sla.solve_continuous_are(A, B_u, Q, R, balanced=True)
            else:
                p = B_w.shape[1]
                X = sla.solve_continuous_are(
                    A, np.hstack([B_u, B_w]), Q, sla.block_diag(R, -(gamma**2) * np.eye(p)),
                    balanced=True,
                )
        except (np.linalg.LinAlgError, ValueError):
            return None
    if not np.isfinite(X).all():
        return None
    X = 0.5 * (X + X.T)
    dg = np.sqrt(np.abs(np.diag(X)))
    if np.any(dg == 0):
        return None
    S2 = np.outer(1 / dg, 1 / dg)
    if np.linalg.eigvalsh(S2 * X)[0] < -1e-8:
        return None
    W = -B_u @ np.linalg.solve(R, B_u.T)
    if math.isfinite(gamma):
        W = W + B_w @ B_w.T / gamma**2
    res = A.T @ X + X @ A + X @ W @ X + Q
    den = (2 * np.linalg.norm(S2 * (A.T @ X)) + np.linalg.norm(S2 * (X @ W @ X))
           + np.linalg.norm(S2 * Q))
    if np.linalg.norm(S2 * res) / den > 1e-8:
        return None
    ev = np.linalg.eigvals(A + W @ X)
    if not np.all(ev.real < -1e-8 * np.abs(ev)):
        return None
    return X


def oracle_gamma_star(A, B_u, B_w, Q, R, rtol=1e-8):
    hi = 1.0
    while scipy_solvable(A, B_u, B_w, Q, R, hi) is None:
        hi *= 2.0
    lo = hi / 2.0
    while scipy_solvable(A, B_u, B_w, Q, R, lo) is not None:
        lo /= 2.0
    while hi / lo - 1.0 > rtol:
        mid = math.sqrt(hi * lo)
        if scipy_solvable(A, B_u, B_w, Q, R, mid) is not None:
            hi = mid
        else:
            lo = mid
    return hi


def linearisation(robot):
    x0, u0 = robot.equilibrium(np.zeros(robot.n_joints))
    lin = robot.linearize(x0, u0)
    A, B_u, B_w = (np.asarray(M, dtype=float) for M in (lin.A, lin.B_u, lin.B_w))
    return A, B_u, B_w, np.eye(A.shape[0]), np.eye(B_u.shape[1])


CASES = {
    "panda k=1e5 J=0.3": lambda: FlexibleJointRobot.from_example_robot_data(
        "panda", stiffness=1e5, motor_inertia=0.3),
    "ur5 k=1e5 J=1e-3": lambda: FlexibleJointRobot.from_example_robot_data(
        "ur5", stiffness=1e5, motor_inertia=1e-3),
    "chain3 k=[1e6,2e5,5e4] J=[1,0.1,1e-3]": lambda: FlexibleJointRobot.planar_chain(
        3, stiffness=[1e6, 2e5, 5e4], motor_inertia=[1.0, 0.1, 1e-3]),
    "chain2 k/J=1e2": lambda: FlexibleJointRobot.planar_chain(2, stiffness=1e2, motor_inertia=1.0),
    "chain2 k/J=1e5": lambda: FlexibleJointRobot.planar_chain(2, stiffness=1e3, motor_inertia=1e-2),
    "chain2 k/J=1e9": lambda: FlexibleJointRobot.planar_chain(2, stiffness=1e6, motor_inertia=1e-3),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    return request.param, linearisation(CASES[request.param]())


def test_gamma_star_matches_independent_scipy_bisection(case):
    """γ* equals the independent bisection on scipy's balanced CARE to relative 1e-6, from
    soft (k/J = 1e2) to harmonic-drive stiff (k/J = 1e9) arms."""
    name, (A, B_u, B_w, Q, R) = case
    expected = oracle_gamma_star(A, B_u, B_w, Q, R)
    assert gamma_star(A, B_u, B_w, Q, R) == pytest.approx(expected, rel=1e-6), name


def test_lqr_succeeds_where_scipy_does_and_agrees(case):
    """γ = ∞ (LQR) has a solution wherever scipy's balanced solver has one, and the two
    agree after the scale-free congruence SXS (relative 1e-6)."""
    name, (A, B_u, B_w, Q, R) = case
    X = scipy_solvable(A, B_u, B_w, Q, R, math.inf)
    assert X is not None, name
    P = game_riccati(A, B_u, B_w, Q, R, math.inf).P
    S2 = np.outer(1 / np.sqrt(np.diag(X)), 1 / np.sqrt(np.diag(X)))
    np.testing.assert_allclose(S2 * P, S2 * X, atol=1e-6)


def test_solution_is_verified_by_the_closed_loop_norm(case):
    """At γ = 1.05γ* the central controller's H∞ norm ν lies in [γ*, γ) (no stabilising
    feedback beats γ*); a frequency sweep written here finds no larger σ̄ and attains ν at
    the reported peak frequency."""
    name, (A, B_u, B_w, Q, R) = case
    gs = gamma_star(A, B_u, B_w, Q, R)
    gamma = 1.05 * gs
    sol = game_riccati(A, B_u, B_w, Q, R, gamma)
    nu = sol.closed_loop_hinf_norm
    assert gs * (1 - 1e-6) <= nu < gamma, name
    K = np.linalg.solve(R, B_u.T @ sol.P)
    Au = A - B_u @ K
    Lq = np.linalg.cholesky(Q)
    Cz = np.vstack([Lq.T, np.linalg.cholesky(R).T @ K])

    def sigma(w):
        return np.linalg.norm(Cz @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - Au, B_w), 2)

    ws = np.concatenate([np.geomspace(1e-3, 1e6, 300), np.abs(np.linalg.eigvals(Au).imag)])
    sweep = max(sigma(w) for w in ws)
    assert sweep <= nu * (1 + 1e-6), name
    assert sigma(sol.peak_frequency) == pytest.approx(nu, rel=1e-6), name


def test_gamma_star_is_invariant_under_a_change_of_units():
    """Expressing the stiff chain's states in other units (x → S x, S = diag(10^k), k from
    −3 to 3) leaves γ* unchanged (to 1e-6): the test is relative to the spectrum, not to
    ‖H‖₁."""
    A, B_u, B_w, Q, R = linearisation(CASES["chain3 k=[1e6,2e5,5e4] J=[1,0.1,1e-3]"]())
    n = A.shape[0]
    s = 10.0 ** np.resize(np.arange(-3, 4), n).astype(float)
    As, Bus, Bws = s[:, None] * A / s[None, :], s[:, None] * B_u, s[:, None] * B_w
    Qs = Q / np.outer(s, s)
    assert gamma_star(As, Bus, Bws, Qs, R) == pytest.approx(
        gamma_star(A, B_u, B_w, Q, R), rel=1e-6)


def test_gamma_below_gamma_star_refused_on_stiff_ur5():
    """Just below γ* the stiff UR5 design is refused with GammaError carrying γ*."""
    A, B_u, B_w, Q, R = linearisation(CASES["ur5 k=1e5 J=1e-3"]())
    gs = gamma_star(A, B_u, B_w, Q, R)
    with pytest.raises(GammaError) as info:
        game_riccati(A, B_u, B_w, Q, R, gs * (1 - 1e-4))
    assert info.value.gamma_star == pytest.approx(gs, rel=1e-9)


def test_hinf_norm_closed_form():
    """ν of a lightly damped oscillator 1/(s² + 2ζω s + ω²) is 1/(2ζω²√(1−ζ²)) at
    ω√(1−2ζ²), for ω from 1 to 1e4 rad/s and ζ = 1e-3."""
    for om in (1.0, 1e2, 1e4):
        z = 1e-3
        A = np.array([[0.0, 1.0], [-(om**2), -2 * z * om]])
        nu, wp = hinf_norm(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
        assert nu == pytest.approx(1 / (2 * z * om**2 * math.sqrt(1 - z**2)), rel=1e-9)
        assert wp == pytest.approx(om * math.sqrt(1 - 2 * z**2), rel=1e-6)
