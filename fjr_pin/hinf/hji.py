r"""Taylor-series solution of the Hamilton–Jacobi–Isaacs equation (nonlinear H∞ control).

Problem
=======
For :math:`\dot x = f(x) + G_u(x) u + G_w(x) w` and the penalty
:math:`z = [h(x);\ R^{1/2} u]` with supply rate :math:`\tfrac12(\gamma^2|w|^2-|z|^2)`, the
HJI equation (the sign convention of the user guide, "The HJI solver") is

.. math::

   \mathcal H(V) := V_x f + \tfrac12 V_x\,(\gamma^{-2} G_w G_w^T - G_u R^{-1} G_u^T)\,V_x^T
   + \tfrac12 h^T h = 0,

with the saddle point :math:`u^* = -R^{-1} G_u^T V_x^T`, :math:`w^* = \gamma^{-2} G_w^T V_x^T`.
``gamma = inf`` is the Hamilton–Jacobi–Bellman equation (nonlinear optimal control,
Al'brekht's method).

Degree by degree
================
Write :math:`V = \sum_{k\ge2} V_k` (homogeneous parts).

* **k = 2** is the game Riccati equation, :math:`V_2 = \tfrac12 x^T P x`
  (:mod:`fjr_pin.riccati`).
* **k ≥ 3**: the degree-``k`` part of :math:`\mathcal H` is linear in :math:`V_k`,

  .. math::  \nabla V_k(x)\, A_{cl}\, x = -[\mathcal H(V_2 + \dots + V_{k-1})]_k,
             \qquad A_{cl} = A + (\gamma^{-2}B_wB_w^T - B_uR^{-1}B_u^T) P.

  The operator :math:`V\mapsto\nabla V\,A_{cl}x` is the Kronecker sum
  :math:`A_{cl}^T\oplus\dots\oplus A_{cl}^T` restricted to symmetric tensors.  With a
  complex Schur form :math:`A_{cl} = U T U^H` and :math:`x = U y` it becomes
  :math:`\tilde V \mapsto \nabla_y\tilde V\, T y`; on the monomial :math:`y^\alpha` it gives
  :math:`(\alpha\cdot\lambda)\, y^\alpha` plus monomials :math:`y^{\alpha-e_i+e_j}`, ``j > i``,
  of strictly higher *level* :math:`\sum_j j\,\alpha_j`.  The equation is therefore solved
  by forward substitution over levels (the symmetric-basis form of the N-way
  Bartels–Stewart recursion), after one Schur factorisation.  ``U = Z Q`` is built from
  the *real* Schur form (``Z`` orthogonal, 2 × 2 blocks) and the unitary 2 × 2 Schur
  vectors ``Q`` of its blocks, so the dense change of variables — the dominant cost — is
  done in real arithmetic, and the complex part only mixes monomials within each pair
  (:class:`~fjr_pin.hinf.schur.SchurCoordinates`).  The eigenvalue sums
  :math:`\alpha\cdot\lambda` are the diagonal; they are reported and a warning is raised
  when one comes close to zero.

A design of degree ``d`` (feedback polynomial of degree ``d``) needs ``V`` through degree
``d + 1`` and a system of degree ≥ ``d``.
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from fjr_pin._memory import check_memory, check_time
from fjr_pin._validation import FloatArray, as_bool, as_degree, as_real, as_states, readonly
from fjr_pin.exceptions import (
    ArgumentError,
    DegreeError,
    GammaError,
    ParameterError,
    SolverError,
)
from fjr_pin.hinf.designfile import FORMAT_VERSION, DesignRecord, read_record, write_record
from fjr_pin.hinf.fastpoly import FastEvaluator, evaluate_rows
from fjr_pin.hinf.hamiltonian import (
    coefficient_residuals,
    degree_operator,
    field_product,
    gradient_part,
    hamiltonian_part,
    inverse_sqrt,
    saddle_point,
)
from fjr_pin.hinf.penalty import GAMMA_MARGIN, check_gamma, input_weight_matrix, output_polynomial
from fjr_pin.hinf.polynomials import Polynomial, basis, n_monomials
from fjr_pin.hinf.riccati import RiccatiSolution, check_riccati_time, game_riccati, gamma_star
from fjr_pin.hinf.schur import SchurCoordinates, eigenvalue_sums, solve_triangular_operator
from fjr_pin.hinf.systems import PolynomialSystem

#: kept for compatibility: a degree is no longer judged by its imaginary part but by its own
#: residual (:func:`_solve_degree`)
IMAG_CHECK = 1e-6
#: largest relative residual of a degree's equation that :func:`solve_hji` accepts: below
#: :data:`~fjr_pin.hinf.designfile.HJI_TOLERANCE` (1e-7), so every solved design can be loaded
SOLVE_TOLERANCE = 1e-9

__all__ = [
    "FORMAT_VERSION",
    "HinfDesign",
    "HinfProblem",
    "check_memory",
    "coefficient_residuals",
    "estimate_memory",
    "estimate_seconds",
    "optimal_gamma",
    "solve_hji",
]


def estimate_memory(n: int, degree: int, n_inputs: int, n_disturbances: int) -> int:
    r"""Estimate the peak bytes of a degree-``degree`` HJI solve with ``n`` states.

    Peak bytes of a degree-``degree`` HJI solve with ``n`` states (a conservative estimate),
    in closed form: O(1) in ``degree``.

    With :math:`N_k = \binom{n+k-1}{k}` (monomials of degree k), ``K = degree + 1`` and
    :math:`M_s = N_{\lfloor s/2\rfloor} N_{\lceil s/2\rceil} = \max_{a+b=s} N_a N_b`
    (log-concavity), the largest arrays of the top degree are the Schur change of variables
    (``n·M_{K−1}`` complex numbers, four live copies), the pairwise products of the
    Hamiltonian (``M_K``, with index tables) and the products ``G(x)ᵀ∇V`` (``M_{K−1}·cols``);
    they grow with k, so their maximum is at k = K.  Summed over the degrees (hockey stick
    :math:`\sum_{k\le K} N_k = \binom{n+K}{K}`, :math:`\sum_{k\le K} kN_k = n\binom{n+K}{K-1}`)
    come the monomial tables, the stored parts of V and the cached product tables
    :math:`\sum_{c\le K}\sum_{a\le c/2} N_aN_{c-a}`, from Vandermonde's
    :math:`\sum_{a=0}^{c} N_aN_{c-a} = \binom{2n+c-1}{c}`.  Before any big integer is
    formed, the leading term is bounded in floating point (``lgamma``); above 2⁷⁰ bytes that
    bound is returned (it is enough to refuse the request).  Within 1.3 % of (and never below)
    the term-by-term sum of the previous version for n ≤ 40, d ≤ 8.
    """
    cols = max(n_inputs, n_disturbances, 1)
    K = int(degree) + 1  # highest degree of V

    def log2N(k: int) -> float:
        if k <= 0:
            return 0.0
        return (math.lgamma(n + k) - math.lgamma(k + 1) - math.lgamma(n)) / math.log(2)

    lead = max(
        log2N(K // 2) + log2N(K - K // 2) + math.log2(40),
        math.log2(n) + log2N((K - 1) // 2) + log2N(K - 1 - (K - 1) // 2) + 6,
        2 * math.log2(K) + math.log2(3),  # the cached tables hold ≥ K²/8 entries
    )
    if lead > 70.0:
        return int(2.0 ** min(lead, 1000.0))
    C = math.comb

    def N(k: int) -> int:
        return C(n + k - 1, k) if k >= 0 else 0

    def M(s_: int) -> int:
        return N(s_ // 2) * N(s_ - s_ // 2)

    big = tables = 0
    if K >= 3:
        big = max(n * M(K - 1) * 64, M(K) * 40, M(K - 1) * cols * 16)
        sN = C(n + K, K) - C(n + 2, 2)  # Σ_{k=3}^{K} N_k
        skN = n * C(n + K, K - 1) - n * C(n + 2, 1)  # Σ_{k=3}^{K} k N_k
        sN1 = C(n + K - 1, K - 1) - C(n + 1, 1)  # Σ_{k=3}^{K} N_{k−1}
        tables = 2 * n * sN + 8 * skN + 8 * n * sN1
    full = C(2 * n + K, K) - 1 - 2 * n  # Σ_{c=2}^{K} C(2n+c−1, c)
    ends = 2 * (C(n + K, K) - 1 - n)  # Σ_{c=2}^{K} 2 N_c
    J = K // 2
    mids = N(J) * (C(n + J, J) - 1)  # ≥ Σ_{j=1}^{J} N_j²
    cached = (full - ends + mids) // 2 * 24
    base = 300 * 2**20  # interpreter, numpy, pinocchio
    return int(big + tables + cached + base + C(n + K, K) * 32)


#: Seconds per unit of :func:`estimate_seconds`'s work count: 4.7e-7 fits the measured
#: CPU times of n = 28 at degree 4 (3.2 s) and HJB degree 3 at n = 64 (5.8 s) on the
#: project's 2-core test machine (README, "HJI solver speed"); it predicts 33 s for n = 28
#: at degree 5 (measured 35 s).  Small problems take longer than this (fixed overheads).
HJI_SECONDS_PER_UNIT = 5e-7


def estimate_seconds(n: int, degree: int) -> float:
    r"""Estimate the seconds the degrees 3..``degree + 1`` of an HJI solve take.

    The work of degree k is dominated by the change of variables of the right-hand side
    (:math:`n M_{k-1}` entries) and the pairwise products of the Hamiltonian
    (:math:`M_k`), with :math:`M_s = N_{\lfloor s/2\rfloor}N_{\lceil s/2\rceil}` as in
    :func:`estimate_memory`; the estimate is :data:`HJI_SECONDS_PER_UNIT` ·
    :math:`\sum_{k=3}^{d+1} (n M_{k-1} + M_k)`.  At most 63 terms (degrees above 64 are
    refused before), each in floating point: O(1).
    """
    def N(k: int) -> float:
        return math.exp(math.lgamma(n + k) - math.lgamma(k + 1) - math.lgamma(n)) if k > 0 \
            else 1.0

    def M(s_: int) -> float:
        return N(s_ // 2) * N(s_ - s_ // 2)

    work = sum(n * M(k - 1) + M(k) for k in range(3, min(int(degree), 64) + 2))
    return HJI_SECONDS_PER_UNIT * work


# ------------------------------------------------------------------ problem
class HinfProblem:
    """A nonlinear H∞ state-feedback problem, inspectable before it is solved.

    Parameters
    ----------
    sys : PolynomialSystem
        The plant (deviation dynamics, ``f(0) = 0``).
    gamma : float
        Attenuation level γ > γ*; ``inf`` gives the HJB (optimal control) problem.
    state_weight : (n, n) matrix or (n,) vector, optional
        ``Q`` in ``h(x) = Q^{1/2} x``; default ``I``.
    output : list of sympy expressions in the state names, or Polynomial, optional
        A polynomial penalty ``h(x)`` (e.g. the paper's ``5000 x1 + 12000 x1² + 15000 x1³``).
    input_weight : scalar, (m,) or (m, m), optional
        ``R``; default ``I``.
    """

    def __init__(
        self,
        sys: PolynomialSystem,
        gamma: float,
        state_weight: Any = None,
        output: Any = None,
        input_weight: Any = None,
    ) -> None:
        if not isinstance(sys, PolynomialSystem):
            raise ArgumentError(
                f"`sys` must be a PolynomialSystem (from robot.taylor or "
                f"PolynomialSystem.from_sympy), got {type(sys).__name__}"
            )
        self.sys = sys
        self.gamma = check_gamma(gamma)
        self.h = output_polynomial(sys, state_weight, output)
        self.R = input_weight_matrix(sys.n_inputs, input_weight)
        C = np.asarray(self.h.homogeneous(1).T, dtype=float)
        self.C: FloatArray = C
        self.Q: FloatArray = C.T @ C
        self._riccati: RiccatiSolution | None = None
        self._gamma_star: float | None = None

    # -- linearisation
    @property
    def n_states(self) -> int:
        """Number of states ``n`` of the system."""
        return self.sys.n_states

    @property
    def A(self) -> FloatArray:
        """Jacobian of the drift at 0, shape ``(n, n)``."""
        return self.sys.A

    @property
    def B_u(self) -> FloatArray:
        """``G_u(0)``, shape ``(n, m)``."""
        return self.sys.B_u

    @property
    def B_w(self) -> FloatArray:
        """``G_w(0)``, shape ``(n, p)``."""
        return self.sys.B_w

    @property
    def gamma_star(self) -> float:
        """γ* of the linearisation (computed once, by bisection to relative 1e-7)."""
        if self._gamma_star is None:
            self._gamma_star = gamma_star(self.A, self.B_u, self.B_w, self.Q, self.R)
        return self._gamma_star

    def riccati(self, *, time_limit: float | None = None) -> RiccatiSolution:
        """The stabilising solution of the degree-2 (game Riccati) equation.

        A finite γ must exceed γ* by a relative margin of ``GAMMA_MARGIN`` (1e-6): the
        equation is also solved at γ/(1 + margin), and if that fails γ is refused with
        γ* (near γ* the solution is unbounded and the design meaningless).  Each solve is
        sized first (``time_limit`` [s], :func:`~fjr_pin.hinf.riccati.check_riccati_time`).
        """
        if self._riccati is None:
            try:
                sol = game_riccati(
                    self.A, self.B_u, self.B_w, self.Q, self.R, self.gamma,
                    state_names=self.sys.state_names, time_limit=time_limit,
                )
                if math.isfinite(self.gamma):
                    try:
                        game_riccati(self.A, self.B_u, self.B_w, self.Q, self.R,
                                     self.gamma / (1.0 + GAMMA_MARGIN),
                                     time_limit=time_limit)
                    except (GammaError, SolverError):
                        gs = self.gamma_star
                        raise GammaError(
                            f"γ = {self.gamma:.8g} is within a relative {GAMMA_MARGIN:g} of "
                            f"γ* = {gs:.8g}, where the Riccati solution blows up; choose "
                            f"γ > {gs * (1 + 10 * GAMMA_MARGIN):.8g}",
                            gamma=self.gamma, gamma_star=gs,
                        ) from None
                self._riccati = sol
            except SolverError as exc:
                exc.problem = self
                exc.degree = 2
                raise
        return self._riccati

    def unknowns(self, degree: int) -> dict[int, int]:
        """Unknowns per degree ``k = 2..degree+1`` of ``V`` in the monomial basis."""
        return {k: n_monomials(self.n_states, k) for k in range(2, degree + 2)}

    def memory_estimate(self, degree: int) -> int:
        """Peak bytes the solver needs for a design of ``degree`` (see :func:`estimate_memory`)."""
        return estimate_memory(
            self.n_states, degree, self.sys.n_inputs, self.sys.n_disturbances
        )

    def __repr__(self) -> str:
        g = "inf" if math.isinf(self.gamma) else f"{self.gamma:.6g}"
        return (
            f"HinfProblem(n_states={self.n_states}, n_inputs={self.sys.n_inputs}, "
            f"n_disturbances={self.sys.n_disturbances}, gamma={g}, "
            f"output_degree={self.h.degree})"
        )


def optimal_gamma(
    sys: PolynomialSystem,
    state_weight: Any = None,
    output: Any = None,
    input_weight: Any = None,
) -> float:
    """γ* of the linearisation of ``sys`` with the given penalty (relative accuracy 1e-7)."""
    return HinfProblem(sys, math.inf, state_weight, output, input_weight).gamma_star


# ------------------------------------------------------------------- design


#: largest N × (monomials) evaluated by the feedback chains at once (else chunked u_poly)
_CHAIN_VALUES = 1 << 20

@dataclass(frozen=True, eq=False)
class HinfDesign(DesignRecord):
    r"""A solved nonlinear H∞ design: :math:`V`, :math:`u^*(x)`, :math:`w^*(x)` and diagnostics.

    All evaluation methods accept one state ``(n,)`` or a batch ``(N, n)``.  The fields
    are those of :class:`~fjr_pin.hinf.designfile.DesignRecord` (what a design file
    holds); :meth:`from_record` builds a design from one.
    """

    _grad: Polynomial | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("P", "R", "closed_loop_eigenvalues", "game_eigenvalues"):
            object.__setattr__(self, name, readonly(getattr(self, name), dtype=None))
        if self._grad is None:
            object.__setattr__(self, "_grad", self.V.jacobian())
        self._prepare_fast()

    def _prepare_fast(self) -> None:
        """Build the one-state evaluator of the feedback (:class:`~.fastpoly.FastEvaluator`)."""
        object.__setattr__(self, "_fast", FastEvaluator.build(self.n_states, self.u_poly.coeffs))

    # ------------------------------------------------------------- sizes
    def eigenvalue_sums(self, k: int) -> NDArray[np.complex128]:
        """Return the diagonal of the degree-``k`` HJI operator.

        The k-fold sums ``α·λ`` (``|α| = k``) of the eigenvalues λ of the game closed loop
        ``A_cl = A + (γ⁻²B_wB_wᵀ − B_uR⁻¹B_uᵀ)P``: the diagonal of the degree-k HJI operator,
        in the monomial order.  None may vanish; all have negative real part.
        """
        lam = np.asarray(self.game_eigenvalues)
        return cast(NDArray[np.complex128], eigenvalue_sums(basis(lam.size), k, lam))

    # --------------------------------------------------------- evaluation
    def value(self, x: ArrayLike) -> NDArray[np.float64]:
        """``V(x)``, shape ``()`` or ``(N,)``."""
        pts, single = as_states(x, "x", self.n_states)
        out = self.V(pts)
        return out[0] if single else out

    def gradient(self, x: ArrayLike) -> NDArray[np.float64]:
        """``∇V(x)``, shape ``(n,)`` or ``(N, n)``."""
        pts, single = as_states(x, "x", self.n_states)
        assert self._grad is not None
        out = self._grad(pts)
        return out[0] if single else out

    def feedback(self, x: ArrayLike) -> NDArray[np.float64]:
        """``u*(x) = −R⁻¹ G_uᵀ ∇Vᵀ`` truncated at the design degree, ``(m,)`` or ``(N, m)``."""
        if (
            type(x) is np.ndarray
            and x.ndim == 1
            and x.shape[0] == self.n_states
            and x.dtype == np.float64
        ):
            out = self._feedback_one(x)
            if not math.isfinite(sum(out.tolist())):  # NaN/inf in x propagates (cheap check)
                as_states(x, "x", self.n_states)  # raises with a clear message on NaN/inf
            return out
        pts, single = as_states(x, "x", self.n_states)
        if single:
            return self.u_poly(pts)[0]  # type: ignore[no-any-return]
        return self.feedback_rows(pts)

    def feedback_rows(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`feedback` at stacked states ``X`` (N, n), finite float64, not validated.

        The simulators' hot path (their states are checked already).  A large polynomial
        by the compiled kernel row by row (:meth:`~fjr_pin.hinf.fastpoly.FastEvaluator.rows`);
        else up to ``_CHAIN_VALUES`` monomial values by
        :func:`~fjr_pin.hinf.fastpoly.evaluate_rows`, beyond that by the chunked ``u_poly``.
        """
        fast: FastEvaluator = self._fast  # type: ignore[attr-defined]
        if fast.compiled:  # the compiled kernel, row by row
            return fast.rows(np.ascontiguousarray(X))
        if X.shape[0] * fast.total > _CHAIN_VALUES:
            return self.u_poly(X)
        return evaluate_rows(X, fast.steps, fast.coef_t, fast.total)

    def _feedback_one(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        fast: FastEvaluator = self._fast  # type: ignore[attr-defined]
        return fast(x if x.flags.c_contiguous and x.flags.writeable else np.array(x))

    def worst_disturbance(self, x: ArrayLike) -> NDArray[np.float64]:
        """``w*(x) = γ⁻² G_wᵀ ∇Vᵀ`` truncated at the design degree, ``(p,)`` or ``(N, p)``."""
        pts, single = as_states(x, "x", self.n_states)
        out = self.w_poly(pts)
        return out[0] if single else out

    def hji_residual(self, x: ArrayLike) -> NDArray[np.float64]:
        r"""Left side :math:`\mathcal H(V)(x)` of the HJI for the truncated ``V``.

        Evaluated with the system's own (truncated) ``f``, ``G_u``, ``G_w`` and ``h``; it
        vanishes to order ``degree + 2`` at the origin.
        """
        pts, single = as_states(x, "x", self.n_states)
        sys_ = self.system
        assert self._grad is not None
        Vx = self._grad(pts)
        f = sys_.f(pts)
        gu = np.einsum("ni,nij->nj", Vx, sys_.g_u(pts))
        gw = np.einsum("ni,nij->nj", Vx, sys_.g_w(pts))
        hh = self.h(pts)
        Rinv_gu = np.linalg.solve(self.R, gu.T).T
        ig2 = 0.0 if math.isinf(self.gamma) else self.gamma**-2
        out = (
            np.einsum("ni,ni->n", Vx, f)
            + 0.5 * ig2 * np.einsum("ni,ni->n", gw, gw)
            - 0.5 * np.einsum("ni,ni->n", gu, Rinv_gu)
            + 0.5 * np.einsum("ni,ni->n", hh, hh)
        )
        return cast(FloatArray, out[0] if single else out)

    # --------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the design to an ``.npz`` file (atomically; exact round trip).

        The one implementation is :func:`fjr_pin.hinf.designfile.write_record` (an existing
        file is replaced only if it is an fjr_pin design file, or with ``overwrite``).
        """
        return write_record(self, path, overwrite=overwrite)

    @classmethod
    def from_record(cls, record: DesignRecord) -> HinfDesign:
        """The design whose fields are those of ``record`` (e.g. from :func:`read_record`)."""
        return cls(**record.record_fields())

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, expect: dict[str, Any] | None = None
    ) -> HinfDesign:
        """Read and validate a design written by :meth:`save`.

        The one validated path is :func:`fjr_pin.hinf.designfile.read_record` (sizes checked
        before inflating, shapes, finiteness, γ > γ*, the Riccati equation); every failure
        is a :class:`~fjr_pin.exceptions.DesignFileError`.  ``expect`` (optional) maps
        metadata keys (e.g. ``"model_hash"``) to the values they must have; differences
        raise :class:`DesignMismatchError` listing them.
        """
        return cls.from_record(read_record(path, expect=expect))

    def __repr__(self) -> str:
        g = "inf" if math.isinf(self.gamma) else f"{self.gamma:.6g}"
        return (
            f"HinfDesign(n_states={self.n_states}, degree={self.degree}, gamma={g}, "
            f"max Re λ(A_cl)={np.max(self.closed_loop_eigenvalues.real):.4g})"
        )



# ------------------------------------------------------------------ solver
def solve_hji(
    problem: HinfProblem,
    degree: int = 3,
    *,
    memory_limit: int | None = None,
    time_limit: float | None = None,
    progress: bool | None = None,
    eigenvalue_warning: float = 1e-8,
) -> HinfDesign:
    r"""Solve the HJI equation of ``problem`` by Taylor series; return the design.

    Parameters
    ----------
    problem : HinfProblem
    degree : int
        Degree ``d ≥ 1`` of the feedback ``u(x)``; ``V`` is computed through ``d + 1``.
        ``d = 1`` is the linear H∞ (Riccati) design.
    memory_limit : int, optional
        Byte budget; default 80 % of the memory available now.  A degree whose
        :meth:`HinfProblem.memory_estimate` exceeds it is refused before allocating.
    time_limit : float, optional
        Time budget [s] of the Riccati step (4 Schur factorisations of the 2n × 2n
        Hamiltonian, :func:`~fjr_pin.hinf.riccati.check_riccati_time`) and of the higher
        degrees (:func:`estimate_seconds`), each refused before it starts when its estimate
        is above; default ``FJR_PIN_TIME_LIMIT``, else no limit (a long estimate is
        printed on stderr, and the progress shown).
    progress : bool, optional
        Print one line per degree to stderr (default: when stderr is a terminal).
    eigenvalue_warning : float
        Warn when the smallest eigenvalue sum ``|α·λ|`` of a degree falls below this
        times ``k·max|λ|`` (a near-resonance: the solution of that degree is ill conditioned).

    Raises
    ------
    DegreeError, GammaError, StabilizabilityError, SolverError, MemoryBudgetError,
    TimeBudgetError
    """
    if not isinstance(problem, HinfProblem):
        raise ArgumentError(f"`problem` must be an HinfProblem, got {type(problem).__name__}")
    degree = as_degree(degree)
    progress = None if progress is None else as_bool(progress, "progress")
    eigenvalue_warning = as_real(eigenvalue_warning, "eigenvalue_warning")
    if eigenvalue_warning < 0:
        raise ParameterError(f"`eigenvalue_warning` must be >= 0, got {eigenvalue_warning!r}"
                             "; pass a small relative tolerance such as 1e-8 (0: no warning)")
    sys_ = problem.sys
    if sys_.degree < degree:
        raise DegreeError(
            f"a design of degree {degree} needs a system of degree >= {degree}, but the "
            f"system has degree {sys_.degree}; expand it with `degree={degree}`"
        )
    check_memory(
        problem.memory_estimate(degree), memory_limit,
        f"a degree-{degree} design with n = {problem.n_states} states",
    )
    n = problem.n_states
    long = degree >= 2 and check_time(
        estimate_seconds(n, degree), time_limit, f"the degrees 3..{degree + 1} of a "
        f"degree-{degree} design with n = {n} states", fix="lower `degree` or design on a "
        "smaller model")
    if problem._riccati is None:
        long |= check_riccati_time(n, 4, time_limit,
                                   f"a degree-{degree} design (its Riccati step)")
    show = (sys.stderr.isatty() or long) if progress is None else progress
    t0 = time.perf_counter()
    ric = problem.riccati(time_limit=time_limit)
    times = {2: time.perf_counter() - t0}
    sizes = {2: n_monomials(n, 2)}
    P = ric.P
    bas = basis(n)
    # V_2 = 1/2 x^T P x in the monomial basis
    ms2 = bas.multisets(2)
    i, j = ms2[:, 0], ms2[:, 1]
    v2 = np.where(i == j, 0.5 * P[i, j], P[i, j])
    V: dict[int, NDArray[Any]] = {2: v2}
    grads = {2: gradient_part(n, 2, v2)}  # ∇V_k, each computed once (residual, u*, w*, ∇V)
    products: dict[Any, Any] = {}  # G_uᵀ∇V, G_wᵀ∇V by degree, continued degree by degree
    eig_min: dict[int, float] = {}
    accuracy: dict[int, tuple[float, str]] = {}
    ig2 = 0.0 if math.isinf(problem.gamma) else problem.gamma**-2
    Rinv_half = inverse_sqrt(problem.R)
    if show:
        print(
            f"[fjr_pin] degree 2 (Riccati): n = {n}, {sizes[2]} unknowns, "
            f"{times[2]:.3f} s", file=sys.stderr,
        )
    if degree >= 2:
        schur = SchurCoordinates(ric.A_cl)
        lam = schur.eigenvalues
        for k in range(3, degree + 2):
            tk = time.perf_counter()
            rhs = -hamiltonian_part(k, V, sys_, problem.h, Rinv_half, ig2, grads, products)
            D_min = float(np.min(np.abs(eigenvalue_sums(bas, k, lam))))
            eig_min[k] = D_min
            if D_min < eigenvalue_warning * k * float(np.max(np.abs(lam))):
                warnings.warn(
                    f"degree {k}: an eigenvalue sum of A_cl is {D_min:.3g}, close to zero; "
                    "the HJI solution of this degree is ill conditioned",
                    RuntimeWarning,
                    stacklevel=2,
                )
            vx, rel, how, grads[k] = _solve_degree(n, k, schur, rhs, ric.A_cl)
            accuracy[k] = (rel, how)
            if not rel <= SOLVE_TOLERANCE:
                raise SolverError(
                    f"degree {k}: the HJI equation of this degree is solved only to a "
                    f"relative residual of {rel:.3g} > {SOLVE_TOLERANCE:g} (Schur solve, "
                    f"iterative refinement{' and the dense solve' if how == 'dense' else ''}"
                    f"); an eigenvalue sum of A_cl near zero (smallest {D_min:.3g}) or "
                    "nearly equal eigenvalues make it ill conditioned: choose a larger γ or "
                    "another state_weight",
                    degree=k,
                    problem=problem,
                )
            if not np.all(np.isfinite(vx)):
                raise SolverError(f"degree {k}: non-finite coefficients", degree=k, problem=problem)
            V[k] = vx
            times[k] = time.perf_counter() - tk
            sizes[k] = bas.size(k)
            if show:
                print(
                    f"[fjr_pin] degree {k}: {sizes[k]} unknowns "
                    f"(Kronecker basis: {n**k}), {times[k]:.3f} s",
                    file=sys.stderr,
                )
    # assemble V, u*, w*
    dV = degree + 1
    # the arrays were built for the design: adopted, not copied (read-only from here)
    Vpoly = Polynomial.adopt(
        n, (), tuple(V.get(k, np.zeros(bas.size(k))) for k in range(dV + 1))
    )
    u_coeffs, w_coeffs = saddle_point(sys_, V, problem.R, ig2, degree, grads, products)
    m = sys_.n_inputs
    p = sys_.n_disturbances
    Rinv = np.linalg.inv(problem.R)
    return HinfDesign(
        gamma=problem.gamma,
        degree=degree,
        P=P,
        V=Vpoly,
        u_poly=Polynomial.adopt(n, (m,), tuple(u_coeffs)),
        w_poly=Polynomial.adopt(n, (p,), tuple(w_coeffs)),
        closed_loop_eigenvalues=np.linalg.eigvals(
            problem.A - problem.B_u @ Rinv @ problem.B_u.T @ P
        ).astype(np.complex128),
        system=sys_,
        h=problem.h,
        R=problem.R,
        riccati_residual=ric.residual,
        solve_times=times,
        sizes=sizes,
        eigenvalue_sum_min=eig_min,
        game_eigenvalues=np.linalg.eigvals(ric.A_cl).astype(np.complex128),
        total_time=time.perf_counter() - t0,
        metadata={**sys_.metadata,
                  "hji_residuals": {k: r for k, (r, _) in accuracy.items()},
                  "hji_solves": {k: h for k, (_, h) in accuracy.items()}},
        _grad=Polynomial.adopt(n, (n,), (np.zeros((1, n)),
                                         *(grads[k] for k in range(2, dV + 1)))),
    )


#: Iterative-refinement steps of a degree's Schur solve before the dense fallback (the
#: stiff UR5 of k = 1e5, J = 1e-3 needs 3 at degree 4: 2.2e-7 → 2.9e-7 → 7.0e-8 → 3.0e-10).
REFINE_STEPS = 6
#: Largest number of unknowns of a degree solved densely when the Schur solve stalls.
DENSE_UNKNOWNS = 3000


def _solve_degree(n: int, k: int, schur: SchurCoordinates, rhs: FloatArray,
                  A_cl: FloatArray) -> tuple[FloatArray, float, str, FloatArray]:
    r"""Solve :math:`\nabla V_k A_{cl}x = \text{rhs}` and judge it by its own residual.

    The Schur-coordinates solve (:func:`solve_triangular_operator`) is followed by
    iterative refinement: the residual :math:`r = \nabla V_k A_{cl}x - \text{rhs}` is
    computed in the original (real) coordinates and the correction solves the same
    equation with :math:`-r`, up to :data:`REFINE_STEPS` times while the relative residual
    is above :data:`SOLVE_TOLERANCE` (where the change of variables loses accuracy, e.g. on
    stiff drives with widely spread eigenvalues); the best iterate is kept.  If the residual
    is still above, a degree with at most :data:`DENSE_UNKNOWNS` unknowns is solved densely
    (the operator assembled column by column, LU, then refined).  Returns the real
    coefficients, the relative residual
    ``max|r| / max(max|rhs|, max|∇V_k A_cl x|)`` and the method (``"schur"``,
    ``"refined"`` or ``"dense"``), and the gradient of the coefficients
    (:func:`~fjr_pin.hinf.hamiltonian.gradient_part`, computed for the residual).  A degree
    is accepted by this residual only.
    """

    def schur_solve(b: FloatArray) -> FloatArray:
        v_z = solve_triangular_operator(n, k, schur.T, schur.to_schur(k, b))
        return schur.from_schur(k, v_z)[0]

    def residual(v: FloatArray) -> tuple[FloatArray, float, FloatArray]:
        grad = gradient_part(n, k, v)
        lin = field_product(n, k, grad, A_cl)
        r = lin - rhs
        size = max(float(np.max(np.abs(rhs), initial=0.0)),
                   float(np.max(np.abs(lin), initial=0.0)), 1e-300)
        bad = not np.all(np.isfinite(r))
        return r, math.inf if bad else float(np.max(np.abs(r), initial=0.0)) / size, grad

    v = schur_solve(rhs)
    r, rel, grad = residual(v)
    how = "schur"
    best = (rel, v, how, grad)
    for _ in range(REFINE_STEPS):  # not monotone: keep the best iterate
        if rel <= SOLVE_TOLERANCE or not math.isfinite(rel):
            break
        v = v - schur_solve(r)
        r, rel, grad = residual(v)
        if rel < best[0]:
            best = (rel, v, "refined", grad)
    rel, v, how, grad = best
    N = rhs.size
    if not rel <= SOLVE_TOLERANCE and N <= DENSE_UNKNOWNS:
        L = np.empty((N, N))
        e = np.zeros(N)
        for j in range(N):
            e[j] = 1.0
            L[:, j] = degree_operator(n, k, e, A_cl)
            e[j] = 0.0
        lu = sla.lu_factor(L)
        vd = sla.lu_solve(lu, rhs)
        rd, reld, gd = residual(vd)
        for _ in range(REFINE_STEPS):
            if reld <= SOLVE_TOLERANCE:
                break
            vd = vd - sla.lu_solve(lu, rd)
            rd, reld, gd = residual(vd)
        if reld < rel:
            v, rel, how, grad = vd, reld, "dense", gd
    return np.asarray(v, dtype=float), rel, how, grad
