"""The penalty z = [h(x); R^{1/2} u] and the attenuation level γ of an H∞ problem, validated.

``h(x)`` is either Q^{1/2} x (``state_weight`` Q, a matrix or a per-state vector) or a
polynomial ``output`` (sympy expressions in the state names, or a
:class:`~fjr_pin.hinf.polynomials.Polynomial`); R is ``input_weight``.  The supply rate is
½(γ²|w|² − |z|²); γ = ∞ gives the HJB problem.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from fjr_pin.exceptions import DimensionError, GammaError, ParameterError
from fjr_pin.hinf.polynomials import Polynomial
from fjr_pin.hinf.systems import PolynomialSystem

__all__ = ["check_gamma", "input_weight_matrix", "output_polynomial"]

FloatArray = NDArray[np.float64]


def output_polynomial(
    sys_: PolynomialSystem, state_weight: Any, output: Any
) -> Polynomial:
    """The penalty output ``h(x)`` as a polynomial with ``h(0) = 0``."""
    n = sys_.n_states
    if output is not None and state_weight is not None:
        raise ParameterError(
            "give either `state_weight` (h = Q^{1/2} x) or `output` (polynomial h), not both"
        )
    if output is None:
        if state_weight is None:
            Q = np.eye(n)
        else:
            q = np.asarray(state_weight, dtype=float)
            if q.ndim == 1:
                if q.shape != (n,):
                    raise DimensionError(
                        f"`state_weight` as a vector must have {n} entries, has {q.shape[0]}"
                    )
                Q = np.diag(q)
            elif q.shape == (n, n):
                Q = 0.5 * (q + q.T)
            else:
                raise DimensionError(
                    f"`state_weight` must be a ({n}, {n}) matrix or a length-{n} vector, "
                    f"got shape {q.shape}"
                )
            if not np.all(np.isfinite(Q)):
                raise ParameterError("`state_weight` contains NaN or inf")
        w, v = np.linalg.eigh(Q)
        if np.min(w) < -1e-12 * max(1.0, float(np.max(np.abs(w)))):
            raise ParameterError(
                f"`state_weight` must be positive semidefinite; its smallest eigenvalue "
                f"is {np.min(w):.3g}"
            )
        C = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T  # symmetric square root
        return Polynomial.linear(C)
    if isinstance(output, Polynomial):
        h = output
        if h.n_vars != n or len(h.shape) != 1:
            raise DimensionError(
                f"`output` must be a vector polynomial in {n} variables, got {h.n_vars} "
                f"variables and shape {h.shape}"
            )
    else:
        import sympy as sp

        syms = [sp.Symbol(s) for s in sys_.state_names]
        names = {str(s): s for s in syms}
        exprs = [sp.sympify(e, locals=names) if isinstance(e, str) else e for e in output]
        free = set().union(*(sp.sympify(e).free_symbols for e in exprs))
        unknown = sorted(str(s) for s in free if str(s) not in sys_.state_names)
        if unknown:
            raise ParameterError(
                f"`output` uses symbols {unknown} that are not states; the states are "
                f"{list(sys_.state_names)}"
            )
        deg = max(sys_.degree + 1, 1)
        for e in exprs:
            try:
                deg = max(deg, int(sp.Poly(sp.sympify(e), *syms).total_degree()))
            except sp.PolynomialError:
                pass
        h = Polynomial.from_sympy(exprs, syms, deg)
    if np.any(h.coeffs[0] != 0):
        raise ParameterError("`output` must vanish at the origin (h(0) = 0)")
    return h


def input_weight_matrix(m: int, input_weight: Any) -> FloatArray:
    """R as a symmetric positive definite (m, m) matrix from None (I), a scalar, (m,) or (m, m)."""
    if input_weight is None:
        return np.eye(m)
    r = np.asarray(input_weight, dtype=float)
    if r.ndim == 0:
        r = r * np.eye(m)
    elif r.ndim == 1:
        if r.shape != (m,):
            raise DimensionError(f"`input_weight` vector must have {m} entries, has {r.size}")
        r = np.diag(r)
    if r.shape != (m, m):
        raise DimensionError(f"`input_weight` must be ({m}, {m}), got {r.shape}")
    r = 0.5 * (r + r.T)
    if not np.all(np.isfinite(r)) or np.min(np.linalg.eigvalsh(r)) <= 0:
        raise ParameterError("`input_weight` R must be symmetric positive definite")
    return cast(FloatArray, r)


def check_gamma(gamma: Any) -> float:
    """γ as a float > 0 (``inf`` allowed: the HJB problem)."""
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise ParameterError(f"`gamma` must be a positive number or inf, got {gamma!r}") from None
    if math.isnan(g) or g <= 0:
        raise GammaError(
            f"`gamma` must be > 0 (or inf for the HJB/optimal-control case), got {g}",
            gamma=g,
            gamma_star=float("nan"),
        )
    return g
