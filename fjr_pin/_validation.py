"""Argument checks shared by every module.

Each helper raises an error of :mod:`fjr_pin.exceptions` whose message uses the
caller's parameter name, states the rule and the offending value, and says what
to pass instead (python-control's ``_check_shape`` style).
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin.exceptions import DegreeError, DimensionError, ParameterError

FloatArray = NDArray[np.float64]


def as_real_array(value: Any, name: str) -> FloatArray:
    """``np.asarray(value, dtype=float)``, refusing what that would silently misread.

    * complex numbers (numpy drops the imaginary part with only a warning),
    * ``True``/``False`` (numpy reads them as 1 and 0),
    * strings, ``None`` and other non-numbers (numpy would raise a bare ``ValueError``
      or ``TypeError``), ragged nested lists.

    Raises
    ------
    ParameterError
        With ``name``, the offending value and what to pass instead.
    """
    if isinstance(value, np.ndarray):
        kind = value.dtype.kind
        if kind in "fiu":
            return np.asarray(value, dtype=float)
        bad = {"c": "complex", "b": "boolean"}.get(kind, f"{value.dtype}")
        raise ParameterError(
            f"`{name}` must hold real numbers, but is a {bad} array; pass floats "
            f"(e.g. the real part, `x.real`, if the imaginary part is zero by construction)."
        )
    _check_scalars(value, name)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(
            f"`{name}` must be a number or a rectangular array of numbers, got "
            f"{_short(value)} ({exc}); every row must have the same length."
        ) from None


def _short(value: Any) -> str:
    r = repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def _check_scalars(value: Any, name: str, depth: int = 0) -> None:
    """Walk nested lists/tuples (bounded) and refuse bool, complex and non-numbers."""
    if depth > 32:
        raise ParameterError(f"`{name}` is nested more than 32 levels deep.")
    if isinstance(value, (list, tuple)):
        for v in value:
            _check_scalars(v, name, depth + 1)
        return
    if isinstance(value, np.ndarray):
        as_real_array(value, name)
        return
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(
            f"`{name}` must be a number, got {value!r} (a boolean is not read as 1/0); pass "
            f"a number."
        )
    if isinstance(value, (complex, np.complexfloating)) or (
        isinstance(value, numbers.Complex) and not isinstance(value, numbers.Real)
    ):
        raise ParameterError(
            f"`{name}` must be real, got the complex number {value!r}; pass a float."
        )
    if isinstance(value, (str, bytes)) or value is None:
        raise ParameterError(f"`{name}` must be a number, got {_short(value)}.")


def positive_number(value: Any, name: str, unit: str = "") -> float:
    """``value`` as a finite float > 0 (not a bool or complex).

    Anything else raises ParameterError naming ``name`` (``unit``, e.g. ``" [s]"``, is
    appended to the rule in the message).
    """
    try:
        v = float(as_real_array(value, name))
    except (ParameterError, TypeError, ValueError):
        raise ParameterError(f"`{name}` must be a positive number{unit}, got {value!r}.") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"`{name}` must be a finite number > 0{unit}, got {value!r}.")
    return v


def as_real(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """A real scalar: refuses bool, complex, strings, NaN (and ±inf unless ``allow_inf``)."""
    arr = as_real_array(value, name)
    if arr.ndim != 0:
        raise DimensionError(f"`{name}` must be a scalar, but has shape {arr.shape}.")
    v = float(arr)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ParameterError(f"`{name}` must be finite, got {v}; pass a finite number.")
    return v


def as_bool(value: Any, name: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (a Python or numpy bool), else refused.

    ``bool("no")`` is ``True``, so a string, a number or ``None`` is refused naming
    ``name`` rather than read by its truth value.

    Raises
    ------
    ParameterError
        Naming ``name`` and the value found.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ParameterError(f"`{name}` must be True or False, got {value!r}; pass a boolean.")


def as_count(value: Any, name: str, minimum: int = 1, maximum: int | None = None,
             hint: str = "") -> int:
    """``value`` as an integer with ``minimum ≤ value ≤ maximum``.

    An integer-valued float such as ``3.0`` is accepted; ``True``/``False``, NaN,
    fractions and strings are refused naming ``name``.

    Raises
    ------
    ParameterError
        With the rule, the value and ``hint``.
    """
    ok = False
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        ok = True
    elif isinstance(value, (float, np.floating)) and math.isfinite(value) \
            and float(value).is_integer():
        ok = True
    hi = "" if maximum is None else f" and <= {maximum}"
    if not ok or int(value) < minimum or (maximum is not None and int(value) > maximum):
        raise ParameterError(
            f"`{name}` must be an integer >= {minimum}{hi}{hint}, got {value!r}."
        )
    return int(value)


#: Largest design / expansion degree accepted (Taylor series of degree > 64 are far
#: beyond double precision; the memory estimates refuse much lower degrees for n > 1).
MAX_DEGREE = 64


def as_degree(value: Any, name: str = "degree") -> int:
    """A polynomial degree, an integer in ``[1, MAX_DEGREE]`` (:class:`DegreeError` else)."""
    try:
        return as_count(value, name, 1, MAX_DEGREE, " (1 = linear H∞)")
    except ParameterError as exc:
        raise DegreeError(str(exc)) from None


def as_vector(value: ArrayLike, name: str, length: int) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(length,)``.

    Raises
    ------
    DimensionError
        If the shape is not ``(length,)``.
    ParameterError
        If an entry is NaN or infinite.
    """
    if (type(value) is np.ndarray and value.dtype == np.float64
            and value.shape == (length,) and np.isfinite(value).all()):
        return value  # the common case, checked without copies
    arr = as_real_array(value, name)
    if arr.shape != (length,):
        raise DimensionError(
            f"`{name}` must have shape ({length},) but has shape {arr.shape}; "
            f"pass a vector with one entry per component."
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ParameterError(
            f"`{name}` must be finite, but entry {bad} is {arr[bad]}; replace NaN/inf values."
        )
    return arr


def as_states(
    value: ArrayLike, name: str, n: int, *, layout: str | None = None
) -> tuple[FloatArray, bool]:
    """Return ``value`` as a finite ``(N, n)`` array and whether the input was a single vector.

    A vector of shape ``(n,)`` is promoted to ``(1, n)`` (and, for a one-state system,
    a scalar to ``(1, 1)``); the flag lets the caller squeeze the result back.
    ``layout`` describes the state for messages (a robot passes ``"x = [q, q̇, θ, θ̇]"``);
    by default the message speaks of n components only.
    """
    arr = as_real_array(value, name)
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1)
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n:
        what = f"states are {layout}" if layout else f"a state has {n} component(s)"
        raise DimensionError(
            f"`{name}` must have shape ({n},) or (N, {n}) but has shape "
            f"{np.asarray(value).shape}; {what}, several states are stacked by rows."
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(
            f"`{name}` contains NaN or inf values; pass finite states."
        )
    return arr, single


def per_joint(
    value: ArrayLike,
    name: str,
    n: int,
    *,
    joint_names: Sequence[str] | None = None,
    positive: bool = True,
    unit: str = "",
    allow_inf: bool = False,
    bounds: tuple[float, float] | None = None,
) -> FloatArray:
    """Broadcast a scalar or per-joint array to shape ``(n,)`` and check its sign.

    Parameters
    ----------
    value : float or array_like
        Scalar (same for every joint) or one entry per joint.
    name : str
        The user's parameter name, used in messages.
    n : int
        Number of joints.
    joint_names : sequence of str, optional
        Used to name the offending joint.
    positive : bool
        ``True``: every entry must be > 0; ``False``: every entry must be ≥ 0.
    unit : str
        Physical unit for messages, e.g. ``"N·m/rad"``.
    allow_inf : bool
        Accept ``+inf`` entries (e.g. "no torque limit on this joint").
    bounds : (low, high), optional
        The range of finite entries the model resolves in floating point (e.g.
        :data:`STIFFNESS_RANGE`); a finite entry outside it is refused naming the range.
    """
    arr = as_real_array(value, name)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise DimensionError(
            f"`{name}` must be a scalar or have one entry per joint ({n}), "
            f"but has shape {arr.shape}; pass a scalar or an array of length {n}."
        )
    names = list(joint_names) if joint_names is not None else [str(i) for i in range(n)]
    u = f" {unit}" if unit else ""
    for i, v in enumerate(arr):
        if not np.isfinite(v) and not (allow_inf and v == np.inf):
            raise ParameterError(
                f"`{name}` must be finite for every joint; joint '{names[i]}' has {v}{u}."
            )
        if positive and v <= 0:
            raise ParameterError(
                f"`{name}` must be > 0 for every joint; joint '{names[i]}' has {v}{u}."
            )
        if not positive and v < 0:
            raise ParameterError(
                f"`{name}` must be >= 0 for every joint; joint '{names[i]}' has {v}{u}."
            )
        if bounds is not None and np.isfinite(v) and not bounds[0] <= v <= bounds[1]:
            raise ParameterError(
                f"`{name}` of joint '{names[i]}' is {v:g}{u}, outside [{bounds[0]:g}, "
                f"{bounds[1]:g}]{u}: a value this small or large overflows or vanishes in the "
                f"floating-point model (singular matrices, lost modes); use a physical value "
                f"within that range"
                + (" (or inf for no limit)" if allow_inf else "")
            )
    return arr


#: Ranges of per-joint parameters the flexible-joint model resolves in floating point:
#: spring stiffness K [N·m/rad] (harmonic drives are 1e3–1e6), reflected motor inertia J
#: [kg·m²], actuator torque limit [N·m] (inf: no limit).
STIFFNESS_RANGE = (1e-6, 1e12)
MOTOR_INERTIA_RANGE = (1e-12, 1e6)
TORQUE_LIMIT_RANGE = (1e-9, 1e12)


def weight_matrix(value: ArrayLike, name: str, size: int, *, definite: bool = False
                  ) -> FloatArray:
    """A weight as a symmetric ``(size, size)`` matrix W.

    A scalar s gives s·I, a ``(size,)`` vector its diagonal matrix, a matrix its symmetric
    part (W + Wᵀ)/2.  Refused: another shape (:class:`DimensionError`), NaN or inf, and a W
    that is not positive semidefinite (``definite``: positive definite), with a tolerance
    of 1e-12·max(1, max|W|) on the smallest eigenvalue (:class:`ParameterError`).
    """
    arr = as_real_array(value, name)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.shape == (size,):
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise DimensionError(
            f"`{name}` must be a scalar, a ({size},) vector or a ({size}, {size}) matrix, but "
            f"has shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"`{name}` contains NaN or inf: {_short(value)}.")
    W = 0.5 * (arr + arr.T)
    low = float(np.linalg.eigvalsh(W).min())
    if low <= 0.0 if definite else low < -1e-12 * max(1.0, float(np.abs(W).max())):
        rule, entries = ("positive definite", "> 0") if definite else (
            "positive semidefinite", ">= 0")
        raise ParameterError(
            f"`{name}` must be {rule}, but its smallest eigenvalue is {low:.3g}; as a vector "
            f"every entry must be {entries}."
        )
    return W


def did_you_mean(word: str, options: Sequence[str], *, cutoff: float = 0.6) -> str:
    """`` Did you mean 'x'?`` for the closest of ``options`` to ``word``, or ``""``."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=cutoff)
    return f" Did you mean '{close[0]}'?" if close else ""


def broadcast_rows(value: ArrayLike | None, name: str, width: int, N: int) -> FloatArray:
    """``value`` of shape (width,) or (N, width) as an (N, width) array; zeros for ``None``."""
    if value is None:
        return np.zeros((N, width))
    arr = as_real_array(value, name)
    if arr.ndim == 1:
        vec = as_vector(arr, name, width)
        return np.broadcast_to(vec, (N, width))
    rows, _ = as_states(arr, name, width)
    if rows.shape[0] != N:
        raise DimensionError(
            f"`{name}` has {rows.shape[0]} rows but the states have {N}; pass shape "
            f"({width},) or ({N}, {width})."
        )
    return rows


def readonly(a: ArrayLike, dtype: Any = float) -> NDArray[Any]:
    """A read-only copy of ``a`` (``dtype=None`` keeps the input's type, e.g. complex)."""
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def result_array(result: object, name: str) -> FloatArray:
    """``result.<name>`` as a float array, or a :class:`ParameterError` naming ``result``.

    For the functions that draw or save a simulation result: anything without a numeric
    ``t``, ``x``, ``u``, … (a path, a dict, None) is refused in the library's words.
    """
    try:
        return np.asarray(getattr(result, name), dtype=float)
    except (AttributeError, TypeError, ValueError):
        raise ParameterError(
            f"`result` must be a simulation result (the SimulationResult of fjr_pin.simulate, "
            f"with a numeric `{name}`), got {type(result).__name__}") from None
