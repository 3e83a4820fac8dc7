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

Method for the q-dependence: univariate Taylor series on lattice directions
-----------------------------------------------------------------------------
Pinocchio's Python API has first derivatives only.  For a function ``F`` of ``q`` and a
direction ξ, :math:`\varphi(t) = F(q_0 + t\xi)` is analytic, and its ``m``-th Taylor
coefficient is the degree-``m`` homogeneous part :math:`p_m(\xi)`.  We

1. sample φ at ``S`` Chebyshev points on ``[−ρ, ρ]`` and read off its Taylor coefficients
   from the Chebyshev interpolant (spectrally accurate: the error falls like
   :math:`(\rho/R)^S` with ``R`` the distance to the nearest complex singularity of the
   dynamics, and roundoff is amplified by about :math:`\rho^{-m}`);
2. do this for the ``C(n+d−1, d)`` lattice directions ``ξ = i/d``, ``i ∈ ℕⁿ``, ``|i| = d``
   (Griewank–Utke–Walther 2000), on which homogeneous interpolation of every degree
   ``m ≤ d`` is unisolvent, and solve for the monomial coefficients of each ``p_m``.

Defaults ``ρ = 0.15`` rad and ``S = 14``.  Measured on the 2-DOF arm against a closed-form
sympy model at three non-equilibrium points (``tests/test_taylor.py``), worst relative
error of the evaluated homogeneous parts:

========  =========  =========  =========  =========  =========
degree    1          2          3          4          5
========  =========  =========  =========  =========  =========
drift     4e-16      1.5e-11    1.2e-10    6e-8       2.7e-6
M⁻¹(q)    2.5e-12    4.8e-11    4.2e-7     1.2e-5     —
========  =========  =========  =========  =========  =========

The error is set by roundoff amplified by the Chebyshev-to-monomial conversion
(≈ ρ⁻ᵐ) and the lattice interpolation; other (ρ, S) pairs from 0.1/14 to 0.35/24 do not
improve degree 5 beyond ~1e-6.  The degree-1 part of the drift is then replaced by the
analytic Jacobian of :meth:`FlexibleJointRobot.linearize`.

Error estimate and the accuracy policy
--------------------------------------
Each expansion estimates its own error per degree (:func:`directional_taylor_with_error`:
Chebyshev tail plus round-off of the samples, propagated through the Chebyshev-to-Taylor
map and the lattice solve; then assembled as the fitted functions enter q̈, where M⁻¹'s
error is multiplied by K).  On the 1-DOF arm, against the exact sympy series, the estimate
is 1.5–25× above the true error at every degree 2–12 (``tests/test_taylor_accuracy.py``).
Estimates are in ``metadata["relative_error"]``; a degree above ``max_relative_error``
(1e-3) is refused with :class:`~fjr_pin.exceptions.DegreeError` or, with
``on_inaccurate="cap"``, capped with a :class:`TaylorAccuracyWarning`.  Measured achievable
degree (estimate ≤ 1e-3, random equilibrium): 1-DOF 6 (degree 7: 1.3e-2), 2-DOF 6
(degree 7: 4.6e-3), 7-joint chain ≥ 4 (degree 4: 2.8e-7; higher not measured).

Cost: ``C(n+d−1, d) · S`` ``pin.aba`` calls for :math:`F_0` and ``C(n+d−2, d−1) · S``
sample points of ``n + 1`` calls each for :math:`M^{-1}` and :math:`\hat\Gamma` (needed
only through degree ``d − 1``, since they multiply at least one deviation).
"""

from __future__ import annotations

import time
import warnings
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


def robot_taylor(
    robot: FlexibleJointRobot,
    x0: ArrayLike,
    u0: ArrayLike,
    degree: int,
    *,
    rho: float = DEFAULT_RHO,
    n_samples: int = DEFAULT_SAMPLES,
    memory_limit: int | None = None,
    max_relative_error: float = MAX_RELATIVE_ERROR,
    on_inaccurate: str = "raise",
) -> PolynomialSystem:
    r"""Taylor expansion of the deviation dynamics of ``robot`` about ``(x0, u0)``.

    Returns the :class:`PolynomialSystem`
    :math:`\delta\dot x = f(x_0+\delta x, u_0) - f(x_0, u_0) + G_u\,\delta u + G_w(x_0+\delta x)\,w`
    with the drift kept through ``degree`` and ``G_w`` through ``degree − 1``.  ``(x0, u0)``
    need not be an equilibrium.  See the module docstring for the method and its error.

    Accuracy policy: every degree's relative coefficient error is estimated
    (:func:`directional_taylor_with_error`, :func:`relative_errors`) and stored in
    ``metadata["relative_error"]`` (system degree → estimate) with
    ``metadata["achievable_degree"]``.  If a degree's estimate exceeds
    ``max_relative_error`` (default 1e-3), ``on_inaccurate="raise"`` raises
    :class:`~fjr_pin.exceptions.DegreeError` with the estimates; ``"cap"`` warns and returns
    the expansion truncated at the highest degree within tolerance.
    """
    if on_inaccurate not in ("raise", "cap"):
        raise ParameterError(
            f"`on_inaccurate` must be 'raise' or 'cap', got {on_inaccurate!r}"
        )
    if not (max_relative_error > 0):
        raise ParameterError(
            f"`max_relative_error` must be > 0, got {max_relative_error!r}"
        )
    as_degree(degree)
    d = int(degree)
    if d >= n_samples:
        raise DegreeError(
            f"`degree` = {d} is above the highest degree the Taylor expansion of a robot "
            f"resolves with {n_samples} Chebyshev samples per direction ({n_samples - 1}; "
            "beyond degree 5 roundoff already limits the coefficients to ≈ 1e-6); choose "
            f"a degree <= {n_samples - 1}"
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
    model = robot.model
    data = model.createData()
    eye = np.eye(n)
    iu = np.triu_indices(n)

    def drift_samples(dq: FloatArray) -> FloatArray:
        out = np.empty((dq.shape[0], n))
        for r in range(dq.shape[0]):
            out[r] = pin.aba(model, data, q0 + dq[r], v0, tau_c)
        return out

    def matrix_samples(dq: FloatArray) -> FloatArray:
        out = np.empty((dq.shape[0], n * n + n * n * n))
        gam = np.empty((n, n, n))
        for r in range(dq.shape[0]):
            q = q0 + dq[r]
            mi = np.array(pin.computeMinverse(model, data, q))
            mi[iu[1], iu[0]] = mi[iu]
            out[r, : n * n] = mi.ravel()
            for a in range(n):
                _, dv, _ = pin.computeABADerivatives(model, data, q, eye[a], np.zeros(n))
                gam[:, a, :] = 0.5 * np.asarray(dv)
            out[r, n * n :] = gam.ravel()
        return out

    # F0 is needed through degree d; M⁻¹ and Γ̂ multiply at least one δx, so d − 1 suffices
    zero_err = [np.zeros(1)]
    f_parts, f_err = (
        directional_taylor_with_error(drift_samples, n, n, d, rho=rho, n_samples=n_samples)
        if d >= 2 or np.any(v0 != 0)
        else ([drift_samples(np.zeros((1, n)))], zero_err)
    )
    m_parts, m_err = (
        directional_taylor_with_error(
            matrix_samples, n, n * n + n**3, d - 1, rho=rho, n_samples=n_samples
        ) if d >= 2
        else ([matrix_samples(np.zeros((1, n)))], zero_err)
    )
    parts = [
        np.concatenate([f_parts[k], m_parts[k] if k < len(m_parts) else
                        np.zeros((f_parts[k].shape[0], n * n + n**3))], axis=1)
        for k in range(len(f_parts))
    ]
    t_samples = time.perf_counter() - t_start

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
    F0 = _with_constant(F0, np.asarray(pin.aba(model, data, q0, v0, tau_c)))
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
    sys_rel = _system_errors(
        f, f_err, m_err, Mi, n, float(np.max(np.maximum(K, Dl))), float(np.max(np.abs(v0)))
    )
    ok = [k for k in range(1, d + 1) if all(sys_rel[j] <= max_relative_error
                                            for j in range(1, k + 1))]
    achievable = ok[-1]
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
    meta = {
        "source": "robot",
        "robot": robot.name,
        "model_hash": robot.model_hash(),
        "x0": x0.tolist(),
        "u0": u0.tolist(),
        "degree": d,
        "method": f"lattice-directional Chebyshev Taylor (rho={rho}, samples={n_samples})",
        "sampling_seconds": t_samples,
        "seconds": time.perf_counter() - t_start,
        "relative_error": {k: float(sys_rel[k]) for k in range(1, d + 1)},
        "achievable_degree": achievable,
    }
    if achievable < d:
        bad = min(k for k in range(1, d + 1) if sys_rel[k] > max_relative_error)
        table = ", ".join(f"{k}: {sys_rel[k]:.1e}" for k in range(2, d + 1))
        why = (
            f"the degree-{d} Taylor expansion of '{robot.name}' is not accurate to "
            f"max_relative_error = {max_relative_error:g}: the degree-{bad} terms have an "
            f"estimated relative error of {sys_rel[bad]:.2g} (estimates by degree: {table}; "
            f"round-off of the {n_samples} Chebyshev samples on ±{rho} rad grows like "
            f"rho^-m); the highest degree within tolerance is {achievable}"
        )
        if on_inaccurate == "raise":
            raise DegreeError(
                f"{why}. Ask for degree <= {achievable}, or pass on_inaccurate='cap' to get "
                "that degree with a warning"
            )
        warnings.warn(f"{why}; returning degree {achievable}", TaylorAccuracyWarning,
                      stacklevel=2)
        meta["degree"] = achievable
        meta["requested_degree"] = d
        return PolynomialSystem(
            f.truncate(achievable), G_u.truncate(achievable - 1),
            G_w.truncate(achievable - 1), names, meta,
        )
    return PolynomialSystem(f, G_u, G_w, names, meta)


class TaylorAccuracyWarning(UserWarning):
    """A Taylor degree was capped because its estimated error exceeded the tolerance."""


def _system_errors(
    f: Polynomial, f_err: list[FloatArray], m_err: list[FloatArray], Mi: Polynomial,
    n: int, gain_tau: float, v0_max: float,
) -> dict[int, float]:
    r"""Relative error estimate per *system* degree k.

    The link-acceleration row of degree k errs by
    :math:`e^{F_0}_k + n\,\max(K, D_l)\,e^{M^{-1}}_{k-1} + 2n^2|v_0|\,e^{\hat\Gamma}_{k-1}
    + n^2 e^{\hat\Gamma}_{k-2}` (how the three fitted functions enter it), judged against
    the assembled row's coefficients (:func:`relative_errors`); the M⁻¹ block of G_w of
    degree k − 1 against M⁻¹'s own coefficients.  Degree 1 is the analytic Jacobian.
    """
    d = f.degree
    nn = n * n

    def err(errs: list[FloatArray], k: int, sl: slice) -> float:
        if k < 0 or k >= len(errs) or errs[k].size <= 1:
            return 0.0
        return float(np.max(errs[k][sl], initial=0.0))

    e_row = [0.0, 0.0] + [
        err(f_err, k, slice(0, n)) + n * gain_tau * err(m_err, k - 1, slice(0, nn))
        + 2 * nn * v0_max * err(m_err, k - 1, slice(nn, None))
        + nn * err(m_err, k - 2, slice(nn, None))
        for k in range(2, d + 1)
    ]
    s_row = [float(np.max(np.abs(f.homogeneous(k)[:, n : 2 * n]), initial=0.0))
             for k in range(d + 1)]
    rel_row = relative_errors(s_row, e_row[: d + 1])
    s_mi = [float(np.max(np.abs(Mi.homogeneous(k)), initial=0.0)) for k in range(Mi.degree + 1)]
    e_mi = [err(m_err, k, slice(0, nn)) for k in range(Mi.degree + 1)]
    rel_mi = relative_errors(s_mi, e_mi)
    out = {1: 0.0}
    for k in range(2, d + 1):
        out[k] = max(rel_row[k], rel_mi[k - 1] if k - 1 < len(rel_mi) else 0.0)
    return out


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
