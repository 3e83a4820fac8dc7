r"""Taylor expansions of the flexible-joint robot dynamics to any degree, around any point.

What is exact and what is not
=============================
With :math:`\tau_c = K(\theta_0 - q_0) - D_l \dot q_0` and
:math:`\ddot q = \mathrm{ABA}(q, v, \tau)`, the link acceleration at
:math:`x_0 + \delta x` is *exactly*

.. math::

   \ddot q = F_0(q) + M^{-1}(q)\,[K(\delta\theta - \delta q) - D_l\,\delta v + w_l]
             + 2\,\hat\Gamma(q)[v_0, \delta v] + \hat\Gamma(q)[\delta v, \delta v],

where :math:`F_0(q) = \mathrm{ABA}(q, v_0, \tau_c)` and
:math:`\hat\Gamma(q)[a, b] = -M^{-1}(q)\,\Gamma(q)[a, b]` is the (symmetric) velocity
quadratic form: ABA is affine in τ and quadratic in v.  The motor side is linear.  Only
the dependence on ``q`` needs approximation, through the functions

* :math:`F_0(q)` (``n``), from one ``pin.aba`` call,
* :math:`M^{-1}(q)` (``n × n``), from ``pin.computeMinverse``,
* :math:`\hat\Gamma(q)` (``n × n × n``), from ``pin.computeABADerivatives`` at
  :math:`v = e_a`: :math:`\partial_v\mathrm{ABA}(q, e_a, 0) = 2\hat\Gamma(q)[e_a,\cdot]`
  (analytic, since the velocity term is quadratic).

Method for the q-dependence: Taylor-mode differentiation on lattice directions
------------------------------------------------------------------------------
For a function ``F`` of ``q`` and a direction ξ, :math:`\varphi(t) = F(q_0 + t\xi)` is
analytic, and its ``m``-th Taylor coefficient is the degree-``m`` homogeneous part
:math:`p_m(\xi)`.  We

1. compute :math:`\varphi_0..\varphi_d` exactly (to round-off) by running the recursive
   Newton–Euler algorithm on truncated power series in ``t``
   (:mod:`fjr_pin.robot.jets`: Cauchy products, sin and cos by recurrence, the series
   inverse of ``M``), for all directions at once;
2. do this for the ``C(n+d−1, d)`` lattice directions ``i/‖i‖``, ``i ∈ ℕⁿ``, ``|i| = d``
   (Griewank–Utke–Walther 2000), on which homogeneous interpolation of every degree
   ``m ≤ d`` is unisolvent, and solve for the monomial coefficients of each ``p_m``
   (:func:`_lattice`; an oversampled random set where the lattice is ill conditioned).

Measured against closed-form models of the 1-DOF and 2-DOF arms
(``tests/test_taylor_jets.py``): every monomial coefficient through degree 10 within
1.4e-13 relative.  The earlier method, a Chebyshev fit of sampled Pinocchio calls
(:func:`directional_taylor_with_error`, round-off amplified like ρ⁻ᵐ: 2.7e-6 at degree 5),
remains available as ``method="chebyshev"`` as an independent check.  The degree-1 part of
the drift is the analytic Jacobian of :meth:`FlexibleJointRobot.linearize`.

Error estimate and the accuracy policy
--------------------------------------
Each expansion bounds the round-off of its coefficients (:func:`jet_coefficients`) and
judges it on the design region :math:`|\delta x_i| \le \rho` relative to the size of the
dynamics there (:func:`region_errors`), not degree by degree: a degree that vanishes by
symmetry (the degree-2 terms of an arm hanging at rest) is not judged against itself.
Estimates are in ``metadata["relative_error"]``; when they sum above
``max_relative_error`` (1e-3) the degree is refused with
:class:`~fjr_pin.exceptions.DegreeError` or, with ``on_inaccurate="cap"``, capped with a
:class:`TaylorAccuracyWarning`.  With exact coefficients this does not happen at the
tolerances people use (every catalogue robot, degrees 1–6, k/J from 1e2 to 1e9, stays
below 1e-9; the largest, 3.7e-10, is the Panda's at degree 6).

Cost: one jet RNEA pass of ``1 + n`` entries over ``C(n+d−1, d)`` directions for
:math:`F_0`, and of ``n + n(n+1)/2`` entries over ``C(n+d−2, d−1)`` directions (degree
``d − 1``) for :math:`M^{-1}` and :math:`\hat\Gamma`; 0.06 s at degree 3 of 7 joints
(``benchmarks/taylor_speed.py``).
"""

from __future__ import annotations

import math
import time
import warnings
from functools import lru_cache
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np
import pinocchio as pin
from numpy.polynomial import chebyshev as cheb
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, as_degree, as_vector
from fjr_pin.exceptions import DegreeError, ParameterError
from fjr_pin.hinf.polynomials import Polynomial, basis
from fjr_pin.hinf.systems import PolynomialSystem

if TYPE_CHECKING:
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = [
    "DEFAULT_RHO",
    "DEFAULT_SAMPLES",
    "MAX_RELATIVE_ERROR",
    "ChebyshevSampling",
    "directional_taylor",
    "directional_taylor_with_error",
    "relative_errors",
    "robot_taylor",
]


def _cheb_to_taylor(
    n_samples: int, degree: int, rho: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Chebyshev sampling on [−ρ, ρ]: nodes and the two sample-to-coefficient matrices.

    Returns the nodes, the matrix mapping samples to Taylor coefficients
    ``c_0..c_degree`` at 0 of their interpolant, shape ``(degree+1, n_samples)``, and the
    matrix mapping samples to Chebyshev coefficients, ``(n_samples, n_samples)``.
    """
    nodes = np.cos(np.pi * (np.arange(n_samples) + 0.5) / n_samples)  # on [-1, 1]
    # interpolation: samples -> Chebyshev coefficients (exact for degree S-1)
    V = cheb.chebvander(nodes, n_samples - 1)
    to_cheb: FloatArray = np.asarray(np.linalg.inv(V), dtype=float)
    # Chebyshev coefficients -> monomial coefficients in s = t / rho
    C2P = np.zeros((n_samples, n_samples))
    for j in range(n_samples):
        e = np.zeros(n_samples)
        e[j] = 1.0
        p = cheb.cheb2poly(e)
        C2P[: p.size, j] = p
    mon = C2P @ to_cheb  # (S, S): samples -> coefficients of s^m
    scale = rho ** -np.arange(degree + 1.0)
    return rho * nodes, mon[: degree + 1] * scale[:, None], to_cheb


#: Defaults of the directional fits: half-width ρ of the sampling interval [rad] and the
#: number S of Chebyshev samples per direction.
DEFAULT_RHO, DEFAULT_SAMPLES = 0.15, 14


class ChebyshevSampling(TypedDict, total=False):
    """The sampling keywords of the directional fits (defaults :data:`DEFAULT_RHO`, …).

    ``rho``: half-width of the sampling interval along each direction (in the units of the
    variables; rad for revolute joints); ``n_samples``: Chebyshev samples per direction.
    """

    rho: float
    n_samples: int


def directional_taylor(fn: Any, n: int, out_size: int, degree: int,
                       **sampling: Unpack[ChebyshevSampling]) -> list[FloatArray]:
    r"""Taylor coefficients through ``degree`` at 0 of a smooth map ``R^n → R^r``.

    Parameters
    ----------
    fn : callable
        ``fn(points)`` with ``points`` of shape ``(M, n)`` returns ``(M, out_size)``.
    n, out_size, degree : int
    **sampling
        ``rho`` and ``n_samples`` (:class:`ChebyshevSampling`).

    Returns
    -------
    list of arrays
        Entry ``m`` has shape ``(N_m, out_size)``: monomial-basis coefficients of the
        homogeneous degree-``m`` part.
    """
    return directional_taylor_with_error(fn, n, out_size, degree, **sampling)[0]


def directional_taylor_with_error(
    fn: Any, n: int, out_size: int, degree: int, *, rho: float = DEFAULT_RHO,
    n_samples: int = DEFAULT_SAMPLES,
) -> tuple[list[FloatArray], list[FloatArray]]:
    r""":func:`directional_taylor` and an estimate of the absolute error of its coefficients.

    Error model, per direction ξ and output: the samples carry an error
    :math:`\varepsilon_s = \max(|a_{S-1}|, |a_{S-2}|) + 8\,\epsilon\max_s|\varphi(t_s)|`
    (the Chebyshev tail of the interpolant, which bounds the aliased truncation error, plus
    round-off of the function values; ε the machine epsilon).  The Taylor coefficient
    :math:`c_m = T_m\cdot\varphi(t)` then errs by about :math:`\varepsilon_s\|T_m\|_2`
    (independent rounding errors; :math:`\|T_m\| \approx \rho^{-m}` times the
    Chebyshev-to-monomial growth), and the lattice interpolation multiplies that by
    :math:`|\mathrm{pinv}(\Xi_m)|` row-wise.

    Returns
    -------
    (parts, errors)
        ``errors[m]`` has shape ``(out_size,)``: the estimated largest absolute error over
        the degree-``m`` monomial coefficients of each output.
    """
    bas = basis(n)
    E = bas.exponents(degree).astype(float)  # (N_d, n) lattice i, |i| = d
    xi = E / degree
    t, to_taylor, to_cheb = _cheb_to_taylor(n_samples, degree, rho)
    pts = (t[None, :, None] * xi[:, None, :]).reshape(-1, n)
    vals = np.asarray(fn(pts), dtype=float).reshape(xi.shape[0], n_samples, out_size)
    # univariate Taylor coefficients along each direction: (d+1, N_d, out)
    coef = np.einsum("ms,dso->mdo", to_taylor, vals)
    ch = np.abs(np.einsum("js,dso->jdo", to_cheb[-2:], vals))  # last two Chebyshev coeffs
    eps_s = ch.max(axis=0) + 8.0 * np.finfo(float).eps * np.abs(vals).max(axis=1)  # (N_d, out)
    gain = np.sqrt((to_taylor**2).sum(axis=1))  # ‖T_m‖₂: independent rounding errors
    out = [coef[0].mean(axis=0, keepdims=True)]
    errs = [eps_s.max(axis=0) * gain[0]]
    mons = bas.monomials(xi, degree)
    for m in range(1, degree + 1):
        sol, *_ = np.linalg.lstsq(mons[m], coef[m], rcond=None)
        out.append(sol)
        amp = np.abs(np.linalg.pinv(mons[m]))  # (N_m, N_d)
        errs.append((amp @ (eps_s * gain[m])).max(axis=0))
    return out, errs


def _embed(c: FloatArray, n_big: int, k: int) -> FloatArray:
    """Degree-``k`` coefficients in the first variables, re-indexed for ``n_big`` variables.

    Colex order lists the monomials of the first variables first, so this is zero padding.
    """
    out = np.zeros((basis(n_big).size(k), *c.shape[1:]))
    out[: c.shape[0]] = c
    return out


#: Largest estimated relative coefficient error a Taylor degree may have (default policy).
MAX_RELATIVE_ERROR = 1e-3


def relative_errors(sizes: list[float], errors: list[float]) -> list[float]:
    r"""Relative error per degree of a polynomial.

    Computed from the size ``s_m`` (largest absolute coefficient of its degree-``m`` part)
    and the estimated absolute error ``e_m``.

    A degree is *resolved* when :math:`s_m > 10 e_m`; it is then judged against its own
    size.  Otherwise (a coefficient that is zero by symmetry, like the even terms of sin q
    at q = 0, or one drowned in noise) it is judged against the *envelope*
    :math:`s_k r^{m-k}` extrapolated from the last resolved lower degree ``k`` with the
    geometric decay ``r`` of the resolved sizes.  A polynomial with no resolved
    non-constant degree (M⁻¹ of a 1-DOF arm, which is constant) is judged against its
    largest coefficient.  An unresolved degree below every resolved non-constant one (the
    odd terms of M⁻¹(q) at a symmetric q, say) is judged against the envelope from the
    constant term :math:`s_0 r^m` when the constant is resolved.
    """
    tiny = 1e-300
    d = len(sizes) - 1
    resolved = [k for k in range(1, d + 1) if sizes[k] > 10.0 * errors[k]]
    if not resolved:
        ref = max(max(sizes), tiny)
        return [e / ref for e in errors]
    k0, k1 = resolved[0], resolved[-1]
    r = (sizes[k1] / sizes[k0]) ** (1.0 / (k1 - k0)) if k1 > k0 else 1.0
    base0 = [0] if sizes[0] > 10.0 * errors[0] else []
    out = []
    for m in range(d + 1):
        lower = [k for k in resolved if k < m] or (base0 if m > 0 else [])
        if m in resolved or m == 0 or not lower:
            env = sizes[m]
        else:
            env = sizes[lower[-1]] * r ** (m - lower[-1])
        out.append(errors[m] / max(env, tiny))
    return out


#: From this degree on (with two or more joints) the directions are an oversampled random
#: set instead of the lattice, whose interpolation is ill conditioned there (see
#: :func:`_lattice`).
RANDOM_FROM_DEGREE = 5
#: Largest number of directions whose least-squares pseudo-inverses come from a QR
#: factorisation; above, from the normal equations (well conditioned at those degrees).
QR_DIRECTIONS = 1000


def _pinvs(mons: list[FloatArray], square_last: bool) -> list[FloatArray]:
    """Pseudo-inverses of the interpolation matrices of each degree.

    The inverse for a square last matrix (the lattice's own degree), ``R⁻¹Qᵀ`` (QR) for up
    to :data:`QR_DIRECTIONS` rows, else the normal equations ``(ΞᵀΞ)⁻¹Ξᵀ`` (the lattice
    matrices below its degree have condition numbers ≤ 50 there).
    """
    out: list[FloatArray] = []
    for m, A in enumerate(mons):
        if square_last and m == len(mons) - 1:
            p = np.linalg.inv(A)
        elif A.shape[0] <= QR_DIRECTIONS:
            Q, R = np.linalg.qr(A)
            p = np.linalg.solve(R, Q.T)
        else:
            p = np.linalg.solve(A.T @ A, A.T)
        out.append(np.asarray(p, dtype=float))
    return out


@lru_cache(maxsize=16)
def _lattice(n: int, d: int) -> tuple[FloatArray, tuple[FloatArray, ...], tuple[FloatArray, ...]]:
    r"""The directions of the Taylor jets and the pseudo-inverses of their interpolation.

    The degree-``m`` Taylor coefficient along ξ is :math:`p_m(\xi) = \sum_\alpha c_\alpha
    \xi^\alpha`; with ``Ξ_m[ξ, α] = ξ^α`` of full column rank, ``c = pinv(Ξ_m) p_m(ξ)``.
    The directions are the lattice points ``i ∈ ℕⁿ``, ``|i| = d``, scaled to unit length
    (unisolvent for every degree ``m ≤ d``, Griewank–Utke–Walther 2000; condition number
    of the degree-``d`` matrix 50 for ``d = 3`` and 280 for ``d = 4`` on 7 variables, 200
    for ``d = 3`` on 16).  The lattice lies in the positive orthant and its condition number
    grows with the degree (1.7e3 for degree 5 and 1.2e4 for degree 6 of 7 variables, 4.5e4
    for degree 10 of 2), so from :data:`RANDOM_FROM_DEGREE` on (and ``n ≥ 2``) the
    directions are ``2 N_d`` random unit vectors (fixed seed), whose least-squares
    interpolation has condition numbers of a few hundred there.  Returns the directions
    and, per degree, the pseudo-inverse and its entrywise absolute value.
    """
    bas = basis(n)
    lat = bas.exponents(d).astype(float)
    if d >= RANDOM_FROM_DEGREE and n >= 2:
        rng = np.random.default_rng(1000 * n + d)
        xi = rng.standard_normal((2 * lat.shape[0], n))
        xi /= np.linalg.norm(xi, axis=1)[:, None]
        square = False
    else:
        xi = lat / np.linalg.norm(lat, axis=1)[:, None] if d >= 1 else lat  # degree 0: q0
        square = True
    pinvs = _pinvs(bas.monomials(xi, d), square)
    return xi, tuple(pinvs), tuple(np.abs(p) for p in pinvs)


def _interpolate(jets: FloatArray, d: int, n: int
                 ) -> tuple[list[FloatArray], list[FloatArray]]:
    """Monomial coefficients and round-off bounds of jets ``(d+1, B, out)`` on the degree-d lattice.

    Round-off per direction: ``64(n+1)ε max_{j≤m}|φ_j|`` (largest coefficient of degree
    ≤ m over the outputs), times ``|pinv(Ξ_m)|`` row-wise (see :func:`jet_coefficients`).
    """
    _, pinvs, apinvs = _lattice(n, d)
    eps = np.finfo(float).eps
    delta = np.maximum.accumulate(np.abs(jets).max(axis=2), axis=0) * (64.0 * (n + 1) * eps)
    parts = [jets[0, :1].copy()]
    errs = [np.full(jets.shape[2], float(delta[0].max()))]
    for m in range(1, d + 1):
        parts.append(pinvs[m] @ jets[m])
        errs.append(np.full(jets.shape[2], float((apinvs[m] @ delta[m]).max())))
    return parts, errs


def jet_coefficients(
    robot: FlexibleJointRobot, q0: FloatArray, v0: FloatArray, tau_c: FloatArray, degree: int
) -> tuple[list[FloatArray], list[FloatArray]]:
    r"""Monomial Taylor coefficients of :math:`F_0`, :math:`M^{-1}`, :math:`\hat\Gamma` at ``q0``.

    Taylor-mode differentiation (:mod:`fjr_pin.robot.jets`) along the lattice directions of
    :func:`_lattice`, then the homogeneous interpolation of each degree: :math:`F_0` through
    degree ``d`` on the degree-``d`` lattice, :math:`M^{-1}` and :math:`\hat\Gamma` (which
    multiply at least one deviation) through ``d − 1`` on the degree-``(d−1)`` lattice.

    Round-off estimate, per direction and function: the degree-``m`` coefficient errs by at
    most :math:`\delta_m = 64(n+1)\epsilon\max_{j\le m}|\varphi_j|` (ε the machine epsilon,
    :math:`\varphi_j` the largest degree-``j`` coefficient of that function along the
    direction: the products that form :math:`\varphi_m` combine lower-degree terms), and the
    interpolation multiplies it by :math:`|\mathrm{pinv}(\Xi_m)|` row-wise.

    Returns
    -------
    (parts, errors)
        As :func:`directional_taylor_with_error`: ``parts[m]`` of shape
        ``(N_m, n + n² + n³)`` (the outputs ``F0 | M⁻¹ | Γ̂`` flattened in C order; the
        degree-``d`` parts of ``M⁻¹`` and ``Γ̂`` are 0), ``errors[m]`` of shape
        ``(n + n² + n³,)``.
    """
    from fjr_pin.robot.jets import drift_jets, matrix_jets

    n = q0.size
    d = int(degree)
    geom = robot._jet_joints()
    F0 = drift_jets(robot.model, q0, _lattice(n, d)[0], d, v0, tau_c, geom)
    f_parts, f_errs = _interpolate(F0, d, n)
    dm = max(d - 1, 0)
    xi_m = _lattice(n, dm)[0] if dm >= 1 else np.zeros((1, n))
    Mi, Gh = matrix_jets(robot.model, q0, xi_m, dm, geom)
    D, B = Mi.shape[:2]
    mi_parts, mi_errs = _interpolate(Mi.reshape(D, B, n * n), dm, n)
    g_parts, g_errs = _interpolate(Gh.reshape(D, B, n**3), dm, n)
    parts, errs = [], []
    width = n * n + n**3
    for m in range(d + 1):
        if m <= dm:
            parts.append(np.concatenate([f_parts[m], mi_parts[m], g_parts[m]], axis=1))
            errs.append(np.concatenate([f_errs[m], mi_errs[m], g_errs[m]]))
        else:
            parts.append(np.concatenate([f_parts[m], np.zeros((f_parts[m].shape[0], width))],
                                        axis=1))
            errs.append(np.concatenate([f_errs[m], np.zeros(width)]))
    return parts, errs


def region_errors(
    parts: list[FloatArray], errors: list[FloatArray], robot: FlexibleJointRobot,
    v0: FloatArray, rho: float, degree: int,
) -> dict[int, float]:
    r"""Error of the truncated model on the design region, per degree, relative to its size.

    The design region is the box :math:`|\delta x_i| \le \rho` around the expansion point.
    On it a homogeneous part :math:`p_m` is bounded by :math:`\rho^m\|p_m\|_1` (the sum of
    its coefficients' magnitudes).  With the link acceleration

    .. math:: \ddot q = F_0(q) + M^{-1}(q)[K(\delta\theta - \delta q) - D_l\delta v + w_l]
              + 2\hat\Gamma(q)[v_0, \delta v] + \hat\Gamma(q)[\delta v, \delta v],

    the size of its deviation on the region is, row ``i``,

    .. math:: S_i = \sum_{m=1}^{d}\rho^m\|F_{0,m}\|_1
              + \sum_{m=0}^{d-1}\rho^{m+1}\sum_j (2K_j + D_{l,j} + 1)\|M^{-1}_{m,ij}\|_1
              + \sum_{m=0}^{d-1}\rho^{m+1}(2|v_0|_\infty + \rho)\sum_{ab}\|\hat\Gamma_{m,iab}\|_1,

    and the error of the system's degree ``k`` is the same sum restricted to its degree-``k``
    terms with the coefficients replaced by their error estimates.  The estimate of degree
    ``k`` is :math:`\max_i E_{k,i} / \max_i S_i` (relative to the size of the dynamics on the
    region, not to the degree-``k`` part, which may vanish by symmetry).  The ``M⁻¹`` block
    of :math:`G_w` is judged the same way against :math:`\sum_m \rho^m\|M^{-1}_m\|_1`.
    Degree 1 is the analytic Jacobian (error 0).
    """
    n = robot.n_joints
    d = int(degree)
    nn = n * n
    gain = 2.0 * robot.stiffness + robot.link_damping + 1.0  # (n,) per column j
    vmax = float(np.max(np.abs(v0))) if v0.size else 0.0

    def l1(m: int, sl: slice, shape: tuple[int, ...], err: bool) -> FloatArray:
        """Per output: ‖part_m‖₁ over monomials (or the error bound of it)."""
        if m < 0 or m >= len(parts):
            return np.zeros(shape)
        if err:
            e = errors[m]
            vals = (np.broadcast_to(e[sl], (parts[m].shape[0], sl.stop - sl.start))
                    if e.size > 1 else np.zeros((1, sl.stop - sl.start)))
        else:
            vals = np.abs(parts[m][:, sl])
        return np.asarray(vals.sum(axis=0), dtype=float).reshape(shape)

    sF, sM, sG = slice(0, n), slice(n, n + nn), slice(n + nn, n + nn + n**3)

    def row(k: int, err: bool) -> FloatArray:
        """Row-wise bound of the degree-k terms of q̈ on the region (without ρ^k)."""
        out = l1(k, sF, (n,), err) if k >= 1 else np.zeros(n)
        out = out + l1(k - 1, sM, (n, n), err) @ gain
        g_prev = l1(k - 1, sG, (n, nn), err).sum(axis=1)
        g_prev2 = l1(k - 2, sG, (n, nn), err).sum(axis=1)
        res: FloatArray = out + 2.0 * vmax * g_prev + g_prev2
        return res

    size = sum(rho**k * row(k, False) for k in range(1, d + 1))
    size_mi = sum(rho**m * float(l1(m, sM, (n, n), False).sum(axis=1).max())
                  for m in range(d))
    big = max(float(np.max(size)), 1e-300)
    out = {1: 0.0}
    for k in range(2, d + 1):
        acc = rho**k * float(np.max(row(k, True))) / big
        gw = rho ** (k - 1) * float(l1(k - 1, sM, (n, n), True).sum(axis=1).max()) / max(
            size_mi, 1e-300)
        out[k] = max(acc, gw)
    return out


#: The methods of :func:`robot_taylor`: Taylor-mode differentiation (exact) and the
#: Chebyshev fit of sampled Pinocchio calls (an independent check of the first).
TAYLOR_METHODS = ("jets", "chebyshev")


def _q_parts(
    robot: FlexibleJointRobot, q0: FloatArray, v0: FloatArray, tau_c: FloatArray, d: int,
    method: str, rho: float, n_samples: int,
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Monomial coefficients (and error estimates) of ``F0 | M⁻¹ | Γ̂`` by ``method``."""
    if method == "jets":
        return jet_coefficients(robot, q0, v0, tau_c, d)
    n = robot.n_joints
    model = robot.model
    data = model.createData()
    eye = np.eye(n)
    iu = np.triu_indices(n)

    def samples(dq: FloatArray) -> FloatArray:
        out = np.empty((dq.shape[0], n + n * n + n**3))
        gam = np.empty((n, n, n))
        for r in range(dq.shape[0]):
            q = q0 + dq[r]
            out[r, :n] = pin.aba(model, data, q, v0, tau_c)
            mi = np.array(pin.computeMinverse(model, data, q))
            mi[iu[1], iu[0]] = mi[iu]
            out[r, n : n + n * n] = mi.ravel()
            for a in range(n):
                _, dv, _ = pin.computeABADerivatives(model, data, q, eye[a], np.zeros(n))
                gam[:, a, :] = 0.5 * np.asarray(dv)
            out[r, n + n * n :] = gam.ravel()
        return out

    return directional_taylor_with_error(samples, n, n + n * n + n**3, d, rho=rho,
                                         n_samples=n_samples)


def taylor_accuracy(
    robot: FlexibleJointRobot, x0: ArrayLike, u0: ArrayLike, degree: int, *,
    method: str = "jets", rho: float = DEFAULT_RHO, n_samples: int = DEFAULT_SAMPLES,
) -> dict[int, float]:
    """The estimates :func:`robot_taylor` judges a degree by, without building the expansion.

    Returns ``{k: relative error of degree k on the design region}`` for ``k = 1..degree``
    (:func:`region_errors`); cheap even where the assembled expansion is large (it works
    with the ``n``-variable functions of ``q`` only).
    """
    d = as_degree(degree)
    n = robot.n_joints
    x0 = as_vector(x0, "x0", 4 * n)
    as_vector(u0, "u0", n)
    q0, v0, th0 = x0[:n], x0[n : 2 * n], x0[2 * n : 3 * n]
    tau_c = robot.stiffness * (th0 - q0) - robot.link_damping * v0
    parts, errs = _q_parts(robot, q0, v0, tau_c, d, method, rho, n_samples)
    return region_errors(parts, errs, robot, v0, rho, d)


def robot_taylor(
    robot: FlexibleJointRobot,
    x0: ArrayLike,
    u0: ArrayLike,
    degree: int,
    *,
    method: str = "jets",
    rho: float = DEFAULT_RHO,
    n_samples: int = DEFAULT_SAMPLES,
    memory_limit: int | None = None,
    max_relative_error: float | None = None,
    on_inaccurate: str = "raise",
) -> PolynomialSystem:
    r"""Taylor expansion of the deviation dynamics of ``robot`` about ``(x0, u0)``.

    Returns the :class:`PolynomialSystem`
    :math:`\delta\dot x = f(x_0+\delta x, u_0) - f(x_0, u_0) + G_u\,\delta u + G_w(x_0+\delta x)\,w`
    with the drift kept through ``degree`` and ``G_w`` through ``degree − 1``.  ``(x0, u0)``
    need not be an equilibrium.  See the module docstring for the method and its error.

    Parameters
    ----------
    method : {"jets", "chebyshev"}
        ``"jets"`` (default): Taylor-mode differentiation of the rigid-body algorithms,
        exact to round-off at every degree.  ``"chebyshev"``: the earlier fit of sampled
        Pinocchio calls (``n_samples`` Chebyshev points on ``±rho``), kept as an
        independent check.
    rho : float
        Half-width of the design region (a box in every state deviation) on which the
        accuracy is judged [rad, rad/s]; also the Chebyshev sampling half-width.
    max_relative_error : float, optional
        Largest accepted error of the truncated model on the design region, relative to
        the size of the dynamics there (:func:`region_errors`); default
        :data:`MAX_RELATIVE_ERROR` (1e-3).
    on_inaccurate : {"raise", "cap"}
        What to do when the errors of the degrees up to ``degree`` sum above
        ``max_relative_error``: raise :class:`~fjr_pin.exceptions.DegreeError`, or warn
        (:class:`TaylorAccuracyWarning`) and return the highest degree within tolerance.

    The estimates are stored in ``metadata["relative_error"]`` (system degree → estimate)
    with ``metadata["achievable_degree"]``.
    """
    if on_inaccurate not in ("raise", "cap"):
        raise ParameterError(
            f"`on_inaccurate` must be 'raise' or 'cap', got {on_inaccurate!r}"
        )
    if method not in TAYLOR_METHODS:
        raise ParameterError(f"`method` must be 'jets' or 'chebyshev', got {method!r}")
    tol = MAX_RELATIVE_ERROR if max_relative_error is None else max_relative_error
    if not (tol > 0):
        raise ParameterError(
            f"`max_relative_error` must be > 0, got {max_relative_error!r}"
        )
    if not (math.isfinite(rho) and rho > 0):
        raise ParameterError(f"`rho` must be a finite number > 0 [rad], got {rho!r}")
    as_degree(degree)
    d = int(degree)
    if method == "chebyshev" and d >= n_samples:
        raise DegreeError(
            f"`degree` = {d} is above the highest degree the Chebyshev fit resolves with "
            f"{n_samples} samples per direction ({n_samples - 1}); choose a degree <= "
            f"{n_samples - 1} or method='jets'"
        )
    n = robot.n_joints
    nx = 4 * n
    from fjr_pin._memory import check_memory
    from fjr_pin.hinf.polynomials import n_monomials

    # largest arrays: Γ̂ (n³ outputs) and M⁻¹, B₁ (n² each) embedded in 4n variables through
    # degree d − 1, the drift and G_w (≈ 5n outputs) through degree d, and the pairwise
    # products while multiplying them out
    below = sum(n_monomials(nx, k) for k in range(d))
    upto = below + n_monomials(nx, d)
    pairs = max(n_monomials(nx, a) * n_monomials(nx, d - a) for a in range(d + 1)) * n
    need = (below * (n**3 + 3 * n**2) + upto * 5 * nx + pairs) * 8 * 2 + 200 * 2**20
    check_memory(int(need), memory_limit, f"a degree-{d} Taylor expansion of a {n}-joint robot")
    x0 = as_vector(x0, "x0", nx)
    u0 = as_vector(u0, "u0", n)
    t_start = time.perf_counter()
    q0, v0, th0 = x0[:n], x0[n : 2 * n], x0[2 * n : 3 * n]
    K, J = robot.stiffness, robot.motor_inertia
    Dl, Dm = robot.link_damping, robot.motor_damping
    tau_c = K * (th0 - q0) - Dl * v0
    eye = np.eye(n)
    parts, q_err = _q_parts(robot, q0, v0, tau_c, d, method, rho, n_samples)
    t_samples = time.perf_counter() - t_start
    sys_rel = region_errors(parts, q_err, robot, v0, rho, d)
    total = 0.0
    achievable = 1
    for k in range(2, d + 1):
        total += sys_rel[k]
        if total > tol:
            break
        achievable = k
    if achievable < d:
        table = ", ".join(f"{k}: {sys_rel[k]:.1e}" for k in range(2, d + 1))
        why = (
            f"the degree-{d} Taylor expansion of '{robot.name}' is not accurate to "
            f"`max_relative_error` = {tol:g} on its design region (±{rho:g} about the "
            f"expansion point): the estimated errors by degree, relative to the size of the "
            f"dynamics there, are {table}; the highest degree within tolerance is {achievable}"
        )
        if on_inaccurate == "raise":
            raise DegreeError(
                f"{why}. Ask for `degree` <= {achievable} (try `fp.robot.taylor.robot_taylor(..., "
                "on_inaccurate='cap')`)"
            )
        warnings.warn(f"{why}; returning degree {achievable}", TaylorAccuracyWarning,
                      stacklevel=2)
    d_req, d = d, achievable
    parts = parts[: d + 1]

    def poly(sl: slice, shape: tuple[int, ...], deg: int) -> Polynomial:
        cs = tuple(
            _embed(parts[k][:, sl].reshape(-1, *shape), nx, k) if k < len(parts)
            else np.zeros((basis(nx).size(k), *shape))
            for k in range(deg + 1)
        )
        return Polynomial(nx, shape, cs)

    F0 = poly(slice(0, n), (n,), d)
    Mi = poly(slice(n, n + n * n), (n, n), max(d - 1, 0))
    Gam = poly(slice(n + n * n, None), (n, n, n), max(d - 1, 0))
    # exact constant terms from Pinocchio
    F0 = _with_constant(F0, np.asarray(pin.aba(robot.model, robot.model.createData(), q0, v0,
                                               tau_c)))
    Mi = _with_constant(Mi, robot.minverse(q0))

    sel = np.zeros((n, nx))
    sel_q, sel_v, sel_th, sel_om = (sel.copy() for _ in range(4))
    sel_q[:, :n] = eye
    sel_v[:, n : 2 * n] = eye
    sel_th[:, 2 * n : 3 * n] = eye
    sel_om[:, 3 * n :] = eye
    lin_tau = Polynomial.linear(K[:, None] * (sel_th - sel_q) - Dl[:, None] * sel_v)
    dv_poly = Polynomial.linear(sel_v)
    # link acceleration
    acc = F0 + Mi.contract(lin_tau, degree=d)
    B1 = Gam.map_output(lambda c: 2.0 * np.einsum("kiab,a->kib", c, v0))  # (n, n)
    acc = acc + B1.contract(dv_poly, degree=d)
    if d >= 2:
        dvdv = dv_poly.map_output(lambda c: c[:, :, None]).contract(
            dv_poly.map_output(lambda c: c[:, None, :]), degree=2
        )  # (n, n) polynomial δv δvᵀ
        gam_flat = Gam.truncate(d - 2).map_output(lambda c: c.reshape(c.shape[0], n, n * n))
        dvdv_flat = dvdv.map_output(lambda c: c.reshape(c.shape[0], n * n))
        acc = acc + gam_flat.contract(dvdv_flat, degree=d)
    motor = Polynomial.linear(
        (K[:, None] * (sel_q - sel_th) - Dm[:, None] * sel_om) / J[:, None]
    )
    f = _stack([Polynomial.linear(sel_v), acc, Polynomial.linear(sel_om), motor], d)
    # deviation dynamics: remove f(x0, u0); put the analytic Jacobian in degree 1
    lin = robot.linearize(x0, u0)
    cs = list(f.coeffs)
    cs[0] = np.zeros_like(cs[0])
    cs[1] = np.asarray(lin.A).T.copy()
    f = Polynomial(nx, (nx,), tuple(cs))
    G_u = Polynomial.constant(nx, robot.input_matrix()).truncate(d - 1)
    zero_nn = Polynomial.zeros(nx, (n, n), d - 1)
    Jinv = Polynomial.constant(nx, np.diag(1.0 / J)).truncate(d - 1)
    top = _hstack([zero_nn, zero_nn], d - 1)
    G_w = _stack_rows(
        [top, _hstack([Mi.truncate(d - 1), zero_nn], d - 1), top, _hstack([zero_nn, Jinv], d - 1)],
        d - 1,
    )
    names = tuple(
        [f"q{i + 1}" for i in range(n)] + [f"dq{i + 1}" for i in range(n)]
        + [f"th{i + 1}" for i in range(n)] + [f"dth{i + 1}" for i in range(n)]
    )
    label = ("Taylor-mode differentiation of RNEA on lattice directions" if method == "jets"
             else f"lattice-directional Chebyshev Taylor (rho={rho}, samples={n_samples})")
    meta: dict[str, Any] = {
        "source": "robot",
        "robot": robot.name,
        "model_hash": robot.model_hash(),
        "x0": x0.tolist(),
        "u0": u0.tolist(),
        "degree": d,
        "method": label,
        "sampling_seconds": t_samples,
        "seconds": time.perf_counter() - t_start,
        "relative_error": {k: float(sys_rel[k]) for k in range(1, d_req + 1)},
        "achievable_degree": achievable,
    }
    if d < d_req:
        meta["requested_degree"] = d_req
    return PolynomialSystem(f, G_u, G_w, names, meta)


class TaylorAccuracyWarning(UserWarning):
    """A Taylor degree was capped because its estimated error exceeded the tolerance."""


def _with_constant(p: Polynomial, value: FloatArray) -> Polynomial:
    cs = list(p.coeffs)
    cs[0] = np.asarray(value, dtype=float).reshape(1, *p.shape)
    return Polynomial(p.n_vars, p.shape, tuple(cs))


def _stack(blocks: list[Polynomial], degree: int) -> Polynomial:
    """Concatenate vector polynomials ``(n_i,)`` into one ``(Σ n_i,)``."""
    n = blocks[0].n_vars
    cs = tuple(
        np.concatenate([b.homogeneous(k) for b in blocks], axis=1) for k in range(degree + 1)
    )
    return Polynomial(n, (cs[0].shape[1],), cs)


def _hstack(blocks: list[Polynomial], degree: int) -> Polynomial:
    n = blocks[0].n_vars
    cs = tuple(
        np.concatenate([b.homogeneous(k) for b in blocks], axis=2) for k in range(degree + 1)
    )
    return Polynomial(n, cs[0].shape[1:], cs)


def _stack_rows(blocks: list[Polynomial], degree: int) -> Polynomial:
    n = blocks[0].n_vars
    cs = tuple(
        np.concatenate([b.homogeneous(k) for b in blocks], axis=1) for k in range(degree + 1)
    )
    return Polynomial(n, cs[0].shape[1:], cs)
