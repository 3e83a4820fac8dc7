r"""The game (H∞) algebraic Riccati equation and the optimal attenuation γ*.

For :math:`\dot x = A x + B_u u + B_w w`, :math:`z = [C x;\ R^{1/2} u]` and the supply
rate :math:`\tfrac12(\gamma^2|w|^2 - |z|^2)`, the quadratic value :math:`V = \tfrac12 x^T P x`
solves

.. math::  A^T P + P A + P\,(\gamma^{-2} B_w B_w^T - B_u R^{-1} B_u^T)\,P + C^T C = 0,

with :math:`P \succeq 0` and :math:`A_{cl} = A + (\gamma^{-2} B_w B_w^T - B_u R^{-1} B_u^T) P`
Hurwitz (the *stabilising* solution).  γ* is the infimum of the γ for which it exists.

The solution is computed from the ordered real Schur form of the Hamiltonian
:math:`H = \begin{bmatrix} A & W_0 \\ -Q & -A^T \end{bmatrix}`,
:math:`P = X_2 X_1^{-1}`, followed by Newton refinement steps
(:math:`A_{cl}^T \Delta + \Delta A_{cl} = -\mathcal R(P)`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from fjr_pin.exceptions import GammaError, SolverError, StabilizabilityError

FloatArray = NDArray[np.float64]

__all__ = ["RiccatiSolution", "game_riccati", "gamma_star", "check_stabilizable"]


@dataclass(frozen=True)
class RiccatiSolution:
    """Stabilising solution of the game Riccati equation and its diagnostics."""

    P: FloatArray
    A_cl: FloatArray
    residual: float  # ‖ARE(P)‖_F / max(1, ‖Q‖_F, ‖P‖_F)
    closed_loop_eigenvalues: NDArray[np.complex128]


def _weights(
    B_u: FloatArray, B_w: FloatArray, R: FloatArray, gamma: float
) -> FloatArray:
    W = -B_u @ np.linalg.solve(R, B_u.T)
    if math.isfinite(gamma):
        W = W + (B_w @ B_w.T) / gamma**2
    return 0.5 * (W + W.T)


def _try_riccati(
    A: FloatArray, W: FloatArray, Q: FloatArray, *, refine: int = 3
) -> tuple[RiccatiSolution | None, str]:
    n = A.shape[0]
    H = np.block([[A, W], [-Q, -A.T]])
    scale = max(1.0, float(np.linalg.norm(H, 1)))
    eig = np.linalg.eigvals(H)
    if np.min(np.abs(eig.real)) < 1e-9 * scale:
        return None, "the Hamiltonian has eigenvalues on the imaginary axis"
    T, Z, sdim = sla.schur(H, output="real", sort="lhp")
    if sdim != n:
        return None, f"the Hamiltonian has {sdim} stable eigenvalues instead of {n}"
    X1, X2 = Z[:n, :n], Z[n:, :n]
    if np.linalg.cond(X1) > 1e12:
        return None, "the stable invariant subspace is not a graph (X1 singular)"
    P = np.linalg.solve(X1.T, X2.T).T
    P = 0.5 * (P + P.T)

    def res(P: FloatArray) -> FloatArray:
        return A.T @ P + P @ A + P @ W @ P + Q

    for _ in range(refine):
        Acl = A + W @ P
        try:
            D = sla.solve_continuous_lyapunov(Acl.T, -res(P))
        except (np.linalg.LinAlgError, ValueError):
            break
        Pn = P + 0.5 * (D + D.T)
        if np.linalg.norm(res(Pn)) < np.linalg.norm(res(P)):
            P = Pn
        else:
            break
    Acl = A + W @ P
    ev = np.linalg.eigvals(Acl)
    if np.max(ev.real) >= 0:
        return None, "the closed loop A + W P is not Hurwitz"
    pmin = float(np.min(np.linalg.eigvalsh(P)))
    pscale = max(1.0, float(np.max(np.abs(P))))
    if pmin < -1e-9 * pscale:
        return None, f"P is not positive semidefinite (smallest eigenvalue {pmin:.3g})"
    r = float(np.linalg.norm(res(P))) / max(
        1.0, float(np.linalg.norm(Q)), float(np.linalg.norm(P))
    )
    return RiccatiSolution(P, Acl, r, ev.astype(np.complex128)), ""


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


def game_riccati(
    A: FloatArray,
    B_u: FloatArray,
    B_w: FloatArray,
    Q: FloatArray,
    R: FloatArray,
    gamma: float,
    *,
    state_names: tuple[str, ...] | None = None,
) -> RiccatiSolution:
    """Stabilising solution of the game Riccati equation at ``gamma`` (``inf``: LQR).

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
    W = _weights(B_u, B_w, R, gamma)
    sol, why = _try_riccati(A, W, Q)
    if sol is not None:
        return sol
    check_stabilizable(A, B_u, state_names)
    if math.isfinite(gamma):
        lqr, why_lqr = _try_riccati(A, _weights(B_u, B_w, R, math.inf), Q)
        if lqr is not None:
            gs = gamma_star(A, B_u, B_w, Q, R)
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
) -> float:
    """γ*: infimum of the γ for which the game Riccati equation has a stabilising P ⪰ 0.

    Bisection (geometric) on the solvability test, to relative accuracy ``rtol``.
    Returns 0.0 if the equation is solvable for every γ > 1e-12·γ_hi.
    """

    def ok(g: float) -> bool:
        return _try_riccati(A, _weights(B_u, B_w, R, g), Q, refine=0)[0] is not None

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
    return hi
