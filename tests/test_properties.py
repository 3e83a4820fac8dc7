"""Property-based tests (hypothesis): polynomial algebra, dynamics invariants, HJI.

Complements tests/test_polynomials.py (which has the product rules, evaluation against
direct sums and substitution against evaluation) with composition and chain rules, and
adds invariants of the flexible-joint dynamics and of the HJI solution on random
instances.  Sizes are small and example counts low so the module runs in well under a
minute.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import fjr_pin as fp
from fjr_pin.hinf.polynomials import Polynomial

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def random_poly(rng: np.random.Generator, n: int, shape: tuple[int, ...], degree: int,
                low: int = 0) -> Polynomial:
    """Standard-normal coefficients in degrees ``low..degree`` (zeros below)."""
    cs = []
    for k in range(degree + 1):
        size = (math.comb(n + k - 1, k), *shape)
        cs.append(rng.standard_normal(size) if k >= low else np.zeros(size))
    return Polynomial(n, shape, tuple(cs))


def assert_same_poly(p: Polynomial, q: Polynomial, tol: float = 1e-10) -> None:
    assert p.shape == q.shape
    for k in range(max(p.degree, q.degree) + 1):
        a = p.homogeneous(k) if k <= p.degree else 0.0
        b = q.homogeneous(k) if k <= q.degree else 0.0
        np.testing.assert_allclose(a, b, rtol=tol, atol=tol)


# ------------------------------------------------------------------ polynomial algebra


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 3), n2=st.integers(1, 3), n3=st.integers(1, 3),
       degree=st.integers(0, 3), seed=seeds)
def test_substitute_linear_composes(n, n2, n3, degree, seed):
    """(p∘U)∘V = p∘(UV): substituting twice equals substituting the product."""
    rng = np.random.default_rng(seed)
    p = random_poly(rng, n, (2,), degree)
    U = rng.standard_normal((n, n2))
    V = rng.standard_normal((n2, n3))
    assert_same_poly(p.substitute_linear(U).substitute_linear(V), p.substitute_linear(U @ V))


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 3), n2=st.integers(1, 3), degree=st.integers(0, 3), seed=seeds)
def test_chain_rule_of_a_linear_substitution(n, n2, degree, seed):
    """∂(p∘U)/∂y (y) = ∂p/∂x (U y) · U, at a random point."""
    rng = np.random.default_rng(seed)
    p = random_poly(rng, n, (), degree)
    U = rng.standard_normal((n, n2))
    y = rng.uniform(-1, 1, n2)
    np.testing.assert_allclose(p.substitute_linear(U).jacobian()(y),
                               p.jacobian()(U @ y) @ U, rtol=1e-10, atol=1e-10)


@settings(max_examples=20, deadline=None)
@given(n=st.integers(1, 3), degree=st.integers(0, 4), seed=seeds)
def test_hessian_is_symmetric(n, degree, seed):
    """The jacobian of the gradient of a scalar polynomial is symmetric, coefficient-wise."""
    rng = np.random.default_rng(seed)
    H = random_poly(rng, n, (), degree).jacobian().jacobian()
    for k in range(H.degree + 1):
        c = H.homogeneous(k)
        np.testing.assert_allclose(c, np.swapaxes(c, -1, -2), rtol=1e-12, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(n=st.integers(1, 3), da=st.integers(0, 3), db=st.integers(0, 3), seed=seeds)
def test_jacobian_of_a_product_agrees_with_sympy(n, da, db, seed):
    """jacobian(a·b) evaluated at a point equals sympy's diff of the product of the two
    sympy expressions (an oracle that shares no code with the library)."""
    rng = np.random.default_rng(seed)
    a, b = random_poly(rng, n, (), da), random_poly(rng, n, (), db)
    syms = sp.symbols(f"x0:{n}")
    expr = sp.expand(a.to_sympy(syms) * b.to_sympy(syms))
    x = rng.uniform(-1, 1, n)
    subs = dict(zip(syms, x, strict=True))
    want = np.array([float(sp.diff(expr, s).subs(subs)) for s in syms])
    np.testing.assert_allclose(a.times(b).jacobian()(x), want, rtol=1e-9, atol=1e-9)
    assert float(expr.subs(subs)) == pytest.approx(float(a.times(b)(x)), rel=1e-10, abs=1e-10)


# ------------------------------------------------------------------ dynamics invariants

chain = st.builds(
    lambda n, seed: (n, seed), st.integers(1, 3), seeds
)


def random_chain(n: int, rng: np.random.Generator, **kw) -> fp.FlexibleJointRobot:
    return fp.FlexibleJointRobot.planar_chain(
        n,
        stiffness=rng.uniform(20.0, 200.0, n),
        motor_inertia=rng.uniform(0.05, 1.0, n),
        link_length=list(rng.uniform(0.3, 1.0, n)),
        link_mass=list(rng.uniform(0.5, 2.0, n)),
        **kw,
    )


@settings(max_examples=8, deadline=None)
@given(spec=chain)
def test_unforced_undamped_robot_conserves_energy(spec):
    """With u = w = 0 and D_l = D_m = 0, E(x(t)) = E(x(0)) to the integrator's tolerance
    (DOP853, rtol 1e-10) over 0.5 s from a random state."""
    n, seed = spec
    rng = np.random.default_rng(seed)
    robot = random_chain(n, rng)
    x0 = rng.uniform(-1, 1, 4 * n)
    u0 = np.zeros(n)
    sol = solve_ivp(lambda t, x: robot.dynamics(x, u0), (0.0, 0.5), x0, method="DOP853",
                    rtol=1e-10, atol=1e-12, dense_output=False, t_eval=np.linspace(0, 0.5, 6))
    assert sol.success
    E = np.array([robot.energy(x) for x in sol.y.T])
    scale = max(abs(E[0]), 1.0)
    assert np.max(np.abs(E - E[0])) < 1e-7 * scale


@settings(max_examples=15, deadline=None)
@given(spec=chain)
def test_mdot_minus_2c_is_skew_symmetric(spec):
    """Ṁ(q, q̇) − 2C(q, q̇) is skew-symmetric, with C from pinocchio.computeCoriolisMatrix
    and Ṁ the central difference of M(q + εq̇) (ε = 1e-6)."""
    n, seed = spec
    rng = np.random.default_rng(seed)
    robot = random_chain(n, rng)
    q, v = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    eps = 1e-6
    Mdot = (robot.mass_matrix(q + eps * v) - robot.mass_matrix(q - eps * v)) / (2 * eps)
    C = np.array(pin.computeCoriolisMatrix(robot.model, robot.model.createData(), q, v))
    N = Mdot - 2 * C
    scale = max(float(np.max(np.abs(Mdot))), float(np.max(np.abs(C))), 1.0)
    assert np.max(np.abs(N + N.T)) < 1e-7 * scale
    # and C q̇ is the Coriolis part of the RNEA (a check that C is the right matrix)
    np.testing.assert_allclose(C @ v, robot.nonlinear_effects(q, v) - robot.gravity_torque(q),
                               rtol=1e-10, atol=1e-10)


@settings(max_examples=10, deadline=None)
@given(spec=chain, pseed=seeds)
def test_perturbed_by_zero_is_the_same_plant(spec, pseed):
    """perturbed(relative=0) has bit-identical dynamics at random states and inputs."""
    n, seed = spec
    rng = np.random.default_rng(seed)
    robot = random_chain(n, rng, motor_damping=0.1, link_damping=0.2)
    plant = robot.perturbed(0.0, seed=pseed)
    X = rng.uniform(-2, 2, (5, 4 * n))
    U = rng.uniform(-5, 5, (5, n))
    np.testing.assert_array_equal(plant.dynamics(X, U), robot.dynamics(X, U))
    assert plant.model_hash() == robot.model_hash()


# ------------------------------------------------------------------ HJI


def random_stable_system(rng: np.random.Generator, n: int, degree: int) -> fp.PolynomialSystem:
    """ẋ = A x + f_{2..d}(x) + B_u u + G_w(x) w with A Hurwitz (spectral abscissa −0.5),
    random higher-order drift, constant B_u (m = 1) and state-dependent G_w (p = 1)."""
    M = rng.standard_normal((n, n))
    A = M - (np.max(np.linalg.eigvals(M).real) + 0.5) * np.eye(n)
    f = random_poly(rng, n, (n,), degree, low=2)
    f = Polynomial(n, (n,), (np.zeros((1, n)), A.T.copy(), *f.coeffs[2:]))
    bu = rng.standard_normal((1, n, 1))
    g_u = Polynomial(n, (n, 1), (bu, *[np.zeros((math.comb(n + k - 1, k), n, 1))
                                        for k in range(1, degree)]))
    gw = random_poly(rng, n, (n, 1), degree - 1)
    names = tuple(f"x{i}" for i in range(n))
    return fp.PolynomialSystem(f, g_u, gw, names)


@settings(max_examples=10, deadline=None)
@given(n=st.integers(2, 4), seed=seeds)
def test_degree_two_solves_the_game_riccati_equation(n, seed):
    """Aᵀ P + P A + P(γ⁻² B_w B_wᵀ − B_u R⁻¹ B_uᵀ) P + Q = 0 to 1e-10 (relative), and
    A_cl = A + (γ⁻² B_w B_wᵀ − B_u B_uᵀ) P is Hurwitz."""
    rng = np.random.default_rng(seed)
    sys_ = random_stable_system(rng, n, 2)
    gamma = 2.0 * fp.optimal_gamma(sys_)
    design = fp.solve_hji(fp.HinfProblem(sys_, gamma), 1)
    A, Bu, Bw, P = sys_.A, sys_.B_u, sys_.B_w, design.P
    S = Bw @ Bw.T / gamma**2 - Bu @ Bu.T
    res = A.T @ P + P @ A + P @ S @ P + np.eye(n)
    scale = np.linalg.norm(A.T @ P) + np.linalg.norm(P @ S @ P) + 1.0
    assert np.linalg.norm(res) <= 1e-10 * scale
    assert np.max(np.linalg.eigvals(A + S @ P).real) < 0


@settings(max_examples=8, deadline=None)
@given(n=st.integers(2, 3), degree=st.integers(2, 3), seed=seeds)
def test_hji_residual_vanishes_at_order_degree_plus_two(n, degree, seed):
    """On a random stable polynomial system of degree d, the design of degree d leaves an
    HJI residual 𝓗(V)(s·x) = O(s^{d+2}): its log-log slope is d + 2."""
    rng = np.random.default_rng(seed)
    sys_ = random_stable_system(rng, n, degree)
    gamma = 2.0 * fp.optimal_gamma(sys_)
    design = fp.solve_hji(fp.HinfProblem(sys_, gamma), degree)
    # max over 16 directions: along a single direction the degree-(d+2) part of the
    # residual may nearly vanish, and the next order then shows in the slope
    X = rng.standard_normal((16, n))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    # small enough to be asymptotic: at s = 0.01 … 0.04 a system whose degree-(d+3) residual
    # coefficient is 20× its degree-(d+2) one gave slope 4.31 for d = 2 (hypothesis seed
    # 251218); here 4.09, and over 240 seeded systems the slope is within 0.09 of d + 2
    # (a design of degree d − 1 gives d + 1, so the check still fails on a wrong order)
    s = np.array([0.0025, 0.005, 0.01])
    r = np.array([np.max(np.abs(design.hji_residual(si * X))) for si in s])
    assert np.all(r > 0)
    slope = np.polyfit(np.log(s), np.log(r), 1)[0]
    assert abs(slope - (degree + 2)) < 0.3, (slope, r)
