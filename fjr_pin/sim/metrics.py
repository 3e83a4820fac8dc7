"""Tracking metrics of a closed-loop run: e = q − q_d, Δu = u − u*, ‖·‖₂ and ‖·‖∞.

‖v‖₂ = (∫|v(t)|² dt)^½ by the trapezoidal rule on the recorded samples; ‖v‖∞ = max over t
and joints.  Units: rad (errors), N·m (torques), s (time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import FloatArray, as_real, as_real_array, per_joint
from fjr_pin.exceptions import DimensionError, ParameterError

__all__ = ["TrackingMetrics", "tracking_metrics", "TAIL_FRACTION"]

#: Fraction of the run at its end over which the "tail" metrics are taken.
TAIL_FRACTION = 0.2
_TAIL = TAIL_FRACTION


@dataclass(frozen=True)
class TrackingMetrics:
    """Tracking metrics of a run: ``overall`` scalars and ``per_joint`` (n,) arrays.

    Keys (both dicts): ``e_l2, e_linf, e_linf_tail, e_rms, du_l2, du_linf, u_l2, u_linf,
    t_saturated``.
    """

    overall: dict[str, float]
    per_joint: dict[str, FloatArray]


def _l2(t: FloatArray, sq: FloatArray) -> FloatArray:
    """(∫ sq dt)^½ by the trapezoid rule along axis 0."""
    if t.shape[0] < 2:
        return np.zeros(sq.shape[1:])
    return np.sqrt(np.trapezoid(sq, t, axis=0))


def _saturated_time(t: FloatArray, u: FloatArray, torque_limit: ArrayLike | None
                    ) -> tuple[FloatArray, float]:
    """(per joint, any joint) time [s] with |u_j| at its limit, u held on [t_k, t_{k+1})."""
    n = u.shape[1]
    if torque_limit is None:
        return np.zeros(n), 0.0
    lim = per_joint(torque_limit, "torque_limit", n, unit="N·m", allow_inf=True)
    if t.shape[0] < 2:
        return np.zeros(n), 0.0
    at = np.abs(u[:-1]) >= lim * (1.0 - 1e-9)
    dt = np.diff(t)
    return dt @ at.astype(float), float(dt @ np.any(at, axis=1).astype(float))


def tracking_metrics(
    t: ArrayLike, e: ArrayLike, du: ArrayLike, u: ArrayLike, *, tail: float = _TAIL,
    torque_limit: ArrayLike | None = None,
) -> TrackingMetrics:
    r"""Tracking metrics on a recorded grid.

    With e = q − q_d (link error [rad]), Δu = u − u* (input deviation [N·m]) and u:

    * ``e_l2 = (∫ |e(t)|² dt)^½`` (trapezoid rule on ``t``; |·| Euclidean over joints;
      per joint: ``(∫ e_j² dt)^½``), likewise ``du_l2`` and ``u_l2``;
    * ``e_linf = max_{t, j} |e_j(t)|``, likewise ``du_linf`` and ``u_linf``;
    * ``e_linf_tail``: ``max |e|`` over the last ``tail`` fraction of the time span
      (``t ≥ t_0 + (1 − tail)(t_end − t_0)``, "after the transient");
    * ``e_rms = e_l2 / (t_end − t_0)^½``;
    * ``t_saturated`` [s]: the time during which some actuator is at its limit,
      ``Σ_k (t_{k+1} − t_k)·[max_j |u_j(t_k)|/limit_j ≥ 1 − 10⁻⁹]`` (u is held from each
      recorded time to the next; per joint: the same for joint j alone); 0 without
      ``torque_limit``.

    Parameters
    ----------
    t : (K,) array
        Increasing times [s].
    e, du, u : (K, n) arrays
    torque_limit : float or (n,) array, optional
        The saturation ``|u_j| ≤ limit_j`` [N·m] the run was simulated with (inf = none).

    Returns
    -------
    TrackingMetrics
        ``overall`` (floats) and ``per_joint`` ((n,) arrays, each maximum/integral per
        joint).
    """
    tt = as_real_array(t, "t")
    if tt.ndim != 1:
        raise DimensionError(f"`t` must be 1-D (K,), but has shape {tt.shape}.")
    arrays = {}
    for name, val in (("e", e), ("du", du), ("u", u)):
        a = as_real_array(val, name)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[0] != tt.shape[0]:
            raise DimensionError(
                f"`{name}` must have shape ({tt.shape[0]}, n) like `t`, but has shape "
                f"{np.asarray(val).shape}."
            )
        arrays[name] = a
    tail = as_real(tail, "tail")
    if not 0.0 < tail <= 1.0:
        raise ParameterError(f"`tail` must be a fraction in (0, 1], got {tail}.")
    ea, da, ua = arrays["e"], arrays["du"], arrays["u"]
    n = ea.shape[1]
    if tt.shape[0] == 0:
        nan = np.full(n, np.nan)
        keys = ("e_l2", "e_linf", "e_linf_tail", "e_rms", "du_l2", "du_linf", "u_l2", "u_linf",
                "t_saturated")
        return TrackingMetrics({k: math.nan for k in keys}, {k: nan.copy() for k in keys})
    span = float(tt[-1] - tt[0])
    tail_mask = tt >= tt[0] + (1.0 - tail) * span - 1e-12 * max(span, 1.0)

    def amax(a: FloatArray) -> FloatArray:
        peak: FloatArray = np.max(np.abs(a), axis=0)
        return peak

    per = {
        "e_l2": _l2(tt, ea**2),
        "e_linf": amax(ea),
        "e_linf_tail": amax(ea[tail_mask]),
        "du_l2": _l2(tt, da**2),
        "du_linf": amax(da),
        "u_l2": _l2(tt, ua**2),
        "u_linf": amax(ua),
    }
    per["e_rms"] = per["e_l2"] / math.sqrt(span) if span > 0 else amax(ea)
    overall = {
        "e_l2": float(_l2(tt, np.sum(ea**2, axis=1))),
        "e_linf": float(np.max(per["e_linf"])),
        "e_linf_tail": float(np.max(per["e_linf_tail"])),
        "du_l2": float(_l2(tt, np.sum(da**2, axis=1))),
        "du_linf": float(np.max(per["du_linf"])),
        "u_l2": float(_l2(tt, np.sum(ua**2, axis=1))),
        "u_linf": float(np.max(per["u_linf"])),
    }
    overall["e_rms"] = overall["e_l2"] / math.sqrt(span) if span > 0 else overall["e_linf"]
    per["t_saturated"], overall["t_saturated"] = _saturated_time(tt, ua, torque_limit)
    for v in per.values():
        v.setflags(write=False)
    return TrackingMetrics(overall, per)


