"""Link reference trajectories q_d(t) with their first four time derivatives.

A flexible-joint robot needs q_d ∈ C⁴: the motor feedforward θ̈*, u* involve
q_d⁽⁴⁾ (see :mod:`fjr_pin.feedforward`).  Every :class:`Reference` returns the
stack [q_d, q̇_d, q̈_d, q⃛_d, q_d⁽⁴⁾].
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, final

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, as_count, as_real, as_real_array, positive_number
from fjr_pin.exceptions import DimensionError, ParameterError

__all__ = [
    "CallableReference",
    "Constant",
    "PointToPoint",
    "Reference",
    "Sinusoid",
    "Superposition",
]


def _times(t: ArrayLike) -> tuple[FloatArray, bool]:
    arr = np.asarray(t, dtype=float)
    if arr.ndim > 1:
        raise DimensionError(
            f"`t` must be a scalar or a 1-D array of times, but has shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError("`t` must be finite; replace NaN/inf times.")
    return np.atleast_1d(arr), arr.ndim == 0


def _params(n_joints: int | None, **values: ArrayLike) -> tuple[int, bool, dict[str, FloatArray]]:
    """Broadcast per-joint parameters; returns (n, all_scalar, arrays)."""
    arrays = {k: as_real_array(v, k) for k, v in values.items()}
    for k, a in arrays.items():
        if a.ndim > 1:
            raise DimensionError(f"`{k}` must be a scalar or a 1-D per-joint array, not {a.shape}.")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"`{k}` must be finite, got {a}.")
    lengths = {a.shape[0] for a in arrays.values() if a.ndim == 1}
    if len(lengths) > 1:
        detail = ", ".join(f"{k}: {a.shape}" for k, a in arrays.items())
        raise DimensionError(f"per-joint parameters have different lengths ({detail}).")
    scalar = not lengths
    n = lengths.pop() if lengths else (n_joints if n_joints is not None else 1)
    if n_joints is not None and n != n_joints:
        raise DimensionError(f"`n_joints` = {n_joints} but the per-joint arrays have length {n}.")
    if n < 1:
        raise DimensionError("a reference needs at least one joint.")
    out = {k: np.broadcast_to(a, (n,)).copy() for k, a in arrays.items()}
    return n, scalar and n_joints is None, out


class Reference(abc.ABC):
    """A link reference q_d(t) ∈ ℝⁿ, at least four times differentiable."""

    @property
    @abc.abstractmethod
    def n_joints(self) -> int:
        """n, the number of joints."""

    @abc.abstractmethod
    def _derivatives(self, t: FloatArray) -> FloatArray:
        """(5, N, n) stack for a 1-D array of N times."""

    @final
    def derivatives(self, t: ArrayLike) -> FloatArray:
        """[q_d, q̇_d, q̈_d, q⃛_d, q_d⁽⁴⁾] at time(s) t [s].

        Returns shape (5, n) for a scalar t and (5, N, n) for an array of N times.
        """
        tt, single = _times(t)
        out = self._derivatives(tt)
        return out[:, 0, :] if single else out

    def __call__(self, t: ArrayLike) -> FloatArray:
        """q_d(t): (n,) for a scalar t, (N, n) for N times."""
        q: FloatArray = self.derivatives(t)[0]
        return q

    def structure(self) -> tuple[float | None, tuple[float, ...]] | None:
        """``(period, breakpoints)`` if q_d is analytic between known breakpoints.

        ``period`` [s] is set for periodic references, ``breakpoints`` lists the times
        where a derivative of order > 4 may jump.  ``None`` (the default) means unknown:
        the feedforward is then evaluated exactly at every time it is needed, never
        interpolated.
        """
        return None

    def for_joints(self, n: int) -> Reference:
        """The same reference for an n-joint robot (scalar-defined references broadcast).

        Raises :class:`DimensionError` if the reference has a different fixed size.
        """
        if n == self.n_joints:
            return self
        raise DimensionError(
            f"the reference has {self.n_joints} joint(s) but the robot has {n}; give one "
            f"value per joint, or scalars (they broadcast)."
        )

    def __add__(self, other: object) -> Reference:
        """``a + b``: the :class:`Superposition` q_d(t) = a(t) + b(t)."""
        if not isinstance(other, Reference):
            return NotImplemented
        return Superposition(self, other)


class _Broadcasting(Reference):
    """A reference of per-joint parameters; defined by scalars, it broadcasts to any n."""

    _n: int
    _broadcast: bool

    @property
    def n_joints(self) -> int:
        """n, the number of joints the reference is defined for."""
        return self._n

    def for_joints(self, n: int) -> Reference:
        """The reference for an n-joint robot (see :meth:`Reference.for_joints`)."""
        if self._broadcast and n != self._n:
            return self._scalar_copy(n)
        return super().for_joints(n)

    @abc.abstractmethod
    def _scalar_copy(self, n: int) -> Reference:
        """The reference of the same scalar parameters for ``n`` joints."""


@final
class Superposition(Reference):
    """q_d(t) = Σᵢ rᵢ(t): the sum of references, e.g. a two-frequency sine.

    ``Sinusoid(0.3, 1.0) + Sinusoid(0.1, 4.3)`` builds one.  Parts defined by scalars
    broadcast to the size of the others (or to any robot, if all of them broadcast).

    Parameters
    ----------
    *parts : Reference
        At least one reference; all of one size once broadcast.
    """

    def __init__(self, *parts: Reference) -> None:
        if not parts or not all(isinstance(p, Reference) for p in parts):
            raise ParameterError(
                "`Superposition` takes one or more fjr_pin references (Sinusoid, "
                "PointToPoint, ...)"
            )
        flat: list[Reference] = []
        for p in parts:
            flat.extend(p.parts if isinstance(p, Superposition) else (p,))
        fixed = {p.n_joints for p in flat if not getattr(p, "_broadcast", False)}
        if len(fixed) > 1:
            raise DimensionError(
                f"the parts of a sum have different sizes {sorted(fixed)}; give every part "
                "one value per joint of the same robot"
            )
        self._broadcast = not fixed
        n = fixed.pop() if fixed else flat[0].n_joints
        self.parts: tuple[Reference, ...] = tuple(
            p if self._broadcast else p.for_joints(n) for p in flat)
        self._n = n

    @property
    def n_joints(self) -> int:
        """n, the number of joints."""
        return self._n

    def for_joints(self, n: int) -> Reference:
        """The sum for an n-joint robot (every part sized to n)."""
        if n == self._n and not self._broadcast:
            return self
        if not self._broadcast:
            return super().for_joints(n)
        return Superposition(*(p.for_joints(n) for p in self.parts))

    def structure(self) -> tuple[float | None, tuple[float, ...]] | None:
        """The union of the parts' breakpoints; their common period, if they share one."""
        infos = [p.structure() for p in self.parts]
        if any(i is None for i in infos):
            return None
        known = [i for i in infos if i is not None]
        periods = [i[0] for i in known]
        first = periods[0]
        same = first is not None and all(
            q is not None and abs(q - first) <= 1e-12 * first for q in periods)
        breaks = sorted({b for i in known for b in i[1]})
        return (first if same else None), tuple(breaks)

    def _derivatives(self, t: FloatArray) -> FloatArray:
        out = np.zeros((5, t.shape[0], self._n))
        for p in self.parts:
            out += p.derivatives(t)
        return out

    def __repr__(self) -> str:
        return " + ".join(repr(p) for p in self.parts)


@final
class Sinusoid(_Broadcasting):
    """q_d(t) = offset + amplitude·sin(omega·t + phase), per joint.

    Parameters
    ----------
    amplitude : float or (n,) array
        [rad] (or [m] for prismatic joints).
    omega : float or (n,) array
        Angular frequency [rad/s].
    offset : float or (n,) array
        [rad].
    phase : float or (n,) array
        [rad].
    n_joints : int, optional
        Number of joints.  If every parameter is a scalar and ``n_joints`` is not given,
        the reference broadcasts to any robot through :meth:`for_joints`.
    """

    def __init__(
        self,
        amplitude: ArrayLike,
        omega: ArrayLike,
        offset: ArrayLike = 0.0,
        phase: ArrayLike = 0.0,
        *,
        n_joints: int | None = None,
    ) -> None:
        n, self._broadcast, p = _params(
            n_joints, amplitude=amplitude, omega=omega, offset=offset, phase=phase
        )
        self._n = n
        self.amplitude, self.omega, self.offset, self.phase = (
            p["amplitude"], p["omega"], p["offset"], p["phase"]
        )
        for a in (self.amplitude, self.omega, self.offset, self.phase):
            a.setflags(write=False)

    def _scalar_copy(self, n: int) -> Reference:
        return Sinusoid(
            self.amplitude[0], self.omega[0], self.offset[0], self.phase[0], n_joints=n
        )

    def mean_position(self) -> FloatArray:
        """Return the time average of q_d over all time [rad].

        The time average of q_d over all time [rad], (n,): ``offset`` for a moving
        joint (ω ≠ 0), ``offset + amplitude·sin(phase)`` for a constant one.
        """
        still = (self.omega == 0) | (self.amplitude == 0)
        return np.asarray(
            self.offset + np.where(still, self.amplitude * np.sin(self.phase), 0.0),
            dtype=float,
        )

    def common_period(self, max_periods: int = 64) -> float | None:
        """The smallest T [s] after which every joint repeats, or ``None``.

        With ω_i/ω_min rational (to 1e-9, denominators ≤ ``max_periods``), T is
        2π/ω_f for the largest ω_f that divides every |ω_i|; ``None`` if the ratios are
        not such fractions or T exceeds ``max_periods`` periods of the slowest joint.
        A reference that does not move returns 1.0 (any window averages it exactly).
        """
        from fractions import Fraction
        from math import gcd

        om = np.unique(np.abs(self.omega[self.amplitude != 0]))
        om = om[om != 0]
        if om.size == 0:
            return 1.0
        base = float(om[0])
        ratios = []
        for w in om:
            r = Fraction(float(w) / base).limit_denominator(max_periods)
            if abs(float(r) - float(w) / base) > 1e-9 * float(w) / base:
                return None
            ratios.append(r)
        lcm = 1
        for r in ratios:
            lcm = lcm * r.denominator // gcd(lcm, r.denominator)
        ints = [int(r * lcm) for r in ratios]
        g = 0
        for k in ints:
            g = gcd(g, k)
        n_slow = lcm // g  # T = n_slow periods of the slowest joint
        if n_slow > max_periods:
            return None
        return 2.0 * np.pi / base * n_slow

    def structure(self) -> tuple[float | None, tuple[float, ...]] | None:
        """(period or None, breakpoints) for the feedforward table (:meth:`Reference.structure`)."""
        om = np.unique(np.abs(self.omega[self.amplitude != 0]))
        om = om[om != 0]
        return (2.0 * np.pi / float(om[0]) if om.size == 1 else None), ()

    def _derivatives(self, t: FloatArray) -> FloatArray:
        arg = self.omega[None, :] * t[:, None] + self.phase[None, :]
        out = np.empty((5, t.shape[0], self._n))
        for k in range(5):
            out[k] = self.amplitude * self.omega**k * np.sin(arg + k * np.pi / 2)
        out[0] += self.offset
        return out

    def __repr__(self) -> str:
        return (
            f"Sinusoid(amplitude={self.amplitude.tolist()}, omega={self.omega.tolist()}, "
            f"offset={self.offset.tolist()}, phase={self.phase.tolist()})"
        )


# p(s) = 126 s⁵ − 420 s⁶ + 540 s⁷ − 315 s⁸ + 70 s⁹: p(0) = 0, p(1) = 1, p⁽ᵏ⁾ = 0 at both
# ends for k = 1..4 (the degree-9 "smoothstep").
_P9 = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
_P9_DERIVS = [_P9.deriv(k) for k in range(5)]


@final
class PointToPoint(_Broadcasting):
    """Rest-to-rest C⁴ motion from ``q_start`` to ``q_goal`` in ``duration`` seconds.

    q_d(t) = q_start + (q_goal − q_start)·p(s), s = (t − t_start)/duration clipped to
    [0, 1], with p(s) = 126s⁵ − 420s⁶ + 540s⁷ − 315s⁸ + 70s⁹ (derivatives 1–4 vanish
    at s = 0 and s = 1).  Constant before ``t_start`` and after ``t_start + duration``.

    Parameters
    ----------
    q_start, q_goal : float or (n,) array
        [rad].
    duration : float
        T [s], > 0.
    t_start : float
        t₀ [s].
    n_joints : int, optional
        As in :class:`Sinusoid`.
    """

    def __init__(
        self,
        q_start: ArrayLike,
        q_goal: ArrayLike,
        duration: float,
        t_start: float = 0.0,
        *,
        n_joints: int | None = None,
    ) -> None:
        T = positive_number(duration, "duration", " [s]")
        t_start = as_real(t_start, "t_start")
        n, self._broadcast, p = _params(n_joints, q_start=q_start, q_goal=q_goal)
        self._n = n
        self.q_start, self.q_goal = p["q_start"], p["q_goal"]
        self.q_start.setflags(write=False)
        self.q_goal.setflags(write=False)
        self.duration = T
        self.t_start = float(t_start)

    def _scalar_copy(self, n: int) -> Reference:
        return PointToPoint(
            self.q_start[0], self.q_goal[0], self.duration, self.t_start, n_joints=n
        )

    def structure(self) -> tuple[float | None, tuple[float, ...]] | None:
        """(period or None, breakpoints) for the feedforward table (:meth:`Reference.structure`)."""
        return None, (self.t_start, self.t_start + self.duration)

    def _derivatives(self, t: FloatArray) -> FloatArray:
        T = self.duration
        s = (t - self.t_start) / T
        inside = (s > 0.0) & (s < 1.0)
        sc = np.clip(s, 0.0, 1.0)
        dq = self.q_goal - self.q_start
        out = np.zeros((5, t.shape[0], self._n))
        out[0] = self.q_start + np.outer(_P9(sc), dq)
        for k in range(1, 5):
            pk = np.where(inside, _P9_DERIVS[k](sc), 0.0) / T**k
            out[k] = np.outer(pk, dq)
        return out

    def __repr__(self) -> str:
        return (
            f"PointToPoint(q_start={self.q_start.tolist()}, q_goal={self.q_goal.tolist()}, "
            f"duration={self.duration}, t_start={self.t_start})"
        )


@final
class Constant(_Broadcasting):
    """q_d(t) = q (set-point regulation); all derivatives are zero."""

    def __init__(self, q: ArrayLike, *, n_joints: int | None = None) -> None:
        n, self._broadcast, p = _params(n_joints, q=q)
        self._n = n
        self.q = p["q"]
        self.q.setflags(write=False)

    def _scalar_copy(self, n: int) -> Reference:
        return Constant(self.q[0], n_joints=n)

    def structure(self) -> tuple[float | None, tuple[float, ...]] | None:
        """(period or None, breakpoints) for the feedforward table (:meth:`Reference.structure`)."""
        return None, ()

    def _derivatives(self, t: FloatArray) -> FloatArray:
        out = np.zeros((5, t.shape[0], self._n))
        out[0] = self.q
        return out

    def __repr__(self) -> str:
        return f"Constant(q={self.q.tolist()})"


@final
class CallableReference(Reference):
    """A user function ``fn(t: float) -> array (5, n)`` of [q_d, q̇_d, q̈_d, q⃛_d, q_d⁽⁴⁾]."""

    def __init__(self, fn: Callable[[float], Any], n_joints: int) -> None:
        if not callable(fn):
            raise ParameterError(
                f"`fn` must be callable t -> (5, n) array, got {type(fn).__name__}."
            )
        self._fn = fn
        self._n = as_count(n_joints, "n_joints")

    @property
    def n_joints(self) -> int:
        """n, the number of joints the reference is defined for."""
        return self._n

    def _derivatives(self, t: FloatArray) -> FloatArray:
        out = np.empty((5, t.shape[0], self._n))
        for i, ti in enumerate(t):
            val = np.asarray(self._fn(float(ti)), dtype=float)
            if val.shape != (5, self._n):
                raise DimensionError(
                    f"the reference function returned shape {val.shape} at t = {ti}; it must "
                    f"return (5, {self._n}) = [q_d, q̇_d, q̈_d, q⃛_d, q_d⁽⁴⁾]."
                )
            if not np.all(np.isfinite(val)):
                raise ParameterError(f"the reference function returned NaN/inf at t = {ti}.")
            out[:, i, :] = val
        return out


def as_reference(ref: Reference, n: int, name: str = "ref") -> Reference:
    """Check that ``ref`` (the parameter ``name``) is a :class:`Reference`, size it for n."""
    if not isinstance(ref, Reference):
        raise ParameterError(
            f"`{name}` must be a fjr_pin Reference (Sinusoid, PointToPoint, "
            f"CallableReference, ...), got {type(ref).__name__}."
        )
    return ref.for_joints(n)

