"""Where the H∞ tracking designs are placed along a reference, and the degree rule.

The schedules of :class:`~fjr_pin.control.hinf.HinfTrackingController` (its module
docstring): the time window a reference covers (:func:`reference_horizon`), the fixed
design's pose (:func:`reference_mean_position`), the poses of ``schedule="pose"``
(:func:`reference_poses`), and the measure of the degree rule (:func:`nonlinear_demand`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError
from fjr_pin.robot.reference import PointToPoint, Reference, Sinusoid

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable

    from fjr_pin.hinf.hji import HinfDesign
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = [
    "MAX_SCHEDULE_POINTS",
    "POSE_SPACING",
    "check_points",
    "design_points",
    "nonlinear_demand",
    "pose_blend",
    "reference_horizon",
    "reference_mean_position",
    "reference_poses",
]

#: Most operating points of ``schedule="reference"`` (each is one full HJI design).
MAX_SCHEDULE_POINTS = 1000
#: poses of ``schedule="pose"`` closer than this [rad] share a design (the default
#: tracking tolerance: a design per pose the arm can tell apart)
POSE_SPACING = 0.01


def reference_horizon(reference: Reference, horizon: float | None = None) -> tuple[float, bool]:
    """``(length, periodic)`` of the time window the schedule covers.

    A :class:`Sinusoid` is periodic with its common period (2π/ω for one frequency; for
    several, the least common multiple when the frequency ratios are simple fractions,
    :meth:`Sinusoid.common_period`); a :class:`PointToPoint` covers
    ``t_start + duration``; otherwise ``horizon`` is required.
    """
    if isinstance(reference, Sinusoid):
        period = reference.common_period()
        if period is not None:
            return period, True
    if horizon is not None:
        if not (horizon > 0 and math.isfinite(horizon)):
            raise ParameterError(f"`horizon` must be a positive time [s], got {horizon}")
        return float(horizon), False
    if isinstance(reference, PointToPoint):
        return float(reference.t_start + reference.duration), False
    what = (
        "its joint frequencies have no common period of at most 64 periods of the slowest "
        f"joint (omega = {np.asarray(reference.omega).tolist()} rad/s)"
        if isinstance(reference, Sinusoid) else "it is not periodic and has no known end"
    )
    raise ParameterError(
        f"schedule='reference' places designs along one period of the reference, but {what}; "
        "pass `horizon=` [s] (for example the simulation's t_final) to place them over "
        "[0, horizon] instead"
    )


def reference_mean_position(reference: Reference, horizon: float | None = None) -> FloatArray:
    """Time average of q_d: the operating point of the fixed schedules.

    For a :class:`Sinusoid` the exact average over all time (its offset, whatever the
    frequencies and ``horizon``); otherwise over the horizon, the point-to-point motion,
    or 10 s.
    """
    if isinstance(reference, Sinusoid):
        return reference.mean_position()
    if horizon is not None or isinstance(reference, PointToPoint):
        length, _ = reference_horizon(reference, horizon)
    else:
        length = 10.0
    ts = np.linspace(0.0, length, 257)[:-1]
    return np.asarray(reference.derivatives(ts)[0].mean(axis=0), dtype=float)


def pose_blend(poses: FloatArray, Q: FloatArray
               ) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """The pose schedule's blend at the reference poses ``Q`` (K, n) [rad].

    Per row q: the two design poses p_a, p_b of ``poses`` (P, n) nearest to q (Euclidean
    distance d), and the weight λ = d_a / (d_a + d_b) of the second (0 when q is a design
    pose).  Returns a, b (K,) and λ (K,).
    """
    d = np.sqrt(np.sum((poses[None, :, :] - Q[:, None, :]) ** 2, axis=2))
    near = np.argsort(d, axis=1)[:, :2]
    da, db = np.take_along_axis(d, near, axis=1).T
    total = da + db
    lam = np.divide(da, total, out=np.zeros_like(da), where=total > 0.0)
    return near[:, 0], near[:, 1], lam


def check_points(n_points: Any) -> int:
    """``n_points`` checked: an integer in [2, :data:`MAX_SCHEDULE_POINTS`]."""
    if (isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer))
            or not 2 <= n_points <= MAX_SCHEDULE_POINTS):
        raise ParameterError(
            f"`n_points` must be an integer in [2, {MAX_SCHEDULE_POINTS}] (each point "
            f"is one HJI design), got {n_points!r}; 8 to 32 points are typical.")
    return int(n_points)


def reference_poses(reference: Reference, horizon: float | None, n_points: int,
                    spacing: float = POSE_SPACING) -> FloatArray:
    """The poses of ``schedule="pose"``: (m, n) [rad], m ≤ ``n_points``.

    The first is the mean position q̄ (:func:`reference_mean_position`, the fixed design's
    pose); each next one is the reference pose q_d(t_k) farthest (Euclidean) from those
    chosen, over 257 times spanning the reference's window (one period, the horizon, the
    point-to-point motion, or 10 s), until ``n_points`` are chosen or every pose of the
    reference lies within ``spacing`` [rad] of one (a constant reference has one pose).
    """
    try:
        length, _ = reference_horizon(reference, horizon)
    except ParameterError:
        length = 10.0
    qs = np.asarray(reference(np.linspace(0.0, length, 257)), dtype=float)
    chosen = [reference_mean_position(reference, horizon)]
    dist = np.sqrt(np.sum((qs - chosen[0]) ** 2, axis=1))
    while len(chosen) < n_points:
        k = int(np.argmax(dist))
        if dist[k] <= spacing:
            break
        chosen.append(qs[k])
        dist = np.minimum(dist, np.sqrt(np.sum((qs - qs[k]) ** 2, axis=1)))
    return np.array(chosen)


def nonlinear_demand(designs: list[HinfDesign], design_error: FloatArray,
                     headroom: FloatArray, samples: int = 16, seed: int = 0) -> float:
    r"""Worst |α_i(δx)|/Δτ_i of the full feedback over designs, joints and design errors.

    The design errors are those of the auto penalty's torque condition
    (:func:`~fjr_pin.control.auto_penalty.torque_demand`): δq = diag(e₀)s on the ellipsoid
    |s|₂ = 1, the link alone (δθ = 0) or the whole joint (δθ = δq) displaced, zero rates
    (and ξ = 0); s runs over the 2n signed axes and ``samples`` seeded random directions.
    The linear part meets Δτ on the whole ellipsoid by the choice of ρ; a value > 1 means the
    higher-degree terms alone take the feedback out of the actuators' range there.
    """
    n = headroom.shape[0]
    rng = np.random.default_rng(seed)
    dirs = np.vstack([np.eye(n), -np.eye(n), rng.normal(size=(samples, n))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dq = dirs * design_error
    worst = 0.0
    for d in designs:
        X = np.zeros((2 * dq.shape[0], d.n_states))
        X[:, :n] = np.vstack([dq, dq])
        X[dq.shape[0]:, 2 * n:3 * n] = dq  # the whole joint displaced
        worst = max(worst, float(np.max(np.abs(d.feedback(X)) / headroom)))
    return worst


def design_points(robot: FlexibleJointRobot, reference: Reference, schedule: str,
                  operating_point: tuple[Any, Any] | None, n_points: int,
                  horizon: float | None,
                  desired: Callable[[float], tuple[FloatArray, FloatArray]]
                  ) -> tuple[list[tuple[FloatArray, FloatArray]], FloatArray, float, bool,
                             FloatArray]:
    """The operating points of a schedule, with its times, period, periodicity and poses.

    ``"fixed"``: the equilibrium at the mean position (or ``operating_point``);
    ``"pose"``: the equilibria at :func:`reference_poses`; ``"reference"``: the reference
    states ``desired(t_i)`` at ``n_points`` times over one period or the horizon.
    """
    n = robot.n_joints
    no_poses = np.zeros((0, n))
    if schedule == "fixed":
        if operating_point is None:
            x0, u0 = robot.equilibrium(reference_mean_position(reference, horizon))
        else:
            x0 = np.asarray(operating_point[0], dtype=float).reshape(4 * n)
            u0 = np.asarray(operating_point[1], dtype=float).reshape(n)
        return [(x0, u0)], np.zeros(1), math.inf, False, no_poses
    if schedule == "pose":
        poses = reference_poses(reference, horizon, check_points(n_points))
        return ([robot.equilibrium(q) for q in poses], np.zeros(poses.shape[0]), math.inf,
                False, poses)
    length, periodic = reference_horizon(reference, horizon)
    times = (np.linspace(0.0, length, int(n_points) + 1)[:-1] if periodic
             else np.linspace(0.0, length, int(n_points)))
    return [desired(float(t)) for t in times], times, length, periodic, no_poses
