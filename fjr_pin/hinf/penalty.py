"""The penalty z = [h(x); R^{1/2} u] and the attenuation level γ of an H∞ problem, validated.

``h(x)`` is either Q^{1/2} x (``state_weight`` Q, a matrix or a per-state vector) or a
polynomial ``output`` (polynomial strings, parsed by the restricted grammar of
:mod:`fjr_pin.hinf.polyparse` and never evaluated; sympy expressions in the state names;
or a :class:`~fjr_pin.hinf.polynomials.Polynomial`); R is ``input_weight``.  The supply rate is
½(γ²|w|² − |z|²); γ = ∞ gives the HJB problem.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fjr_pin._validation import FloatArray, as_real_array, weight_matrix
from fjr_pin.exceptions import DegreeError, DimensionError, GammaError, ParameterError
from fjr_pin.hinf.polynomials import Polynomial
from fjr_pin.hinf.polyparse import parse_polynomial
from fjr_pin.hinf.systems import PolynomialSystem

__all__ = ["GAMMA_MARGIN", "check_gamma", "input_weight_matrix", "output_polynomial"]

#: relative margin by which a finite γ must exceed γ*
GAMMA_MARGIN = 1e-6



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
        Q = np.eye(n) if state_weight is None else weight_matrix(state_weight, "state_weight", n)
        w, v = np.linalg.eigh(Q)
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
        h = _output_from_list(sys_, output)
    if np.any(h.coeffs[0] != 0):
        raise ParameterError("`output` must vanish at the origin (h(0) = 0)")
    return h


def _output_from_list(sys_: PolynomialSystem, output: Any) -> Polynomial:
    """The penalty output ``h`` from a list of components.

    Components are polynomial strings (parsed by
    :func:`fjr_pin.hinf.polyparse.parse_polynomial`, never evaluated) or sympy
    expressions in the state names.  They are expanded through the system's degree ``d``: a
    design of degree ≤ d uses ``h`` only through degree d, so a polynomial term above it is
    refused (strings: before it is expanded) rather than dropped; an analytic sympy
    expression (``sin``) is Taylor-truncated at d.
    """
    import sympy as sp

    if isinstance(output, (str, bytes)) or not isinstance(output, (list, tuple)):
        raise ParameterError(
            f"`output` must be a list of the components of h(x) (polynomial strings such as "
            f"'5000*q1 + 12000*q1**2' or sympy expressions), got {type(output).__name__}."
        )
    if not output:
        raise ParameterError("`output` is an empty list; give at least one component of h(x).")
    names = list(sys_.state_names)
    n, limit = sys_.n_states, sys_.degree
    syms = [sp.Symbol(s) for s in names]
    parts: list[Polynomial] = []
    for i, e in enumerate(output):
        what = f"`output[{i}]`"
        if isinstance(e, str):
            terms = parse_polynomial(e, names, max_degree=limit, what=what)
            parts.append(Polynomial.from_terms(n, (), [(k, (), c) for k, c in terms.items()],
                                               degree=limit))
            continue
        if isinstance(e, (bool, np.bool_)) or not isinstance(e, (sp.Basic, int, float)):
            raise ParameterError(
                f"{what} must be a polynomial string or a sympy expression in the states, "
                f"got {type(e).__name__} {e!r}."
            )
        expr = sp.sympify(e, strict=True)  # safe: a sympy object or number; strings parsed above
        unknown = sorted(str(s) for s in expr.free_symbols if str(s) not in names)
        if unknown:
            raise ParameterError(
                f"{what} uses symbols {unknown} that are not states; the states are {names}"
            )
        try:
            deg = int(sp.Poly(expr, *syms).total_degree())
        except sp.PolynomialError:
            deg = None  # analytic (e.g. sin): Taylor-truncated below
        if deg is not None and deg > limit:
            raise DegreeError(
                f"{what} has degree {deg}, above the degree {limit} of the system (the "
                f"highest design degree); expand the system to degree >= {deg} or drop the "
                f"terms above degree {limit}."
            )
        parts.append(Polynomial.from_sympy(expr, syms, limit))
    coeffs = tuple(np.stack([np.asarray(p.coeffs[k]) for p in parts], axis=-1)
                   for k in range(limit + 1))
    return Polynomial(n, (len(parts),), coeffs)


def input_weight_matrix(m: int, input_weight: Any) -> FloatArray:
    """R as a symmetric positive definite (m, m) matrix from None (I), a scalar, (m,) or (m, m)."""
    if input_weight is None:
        return np.eye(m)
    return weight_matrix(input_weight, "input_weight", m, definite=True)


def check_gamma(gamma: Any) -> float:
    """γ as a float > 0 (``inf`` allowed: the HJB problem)."""
    try:
        arr = as_real_array(gamma, "gamma")  # refuses True/False, complex, strings
        g = float(arr)
    except (ParameterError, TypeError, ValueError):
        raise ParameterError(
            f"`gamma` must be a positive number or inf, got {gamma!r}; pass e.g. "
            f"gamma=2 * fp.optimal_gamma(sys)."
        ) from None
    if math.isnan(g) or g <= 0:
        raise GammaError(
            f"`gamma` must be > 0 (or inf for the HJB/optimal-control case), got {g}",
            gamma=g,
            gamma_star=float("nan"),
        )
    return g
