"""The H∞ tracking designs: what they are solved from, the solve, and their cache.

:class:`~fjr_pin.control.hinf.HinfTrackingController` chooses its operating points and
penalty and hands them here: :class:`DesignSpec` holds the robot, degree, integral action,
penalty weights and the record stored in each design's metadata; :func:`solve_designs`
expands the error system at each point (:meth:`DesignSpec.system`), finds γ*
(``gamma="auto"``) and solves the HJI (:func:`~fjr_pin.hinf.hji.solve_hji`);
:func:`shaped_penalty` chooses the automatic penalty's input scale ρ.

Designs and their γ = ∞ problems are cached by their inputs (model hash, operating point,
degree, γ, penalty), so building the same controller twice, or a campaign of them,
designs once.  The caches keep the :data:`DESIGN_CACHE_SIZE` most recently used entries
(:func:`design_cache_clear` empties them).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import OrderedDict
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np

from fjr_pin._progress import progress as _progress
from fjr_pin._validation import FloatArray, as_real
from fjr_pin.control.auto_penalty import AutoPenalty, shape_input_weight
from fjr_pin.control.sampled import check_riccati_sampling
from fjr_pin.exceptions import ParameterError
from fjr_pin.hinf.hji import HinfDesign, HinfProblem, solve_hji
from fjr_pin.hinf.riccati import game_riccati, gamma_star
from fjr_pin.hinf.systems import PolynomialSystem

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = [
    "DESIGN_CACHE_SIZE",
    "BoundedCache",
    "DesignSpec",
    "design_cache_clear",
    "design_record",
    "linear_error_system",
    "problem_at",
    "scaled_disturbance",
    "shaped_penalty",
    "solve_designs",
    "stored_design_bytes",
]

#: Most designs (and, separately, γ = ∞ problems) the process keeps.
DESIGN_CACHE_SIZE = 256

T = TypeVar("T")


class BoundedCache(Generic[T]):
    """A mapping that keeps its ``size`` most recently used entries (least recent dropped)."""

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self._items: OrderedDict[str, T] = OrderedDict()

    def get(self, key: str) -> T | None:
        """The entry of ``key`` (now the most recent), or None."""
        hit = self._items.get(key)
        if hit is not None:
            self._items.move_to_end(key)
        return hit

    def __setitem__(self, key: str, value: T) -> None:
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        """Drop every entry."""
        self._items.clear()


def stored_design_bytes(nx: int, degree: int, m: int, p: int) -> int:
    """Estimate the bytes one design of ``degree`` keeps.

    Bytes one design of ``degree`` keeps (V and ∇V, u*, w*, the system f, G_u, G_w),
    from closed-form sums of monomial counts, doubled for the evaluation tables.

    With ``S(k) = Σ_{j≤k} C(nx+j−1, j) = C(nx+k, k)``: V is ``S(d+1)`` numbers, ∇V
    ``nx·S(d)``, u* and w* ``(m+p)·S(d)``, f ``nx·S(d)``, G_u and G_w ``nx·(m+p)·S(d−1)``.
    """
    def S(k: int) -> int:
        return math.comb(nx + k, k) if k >= 0 else 0

    d = int(degree)
    numbers = S(d + 1) + (2 * nx + m + p) * S(d) + nx * (m + p) * S(d - 1)
    return 2 * 8 * numbers


_DESIGNS: BoundedCache[tuple[HinfDesign, float]] = BoundedCache(DESIGN_CACHE_SIZE)


#: the γ = ∞ problems (Taylor system and γ*) by robot, operating point, degree and weights
_PROBLEMS: BoundedCache[HinfProblem] = BoundedCache(DESIGN_CACHE_SIZE)


def design_cache_clear() -> None:
    """Forget every cached design (and the cached Taylor systems and γ*)."""
    _DESIGNS.clear()
    _PROBLEMS.clear()


def design_record(penalty: str, weights: tuple[Any, Any, Any], degree: int,
                  integral_action: bool, disturbance_scale: FloatArray | None = None
                  ) -> dict[str, Any]:
    """The penalty and options a design is solved with, as stored in its ``metadata``.

    ``{"penalty": {"name", "state_weight", "output", "input_weight"}, "options":
    {"degree", "integral_action"[, "disturbance_scale"]}}`` (JSON-able; so in a saved
    design file, beside the robot's record); ``weights`` are the ``(state_weight, output,
    input_weight)`` of the problem, None for I; ``disturbance_scale`` the (2n,) channel
    scales W of :class:`DesignSpec` (None: unit torque channels, not recorded).
    """
    sw, out, iw = weights
    options: dict[str, Any] = {"degree": int(degree), "integral_action": bool(integral_action)}
    if disturbance_scale is not None:
        options["disturbance_scale"] = np.asarray(disturbance_scale, dtype=float).tolist()
    return {
        "penalty": {"name": penalty,
                    "state_weight": None if sw is None else np.asarray(sw).tolist(),
                    "output": None if out is None else [str(e) for e in out],
                    "input_weight": None if iw is None else np.asarray(iw).tolist()},
        "options": options,
    }


@dataclasses.dataclass(frozen=True)
class DesignSpec:
    """What an H∞ tracking design is solved from, besides γ and the operating point.

    ``penalty`` is the ``(state_weight, output, input_weight)`` of
    :class:`~fjr_pin.hinf.hji.HinfProblem` (None: I); ``record`` (the penalty's name and
    weights, the degree and the integral action) is stored in each design's metadata.
    ``disturbance_scale`` W (2n,) [N·m] scales the torque channels: the design's
    disturbance is ŵ with w = diag(W)ŵ, G_w ← G_w diag(W) (None: W = 1).
    """

    robot: FlexibleJointRobot
    degree: int
    integral_action: bool
    penalty: tuple[Any, Any, Any]
    record: dict[str, Any]
    disturbance_scale: FloatArray | None = None

    def system(self, x0: FloatArray, u0: FloatArray) -> PolynomialSystem:
        """The error system's Taylor expansion at (x0, u0) (with ξ̇ = δq under integral action)."""
        sys_ = self.robot.taylor(x0, u0, max(self.degree, 1))
        if self.disturbance_scale is not None:
            sys_ = scaled_disturbance(sys_, self.disturbance_scale)
        if self.integral_action:
            n = self.robot.n_joints
            sys_ = sys_.with_integrators(range(n), [f"int_q{i}" for i in range(n)])
        return sys_

    def key(self, x0: FloatArray, u0: FloatArray, **extra: Any) -> str:
        """The cache key of a design (or, without γ in ``extra``, of its γ = ∞ problem)."""
        return _key(self.robot, x0, u0, self.degree, {**self.record, **extra})


def problem_at(spec: DesignSpec, x0: FloatArray, u0: FloatArray) -> HinfProblem:
    """The γ = ∞ problem of ``spec`` at (x0, u0), shared by designs of equal inputs.

    The Taylor expansion and γ* depend only on the robot, the point, the degree and the
    penalty (not on γ or the reference), so the controllers of a study that differ in γ or
    reference expand the system and bisect γ* once.
    """
    key = spec.key(x0, u0)
    hit = _PROBLEMS.get(key)
    if hit is None:
        hit = _PROBLEMS[key] = HinfProblem(spec.system(x0, u0), math.inf, *spec.penalty)
    return hit


def solve_designs(spec: DesignSpec, points: list[tuple[FloatArray, FloatArray]],
                  gamma: float | str, factor: float, *, label: str, show: bool | None,
                  period: float | None = None, what: str = "the design",
                  ) -> tuple[list[HinfDesign], float]:
    """The designs of ``spec`` at ``points`` and γ* (NaN unless ``gamma="auto"``).

    ``gamma="auto"`` is ``factor`` times the largest γ* over the points.  Designs are
    cached by their inputs; each carries ``spec.record`` in its metadata.  With a
    ``period`` [s], a design whose linear part that period cannot sample is refused
    before its higher degrees are solved
    (:func:`~fjr_pin.control.sampled.check_riccati_sampling`; ``what`` names it in the
    error).
    """
    problems = [problem_at(spec, x, u) for x, u in points]
    if isinstance(gamma, str):
        if gamma != "auto":
            raise ParameterError(f"`gamma` must be a number > γ* or 'auto', got {gamma!r}")
        g_star = max(p.gamma_star for p in problems)
        g = factor * g_star
    else:
        g = as_real(gamma, "gamma", allow_inf=True)
        g_star = float("nan")
    out: list[HinfDesign] = []
    for (x0, u0), p in _progress(list(zip(points, problems, strict=True)), label=label,
                                 enabled=show if len(problems) > 1 else False):
        key = spec.key(x0, u0, gamma=g)
        hit = _DESIGNS.get(key)
        if hit is None:
            problem = HinfProblem(p.sys, g, *spec.penalty)
            problem._gamma_star = p._gamma_star  # known already (gamma="auto")
            check_riccati_sampling(problem, period, what,
                                   len(out) if len(problems) > 1 else None)
            design = solve_hji(problem, degree=spec.degree,
                               progress=show is True and len(problems) == 1)
            design = dataclasses.replace(design, metadata={**design.metadata, **spec.record})
            hit = _DESIGNS[key] = (design, g)
        out.append(hit[0])
    return out, g_star


def shaped_penalty(robot: FlexibleJointRobot, points: list[tuple[FloatArray, FloatArray]],
                   base: AutoPenalty, e0: FloatArray | None, gamma: float | str,
                   factor: float, integral_action: bool,
                   sample_period: float | None,
                   disturbance_scale: FloatArray | None = None) -> AutoPenalty:
    """``base`` with ρ chosen at every design point (:mod:`~fjr_pin.control.auto_penalty`)."""
    systems = [linear_error_system(robot, x, u, integral_action, disturbance_scale)
               for x, u in points]
    Q = np.diag(base.state_weight)

    def gains(rho: float) -> list[FloatArray]:
        R = np.diag(rho / base.headroom**2)
        if isinstance(gamma, str):
            g = factor * max(gamma_star(A, Bu, Bw, Q, R) for A, Bu, Bw in systems)
        else:
            g = float(gamma)
        return [np.asarray(np.linalg.solve(R, Bu.T @ game_riccati(A, Bu, Bw, Q, R, g).P),
                           dtype=float) for A, Bu, Bw in systems]

    rho = shape_input_weight(
        gains, [(A, Bu) for A, Bu, _ in systems], base.headroom, e0,
        sample_period=sample_period,
    )
    return base.with_input_scale(rho)


def scaled_disturbance(sys_: PolynomialSystem, scale: FloatArray) -> PolynomialSystem:
    """``sys_`` with its disturbance matrix G_w(x) ← G_w(x) diag(``scale``) (every degree)."""
    w = np.asarray(scale, dtype=float)
    g = sys_.g_w
    coeffs = tuple(np.asarray(c) * w for c in g.coeffs)  # the last axis is the channel
    return PolynomialSystem(sys_.f, sys_.g_u, type(g)(g.n_vars, g.shape, coeffs),
                            sys_.state_names, dict(sys_.metadata))


def _key(robot: FlexibleJointRobot, x0: FloatArray, u0: FloatArray, degree: int,
         weights: dict[str, Any]) -> str:
    payload = json.dumps(
        {
            "robot": robot.model_hash(),
            "x0": np.round(x0, 12).tolist(),
            "u0": np.round(u0, 12).tolist(),
            "degree": degree,
            "weights": weights,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


def linear_error_system(robot: FlexibleJointRobot, x0: FloatArray, u0: FloatArray,
                        integral_action: bool, disturbance_scale: FloatArray | None = None
                        ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A, B_u, B_w) of the error system linearised at (x0, u0).

    With ``integral_action`` the state is augmented by ξ = ∫(q − q_d)dt, ξ̇ = δq:
    A ← [[A, 0], [S, 0]] with S = [I_n 0 0 0], and B_u, B_w get n zero rows.  With a
    ``disturbance_scale`` W, B_w ← B_w diag(W).
    """
    lin = robot.linearize(x0, u0)
    A, Bu, Bw = lin.A, lin.B_u, lin.B_w
    if disturbance_scale is not None:
        Bw = Bw * np.asarray(disturbance_scale, dtype=float)
    if integral_action:
        n = robot.n_joints
        A = np.block([[A, np.zeros((4 * n, n))],
                      [np.eye(n, 4 * n), np.zeros((n, n))]])
        Bu = np.vstack([Bu, np.zeros((n, n))])
        Bw = np.vstack([Bw, np.zeros((n, Bw.shape[1]))])
    return A, Bu, Bw


@dataclasses.dataclass(frozen=True)
class TrackingDesigns:
    """What :func:`solve_tracking_designs` returns.

    ``designs`` (one per point), ``gamma_star`` (the largest γ* over the points; NaN unless
    ``gamma="auto"``), ``penalty`` (the shaped automatic penalty, None for explicit
    weights), ``degree`` (the one solved) and ``nonlinear_demand`` (the degree rule's
    measure, NaN where it was not applied).
    """

    designs: list[HinfDesign]
    gamma_star: float
    penalty: AutoPenalty | None
    degree: int
    nonlinear_demand: float


def solve_tracking_designs(robot: FlexibleJointRobot,
                           points: list[tuple[FloatArray, FloatArray]], *, degree: int,
                           degree_rule: bool, integral_action: bool, penalty: str,
                           weights: tuple[Any, Any, Any], base: AutoPenalty | None,
                           design_error: FloatArray | None, gamma: float | str,
                           factor: float, period: float | None, scale: FloatArray | None,
                           label: str, show: bool | None, what: str) -> TrackingDesigns:
    """The designs of a tracking controller at its operating points.

    With the automatic penalty (``base``) one ρ is shaped (:func:`shaped_penalty`) over all
    the points together: the gains of every point meet the torque condition.  (ρ shaped at
    each point for its own design was measured worse: on the held-out benchmark's 7-joint
    tune arm the sine's ‖e‖₂ rose from 0.139 to 0.54.)  With ``degree_rule`` and degree > 1
    the full feedback's demand at ``design_error`` is checked
    (:func:`~fjr_pin.control.schedules.nonlinear_demand`); above 1 every design is solved
    again at degree 1.
    """
    from fjr_pin.control.schedules import nonlinear_demand

    shaped = None if base is None else shaped_penalty(
        robot, points, base, design_error, gamma, factor, integral_action, period, scale)
    w = weights if shaped is None else (shaped.state_weight, None, shaped.input_weight)

    def solve(deg: int) -> tuple[list[HinfDesign], float]:
        spec = DesignSpec(robot, deg, integral_action, w,
                          design_record(penalty, w, deg, integral_action, scale), scale)
        return solve_designs(spec, points, gamma, factor, label=label, show=show,
                             period=period, what=what)

    designs, g_star = solve(degree)
    demand = float("nan")
    if degree_rule and degree > 1 and base is not None and design_error is not None:
        demand = nonlinear_demand(designs, design_error, base.headroom)
        if demand > 1.0:
            degree = 1
            designs, g_star = solve(1)
    return TrackingDesigns(designs, g_star, shaped, degree, demand)
