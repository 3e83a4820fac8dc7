"""Argument checks shared by every module.

Each helper raises an error of :mod:`fjr_pin.exceptions` whose message uses the
caller's parameter name, states the rule and the offending value, and says what
to pass instead (python-control's ``_check_shape`` style).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin.exceptions import DimensionError, ParameterError

FloatArray = NDArray[np.float64]


def as_vector(value: ArrayLike, name: str, length: int) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(length,)``.

    Raises
    ------
    DimensionError
        If the shape is not ``(length,)``.
    ParameterError
        If an entry is NaN or infinite.
    """
    arr = np.asarray(value, dtype=float)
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


def as_states(value: ArrayLike, name: str, n: int) -> tuple[FloatArray, bool]:
    """Return ``value`` as a finite ``(N, n)`` array and whether the input was a single vector.

    A vector of shape ``(n,)`` is promoted to ``(1, n)``; the flag lets the caller
    squeeze the result back.
    """
    arr = np.asarray(value, dtype=float)
    single = arr.ndim == 1
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n:
        raise DimensionError(
            f"`{name}` must have shape ({n},) or (N, {n}) but has shape "
            f"{np.asarray(value).shape}; states are x = [q, q̇, θ, θ̇] stacked by rows."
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
    """
    arr = np.asarray(value, dtype=float)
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
    return arr


def did_you_mean(word: str, options: Sequence[str], *, cutoff: float = 0.6) -> str:
    """`` Did you mean 'x'?`` for the closest of ``options`` to ``word``, or ``""``."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=cutoff)
    return f" Did you mean '{close[0]}'?" if close else ""


def broadcast_rows(value: ArrayLike | None, name: str, width: int, N: int) -> FloatArray:
    """``value`` of shape (width,) or (N, width) as an (N, width) array; zeros for ``None``."""
    if value is None:
        return np.zeros((N, width))
    arr = np.asarray(value, dtype=float)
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
