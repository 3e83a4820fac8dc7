r"""Polynomial control systems :math:`\dot x = f(x) + G_u(x) u + G_w(x) w`.

A :class:`PolynomialSystem` is what the HJI solver consumes.  It is built either
from a robot (:meth:`fjr_pin.FlexibleJointRobot.taylor`, the deviation dynamics around a
point) or exactly from user-written sympy expressions (:meth:`PolynomialSystem.from_sympy`).

Degree rule: a system of degree ``d`` keeps the drift through degree ``d``
and the input and disturbance matrices through degree ``d − 1``, so that every term of
:math:`\dot x` has total degree ≤ ``d``.  The drift vanishes at the origin.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import as_degree, as_states
from fjr_pin.exceptions import ArgumentError, DegreeError, DimensionError, ParameterError
from fjr_pin.hinf.polynomials import Polynomial, n_monomials

__all__ = ["PolynomialSystem"]


@dataclass(frozen=True, eq=False)
class PolynomialSystem:
    r"""The polynomial system :math:`\dot x = f(x) + G_u(x)\,u + G_w(x)\,w`.

    Parameters
    ----------
    f : Polynomial
        Drift, output shape ``(n,)``, degree ``d``, ``f(0) = 0``.
    g_u : Polynomial
        Input matrix, output shape ``(n, m)``, degree ``d − 1``.
    g_w : Polynomial
        Disturbance matrix, output shape ``(n, p)``, degree ``d − 1``.
    state_names : tuple of str
        Names of the states (for messages and plots).
    metadata : dict
        Free-form provenance (robot, expansion point, method, timings).
    """

    f: Polynomial
    g_u: Polynomial
    g_w: Polynomial
    state_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("f", "g_u", "g_w"):
            if not isinstance(getattr(self, name), Polynomial):
                raise ArgumentError(
                    f"`{name}` must be a Polynomial, got {type(getattr(self, name)).__name__}; "
                    "build the system with PolynomialSystem.from_sympy or robot.taylor")
        if not isinstance(self.metadata, dict):
            raise ArgumentError(f"`metadata` must be a dict, got {type(self.metadata).__name__}")
        n = self.f.n_vars
        names = self.state_names
        if not isinstance(names, (tuple, list)) or not all(isinstance(v, str) for v in names):
            raise ArgumentError(f"`state_names` must be a tuple of {n} strings, got "
                                f"{type(names).__name__}")
        if names and len(names) != n:
            raise DimensionError(f"`state_names` must have {n} entries (one per state), has "
                                 f"{len(names)}")
        object.__setattr__(self, "state_names", tuple(names))
        if self.f.shape != (n,):
            raise DimensionError(f"drift `f` must have output shape ({n},), has {self.f.shape}")
        for name, g in (("g_u", self.g_u), ("g_w", self.g_w)):
            if g.n_vars != n or len(g.shape) != 2 or g.shape[0] != n:
                raise DimensionError(
                    f"`{name}` must be a polynomial in {n} variables with output shape "
                    f"({n}, m); got {g.n_vars} variables and shape {g.shape}"
                )
        if np.any(np.abs(self.f.coeffs[0]) > 1e-12 * max(1.0, _scale(self.f))):
            raise DimensionError(
                "the drift must vanish at the origin (f(0) = 0); expand around an "
                "equilibrium or subtract f(0) (deviation dynamics)"
            )
        if not self.state_names:
            object.__setattr__(self, "state_names", tuple(f"x{i}" for i in range(n)))
        # truncate to the degree rule
        d = self.f.degree
        object.__setattr__(self, "g_u", self.g_u.truncate(max(d - 1, 0)))
        object.__setattr__(self, "g_w", self.g_w.truncate(max(d - 1, 0)))

    # --------------------------------------------------------------- sizes
    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.f.n_vars

    @property
    def n_inputs(self) -> int:
        """Number of control inputs ``m``."""
        return self.g_u.shape[1]

    @property
    def n_disturbances(self) -> int:
        """Number of disturbance inputs ``p``."""
        return self.g_w.shape[1]

    @property
    def degree(self) -> int:
        """Degree ``d`` of the drift (input matrices are kept through ``d − 1``)."""
        return self.f.degree

    # ---------------------------------------------------------- evaluation
    def drift(self, x: ArrayLike) -> NDArray[np.float64]:
        """``f(X)``: ``(n,)`` → ``(n,)`` or ``(N, n)`` → ``(N, n)``."""
        pts, single = as_states(x, "X", self.n_states)
        out = self.f(pts)
        return out[0] if single else out

    def input_matrix(self, x: ArrayLike) -> NDArray[np.float64]:
        """``G_u(X)``: ``(N, n)`` → ``(N, n, m)`` (or ``(n, m)`` for one state)."""
        pts, single = as_states(x, "X", self.n_states)
        out = self.g_u(pts)
        return out[0] if single else out

    def disturbance_matrix(self, x: ArrayLike) -> NDArray[np.float64]:
        """``G_w(X)``: ``(N, n)`` → ``(N, n, p)`` (or ``(n, p)`` for one state)."""
        pts, single = as_states(x, "X", self.n_states)
        out = self.g_w(pts)
        return out[0] if single else out

    def __call__(
        self, x: ArrayLike, u: ArrayLike | None = None, w: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """``ẋ = f(x) + G_u(x) u + G_w(x) w`` at one state or a batch."""
        pts, single = as_states(x, "x", self.n_states)
        out = self.f(pts)
        if u is not None:
            uu = np.broadcast_to(np.asarray(u, float), (pts.shape[0], self.n_inputs))
            out = out + np.einsum("nij,nj->ni", self.g_u(pts), uu)
        if w is not None:
            ww = np.broadcast_to(np.asarray(w, float), (pts.shape[0], self.n_disturbances))
            out = out + np.einsum("nij,nj->ni", self.g_w(pts), ww)
        return out[0] if single else out

    # ------------------------------------------------------- linearisation
    @property
    def A(self) -> NDArray[np.float64]:
        """Jacobian of the drift at 0, shape ``(n, n)``."""
        return np.asarray(self.f.homogeneous(1).T, dtype=float)

    @property
    def B_u(self) -> NDArray[np.float64]:
        """``G_u(0)``, shape ``(n, m)``."""
        return np.asarray(self.g_u.homogeneous(0)[0], dtype=float)

    @property
    def B_w(self) -> NDArray[np.float64]:
        """``G_w(0)``, shape ``(n, p)``."""
        return np.asarray(self.g_w.homogeneous(0)[0], dtype=float)

    def truncate(self, degree: int) -> PolynomialSystem:
        """The same system kept through ``degree`` (drift) and ``degree − 1`` (matrices)."""
        if degree < 1:
            raise DegreeError(f"`degree` must be >= 1, got {degree}")
        if degree > self.degree:
            raise DegreeError(
                f"cannot raise a system of degree {self.degree} to {degree}: re-expand it "
                f"with `degree={degree}`"
            )
        return PolynomialSystem(
            self.f.truncate(degree),
            self.g_u.truncate(degree - 1),
            self.g_w.truncate(degree - 1),
            self.state_names,
            dict(self.metadata),
        )

    def with_integrators(self, indices: Sequence[int],
                         names: Sequence[str] | None = None) -> PolynomialSystem:
        r"""The system augmented by integrators of the states ``indices``.

        With ``m = len(indices)`` new states :math:`\xi_j` appended after ``x``,

        .. math::  \dot x = f(x) + G_u(x)u + G_w(x)w, \qquad \dot\xi_j = x_{i_j},

        so the augmented drift is :math:`[f(x);\ S x]` with the selection matrix S, and the
        augmented input and disturbance matrices are :math:`[G_u(x); 0]`, :math:`[G_w(x); 0]`.
        Nothing depends on ξ, so by the prefix property of the colex monomial order every
        coefficient array of ``x`` is copied unchanged into the first rows of the larger basis.
        The degree is unchanged (``ξ̇`` is linear).  Used for integral action, ξ = ∫(q − q_d)dt.
        """
        idx = [int(i) for i in indices]
        n = self.n_states
        if not idx or any(not 0 <= i < n for i in idx):
            raise DimensionError(
                f"`indices` must be a non-empty list of state indices in [0, {n}), got {idx}"
            )
        m = len(idx)
        big = n + m

        def pad(p: Polynomial, extra_rows: int) -> Polynomial:
            cs = []
            for k, c in enumerate(p.coeffs):
                out = np.zeros((n_monomials(big, k), c.shape[1] + extra_rows, *c.shape[2:]),
                               dtype=c.dtype)
                out[: c.shape[0], : c.shape[1]] = c
                cs.append(out)
            return Polynomial(big, (p.shape[0] + extra_rows, *p.shape[1:]), tuple(cs))

        f = pad(self.f, m)
        if f.degree >= 1:
            c1 = np.array(f.coeffs[1])
            c1[idx, n + np.arange(m)] = 1.0  # the degree-1 monomial x_i has rank i
            f = Polynomial(big, f.shape, (f.coeffs[0], c1, *f.coeffs[2:]))
        new = tuple(names) if names is not None else tuple(f"int_{self.state_names[i]}"
                                                           for i in idx)
        if len(new) != m:
            raise DimensionError(f"`names` must have {m} entries, has {len(new)}")
        return PolynomialSystem(
            f, pad(self.g_u, m), pad(self.g_w, m), (*self.state_names, *new),
            {**self.metadata, "integrators": idx},
        )

    # --------------------------------------------------------- construction
    @classmethod
    def from_sympy(
        cls,
        f: Any,
        g_u: Any,
        g_w: Any,
        states: Sequence[Any],
        degree: int,
    ) -> PolynomialSystem:
        """Exact Taylor expansion at 0 of a system written in sympy.

        Parameters
        ----------
        f : sequence of sympy expressions, length n
            Drift; must vanish at the origin.
        g_u : sympy matrix or nested list, shape (n, m)
            Input matrix (a length-n vector is taken as one input column).
        g_w : sympy matrix or nested list, shape (n, p), or None
            Disturbance matrix; ``None`` means no disturbance (``p = 0`` is replaced
            by a zero column so that γ-problems stay well defined).
        states : sequence of sympy symbols, length n
        degree : int
            ``d ≥ 1``: the drift is kept through ``d``, the matrices through ``d − 1``.
        """
        import sympy as sp

        as_degree(degree)
        for name, value in (("f", f), ("g_u", g_u), ("g_w", g_w)):
            if value is not None or name == "f":
                _check_sympy(value, name)
        if not isinstance(states, (list, tuple)) or not states or not all(
                isinstance(s, sp.Symbol) for s in states):
            raise ArgumentError(
                f"`states` must be a non-empty list of sympy symbols, got {states!r:.80}; "
                "e.g. sympy.symbols('x1 x2')")
        if len(set(states)) != len(states):
            raise ParameterError(f"`states` names a symbol twice: {list(states)!r:.80}")
        syms = list(states)
        n = len(syms)
        fs = list(sp.Matrix(f)) if not isinstance(f, sp.Expr) else [f]
        if len(fs) != n:
            raise DimensionError(f"`f` has {len(fs)} entries but there are {n} states")

        def as_matrix(g: Any, name: str) -> Any:
            if g is None:
                return sp.zeros(n, 1)
            mat = sp.Matrix([g]) if isinstance(g, sp.Expr) else sp.Matrix(g)
            if mat.shape == (1, n) and n != 1:
                mat = mat.T
            if mat.shape[0] != n:
                raise DimensionError(f"`{name}` must have {n} rows, has shape {mat.shape}")
            return mat

        gu = as_matrix(g_u, "g_u")
        gw = as_matrix(g_w, "g_w")
        fp = Polynomial.from_sympy(fs, syms, degree)
        gup = Polynomial.from_sympy(gu.tolist(), syms, degree - 1)
        gwp = Polynomial.from_sympy(gw.tolist(), syms, degree - 1)
        return cls(
            fp,
            gup,
            gwp,
            tuple(str(s) for s in syms),
            {"source": "sympy", "degree": degree},
        )

    def __repr__(self) -> str:
        return (
            f"PolynomialSystem(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_disturbances={self.n_disturbances}, degree={self.degree})"
        )


def _check_sympy(value: Any, name: str, depth: int = 0) -> None:
    """Refuse anything but sympy expressions, sympy matrices, numbers and lists of them.

    Text is never parsed (``sympy.Matrix(["x**2"])`` would run ``sympify`` on it).
    """
    import numbers

    import sympy as sp

    if isinstance(value, (sp.Basic, sp.MatrixBase)):
        return
    if isinstance(value, numbers.Real) and not isinstance(value, bool) and depth > 0:
        if not np.isfinite(float(value)):
            raise ParameterError(f"`{name}` holds the non-finite number {value!r}")
        return
    if isinstance(value, (list, tuple)) and depth < 3:
        for v in value:
            _check_sympy(v, name, depth + 1)
        return
    raise ArgumentError(
        f"`{name}` must be a sympy expression, a sympy Matrix or a (nested) list of them "
        f"and numbers, got {type(value).__name__} {value!r:.60}; text is not parsed: build "
        "the expressions with sympy (e.g. x1 = sympy.Symbol('x1'); [x1**2])")


def _scale(p: Polynomial) -> float:
    return max((float(np.max(np.abs(c), initial=0.0)) for c in p.coeffs), default=0.0)
