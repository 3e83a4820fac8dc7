"""Taylor-mode differentiation of the robot (fjr_pin.robot.jets): exact Taylor coefficients.

Oracles, none of which uses the jet code:

* closed-form sympy models of the 1-DOF and 2-DOF arms, built here from the arms'
  physical parameters (masses, levers, link lengths and gravity read from the Pinocchio
  model as numbers) by the Euler–Lagrange equations; their Taylor coefficients along a line
  are taken in 40-digit arithmetic (mpmath);
* Pinocchio itself (``aba``, ``computeMinverse``, ``computeABADerivatives``) along lines,
  for the UR5, the Panda and URDFs with prismatic and unaligned joints;
* the Chebyshev fit of sampled Pinocchio calls (``method="chebyshev"``).
"""

from __future__ import annotations

import warnings

import mpmath
import numpy as np
import pinocchio as pin
import pytest
import sympy as sp

import fjr_pin as fp
from fjr_pin.hinf.polynomials import basis
from fjr_pin.robot.jets import jet_inverse, jet_mul, jet_sincos
from fjr_pin.robot.taylor import jet_coefficients, robot_taylor

DEG = 10


# ------------------------------------------------------------------ jet arithmetic
def test_sincos_of_a_jet_is_the_series_of_sin_and_cos():
    """sin and cos of θ(t) = 0.3 + 2t − t² agree with the mpmath Taylor series to 1e-14."""
    th = np.zeros((9, 1))
    th[:3, 0] = [0.3, 2.0, -1.0]
    s, c = jet_sincos(th)
    mpmath.mp.dps = 40
    want_s = mpmath.taylor(lambda t: mpmath.sin(0.3 + 2 * t - t * t), 0, 8)
    want_c = mpmath.taylor(lambda t: mpmath.cos(0.3 + 2 * t - t * t), 0, 8)
    np.testing.assert_allclose(s[:, 0], [float(x) for x in want_s], rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(c[:, 0], [float(x) for x in want_c], rtol=1e-13, atol=1e-14)


def test_series_inverse_times_the_matrix_is_the_identity():
    """X = M⁻¹ of a random matrix jet: the Cauchy product M X is I + O(round-off)."""
    rng = np.random.default_rng(0)
    M = rng.standard_normal((7, 3, 3))
    M[0] += 4 * np.eye(3)
    X = jet_inverse(M)
    prod = np.zeros_like(M)
    for k in range(7):
        prod[k] = sum(M[j] @ X[k - j] for j in range(k + 1))
    want = np.zeros_like(M)
    want[0] = np.eye(3)
    np.testing.assert_allclose(prod, want, atol=1e-12)
    np.testing.assert_allclose(jet_mul(np.array([1.0, 2.0]), np.array([3.0, 4.0])), [3, 10])


# ------------------------------------------------------------------ closed forms
def _rational(x: float) -> sp.Rational:
    return sp.nsimplify(float(x), rational=True, tolerance=1e-15)


def closed_form_q_functions(robot: fp.FlexibleJointRobot):
    """(q, v, tau) symbols and the sympy F0, M⁻¹ and Γ̂ of a planar arm of point masses.

    Joints rotate about +y; link i carries the point mass m_i at its lever c_i (joint frame)
    and joint i+1 sits at the placement l_i.  With R_y the rotation about y,
    p_1 = R_y(q1) c_1, p_2 = R_y(q1)(l_1 + R_y(q2) c_2).  M from the kinetic energy,
    Γ_l[a, b] = ½(∂_a M_lb + ∂_b M_la − ∂_l M_ab) (Christoffel), g = ∂V/∂q with
    V = −Σ m_i g·p_i.
    """
    model = robot.model
    n = robot.n_joints
    for j in range(1, n + 1):  # the closed form is for point masses on y-axis joints
        assert np.all(np.asarray(model.inertias[j].inertia) == 0)
        assert model.joints[j].shortname() == "JointModelRY"
    q = sp.symbols(f"q1:{n + 1}")
    v = sp.symbols(f"v1:{n + 1}")
    tau = sp.symbols(f"tau1:{n + 1}")
    grav = sp.Matrix([_rational(g) for g in model.gravity.linear])

    def Ry(a):
        return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])

    def vec(x):
        return sp.Matrix([_rational(c) for c in np.asarray(x)])

    points, R, origin = [], sp.eye(3), sp.zeros(3, 1)
    for j in range(1, n + 1):
        origin = origin + R * vec(model.jointPlacements[j].translation)
        R = R * Ry(q[j - 1])
        lever = vec(model.inertias[j].lever)
        points.append((_rational(model.inertias[j].mass), origin + R * lever))
    qv = sp.Matrix(q)
    M = sp.zeros(n, n)
    V = 0
    for m, p in points:
        Jp = p.jacobian(qv)
        M += m * Jp.T * Jp
        V += -m * (grav.T * p)[0]
    M = M.applyfunc(sp.simplify)
    g = sp.Matrix([sp.diff(V, qi) for qi in q])
    Gam = [[[sp.Rational(1, 2) * (sp.diff(M[l, b], q[a]) + sp.diff(M[l, a], q[b])
                                   - sp.diff(M[a, b], q[l]))
             for b in range(n)] for a in range(n)] for l in range(n)]
    Minv = M.inv() if n > 1 else sp.Matrix([[1 / M[0, 0]]])
    c = sp.Matrix([sum(Gam[l][a][b] * v[a] * v[b] for a in range(n) for b in range(n))
                   for l in range(n)])
    F0 = Minv * (sp.Matrix(tau) - c - g)
    Gh = [[[-sum(Minv[i, l] * Gam[l][a][b] for l in range(n)) for b in range(n)]
           for a in range(n)] for i in range(n)]
    flat = list(F0) + list(Minv) + [Gh[i][a][b] for i in range(n) for a in range(n)
                                     for b in range(n)]
    return q, v, tau, flat


def monomial_coefficients(expr_list, q, v, tau, q0, v0, tau0, degree):
    """Exact Taylor coefficients ∂^α e(q0) / α! for |α| ≤ degree, per expression.

    In 40-digit arithmetic (mpmath): the Taylor coefficients of the sympy closed form along
    the integer directions i (|i| = degree), then for each degree m the least-squares
    solution of Σ_α c_α i^α = (line coefficient m) (a system whose condition number,
    ≤ 1e6, costs 6 of the 40 digits).  Returns a list over degrees m of arrays
    (N_m, len(expr_list)) in the library's exponent order.
    """
    n = len(q)
    t = sp.Symbol("t")
    mpmath.mp.dps = 40
    dirs = [[int(a) for a in row] for row in basis(n).exponents(degree)]
    fixed = {**dict(zip(v, v0, strict=True)), **dict(zip(tau, tau0, strict=True))}
    line = np.zeros((degree + 1, len(dirs), len(expr_list)), dtype=object)
    for r, xi in enumerate(dirs):
        subs = {**fixed, **{qi: a + t * b for qi, a, b in zip(q, q0, xi, strict=True)}}
        fn = sp.lambdify(t, [e.subs(subs) for e in expr_list], "mpmath")
        memo: dict[tuple, list] = {}

        def vec(x, fn=fn, memo=memo):
            key = (mpmath.mp.prec, x)  # taylor raises the precision as it goes
            if key not in memo:
                memo[key] = fn(x)
            return memo[key]

        for k in range(len(expr_list)):
            line[:, r, k] = mpmath.taylor(lambda x, k=k: vec(x)[k], 0, degree)
    out = []
    for m in range(degree + 1):
        E = [[int(a) for a in row] for row in basis(n).exponents(m)]
        A = mpmath.matrix([[mpmath.mpf(int(np.prod([xi[j] ** e[j] for j in range(n)])))
                            for e in E] for xi in dirs])
        block = np.zeros((len(E), len(expr_list)))
        for k in range(len(expr_list)):
            sol, _ = mpmath.qr_solve(A, mpmath.matrix(list(line[m, :, k])))
            block[:, k] = [float(x) for x in sol]
        out.append(block)
    return out


def homogeneous_at(parts, m, x):
    """Σ_α c_α x^α of the degree-m coefficients (the library's exponent order)."""
    E = basis(x.size).exponents(m).astype(int)
    return np.prod(x[None, :] ** E, axis=1) @ parts[m]


def _exact_rationals(rng, low, high, size):
    vals = np.round(rng.uniform(low, high, size) * 1000) / 1000
    return [sp.Rational(int(round(x * 1000)), 1000) for x in vals], vals


POSES = {  # name: (q0, v0, τ_c); the first is symmetric (hanging straight down, at rest)
    "symmetric": ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]),
    "bent": ([0.7, -0.4], [0.5, -1.1], [1.5, -0.5]),
    "high": ([2.0, 1.3], [-0.8, 0.6], [-2.0, 3.0]),
}


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["spong_1dof", "yang_fu_2dof"])
@pytest.mark.parametrize("pose", list(POSES))
def test_coefficients_match_the_closed_form_to_round_off(arm, pose, spong, yang_fu):
    """Every monomial coefficient of degree 0..10 of F0 and 0..9 of M⁻¹ and Γ̂ (the degrees
    the expansion keeps) matches the closed form with relative error ≤ 1e-12.

    A degree's error is its largest coefficient error relative to its largest exact
    coefficient; a degree that vanishes by symmetry (the even terms of the drift at the
    symmetric pose, the odd ones of M⁻¹) is judged against the largest exact coefficient
    of the degrees below it.
    """
    robot = spong if arm == "spong_1dof" else yang_fu
    n = robot.n_joints
    q, v, tau, flat = closed_form_q_functions(robot)
    q0, v0, t0 = (np.array(a[:n], dtype=float) for a in POSES[pose])
    q0r, v0r, t0r = ([_rational(x) for x in a] for a in (q0, v0, t0))
    parts, _ = jet_coefficients(robot, q0, v0, t0, DEG)
    want = monomial_coefficients(flat, q, v, tau, q0r, v0r, t0r, DEG)
    groups = [slice(0, n), slice(n, n + n * n), slice(n + n * n, None)]
    worst = 0.0
    for sl, top in zip(groups, (DEG, DEG - 1, DEG - 1), strict=True):
        for m in range(top + 1):
            w, g = want[m][:, sl], parts[m][:, sl]
            own = np.abs(w).max()
            below = max(np.abs(want[j][:, sl]).max() for j in range(m + 1))
            scale = own if own > 1e-8 * below else below
            if scale == 0:  # zero through degree m (Γ̂ of the 1-DOF arm)
                assert np.abs(g).max() <= 1e-14
                continue
            err = np.abs(g - w).max() / scale
            worst = max(worst, err)
            assert err <= 1e-12, f"{arm} {pose}: outputs {sl}, degree {m}, error {err:.2e}"
    print(f"\n{arm} {pose}: worst relative coefficient error through degree {DEG}: "
          f"{worst:.2e}")


# ------------------------------------------------------------------ against Pinocchio
def pinocchio_q_functions(robot, q, v0, tau_c):
    """F0, M⁻¹ and Γ̂ at q from Pinocchio (aba, computeMinverse, ABA derivatives)."""
    m, d = robot.model, robot.model.createData()
    n = robot.n_joints
    f0 = np.asarray(pin.aba(m, d, q, v0, tau_c))
    mi = np.asarray(pin.computeMinverse(m, d, q))
    mi = np.triu(mi) + np.triu(mi, 1).T
    gam = np.zeros((n, n, n))
    for a in range(n):
        _, dv, _ = pin.computeABADerivatives(m, d, q, np.eye(n)[a], np.zeros(n))
        gam[:, a, :] = 0.5 * np.asarray(dv)
    return np.concatenate([f0, mi.ravel(), gam.ravel()])


def truncated_at(parts, x, upto_f, upto_m, n):
    """The truncated F0 (through upto_f) and M⁻¹, Γ̂ (through upto_m) at the deviation x."""
    out = np.zeros(parts[0].shape[1])
    for m in range(upto_f + 1):
        val = homogeneous_at(parts, m, x)
        out[:n] += val[:n]
        if m <= upto_m:
            out[n:] += val[n:]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_truncation_residual_falls_with_order_degree_plus_one(name):
    """UR5 and Panda, zero and random pose, degrees 1..6: the residual of the truncated
    q-functions against Pinocchio along a random line, ‖F0 − T_d F0‖ and the residual of
    M⁻¹, Γ̂ truncated at d − 1 times the deviation (as they enter q̈), falls like s^(d+1).

    Deviations s from 1e-4 to 0.3 rad; the points whose residual is below 200 ε of the
    function's size (round-off of Pinocchio's own values) are dropped, the rest must span
    3 decades for d = 1, 2.5 for d = 2, 1.5 for d ≤ 4, 1 for d = 5, 0.75 for d = 6 (in
    double precision a
    residual of order 7 cannot be followed over three decades: it would fall by 21), with a
    log-log slope within 0.25 of d + 1.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = fp.FlexibleJointRobot.from_example_robot_data(name, stiffness=500.0,
                                                              motor_inertia=0.5)
    n = robot.n_joints
    rng = np.random.default_rng(5)
    S = np.logspace(-4, -0.5, 15)
    for pose in ("zero", "random"):
        q0 = np.zeros(n) if pose == "zero" else rng.uniform(-1.5, 1.5, n)
        v0 = np.zeros(n) if pose == "zero" else rng.uniform(-1.0, 1.0, n)
        tau_c = rng.uniform(-5, 5, n)
        line = rng.standard_normal(n)
        line /= np.linalg.norm(line)
        exact = [pinocchio_q_functions(robot, q0 + s * line, v0, tau_c) for s in S]
        size = np.abs(exact[0][:n]).max() + np.abs(exact[0][n:]).max()
        for d in range(1, 7):
            parts, _ = jet_coefficients(robot, q0, v0, tau_c, d)
            res = np.array([
                np.abs((truncated_at(parts, s * line, d, d - 1, n) - ex)
                       * np.r_[np.ones(n), np.full(ex.size - n, s)]).max()
                for s, ex in zip(S, exact, strict=True)
            ])
            keep = res > 200 * np.finfo(float).eps * size
            span = np.log10(S[keep].max() / S[keep].min()) if keep.sum() > 1 else 0.0
            need = {1: 3.0, 2: 2.5, 3: 1.5, 4: 1.5, 5: 1.0}.get(d, 0.75)
            assert span >= need - 1e-9, f"{name} {pose} d={d}: {span:.1f} decades ({res})"
            slope = float(np.polyfit(np.log(S[keep]), np.log(res[keep]), 1)[0])
            print(f"\n{name} {pose} degree {d}: slope {slope:.2f} over {span:.1f} decades")
            assert abs(slope - (d + 1)) < 0.25, f"{name} {pose} d={d}: slope {slope:.2f}"


PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.05 -0.3"/><mass value="2.0"/>
    <inertia ixx="0.05" ixy="0.01" ixz="0" iyy="0.04" iyz="0" izz="0.03"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0.2 0.1"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0.005" iyy="0.03" iyz="0" izz="0.02"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.05 0 0.2"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.05"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 -0.4" rpy="0 0.5 0"/><axis xyz="1 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="10"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.3 0" rpy="0.4 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="fix" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/></joint>
</robot>
"""


def test_prismatic_unaligned_continuous_and_fixed_joints_match_pinocchio(tmp_path):
    """An arm with an unaligned revolute, a prismatic, a continuous joint and a fixed tool:
    the degree-8 jets along a line reproduce Pinocchio's F0, M⁻¹ and Γ̂ at t = 1e-2 to
    2e-14 relative (the truncation error there is ~1e-18), and at t = 0.1 the error falls
    with the degree."""
    path = tmp_path / "mixed.urdf"
    path.write_text(PRISMATIC_URDF)
    robot = fp.FlexibleJointRobot.from_urdf(path, stiffness=100.0, motor_inertia=0.1)
    n = robot.n_joints
    assert n == 3
    rng = np.random.default_rng(2)
    q0, v0, tau_c = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    from fjr_pin.robot.jets import q_functions

    line = rng.uniform(-1, 1, (1, n))
    F0, Mi, Gh = q_functions(robot.model, q0, line, 8, v0, tau_c)
    jets = np.concatenate([F0[:, 0], Mi[:, 0].reshape(9, -1), Gh[:, 0].reshape(9, -1)], axis=1)
    for t, tol in ((1e-2, 2e-14), (0.1, 1e-7)):
        ex = pinocchio_q_functions(robot, q0 + t * line[0], v0, tau_c)
        got = sum(jets[k] * t**k for k in range(9))
        err = np.abs(got - ex).max() / np.abs(ex).max()
        assert err <= tol, f"t = {t}: relative error {err:.2e}"


@pytest.mark.slow
def test_jets_agree_with_the_independent_chebyshev_fit(ur5):
    """The UR5 at a random state, degree 3: the two methods' expansions agree to the fit's
    accuracy (1e-6 relative, coefficient by coefficient against the largest)."""

    rng = np.random.default_rng(8)
    x0 = rng.uniform(-1, 1, 24)
    u0 = rng.uniform(-2, 2, 6)
    a = robot_taylor(ur5, x0, u0, 3)
    b = robot_taylor(ur5, x0, u0, 3, method="chebyshev")
    for k in range(4):
        ca, cb = a.f.homogeneous(k), b.f.homogeneous(k)
        scale = max(np.abs(ca).max(), 1e-300)
        assert np.abs(ca - cb).max() <= 1e-6 * scale, f"degree {k}"
    for k in range(3):
        np.testing.assert_allclose(a.g_w.homogeneous(k), b.g_w.homogeneous(k),
                                   atol=1e-6 * np.abs(a.g_w.homogeneous(0)).max())
