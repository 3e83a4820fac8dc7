r"""Sampled-data checks: whether a continuous-time design is safe at the control period.

A controller runs as a zero-order hold: :math:`u(t) = u_k` on :math:`[t_k, t_k + h)`.  For the
linear part of a design, :math:`\delta u_k = K\,\delta x_k`, the error dynamics between
samples are exactly

.. math::  \delta x_{k+1} = (A_d + B_d K)\,\delta x_k, \qquad
           \exp\!\Big(h\begin{bmatrix} A & B_u \\ 0 & 0 \end{bmatrix}\Big)
           = \begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix}

(the hold-aware feedforward :math:`u^*` of :mod:`fjr_pin.control.base` cancels the
reference's own motion over the interval and does not enter this matrix).

Rules (:func:`check_sampled_design`)
-----------------------------------
* spectral radius :math:`\rho(A_d + B_dK) \ge 1` → :class:`~fjr_pin.exceptions.SamplingError`
  naming the period, the offending mode's frequency [rad/s and Hz], the Nyquist frequency
  π/h and the fix;
* **margin**: the sampled loop's decay rate :math:`\sigma_d = -\ln\rho/h` compared with the
  continuous design's :math:`\sigma_c = -\max\mathrm{Re}\,\lambda(A + B_uK)`.  A ratio
  :math:`\sigma_d/\sigma_c <` ``MARGIN_WARN`` (0.5: sampling has removed more than half of
  the designed decay rate) gives a :class:`SamplingWarning`.

:func:`undersampled_modes` lists the plant's own modes above a fraction of the Nyquist
frequency (used by ``simulate`` to warn).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError, SamplingError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.hinf.hji import HinfDesign, HinfProblem
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = [
    "MARGIN_WARN",
    "UNDERSAMPLED_FRACTION",
    "SampledCheck",
    "SamplingWarning",
    "check_designs",
    "check_riccati_sampling",
    "check_sampled_design",
    "discrete_lqr_gain",
    "discretize_zoh",
    "undersampled_modes",
    "warn_if_undersampled",
]

#: Warn when the sampled loop keeps less than this fraction of the continuous decay rate.
MARGIN_WARN = 0.5


class SamplingWarning(UserWarning):
    """The control period is close to what the design (or the plant) tolerates.

    Besides its message (which gives the advice in Python's words), it carries what an
    interface needs to give the advice in its own words: ``finding`` (what is wrong, no
    advice), ``period`` (the control period h [s]) and ``suggested_period`` (a period
    that would do [s], or None when the fix is not a number, e.g. a slower design).
    """

    def __init__(self, message: str, *, finding: str = "", period: float = math.nan,
                 suggested_period: float | None = None) -> None:
        super().__init__(message)
        self.finding = finding or message
        self.period = period
        self.suggested_period = suggested_period


@dataclass(frozen=True)
class SampledCheck:
    """Result of :func:`check_sampled_design`.

    Attributes
    ----------
    period : float
        h [s].
    spectral_radius : float
        ρ(A_d + B_d K).
    decay_ratio : float
        σ_d / σ_c (1: sampling costs nothing; ≤ 0: unstable).
    mode_frequency : float
        |λ| [rad/s] of the continuous closed-loop mode closest (by eigenvector) to the
        discrete mode of largest modulus.
    fastest_frequency : float
        Largest |λ| [rad/s] of the continuous closed loop A + B_u K.
    """

    period: float
    spectral_radius: float
    decay_ratio: float
    mode_frequency: float
    fastest_frequency: float


def discretize_zoh(A: FloatArray, B: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation (A_d, B_d) at period ``h`` [s] (block expm)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    return np.asarray(E[:n, :n]), np.asarray(E[:n, n:])


def _hz(w: float) -> float:
    return w / (2.0 * math.pi)


def check_sampled_design(
    A: FloatArray, B_u: FloatArray, K: FloatArray, period: float, *, what: str = "the design",
    warn: bool = True,
) -> SampledCheck:
    r"""Check the linear closed loop :math:`\dot x = (A + B_uK)x` run at ``period`` with ZOH.

    Parameters
    ----------
    A : (n, n), B_u : (n, m), K : (m, n)
        Linearisation and linear feedback gain (δu = K δx).
    period : float
        Control period h [s] (> 0).
    what : str
        Name of the design for the messages.

    Raises
    ------
    SamplingError
        If ρ(A_d + B_dK) ≥ 1.
    """
    h = float(period)
    Ad, Bd = discretize_zoh(A, B_u, h)
    Fd = Ad + Bd @ K
    mu, Vd = np.linalg.eig(Fd)
    i = int(np.argmax(np.abs(mu)))
    rho = float(abs(mu[i]))
    Acl = A + B_u @ K
    lam, Vc = np.linalg.eig(Acl)
    sigma_c = -float(np.max(lam.real))
    vd = Vd[:, i] / np.linalg.norm(Vd[:, i])
    align = np.abs(np.conj(Vc / np.linalg.norm(Vc, axis=0)).T @ vd)
    mode = float(abs(lam[int(np.argmax(align))]))
    fastest = float(np.max(np.abs(lam)))
    sigma_d = -math.log(rho) / h if rho > 0 else math.inf
    ratio = sigma_d / sigma_c if sigma_c > 0 else -math.inf
    nyq = math.pi / h
    if rho >= 1.0:
        raise SamplingError(
            f"{what} is unstable at control_period = {h:g} s (zero-order hold): the "
            f"discretised closed loop has spectral radius {rho:.6g} ≥ 1; the offending mode "
            f"is at {mode:.4g} rad/s ({_hz(mode):.4g} Hz), against a Nyquist frequency of "
            f"π/h = {nyq:.4g} rad/s ({_hz(nyq):.4g} Hz); fastest closed-loop mode "
            f"{fastest:.4g} rad/s. Fix: a shorter control_period (below "
            f"{math.pi / max(mode, fastest):.3g} s puts that mode under Nyquist), or a slower "
            "design (a smaller state weight / larger input weight on the stiff motor states, "
            "or a larger gamma)",
            period=h, frequency=mode, spectral_radius=rho,
        )
    if warn and ratio < MARGIN_WARN:
        finding = (
            f"{what} keeps only {max(ratio, 0.0):.2f} of its continuous decay rate at a "
            f"control period of {h:g} s (spectral radius {rho:.6g}; mode at {mode:.4g} rad/s "
            f"= {_hz(mode):.4g} Hz, Nyquist {nyq:.4g} rad/s)")
        warnings.warn(
            SamplingWarning(
                f"{what} keeps only {max(ratio, 0.0):.2f} of its continuous decay rate at "
                f"control_period = {h:g} s (spectral radius {rho:.6g}; mode at {mode:.4g} "
                f"rad/s = {_hz(mode):.4g} Hz, Nyquist {nyq:.4g} rad/s); shorten the period or "
                "slow the design",
                finding=finding, period=h, suggested_period=None),
            stacklevel=3,
        )
    return SampledCheck(h, rho, ratio, mode, fastest)


def check_riccati_sampling(problem: HinfProblem, period: float | None, what: str,
                           point: int | None = None) -> None:
    """Refuse, before the higher degrees are solved, a design its period cannot sample.

    The linear part of u*(x) is the Riccati gain :math:`K = -R^{-1}B_u^TP` of the problem
    (the same for every degree), so :func:`check_sampled_design` can judge the design from
    the degree-2 solve alone; :func:`check_designs` repeats the check on the finished
    designs (and warns on small margins).  ``period=None`` (continuous control) passes;
    ``point`` numbers the design point in the message of a scheduled controller.
    """
    if period is None:
        return
    if point is not None:
        what = f"{what} (design point {point})"
    ric = problem.riccati()
    K = np.asarray(-np.linalg.solve(problem.R, problem.B_u.T @ ric.P), dtype=float)
    check_sampled_design(problem.A, problem.B_u, K, float(period), what=what, warn=False)


def undersampled_modes(A: FloatArray, period: float, *, fraction: float = 0.5) -> FloatArray:
    """Frequencies |λ| [rad/s] of the modes of ``A`` above ``fraction`` × Nyquist (π/h).

    Sorted from the fastest; empty if none.
    """
    lam = np.linalg.eigvals(np.asarray(A, dtype=float))
    w = np.abs(lam)
    out = np.sort(w[w > fraction * math.pi / float(period)])[::-1]
    return np.asarray(out, dtype=float)


def check_designs(
    designs: Sequence[HinfDesign], period: float | None, *, what: str = "the design"
) -> list[SampledCheck]:
    """:func:`check_sampled_design` for the linear part of every design.

    δu = K δx with K the degree-1 part of u*(x).  ``period=None`` is continuous control:
    nothing to check, an empty list.
    """
    if period is None:
        return []
    h = float(period)
    if not (h > 0 and math.isfinite(h)):
        raise ParameterError(
            f"`control_period` must be a positive time [s] or None (continuous control), "
            f"got {period!r}"
        )
    out = []
    for i, d in enumerate(designs):
        K = np.asarray(d.u_poly.homogeneous(1), dtype=float).T
        label = what if len(designs) == 1 else f"{what} (design point {i})"
        out.append(check_sampled_design(d.system.A, d.system.B_u, K, h, what=label))
    return out


def discrete_lqr_gain(
    A: FloatArray, B_u: FloatArray, Q: FloatArray, R: FloatArray, period: float
) -> FloatArray:
    r"""Gain K (δu_k = K δx_k) of the discrete-time LQR for the ZOH model at ``period``.

    Minimises :math:`\sum_k h\,(x_k^TQx_k + u_k^TRu_k)` subject to
    :math:`x_{k+1} = A_dx_k + B_du_k` (the Riemann sum of the continuous cost; the
    intersample cross terms are neglected), from scipy's balanced discrete Riccati solver:
    :math:`K = -(hR + B_d^TPB_d)^{-1}B_d^TPA_d`.  Stable at its own period by construction,
    whatever the plant's fastest mode — the alternative to refusing a continuous design
    (measured in ``benchmarks/stiff_sim.py``).
    """
    h = float(period)
    Ad, Bd = discretize_zoh(A, B_u, h)
    P = sla.solve_discrete_are(Ad, Bd, Q * h, R * h, balanced=True)
    return np.asarray(-np.linalg.solve(R * h + Bd.T @ P @ Bd, Bd.T @ P @ Ad), dtype=float)


#: ``simulate`` warns when the plant's fastest mode exceeds this fraction of π/h.
UNDERSAMPLED_FRACTION = 0.5


def warn_if_undersampled(
    plant: FlexibleJointRobot, x0: FloatArray, period: float | None
) -> FloatArray:
    """Warn (:class:`SamplingWarning`) when the plant has modes too fast for the hold.

    The plant is linearised at ``x0``; a mode is too fast above ``UNDERSAMPLED_FRACTION`` ×
    the Nyquist frequency π/h of the hold.  Returns their frequencies [rad/s] (empty if
    none, or if ``period`` is None).
    """
    if period is None:
        return np.zeros(0)
    n = plant.n_joints
    A = np.asarray(plant.linearize(x0, np.zeros(n)).A, dtype=float)
    fast = undersampled_modes(A, period, fraction=UNDERSAMPLED_FRACTION)
    if fast.size:
        nyq = math.pi / float(period)
        below = math.pi * UNDERSAMPLED_FRACTION / fast[0]
        finding = (
            f"the plant '{plant.name}' has {fast.size} mode(s) above "
            f"{UNDERSAMPLED_FRACTION:g} × the Nyquist frequency of a control period of "
            f"{float(period):g} s (π/h = {nyq:.4g} rad/s = {_hz(nyq):.4g} Hz); the fastest is "
            f"{fast[0]:.4g} rad/s ({_hz(fast[0]):.4g} Hz), and the held input cannot act on "
            "it as designed")
        warnings.warn(
            SamplingWarning(
                f"the plant '{plant.name}' has {fast.size} mode(s) above "
                f"{UNDERSAMPLED_FRACTION:g} × the Nyquist frequency of control_period = "
                f"{float(period):g} s (π/h = {nyq:.4g} rad/s = {_hz(nyq):.4g} Hz); the fastest "
                f"is {fast[0]:.4g} rad/s ({_hz(fast[0]):.4g} Hz). The held input cannot act on "
                f"it as designed: use control_period < {below:.3g} s, or check the design at "
                "this period (HinfTrackingController(..., control_period=...))",
                finding=finding, period=float(period), suggested_period=below),
            stacklevel=3,
        )
    return fast
