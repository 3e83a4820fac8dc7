r"""Taylor-mode differentiation of the rigid-body algorithms: exact Taylor coefficients in q.

A *jet* of degree ``d`` is the truncated power series :math:`a(t) = \sum_{k=0}^{d} a_k t^k`,
stored as an array whose first axis holds ``a_0 .. a_d`` (the other axes are the value's
shape, broadcast as in numpy).  Arithmetic on jets is the arithmetic of the series modulo
:math:`t^{d+1}`:

* product (Cauchy): :math:`(ab)_k = \sum_{j=0}^{k} a_j b_{k-j}` (:func:`jet_mul`,
  :func:`jet_cross`, :func:`jet_matmul`);
* sine and cosine by their recurrences: from :math:`s' = c\,\theta'`, :math:`c' = -s\,\theta'`,

  .. math:: k s_k = \sum_{j=1}^{k} j\,\theta_j c_{k-j}, \qquad
            k c_k = -\sum_{j=1}^{k} j\,\theta_j s_{k-j}

  (:func:`jet_sincos`);
* the inverse of a matrix series: :math:`X_0 = M_0^{-1}`,
  :math:`X_k = -X_0 \sum_{j=1}^{k} M_j X_{k-j}` (:func:`jet_inverse`).

Every coefficient is then exact up to round-off, at every degree: no sampling, no step size.

:func:`rnea_jets` runs the recursive Newton–Euler algorithm of a Pinocchio model on the
line :math:`q(t) = q_0 + t\,\xi` for a batch of directions ξ and a batch of
(velocity, acceleration, gravity) *entries*.  Along each direction the joint transforms are
jets (the joint angle enters through sin and cos, the prismatic offset linearly); the
velocities and accelerations of the entries are constants.  RNEA is linear in the
acceleration and in gravity and quadratic in the velocity, so a few entries give
everything :mod:`fjr_pin.robot.taylor` needs (:func:`q_functions`):

* :math:`M(q)` from the entries :math:`(v, a, g) = (0, e_j, 0)`,
* the velocity quadratic form :math:`\Gamma(q)[a, b]` (with :math:`C(q, v)v = \Gamma(q)[v, v]`)
  by polarisation of the entries :math:`(e_a, 0, 0)` and :math:`(e_a + e_b, 0, 0)`,
* :math:`b(q) = C(q, v_0)v_0 + g(q)` from :math:`(v_0, 0, g)`,

and then :math:`M^{-1}(q)` (series inverse), :math:`F_0 = M^{-1}(\tau_c - b)` and
:math:`\hat\Gamma = -M^{-1}\Gamma`.  The joints are those Pinocchio builds for serial arms
from a URDF: revolute (``RX``, ``RY``, ``RZ``, unaligned), continuous (turned into revolute
on loading) and prismatic (``PX``, ``PY``, ``PZ``, unaligned); fixed joints are merged into
their parent body by Pinocchio's URDF parser.  Frames and conventions are Pinocchio's:
spatial motions ``(linear, angular)`` in the body frame, the joint placement
:math:`{}^{\lambda(i)}M_i = \mathrm{placement}_i \cdot M_J(q_i)`, the root acceleration
:math:`-g`.

Why numpy and not an AD library: the algorithm needs only products, sin and cos of
univariate series, vectorised over directions and entries; in numpy that is a few hundred
array operations, with no new dependency and no tracing or compilation time (the
expansion must not be slower than the Chebyshev fit it replaces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import UnsupportedJointError

__all__ = [
    "JointGeometry",
    "chain_geometry",
    "drift_jets",
    "jet_cross",
    "jet_inverse",
    "jet_matmul",
    "jet_mul",
    "jet_sincos",
    "matrix_jets",
    "q_functions",
    "rnea_jets",
]


# ------------------------------------------------------------------ jet arithmetic
def jet_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    r"""Cauchy product of two jets (first axis: degree), broadcasting the other axes.

    :math:`(ab)_k = \sum_{j=0}^{k} a_j b_{k-j}`, truncated at the common degree.
    """
    D = a.shape[0]
    out = np.zeros((D, *np.broadcast_shapes(a.shape[1:], b.shape[1:])))
    for j in range(D):
        out[j:] += a[j] * b[: D - j]
    return out


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis (length 3), broadcasting the others."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def jet_cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of two 3-vector jets (last axis 3): the Cauchy product of ``a × b``."""
    D = a.shape[0]
    out = np.zeros((D, *np.broadcast_shapes(a.shape[1:], b.shape[1:])))
    for j in range(D):
        out[j:] += _cross(a[j][None], b[: D - j])
    return out


def jet_matmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cauchy product of two matrix jets: ``(AB)_k = Σ_j A_j @ B_{k−j}`` (numpy ``@`` rules)."""
    D = a.shape[0]
    first = a[0] @ b[0]
    out = np.zeros((D, *first.shape))
    for j in range(D):
        out[j:] += a[j][None] @ b[: D - j]
    return out


def jet_sincos(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    r"""Sine and cosine of a jet, by recurrences.

    From :math:`s' = c\theta'` and :math:`c' = -s\theta'`:

    :math:`s_0 = \sin\theta_0`, :math:`c_0 = \cos\theta_0`,
    :math:`k s_k = \sum_{j=1}^k j\theta_j c_{k-j}`, :math:`k c_k = -\sum_{j=1}^k j\theta_j s_{k-j}`.
    """
    D = theta.shape[0]
    s = np.zeros_like(theta)
    c = np.zeros_like(theta)
    s[0], c[0] = np.sin(theta[0]), np.cos(theta[0])
    jt = np.arange(D).reshape((D,) + (1,) * (theta.ndim - 1)) * theta  # j θ_j
    for k in range(1, D):
        s[k] = np.sum(jt[1 : k + 1] * c[k - 1 :: -1][:k], axis=0) / k
        c[k] = -np.sum(jt[1 : k + 1] * s[k - 1 :: -1][:k], axis=0) / k
    return s, c


def jet_inverse(m: FloatArray) -> FloatArray:
    r"""Inverse of a jet of square matrices ``(D, ..., n, n)``.

    :math:`X_0 = M_0^{-1}`, :math:`X_k = -X_0\sum_{j=1}^{k} M_j X_{k-j}` (from
    :math:`\sum_j M_j X_{k-j} = 0` for :math:`k \ge 1`).
    """
    D = m.shape[0]
    x = np.zeros_like(m)
    x[0] = np.linalg.inv(m[0])
    for k in range(1, D):
        acc = m[1] @ x[k - 1]
        for j in range(2, k + 1):
            acc += m[j] @ x[k - j]
        x[k] = -(x[0] @ acc)
    return x


# ------------------------------------------------------------------ the kinematic tree
@dataclass(frozen=True)
class JointGeometry:
    """One 1-DOF joint of a Pinocchio model, as :func:`rnea_jets` uses it.

    Attributes
    ----------
    parent : int
        Index of the parent joint (0: the fixed base).
    index : int
        Index of the joint's coordinate in ``q`` and ``v``.
    rotation, translation : ndarray
        The joint placement in the parent joint's frame (3 × 3 and 3,).
    axis : ndarray
        Unit axis (3,) in the joint frame.
    revolute : bool
        Revolute (rotation about ``axis``) or prismatic (translation along it).
    mass : float
        Mass of the body carried by the joint [kg] (fixed children merged).
    lever : ndarray
        Centre of mass in the joint frame [m] (3,).
    inertia : ndarray
        Rotational inertia about the centre of mass [kg·m²] (3 × 3).
    armature : float
        Rotor inertia added to ``M``'s diagonal [kg·m²].
    """

    parent: int
    index: int
    rotation: FloatArray
    translation: FloatArray
    axis: FloatArray
    revolute: bool
    mass: float
    lever: FloatArray
    inertia: FloatArray
    armature: float


_REVOLUTE_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC_AXES = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}


def chain_geometry(model: pin.Model) -> list[JointGeometry]:
    """The joints of ``model`` (``nq = nv``, 1-DOF revolute or prismatic), in tree order.

    The joint axis is read from the motion subspace ``S`` of the joint
    (``(0, u)`` for a revolute, ``(u, 0)`` for a prismatic joint), and the joint
    transform is checked against the one assumed here at a test angle.

    Raises
    ------
    UnsupportedJointError
        For any other joint type.
    """
    out = []
    data = model.createData()
    for j in range(1, model.njoints):
        jm = model.joints[j]
        short = jm.shortname()
        name = model.names[j]
        if jm.nq != 1 or jm.nv != 1:
            raise UnsupportedJointError(
                f"joint '{name}' ({short}) has nq = {jm.nq}, nv = {jm.nv}; the Taylor "
                "expansion handles 1-DOF revolute and prismatic joints",
                joint=name, joint_type=short,
            )
        jd = jm.createData()
        jm.calc(jd, np.array([0.3]))
        S = np.asarray(jd.S, dtype=float).reshape(6)
        revolute = bool(np.linalg.norm(S[3:]) > 0.5)
        u = S[3:] if revolute else S[:3]
        # the joint transform at a test value, from the model's own forward kinematics
        q = pin.neutral(model)
        q[jm.idx_q] = 0.3
        pin.forwardKinematics(model, data, q)
        P = model.jointPlacements[j]
        got = P.inverse() * data.liMi[j]
        if revolute:
            K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            R, p = np.eye(3) + np.sin(0.3) * K + (1 - np.cos(0.3)) * K @ K, np.zeros(3)
        else:
            R, p = np.eye(3), 0.3 * u
        ok = np.allclose(got.rotation, R, atol=1e-12) and np.allclose(got.translation, p,
                                                                        atol=1e-12)
        if not ok or abs(np.linalg.norm(u) - 1) > 1e-12:
            raise UnsupportedJointError(
                f"joint '{name}' ({short}) is not a revolute or prismatic joint of a fixed "
                "axis; the Taylor expansion handles those only",
                joint=name, joint_type=short,
            )
        Y = model.inertias[j]
        out.append(JointGeometry(
            parent=int(model.parents[j]), index=int(jm.idx_v),
            rotation=np.array(P.rotation, dtype=float),
            translation=np.array(P.translation, dtype=float),
            axis=np.array(u, dtype=float), revolute=revolute, mass=float(Y.mass),
            lever=np.array(Y.lever, dtype=float), inertia=np.array(Y.inertia, dtype=float),
            armature=float(np.asarray(model.armature)[jm.idx_v]),
        ))
    return out


def _rotate(s: FloatArray, c1: FloatArray, u: FloatArray, x: FloatArray,
            sign: float) -> FloatArray:
    r"""Rodrigues rotation of a vector jet by the jet angle: ``R(θ)x`` (``sign = 1``) or ``R(θ)ᵀx``.

    :math:`R(\theta)x = x + \sin\theta\,(u\times x) + (1-\cos\theta)\,u\times(u\times x)`;
    ``s`` and ``c1 = 1 − cos`` are scalar jets broadcast against ``x``.
    """
    ux = _cross(u, x)
    return x + sign * jet_mul(s, ux) + jet_mul(c1, _cross(u, ux))


_Frame = tuple[FloatArray, FloatArray, "FloatArray | None"]


def _act_inv(jg: JointGeometry, frame: _Frame, lin: FloatArray, ang: FloatArray
             ) -> tuple[FloatArray, FloatArray]:
    r"""A parent-frame motion jet in the joint frame: :math:`{}^{\lambda}M_i^{-1}(v, \omega)`.

    :math:`v' = R^T(v - p\times\omega)`, :math:`\omega' = R^T\omega` with
    :math:`R = R_p R_J(q)`, :math:`p = p_p` (revolute) or :math:`p_p + R_p u\,q` (prismatic).
    """
    s, c1, dj = frame
    Rp, u = jg.rotation, jg.axis
    lin = lin - _cross(jg.translation, ang)
    if dj is not None:  # prismatic: translation p + R_p u q(t)
        lin = lin - jet_mul(dj, _cross(Rp @ u, ang))
    lin, ang = lin @ Rp, ang @ Rp  # R_pᵀ x for row vectors
    if jg.revolute:
        lin = _rotate(s, c1, u, lin, -1.0)
        ang = _rotate(s, c1, u, ang, -1.0)
    return lin, ang


def _inertia_times(jg: JointGeometry, lin: FloatArray, ang: FloatArray
                   ) -> tuple[FloatArray, FloatArray]:
    r"""Spatial inertia times a motion: :math:`(m(v - c\times\omega),\ I_c\omega + c\times f)`."""
    fl = jg.mass * (lin - _cross(jg.lever, ang))
    return fl, ang @ jg.inertia.T + _cross(jg.lever, fl)


def rnea_jets(joints: list[JointGeometry], q: FloatArray, v: FloatArray, a: FloatArray,
              gravity: FloatArray) -> FloatArray:
    r"""RNEA on jets of joint positions: :math:`\tau_e(q(t))` for every direction and entry.

    Parameters
    ----------
    joints : list of JointGeometry
        From :func:`chain_geometry`.
    q : (D, B, n) ndarray
        Jets of degree ``D − 1`` of the joint positions along ``B`` directions [rad or m].
    v, a : (E, n) ndarray
        Joint velocities [rad/s] and accelerations [rad/s²] of the ``E`` entries
        (constants along the lines).
    gravity : (E, 3) ndarray
        Gravity of each entry in the base frame [m/s²] (``model.gravity.linear`` or 0).

    Returns
    -------
    (D, B, E, n) ndarray
        Jets of :math:`\tau = M(q)a + C(q, v)v + g(q)` (with each entry's gravity).
    """
    D, B, n = q.shape
    E = v.shape[0]
    shape = (D, B, E, 3)
    nb = len(joints) + 1
    vel: list[tuple[FloatArray, FloatArray]] = [(np.zeros(shape), np.zeros(shape))]
    acc: list[tuple[FloatArray, FloatArray]] = [(np.zeros(shape), np.zeros(shape))]
    acc[0][0][0] = -gravity[None, :, :]
    frames: list[_Frame] = [
        (np.zeros((D, B, 1, 1)), np.zeros((D, B, 1, 1)), None)
    ]
    forces: list[tuple[FloatArray, FloatArray]] = []
    for jg in joints:
        qj = q[:, :, jg.index]
        u = jg.axis
        if jg.revolute:
            s, c = jet_sincos(qj)
            c1 = -c
            c1[0] += 1.0
            frames.append((s[:, :, None, None], c1[:, :, None, None], None))
        else:
            frames.append((np.zeros((D, B, 1, 1)), np.zeros((D, B, 1, 1)),
                           qj[:, :, None, None]))
        vp, wp = vel[jg.parent]
        ap, bp = acc[jg.parent]
        vl, wl = _act_inv(jg, frames[-1], vp, wp)
        al, bl = _act_inv(jg, frames[-1], ap, bp)
        qd = v[:, jg.index][:, None] * u  # (E, 3): S q̇ (part)
        qdd = a[:, jg.index][:, None] * u
        if jg.revolute:
            wl = wl.copy()
            wl[0] += qd
            bl = bl.copy()
            bl[0] += qdd
            # v_i × S q̇ = (v × u q̇, ω × u q̇)
            al = al + _cross(vl, qd)
            bl = bl + _cross(wl, qd)
        else:
            vl = vl.copy()
            vl[0] += qd
            al = al.copy()
            al[0] += qdd
            al = al + _cross(wl, qd)  # (ω × u q̇, 0)
        vel.append((vl, wl))
        acc.append((al, bl))
        # f = I a + v ×* (I v)
        hl, ha = _inertia_times(jg, vl, wl)
        fl, fa = _inertia_times(jg, al, bl)
        fl = fl + jet_cross(wl, hl)
        fa = fa + jet_cross(wl, ha) + jet_cross(vl, hl)
        forces.append((fl, fa))
    tau = np.zeros((D, B, E, n))
    f_acc = [(np.zeros(shape), np.zeros(shape)) for _ in range(nb)]
    for i in range(len(joints), 0, -1):
        jg = joints[i - 1]
        fl = forces[i - 1][0] + f_acc[i][0]
        fa = forces[i - 1][1] + f_acc[i][1]
        u = jg.axis
        tau[:, :, :, jg.index] = (fa if jg.revolute else fl) @ u
        if jg.armature:
            tau[0, :, :, jg.index] += jg.armature * a[:, jg.index]
        if jg.parent == 0:
            continue
        sj, c1j, dj = frames[i]
        if jg.revolute:
            fl = _rotate(sj, c1j, u, fl, 1.0)
            fa = _rotate(sj, c1j, u, fa, 1.0)
        fl, fa = fl @ jg.rotation.T, fa @ jg.rotation.T
        fa = fa + _cross(jg.translation, fl)
        if dj is not None:
            fa = fa + jet_mul(dj, _cross(jg.rotation @ u, fl))
        pl, pa = f_acc[jg.parent]
        f_acc[jg.parent] = (pl + fl, pa + fa)
    return tau


def _entries(n: int, v0: FloatArray, gravity: FloatArray, with_bias: bool,
             with_gamma: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RNEA entries ``(v, a, g)``.

    ``(v0, 0, g)`` (with ``with_bias``), ``(0, e_j, 0)``, and with ``with_gamma``
    ``(e_a, 0, 0)`` and ``(e_a + e_b, 0, 0)`` for ``a < b``.
    """
    eye = np.eye(n)
    ia, ib = np.triu_indices(n, 1)
    V, A = [np.zeros((0, n))], [np.zeros((0, n))]
    if with_bias:
        V.append(v0[None])
        A.append(np.zeros((1, n)))
    V.append(np.zeros((n, n)))
    A.append(eye)
    if with_gamma:
        V += [eye, eye[ia] + eye[ib]]
        A.append(np.zeros((n + ia.size, n)))
    Vm, Am = np.concatenate(V), np.concatenate(A)
    G = np.zeros((Vm.shape[0], 3))
    if with_bias:
        G[0] = gravity
    return Vm, Am, G


def _line(q0: FloatArray, xi: FloatArray, degree: int) -> FloatArray:
    """Jets of ``q0 + t ξ``: shape ``(degree + 1, B, n)``."""
    q = np.zeros((degree + 1, xi.shape[0], q0.size))
    q[0] = q0
    if degree >= 1:
        q[1] = xi
    return q


def _mass(tau: FloatArray, first: int, n: int) -> FloatArray:
    """M(q) jets from the RNEA entries ``(0, e_j, 0)`` starting at ``first`` (symmetrised)."""
    Mj = np.swapaxes(tau[:, :, first : first + n], -1, -2)
    return 0.5 * (Mj + np.swapaxes(Mj, -1, -2))


def drift_jets(model: pin.Model, q0: FloatArray, xi: FloatArray, degree: int,
               v0: FloatArray, tau_c: FloatArray,
               joints: list[JointGeometry] | None = None) -> FloatArray:
    r"""Jets of :math:`F_0(q) = M^{-1}(q)(\tau_c - C(q, v_0)v_0 - g(q))` along :math:`q_0 + t\xi`.

    Shape ``(degree + 1, B, n)`` [rad/s²] for the ``B`` directions ``xi`` ``(B, n)``.
    """
    geom = chain_geometry(model) if joints is None else joints
    n = q0.size
    V, A, G = _entries(n, v0, np.asarray(model.gravity.linear, dtype=float), True, False)
    tau = rnea_jets(geom, _line(q0, xi, degree), V, A, G)
    rhs = -tau[:, :, 0]
    rhs[0] += tau_c
    return jet_matmul(jet_inverse(_mass(tau, 1, n)), rhs[..., None])[..., 0]


def matrix_jets(model: pin.Model, q0: FloatArray, xi: FloatArray, degree: int,
                joints: list[JointGeometry] | None = None) -> tuple[FloatArray, FloatArray]:
    r"""Jets of :math:`M^{-1}(q)` and :math:`\hat\Gamma(q)` along :math:`q_0 + t\xi`.

    Shapes ``(degree + 1, B, n, n)`` [1/(kg·m²)] and ``(degree + 1, B, n, n, n)`` with
    :math:`\hat\Gamma_i[a, b] = -(M^{-1}\Gamma[e_a, e_b])_i` and
    :math:`\Gamma[a, b] = \tfrac12(c(a + b) - c(a) - c(b))`, :math:`c(v) = C(q, v)v`.
    """
    geom = chain_geometry(model) if joints is None else joints
    n = q0.size
    V, A, G = _entries(n, np.zeros(n), np.zeros(3), False, True)
    tau = rnea_jets(geom, _line(q0, xi, degree), V, A, G)
    D, B = tau.shape[:2]
    ia, ib = np.triu_indices(n, 1)
    cv = tau[:, :, n:]  # (D, B, n + pairs, n)
    gam = np.zeros((D, B, n, n, n))  # Γ_l[a, b] stored at [..., l, a, b]
    diag = np.moveaxis(cv[:, :, :n], 2, 3)  # (D, B, l, a) = c(e_a)_l
    gam[:, :, :, np.arange(n), np.arange(n)] = diag
    off = 0.5 * (np.moveaxis(cv[:, :, n:], 2, 3) - diag[..., ia] - diag[..., ib])
    gam[:, :, :, ia, ib] = off
    gam[:, :, :, ib, ia] = off
    Minv = jet_inverse(_mass(tau, 0, n))
    gh = -jet_matmul(Minv, gam.reshape(D, B, n, n * n)).reshape(D, B, n, n, n)
    return Minv, gh


def q_functions(model: pin.Model, q0: FloatArray, xi: FloatArray, degree: int,
                v0: FloatArray, tau_c: FloatArray,
                joints: list[JointGeometry] | None = None
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Jets of :math:`F_0`, :math:`M^{-1}` and :math:`\hat\Gamma` along :math:`q_0 + t\xi`.

    :func:`drift_jets` and :func:`matrix_jets` on the same directions ``xi`` ``(B, n)``;
    shapes ``(d+1, B, n)``, ``(d+1, B, n, n)``, ``(d+1, B, n, n, n)``.
    """
    geom = chain_geometry(model) if joints is None else joints
    F0 = drift_jets(model, q0, xi, degree, v0, tau_c, geom)
    Minv, gh = matrix_jets(model, q0, xi, degree, geom)
    return F0, Minv, gh
