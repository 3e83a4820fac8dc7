r"""The game (H∞) algebraic Riccati equation and the optimal attenuation γ*.

For :math:`\dot x = A x + B_u u + B_w w`, :math:`z = [C x;\ R^{1/2} u]` and the supply
rate :math:`\tfrac12(\gamma^2|w|^2 - |z|^2)`, the quadratic value :math:`V = \tfrac12 x^T P x`
solves

.. math::  A^T P + P A + P\,(\gamma^{-2} B_w B_w^T - B_u R^{-1} B_u^T)\,P + C^T C = 0,

with :math:`P \succeq 0` and :math:`A_{cl} = A + (\gamma^{-2} B_w B_w^T - B_u R^{-1} B_u^T) P`
Hurwitz (the *stabilising* solution).  γ* is the infimum of the γ for which it exists.

Method (scale-invariant)
------------------------
Stiff flexible joints put entries of size K/J ~ 1e8 s⁻² next to entries of size 1 in A, so
every test below is made in *balanced* coordinates and relative to the spectrum:

1. **Symplectic balancing.**  A diagonal :math:`D = \mathrm{diag}(2^{s})` equilibrates
   the Hamiltonian :math:`H = \begin{bmatrix} A & W \\ -Q & -A^T \end{bmatrix}` as
   LAPACK's ``gebal`` would, restricted to the symplectic form
   :math:`\mathrm{diag}(D, D^{-1})` (Benner's rule, as in scipy's balanced CARE).  In
   :math:`\tilde x = D x` the data are :math:`\tilde A = DAD^{-1}`, :math:`\tilde W = DWD`,
   :math:`\tilde Q = D^{-1}QD^{-1}` and :math:`P = D\tilde P D`; powers of two make this
   exact in floating point.
2. **Imaginary-axis test relative to each eigenvalue.**  λ counts as on the axis when
   :math:`|\mathrm{Re}\,\lambda| \le 10^{-10}|\lambda| + 10^{3}\,\epsilon\,\|\tilde H\|_1`
   (ε the machine epsilon): a mode at 1 rad/s is judged against 1 rad/s, not against the
   1e4 rad/s motor mode of the same matrix.
3. :math:`\tilde P = X_2 X_1^{-1}` from the ordered real Schur form, then Newton steps
   (:math:`\tilde A_{cl}^T \Delta + \Delta \tilde A_{cl} = -\mathcal R(\tilde P)`).
4. **Verification** of every solution returned: relative residual
   :math:`\|\mathcal R(\tilde P)\|_F / (\|\tilde Q\|_F + 2\|\tilde A\|_F\|\tilde P\|_F +
   \|\tilde W\|_F\|\tilde P\|_F^2) \le 10^{-8}`, :math:`A_{cl}` Hurwitz with the margin of
   step 2, :math:`\tilde P \succeq 0`, and for finite γ the closed-loop H∞ norm of the
   central controller :math:`u = -R^{-1}B_u^T P x`,

   .. math::  \nu = \big\|\, C_z (sI - A + B_uR^{-1}B_u^TP)^{-1} B_w \big\|_\infty,
              \quad C_z^T C_z = C^TC + P B_u R^{-1} B_u^T P,

   computed by the Bruinsma–Steinbuch level-set iteration (:func:`hinf_norm`), must be
   < γ.  For γ below γ* every stabilising feedback has ν ≥ γ* > γ, so this last check
   alone refuses any spurious "solution" that slipped through the eigenvalue tests.
5. For γ = ∞ (LQR), if the Hamiltonian route fails, scipy's balanced
   ``solve_continuous_are`` (extended-pencil QZ) is tried and verified in the same way.
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import GammaError, ParameterError, SolverError, StabilizabilityError

__all__ = [
    "RICCATI_TEST_SECONDS",
    "RiccatiSolution",
    "check_riccati_time",
    "check_stabilizable",
    "game_riccati",
    "gamma_star",
    "hinf_norm",
    "symplectic_balance",
]


#: λ of a Hamiltonian is on the imaginary axis when |Re λ| ≤ AXIS_RTOL·|λ| + AXIS_ATOL·ε·‖H̃‖₁.
AXIS_RTOL = 1e-10
AXIS_ATOL = 1e3
#: Largest relative residual (balanced coordinates) of an accepted Riccati solution.
RESIDUAL_TOL = 1e-8
#: An accepted finite-γ solution has a closed-loop H∞ norm ν ≤ γ·(1 + NORM_RTOL); the slack
#: covers the rounding of ν for near-singular P (measured ≈ 1e-8 at ‖P‖ ≈ 1e9).
NORM_RTOL = 1e-7
_EPS = float(np.finfo(float).eps)

#: Seconds per (2n)³ of one solvability test (ordered real Schur form of the 2n × 2n
#: Hamiltonian, a Newton step, the checks): 3.3e-8 measured for n = 80 states on one core
#: of the project's 2-core test machine (0.13 s a test); a faster core takes
#: proportionally less, so the estimates below err on the long side.
RICCATI_TEST_SECONDS = 3.3e-8
#: Solvability tests of a γ* bisection (37 measured for 5- to 40-link chains: bracket,
#: halvings to relative 1e-7, the verified answer).
GAMMA_STAR_TESTS = 40


@dataclass(frozen=True)
class RiccatiSolution:
    r"""Stabilising solution of the game Riccati equation and its diagnostics.

    Attributes
    ----------
    P : (n, n) array
        The stabilising solution (physical coordinates).
    A_cl : (n, n) array
        :math:`A + (\gamma^{-2}B_wB_w^T - B_uR^{-1}B_u^T)P`.
    residual : float
        Relative residual in balanced coordinates,
        ‖ℛ(P̃)‖_F / (‖Q̃‖_F + 2‖Ã‖_F‖P̃‖_F + ‖W̃‖_F‖P̃‖_F²) (a backward error).
    closed_loop_eigenvalues : (n,) complex array
        Eigenvalues of ``A_cl``.
    closed_loop_hinf_norm : float
        ν: H∞ norm w → z of the central controller u = −R⁻¹B_uᵀPx (< γ; ``nan`` if there
        is no disturbance channel).
    peak_frequency : float
        Frequency [rad/s] at which ν is attained.
    scaling : (n,) array
        The balancing D (x̃ = D x, P = D P̃ D).
    """

    P: FloatArray
    A_cl: FloatArray
    residual: float
    closed_loop_eigenvalues: NDArray[np.complex128]
    closed_loop_hinf_norm: float = float("nan")
    peak_frequency: float = float("nan")
    scaling: FloatArray | None = None


def _weights(
    B_u: FloatArray, B_w: FloatArray, R: FloatArray, gamma: float
) -> FloatArray:
    W = -B_u @ np.linalg.solve(R, B_u.T)
    if math.isfinite(gamma):
        W = W + (B_w @ B_w.T) * (1.0 / gamma) ** 2  # (1/γ)² underflows to 0, γ² overflows
    sym: FloatArray = 0.5 * (W + W.T)
    return sym


def check_finite(**matrices: FloatArray) -> None:
    """Raise :class:`ParameterError` if a matrix of the linearisation is not finite.

    Parameters so large or small that they overflow in floating point (a stiffness of
    1e308 N·m/rad, a motor inertia of 1e-300 kg·m², an input weight of 1e-308) give
    inf/NaN entries, on which no Riccati solver can work.
    """
    bad = [name for name, M in matrices.items() if not np.all(np.isfinite(M))]
    if bad:
        raise ParameterError(
            f"the linearisation has non-finite entries in {', '.join(bad)}: a parameter "
            "overflows in floating point (a huge stiffness or weight, a tiny inertia or "
            "input weight); use physically scaled values"
        )


def symplectic_balance(A: FloatArray, W: FloatArray, Q: FloatArray) -> FloatArray:
    r"""Diagonal scaling ``d`` (powers of 2) that balances the Hamiltonian symplectically.

    LAPACK's balancing of :math:`|H|` (diagonal removed) gives ``diag(t)``; Benner's rule
    keeps the symplectic form by using :math:`D = 2^{\mathrm{round}((\log_2 t_{n:} -
    \log_2 t_{:n})/2)}` for the states and ``D⁻¹`` for the costates.  In :math:`\tilde x =
    Dx`: :math:`\tilde A = DAD^{-1}`, :math:`\tilde W = DWD`, :math:`\tilde Q =
    D^{-1}QD^{-1}`, and :math:`P = D\tilde PD`.
    """
    n = A.shape[0]
    M = np.abs(np.block([[A, W], [Q, A.T]]))
    np.fill_diagonal(M, 0.0)
    if not np.isfinite(M).all():
        return np.ones(n)
    _, (sca, _) = sla.matrix_balance(M, permute=False, separate=True)
    lg = np.log2(np.asarray(sca, dtype=float))
    s = np.round((lg[n:] - lg[:n]) / 2.0)
    return np.asarray(2.0**s, dtype=float)


def _scaled(d: FloatArray, A: FloatArray, sym_up: FloatArray, sym_down: FloatArray) -> tuple[
    FloatArray, FloatArray, FloatArray
]:
    """(DAD⁻¹, D·sym_up·D, D⁻¹·sym_down·D⁻¹)."""
    return (
        d[:, None] * A / d[None, :],
        d[:, None] * sym_up * d[None, :],
        sym_down / (d[:, None] * d[None, :]),
    )


def _schur_eigenvalues(T: FloatArray) -> NDArray[np.complex128]:
    """Eigenvalues of a real quasi-triangular Schur factor, in its diagonal order."""
    m = T.shape[0]
    out = np.empty(m, dtype=complex)
    i = 0
    while i < m:
        if i + 1 < m and T[i + 1, i] != 0.0:
            a, b, c, dd = T[i, i], T[i, i + 1], T[i + 1, i], T[i + 1, i + 1]
            mean = 0.5 * (a + dd)
            disc = complex(0.25 * (a - dd) ** 2 + b * c)
            root = np.sqrt(disc)
            out[i], out[i + 1] = mean + root, mean - root
            i += 2
        else:
            out[i] = T[i, i]
            i += 1
    return out


def _axis_tolerance(lam: NDArray[Any], norm1: float) -> FloatArray:
    return np.asarray(AXIS_RTOL * np.abs(lam) + AXIS_ATOL * _EPS * norm1, dtype=float)


def hinf_norm(
    A: FloatArray, B: FloatArray, C: FloatArray, *, rtol: float = 1e-11, max_iter: int = 60
) -> tuple[float, float]:
    r"""H∞ norm of :math:`G(s) = C(sI - A)^{-1}B` (A Hurwitz) and the peak frequency [rad/s].

    The realisation is first balanced (LAPACK ``gebal`` on :math:`[A\ B; C\ 0]`), so that a
    high-gain closed loop (entries of A from 1 to 1e9) is evaluated componentwise-accurately.
    Bruinsma–Steinbuch level-set iteration: start from the largest
    :math:`\bar\sigma(G(j\omega))` over 0, the poles' frequencies and a logarithmic grid;
    at the level :math:`g = (1+2\,\mathrm{rtol})\,\nu_{lb}` the Hamiltonian
    :math:`\begin{bmatrix} A & BB^T/g^2 \\ -C^TC & -A^T\end{bmatrix}` has imaginary
    eigenvalues exactly at the frequencies where :math:`\bar\sigma = g`; evaluating
    :math:`\bar\sigma` at those and at the midpoints between them raises the bound until
    none are left.  The bound is always an attained value of :math:`\bar\sigma`, so the
    norm is not over-estimated.

    Returns
    -------
    (norm, peak_frequency); ``(inf, nan)`` if A is not Hurwitz.
    """
    n = A.shape[0]
    if n == 0 or B.shape[1] == 0 or C.shape[0] == 0:
        return 0.0, 0.0
    p, r = B.shape[1], C.shape[0]
    S = np.zeros((n + r, n + p))
    S[:n, :n], S[:n, n:], S[n:, :n] = A, B, C
    big = np.zeros((n + max(p, r), n + max(p, r)))
    big[: n + r, : n + p] = np.abs(S)
    np.fill_diagonal(big, 0.0)
    _, (t, _) = sla.matrix_balance(big, permute=False, separate=True)
    t = np.asarray(t[:n], dtype=float)
    A = A * t[None, :] / t[:, None]
    B = B / t[:, None]
    C = C * t[None, :]
    ev = np.linalg.eigvals(A)
    if float(np.max(ev.real)) >= 0.0:
        return math.inf, float("nan")
    eye = np.eye(n)

    def sig(ws: FloatArray) -> FloatArray:
        """σ̄(G(jω)) for every ω in ``ws`` (one batched solve and SVD)."""
        Ms = 1j * ws[:, None, None] * eye[None] - A[None]
        G = C[None] @ np.linalg.solve(Ms, np.broadcast_to(B, (ws.size, *B.shape)))
        GG = np.conj(np.swapaxes(G, 1, 2)) @ G if G.shape[1] >= G.shape[2] else (
            G @ np.conj(np.swapaxes(G, 1, 2)))
        return np.sqrt(np.maximum(np.linalg.eigvalsh(GG)[:, -1], 0.0))

    mags = np.abs(ev)
    grid = np.geomspace(float(mags.min()) / 10.0, float(mags.max()) * 10.0, 40)
    cand = np.unique(np.concatenate([[0.0], np.abs(ev.imag), mags, grid]))
    vals = sig(cand)
    k = int(np.argmax(vals))
    best, w_best = float(vals[k]), float(cand[k])
    if best <= 0.0:
        return 0.0, w_best
    BB, CC = B @ B.T, C.T @ C
    for _ in range(max_iter):
        g = best * (1.0 + 2.0 * rtol)
        H = np.block([[A, BB / g**2], [-CC, -A.T]])
        lam = np.linalg.eigvals(H)
        loose = 1e-6 * np.abs(lam) + 1e3 * _EPS * float(np.linalg.norm(H, 1))
        ws = np.unique(np.abs(lam.imag[np.abs(lam.real) <= loose]))
        if ws.size == 0:
            break
        pts = np.concatenate([ws, 0.5 * (ws[1:] + ws[:-1])]) if ws.size > 1 else ws
        new = sig(pts)
        j = int(np.argmax(new))
        if new[j] <= best * (1.0 + rtol):
            break
        best, w_best = float(new[j]), float(pts[j])
    return best, w_best


def _factor(Q: NDArray[Any]) -> FloatArray:
    """A C with CᵀC = Q for a symmetric Q ⪰ 0 (rows of the numerically nonzero part)."""
    lam, V = np.linalg.eigh(0.5 * (Q + Q.T))
    keep = lam > 1e-14 * max(float(np.max(np.abs(lam))), 1e-300)
    return np.asarray(np.sqrt(lam[keep])[:, None] * V[:, keep].T, dtype=float)


def _verify(
    At: FloatArray, Wt: FloatArray, Qt: FloatArray, Bt: FloatArray, R: FloatArray,
    Bwt: FloatArray, Pt: FloatArray, gamma: float, d: FloatArray, A: FloatArray,
    W: FloatArray, check_norm: bool = True,
) -> tuple[RiccatiSolution | None, str]:
    """Accept ``P̃`` only if residual, stability, P̃ ⪰ 0 and ν < γ hold (module docstring)."""
    res_m = At.T @ Pt + Pt @ At + Pt @ Wt @ Pt + Qt
    nP = float(np.linalg.norm(Pt))
    denom = float(np.linalg.norm(Qt)) + 2.0 * float(np.linalg.norm(At)) * nP + float(
        np.linalg.norm(Wt)) * nP**2
    r = float(np.linalg.norm(res_m)) / max(denom, 1e-300)
    if not np.isfinite(Pt).all() or not r <= RESIDUAL_TOL:
        return None, f"the Riccati residual {r:.3g} exceeds {RESIDUAL_TOL:g}"
    Acl_t = At + Wt @ Pt
    ev = np.linalg.eigvals(Acl_t)
    margin = _axis_tolerance(ev, float(np.linalg.norm(Acl_t, 1)))
    if np.any(ev.real >= -margin):
        i = int(np.argmax(ev.real + margin))
        return None, f"the closed loop A + W P is not Hurwitz (eigenvalue {ev[i]:.6g})"
    pe = np.linalg.eigvalsh(Pt)
    if pe[0] < -1e-9 * max(float(np.max(np.abs(pe))), 1e-300):
        return None, f"P is not positive semidefinite (smallest eigenvalue {pe[0]:.3g} in " \
                     "balanced coordinates)"
    nu, w_peak = float("nan"), float("nan")
    if Bwt.shape[1] > 0 and check_norm:
        Au = At - Bt @ np.linalg.solve(R, Bt.T @ Pt)
        Cz = np.vstack([_factor(Qt), _factor(np.linalg.inv(R)) @ Bt.T @ Pt])
        nu, w_peak = hinf_norm(Au, Bwt, Cz)
        if math.isfinite(gamma) and not nu <= gamma * (1.0 + NORM_RTOL):
            return None, (
                f"the central controller's closed-loop H∞ norm {nu:.8g} (at {w_peak:.4g} rad/s) "
                f"is not below γ = {gamma:.8g}"
            )
    P = d[:, None] * Pt * d[None, :]
    P = 0.5 * (P + P.T)
    A_cl = A + W @ P
    return RiccatiSolution(
        P, A_cl, r, ev.astype(np.complex128), nu, w_peak, d.copy()
    ), ""


def try_riccati(
    A: FloatArray, B_u: FloatArray, B_w: FloatArray, Q: FloatArray, R: FloatArray,
    gamma: float, *, refine: int = 3, quick: bool = False,
) -> tuple[RiccatiSolution | None, str]:
    """Solve in balanced coordinates and verify (module docstring); ``(None, reason)`` if not.

    ``quick`` (the γ* bisection only): skip the closed-loop norm when every Hamiltonian
    eigenvalue is at least 1e-6·|λ| off the axis, a million times the rounding of the axis
    test, where the stable/unstable split cannot be a rounding artefact.
    """
    n = A.shape[0]
    W = _weights(B_u, B_w, R, gamma)
    d = symplectic_balance(A, W, Q)
    At, Wt, Qt = _scaled(d, A, W, Q)
    Bt = d[:, None] * B_u
    Bwt = d[:, None] * B_w
    H = np.block([[At, Wt], [-Qt, -At.T]])
    why = ""
    far = False
    Pt: FloatArray | None = None
    if np.isfinite(H).all():
        try:
            T, Z, sdim = sla.schur(H, output="real", sort="lhp")
        except (np.linalg.LinAlgError, ValueError) as exc:
            # LAPACK's reordering moved an eigenvalue across the axis: it is within
            # roundoff of it
            T, Z, sdim = np.zeros_like(H), np.zeros_like(H), -1
            why = f"the Hamiltonian's stable subspace cannot be separated ({exc})"
        lam = _schur_eigenvalues(T)
        on = np.abs(lam.real) <= _axis_tolerance(lam, float(np.linalg.norm(H, 1)))
        far = bool(np.all(np.abs(lam.real) > 1e-6 * np.abs(lam)))
        if sdim < 0:
            pass
        elif np.any(on):
            k = int(np.argmin(np.abs(lam.real) / np.maximum(np.abs(lam), 1e-300)))
            why = (
                f"the Hamiltonian has {int(on.sum())} eigenvalue(s) on the imaginary axis "
                f"(e.g. λ = {lam[k]:.6g}, |Re λ|/|λ| = "
                f"{abs(lam[k].real) / max(abs(lam[k]), 1e-300):.2g})"
            )
        elif sdim != n:
            why = f"the Hamiltonian has {sdim} stable eigenvalues instead of {n}"
        else:
            X1, X2 = Z[:n, :n], Z[n:, :n]
            if np.linalg.cond(X1) > 1e12:
                why = "the stable invariant subspace is not a graph (X1 singular)"
            else:
                Pt = np.linalg.solve(X1.T, X2.T).T
                Pt = _newton(At, Wt, Qt, 0.5 * (Pt + Pt.T), refine)
    else:
        why = "the data are not finite"
    if Pt is not None:
        sol, why = _verify(At, Wt, Qt, Bt, R, Bwt, Pt, gamma, d, A, W,
                           check_norm=not (quick and far))
        if sol is not None:
            return sol, ""
    if not math.isfinite(gamma):
        # second route for the LQR case: scipy's balanced extended-pencil solver
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                X = sla.solve_continuous_are(A, B_u, Q, R, balanced=True)
        except (np.linalg.LinAlgError, ValueError):
            return None, why
        Ps = _newton(At, Wt, Qt, X / (d[:, None] * d[None, :]), refine)
        sol, why2 = _verify(At, Wt, Qt, Bt, R, Bwt, Ps, gamma, d, A, W)
        if sol is not None:
            return sol, ""
        why = f"{why}; scipy's balanced solver: {why2}"
    return None, why


def _newton(At: FloatArray, Wt: FloatArray, Qt: FloatArray, P: FloatArray,
            steps: int) -> FloatArray:
    """Newton refinement of a Riccati solution, kept only while the residual falls."""

    def res(P: FloatArray) -> FloatArray:
        return At.T @ P + P @ At + P @ Wt @ P + Qt

    for _ in range(steps):
        Acl = At + Wt @ P
        try:
            with warnings.catch_warnings():
                # scipy warns about near-singular Lyapunov operators; the step is then
                # rejected by the residual comparison below
                warnings.simplefilter("ignore", RuntimeWarning)
                D = sla.solve_continuous_lyapunov(Acl.T, -res(P))
        except (np.linalg.LinAlgError, ValueError):
            break
        Pn = P + 0.5 * (D + D.T)
        if np.linalg.norm(res(Pn)) < np.linalg.norm(res(P)):
            P = Pn
        else:
            break
    return P

def check_stabilizable(
    A: FloatArray, B_u: FloatArray, state_names: tuple[str, ...] | None = None
) -> None:
    """PBH test: raise :class:`StabilizabilityError` naming an unstabilisable mode.

    A mode λ with Re λ ≥ 0 is unstabilisable when ``rank [A − λI, B_u] < n``.
    """
    n = A.shape[0]
    w, vl = sla.eig(A, left=True, right=False)
    for i, lam in enumerate(w):
        if lam.real < -1e-12:
            continue
        left = vl[:, i]
        # left eigenvector orthogonal to B_u <=> uncontrollable mode
        if float(np.linalg.norm(left.conj() @ B_u)) <= 1e-9 * max(1.0, float(np.linalg.norm(B_u))):
            j = int(np.argmax(np.abs(left)))
            name = state_names[j] if state_names else f"x{j}"
            raise StabilizabilityError(
                f"the linearisation is not stabilisable: the mode λ = {lam:.6g} "
                f"(mostly in state '{name}') cannot be moved by the control input; "
                "add an actuator on it, or expand around another point",
                eigenvalue=complex(lam),
            )
    _ = n


def check_riccati_time(n: int, tests: int, time_limit: float | None, what: str) -> bool:
    r"""Size ``tests`` Riccati tests on ``n`` states; refuse them above the time limit.

    The estimate is ``tests`` · :data:`RICCATI_TEST_SECONDS` · (2n)³ seconds (each test
    factorises the 2n × 2n Hamiltonian); the limit is that of
    :func:`fjr_pin._memory.check_time` (``time_limit``, else ``FJR_PIN_TIME_LIMIT``, else
    none: a long estimate is printed and the work goes ahead).  E.g. the γ* bisection of
    a 200-link arm (n = 800): about 1.5 h.  Returns whether the estimate is long.
    """
    from fjr_pin._memory import check_time

    return check_time(
        tests * RICCATI_TEST_SECONDS * (2.0 * n) ** 3, time_limit,
        f"{what} on n = {n} states ({tests} Schur factorisations of the {2 * n} × {2 * n} "
        "Hamiltonian)",
        fix="design on a smaller model (lock joints with `joints=[...]`, or fewer links)",
    )


def game_riccati(
    A: FloatArray,
    B_u: FloatArray,
    B_w: FloatArray,
    Q: FloatArray,
    R: FloatArray,
    gamma: float,
    *,
    state_names: tuple[str, ...] | None = None,
    time_limit: float | None = None,
) -> RiccatiSolution:
    """Stabilising solution of the game Riccati equation at ``gamma`` (``inf``: LQR).

    ``time_limit`` [s]: see :func:`check_riccati_time` (the solve is sized before it starts).

    Raises
    ------
    StabilizabilityError
        If an unstable mode is uncontrollable.
    GammaError
        If ``gamma`` ≤ γ* (the message gives γ*).
    SolverError
        If no stabilising solution exists for another reason (e.g. an unobservable
        mode on the imaginary axis).
    """
    try:
        gamma = float(gamma)
    except (TypeError, ValueError):
        raise GammaError(
            f"`gamma` must be a positive number or inf, got {gamma!r}",
            gamma=float("nan"), gamma_star=float("nan"),
        ) from None
    if math.isnan(gamma) or gamma <= 0:
        raise GammaError(
            f"`gamma` must be > 0 (or inf for the LQR/HJB case), got {gamma}",
            gamma=gamma, gamma_star=float("nan"),
        )
    check_riccati_time(A.shape[0], 2, time_limit, "the game Riccati equation")
    check_finite(A=A, B_u=B_u, B_w=B_w, Q=Q, R=R)
    with np.errstate(over="ignore", invalid="ignore"):
        check_finite(**{"B_u R⁻¹ B_uᵀ": _weights(B_u, B_w, R, gamma)})
    sol, why = try_riccati(A, B_u, B_w, Q, R, gamma)
    if sol is not None:
        return sol
    check_stabilizable(A, B_u, state_names)
    if math.isfinite(gamma):
        lqr, why_lqr = try_riccati(A, B_u, B_w, Q, R, math.inf)
        if lqr is not None:
            gs = gamma_star(A, B_u, B_w, Q, R, time_limit=time_limit)
            raise GammaError(
                f"γ = {gamma:.6g} is at or below γ* = {gs:.6g} of the linearisation "
                f"({why}); choose γ > {gs:.6g} (try `fp.optimal_gamma(sys)`)",
                gamma=gamma,
                gamma_star=gs,
            )
        why = why_lqr
    raise SolverError(
        f"the Riccati equation has no stabilising solution even without disturbance "
        f"({why}); check that every mode on the imaginary axis is seen by the penalty "
        "(state_weight/output)",
    )


def gamma_star(
    A: FloatArray,
    B_u: FloatArray,
    B_w: FloatArray,
    Q: FloatArray,
    R: FloatArray,
    *,
    rtol: float = 1e-7,
    progress: bool | None = None,
    time_limit: float | None = None,
) -> float:
    """γ*: infimum of the γ for which the game Riccati equation has a stabilising P ⪰ 0.

    Bisection (geometric) on the solvability test, to relative accuracy ``rtol``.
    Returns 0.0 if the equation is solvable for every γ > 1e-12·γ_hi.  Each test is one
    Schur factorisation of the 2n × 2n Hamiltonian (O(n³)), about 40 tests in all; with
    ``progress`` (default: when stderr is a terminal) each test is shown, which matters
    from a few hundred states on.  Before any test, the bisection is sized
    (:func:`check_riccati_time`, :data:`GAMMA_STAR_TESTS` tests) and refused above
    ``time_limit`` [s] (default ``FJR_PIN_TIME_LIMIT``, else no limit; a long estimate is
    printed and the progress shown).
    """
    from fjr_pin._progress import progress as _progress

    if check_riccati_time(A.shape[0], GAMMA_STAR_TESTS, time_limit, "the γ* bisection"):
        progress = True if progress is None else progress
    # bracket search ≤ 2·41 tests, then ⌈log₂(log(hi/lo)/log(1+rtol))⌉ ≤ 24 halvings
    steps = iter(_progress(range(10**6), total=2 + 24 + 2 * 41, label="γ* bisection",
                           enabled=progress))

    check_finite(A=A, B_u=B_u, B_w=B_w, Q=Q, R=R)
    with np.errstate(over="ignore", invalid="ignore"):
        check_finite(**{"B_u R⁻¹ B_uᵀ": _weights(B_u, B_w, R, math.inf)})

    def ok(g: float) -> bool:
        next(steps, None)
        return try_riccati(A, B_u, B_w, Q, R, g, refine=1, quick=True)[0] is not None

    try:
        return _bisect(ok, rtol, A, B_u, B_w, Q, R)
    finally:
        if (sys.stderr.isatty() if progress is None else progress):
            sys.stderr.write("\n")


def _bisect(
    ok: Callable[[float], bool], rtol: float, A: FloatArray, B_u: FloatArray, B_w: FloatArray,
    Q: FloatArray, R: FloatArray,
) -> float:
    if not ok(math.inf):
        check_stabilizable(A, B_u)
        raise SolverError("the Riccati equation has no stabilising solution at γ = ∞")
    hi = 1.0
    while not ok(hi):
        hi *= 2.0
        if hi > 1e12:
            raise SolverError("γ* exceeds 1e12; the disturbance channel is not attenuable")
    lo = hi
    while ok(lo):
        lo /= 2.0
        if lo < 1e-12 * hi:
            return 0.0
    # ok(hi) and not ok(lo)
    while hi / lo - 1.0 > rtol:
        mid = math.sqrt(hi * lo)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    # the answer is a verified solution, closed-loop norm included
    for _ in range(100):
        if try_riccati(A, B_u, B_w, Q, R, hi, refine=1)[0] is not None:
            return hi
        hi *= 1.0 + rtol
    raise SolverError(f"γ* bisection ended at γ = {hi:.8g} without a verified solution")
