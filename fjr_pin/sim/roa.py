r"""Domain of attraction of a tracking controller.

How large may the initial error be?

Two estimates, both for the initial tracking error :math:`e_0 = x(0) - x^*(0)`:

**Bisection by simulation** (an outer, empirical estimate).  Along each direction ``d``
(unit vector in the scaled error space) find the largest ``s`` such that the run from
:math:`x^*(0) + s\,d` succeeds and is attracted: the peak of :math:`\|x - x^*\|` over the
last fifth of the run is below ``max(converge_tol, ½ · its peak over the first fifth)``.
(A slow or lightly damped but stable design passes; a run that diverges, or swings to
another orbit, does not.)
Bisection on ``s ∈ [0, s_max]`` to relative ``rtol``.  This assumes the converging set
along a ray is an interval, which bisection cannot check.

**Sublevel set of V with V̇ < 0 on samples** (an inner estimate, certified on the samples).
For a controller that carries a value function ``V`` (:class:`HinfTrackingController`),
sample errors ``e`` densely (random directions and radii) and times ``t`` over the
reference window, and evaluate along the true closed loop

.. math::  \dot V(t, e) = \nabla V(e)\cdot\big[f(x^*(t)+e,\ u(t, x^*(t)+e)) - \dot x^*(t)\big],
           \qquad \dot x^*(t) = f(x^*(t), u^*(t)).

Along each sampled ray the radii are scanned outwards; the ray stops at the first radius
where V̇ ≥ 0, or V stops increasing or is not positive (beyond that point the sublevel set
need not be the component containing the origin).  The estimate ``c*`` is the smallest V at
such a stopping point over all rays and times; every sample inside ``{V < c*}`` on the rays
has V̇ < 0.  For a *tracking* error system, V of a fixed design is not in general a
Lyapunov function of the time-varying error dynamics, so ``c*`` can be very small even when
the simulations converge: that is an honest outcome, not a bug.  The extent of
``{V < c*}`` along each direction is reported as a radius.  It is a certificate only up
to the sampling density (documented, not a proof).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import (
    FloatArray,
    as_bool,
    as_count,
    as_real_array,
    as_vector,
    positive_number,
    readonly,
)
from fjr_pin.exceptions import ParameterError
from fjr_pin.sim.options import SimulationOptions, split_keywords

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.control.base import TrackingController
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = [
    "RegionOfAttraction",
    "bisect_radii",
    "random_directions",
    "region_of_attraction",
    "regions_of_attraction",
    "sublevel_estimate",
]




@dataclass(frozen=True)
class RegionOfAttraction:
    """Result of :func:`region_of_attraction`.

    Attributes
    ----------
    directions : (M, 4n) unit vectors in the scaled error space
    radii : (M,) largest converging scale along each direction (bisection), in the scaled
        norm; ``s_max`` means "converged at the largest scale tried"
    scale : (4n,) per-state scaling (error = scale ⊙ (s · d))
    level : float or nan — c* of the V-sublevel estimate
    level_radii : (M,) extent of {V < c*} along each direction (nan if no V)
    n_simulations : int
    """

    directions: FloatArray
    radii: FloatArray
    scale: FloatArray
    s_max: float
    level: float = float("nan")
    level_radii: FloatArray = field(default_factory=lambda: readonly(np.zeros(0)))
    n_simulations: int = 0
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("directions", "radii", "scale", "level_radii"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    @property
    def min_radius(self) -> float:
        """Smallest bisection radius over the directions."""
        return float(np.min(self.radii)) if self.radii.size else float("nan")

    @property
    def mean_radius(self) -> float:
        """Mean bisection radius over the directions."""
        return float(np.mean(self.radii)) if self.radii.size else float("nan")

    def summary(self) -> dict[str, float]:
        """Scalar summary of the estimate.

        Smallest, mean and largest bisection radius, the level c* and the smallest finite
        radius of its sublevel set (NaN where undefined).
        """
        return {
            "min_radius": self.min_radius,
            "mean_radius": self.mean_radius,
            "max_radius": float(np.max(self.radii)) if self.radii.size else float("nan"),
            "level": self.level,
            "level_min_radius": float(np.nanmin(self.level_radii))
            if self.level_radii.size and np.any(np.isfinite(self.level_radii))
            else float("nan"),
        }


def random_directions(n: int, count: int, seed: int = 0) -> FloatArray:
    """``count`` Gaussian directions in ℝⁿ normalised to unit length (seeded)."""
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((count, n))
    return d / np.linalg.norm(d, axis=1, keepdims=True)  # type: ignore[no-any-return]


def _attracted(res: Any, converge_tol: float, contraction: float = 0.5) -> bool:
    """Tell whether the run succeeded and is attracted.

    Attracted: the peak state error ``‖x − x*‖`` over the last fifth of the run is below
    ``max(converge_tol, contraction · peak over the first fifth)`` (a decaying error, even
    through lightly damped spring oscillations).
    """
    if not res.success:
        return False
    err = np.linalg.norm(res.x - res.x_star, axis=1)
    k = max(1, err.size // 5)
    head, tail = float(np.max(err[:k])), float(np.max(err[-k:]))
    return tail <= max(converge_tol, contraction * head)


def _converges(
    plant: FlexibleJointRobot,
    controller: TrackingController,
    x0: FloatArray,
    t_final: float,
    converge_tol: float,
    options: dict[str, Any],
    contraction: float = 0.5,
) -> bool:
    """Whether the run from ``x0`` succeeds and is attracted (:func:`_attracted`)."""
    from fjr_pin.sim.batch import simulate_batch

    res = simulate_batch([plant], [controller], t_final, x0[None, :], **options)[0]
    return _attracted(res, converge_tol, contraction)


def converges_batch(
    plants: Sequence[FlexibleJointRobot],
    controllers: Sequence[TrackingController],
    x0s: FloatArray,
    t_final: float,
    converge_tol: float,
    options: dict[str, Any],
) -> list[bool]:
    """:func:`_converges` of B runs, simulated together (:func:`fjr_pin.simulate_batch`)."""
    from fjr_pin.sim.batch import simulate_batch

    if len(plants) == 0:
        return []
    results = simulate_batch(list(plants), list(controllers), t_final, x0s, **options)
    return [_attracted(r, converge_tol) for r in results]


def bisect_radii(
    plants: Sequence[FlexibleJointRobot],
    controllers: Sequence[TrackingController],
    starts: FloatArray,
    steps: FloatArray,
    *,
    s_max: float,
    rtol: float,
    t_final: float,
    converge_tol: float,
    options: dict[str, Any],
    record: list[tuple[int, float, bool]] | None = None,
    lookahead: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Largest converging ``s ∈ [0, s_max]`` of ``x0 = starts[j] + s·steps[j]`` for J rays.

    The bisection of each ray is exactly the one-ray bisection (try ``s_max``, then halve
    ``[lo, hi]`` until ``hi − lo ≤ rtol·s_max``, keeping ``lo`` converging); the rays are
    advanced together, one :func:`fjr_pin.simulate_batch` per round.  With ``lookahead``
    a round also tries the two midpoints the next halving could need, ½(lo + m) and
    ½(m + hi) beside m = ½(lo + hi), and takes two halvings: the same radii (the same
    decisions on the same points) in half the rounds, for up to 3 simulations per round.
    Returns the radii and the number of simulations per ray; ``record`` (if given) receives
    every ``(ray, s, converged)`` tried.
    """
    J = len(plants)
    runs = np.zeros(J, dtype=int)
    first = converges_batch(plants, controllers, starts + s_max * steps, t_final,
                            converge_tol, options)
    runs += 1
    if record is not None:
        record.extend((j, s_max, bool(ok)) for j, ok in enumerate(first))
    lo = np.zeros(J)
    hi = np.full(J, s_max)
    tol = rtol * s_max
    active = [j for j in range(J) if not first[j]]
    while True:
        active = [j for j in active if hi[j] - lo[j] > tol]
        if not active:
            break
        # the points of this round: each ray's midpoint, and with lookahead the next ones
        tries: list[tuple[int, float]] = []
        for j in active:
            m_ = 0.5 * (lo[j] + hi[j])
            tries.append((j, m_))
            if lookahead:
                tries += [(j, s_) for s_, width in ((0.5 * (lo[j] + m_), m_ - lo[j]),
                                                    (0.5 * (m_ + hi[j]), hi[j] - m_))
                          if width > tol]
        idx = [j for j, _ in tries]
        mid = np.array([s_ for _, s_ in tries])
        ok = converges_batch([plants[j] for j in idx], [controllers[j] for j in idx],
                             starts[idx] + mid[:, None] * steps[idx], t_final,
                             converge_tol, options)
        seen: dict[int, dict[float, bool]] = {}
        for j, m_, good in zip(idx, mid.tolist(), ok, strict=True):
            runs[j] += 1
            seen.setdefault(j, {})[m_] = bool(good)
            if record is not None:
                record.append((j, float(m_), bool(good)))
        for j in active:  # one halving, then (lookahead) the second on a tried point
            for _ in range(2 if lookahead else 1):
                m_ = 0.5 * (lo[j] + hi[j])
                if hi[j] - lo[j] <= tol or m_ not in seen[j]:
                    break
                if seen[j][m_]:
                    lo[j] = m_
                else:
                    hi[j] = m_
    return np.where(first, s_max, lo), runs


def _bisect_rays(args: tuple[Any, ...]) -> tuple[FloatArray, FloatArray]:
    plants, controllers, starts, steps, kwargs = args
    return bisect_radii(plants, controllers, starts, steps, **kwargs)


def sublevel_estimate(
    plant: FlexibleJointRobot,
    controller: Any,
    directions: FloatArray,
    scale: FloatArray,
    *,
    r_max: float,
    n_radii: int = 60,
    n_times: int = 16,
    r_min: float = 1e-4,
    seed: int = 0,
    extra_samples: int = 4000,
) -> tuple[float, FloatArray]:
    """c* and the extent of ``{V < c*}`` along ``directions`` (see the module docstring)."""
    if not hasattr(controller, "designs") or getattr(controller, "integral_action", False):
        # no design, or V(δx, ξ) of an integral design (ξ is the controller's state, not a
        # function of the plant state): no sublevel certificate
        return float("nan"), np.full(directions.shape[0], np.nan)
    rng = np.random.default_rng(seed)
    nx = directions.shape[1]
    dirs = np.vstack([directions, random_directions(nx, max(extra_samples // n_radii, 1), seed)])
    radii = np.geomspace(r_min, r_max, n_radii)
    E = (radii[None, :, None] * dirs[:, None, :]).reshape(-1, nx) * scale
    window = getattr(controller, "period", math.inf)
    if not math.isfinite(window):
        window = 2.0 * math.pi
    times = rng.uniform(0.0, window, n_times)
    n_rays = dirs.shape[0]
    V_all = np.empty((n_times, n_rays, n_radii))
    bad_all = np.zeros((n_times, n_rays, n_radii), dtype=bool)
    for it, t in enumerate(times):
        x_star, u_star = controller.desired(float(t))
        X = x_star + E
        U = u_star + controller.feedback(float(t), X, x_star)  # vectorised α(e)
        xdot = plant.dynamics(X, U)
        ref_dot = plant.dynamics(x_star, u_star)
        i, j, lam = controller._blend(float(t))
        d_i = controller.designs[i]
        grad = d_i.gradient(E)
        V = d_i.value(E)
        if lam and i != j:
            d_j = controller.designs[j]
            grad = (1 - lam) * grad + lam * d_j.gradient(E)
            V = (1 - lam) * V + lam * d_j.value(E)
        vdot = np.einsum("ni,ni->n", grad, xdot - ref_dot)
        V_all[it] = V.reshape(n_rays, n_radii)
        bad_all[it] = (vdot >= 0).reshape(n_rays, n_radii)
    # Along each ray keep the part where V is positive and increasing (the component of the
    # sublevel set that contains the origin); the first radius where V stops increasing or
    # V̇ ≥ 0 bounds the level.
    worst_level = math.inf
    for it in range(n_times):
        for ray in range(n_rays):
            v = V_all[it, ray]
            stop = ~(np.diff(v, prepend=-np.inf) > 0) | (v <= 0) | bad_all[it, ray]
            hit = np.flatnonzero(stop)
            if hit.size:
                worst_level = min(worst_level, float(v[hit[0]]) if v[hit[0]] > 0 else 0.0)
    level = worst_level if math.isfinite(worst_level) else float("nan")
    # extent of {V < c*} along each requested direction (first crossing on a fine grid)
    fine = np.geomspace(r_min, r_max, 400)
    d0 = controller.designs[0]
    ext = np.full(directions.shape[0], r_max if not math.isfinite(worst_level) else np.nan)
    if math.isfinite(worst_level):
        for m, d in enumerate(directions):
            vals = d0.value((fine[:, None] * d[None, :]) * scale)
            above = np.flatnonzero(vals >= worst_level)
            ext[m] = fine[above[0]] if above.size else r_max
    return level, ext


def region_of_attraction(
    plant: FlexibleJointRobot,
    controller: TrackingController,
    **kwargs: Any,
) -> RegionOfAttraction:
    r"""Estimate how far the initial tracking error may go (see the module docstring).

    The keywords are those of :func:`regions_of_attraction` (this is its one-controller
    case).
    """
    return regions_of_attraction(plant, [controller], **kwargs)[0]


def regions_of_attraction(
    plant: FlexibleJointRobot,
    controllers: Sequence[TrackingController],
    *,
    directions: ArrayLike | None = None,
    n_directions: int = 12,
    seed: int = 0,
    scale: ArrayLike | None = None,
    s_max: float = 10.0,
    rtol: float = 0.02,
    t_final: float = 5.0,
    converge_tol: float = 1e-2,
    certify: bool = True,
    executor: Executor | None = None,
    progress: bool | None = None,
    simulate_options: dict[str, Any] | None = None,
    batch_size: int | None = None,
    lookahead: bool = False,
    options: SimulationOptions | None = None,
) -> list[RegionOfAttraction]:
    r"""The region of attraction of each controller along the same directions.

    Parameters
    ----------
    plant : FlexibleJointRobot
        The simulated plant.
    controllers : sequence of TrackingController
    directions : (M, 4n) array, optional
        Error directions (normalised internally); default ``n_directions`` seeded random ones.
    scale : (4n,) array, optional
        Per-state scaling of the error (default 1: rad and rad/s alike).
    s_max : float
        Largest scale tried; ``rtol`` the bisection resolution relative to it.
    t_final, converge_tol : float
        A run converges if it succeeds and its tail error is below ``converge_tol`` [rad].
    certify : bool
        Also compute the V-sublevel inner estimate (controllers with a design only).
    executor : concurrent.futures.Executor, optional
        Runs the rays in parallel (the controllers and plant must be picklable).
    batch_size : int, optional
        Rays (controller × direction) bisected together, as one lockstep batch per
        bisection round (:func:`bisect_radii`); default all of them without an executor,
        one per job with one.  The radii do not depend on it.
    lookahead : bool
        Bisect with :func:`bisect_radii`'s lookahead: the same radii in half the rounds
        (batches), with up to three simulations per ray and round.
    options : SimulationOptions, optional
        How each run is simulated (:class:`~fjr_pin.sim.options.SimulationOptions`).
    simulate_options : dict, optional
        simulate()'s other keywords (``disturbance``, ``disturbance_scale``); option
        fields here (``{"torque_limit": 5.0}``) still work, with a ``DeprecationWarning``.
    """
    from fjr_pin.control.base import TrackingController
    from fjr_pin.robot.model import FlexibleJointRobot

    if not isinstance(plant, FlexibleJointRobot):
        raise ParameterError(f"`plant` must be a FlexibleJointRobot, got {type(plant).__name__}")
    controllers = list(controllers)
    for c in controllers:
        if not isinstance(c, TrackingController):
            raise ParameterError(f"`controller` must be a TrackingController (one with a "
                                 f"reference), got {type(c).__name__}")
    seed = as_count(seed, "seed", minimum=0)
    s_max = positive_number(s_max, "s_max")
    rtol = positive_number(rtol, "rtol")
    t_final = positive_number(t_final, "t_final", " [s]")
    converge_tol = positive_number(converge_tol, "converge_tol", " [rad]")
    lookahead, certify = as_bool(lookahead, "lookahead"), as_bool(certify, "certify")
    if batch_size is not None:
        batch_size = as_count(batch_size, "batch_size")
    nx = plant.nx
    if directions is None:
        D = random_directions(nx, as_count(n_directions, "n_directions"), seed)
    else:
        D = np.atleast_2d(as_real_array(directions, "directions"))
        if D.ndim != 2 or not np.all(np.isfinite(D)):
            raise ParameterError("`directions` must be a finite (M, 4n) array")
        if D.shape[1] != nx:
            raise ParameterError(f"`directions` must have {nx} columns, has {D.shape[1]}")
        norms = np.linalg.norm(D, axis=1, keepdims=True)
        if np.any(norms == 0):
            raise ParameterError("`directions` contains a zero vector")
        D = D / norms
    sc = np.ones(nx) if scale is None else as_vector(scale, "scale", nx)
    if not (np.all(np.isfinite(sc)) and np.all(sc > 0)):
        raise ParameterError(f"`scale` must hold finite numbers > 0, got {sc.tolist()}")
    run_opts, rest = split_keywords(simulate_options or {}, options, "regions_of_attraction")
    run_kw: dict[str, Any] = {**rest, "options": run_opts}
    M, C = D.shape[0], len(controllers)
    rays_c = [c for c in controllers for _ in range(M)]
    starts = np.array([c.desired(0.0)[0] for c in rays_c]).reshape(M * C, nx)
    steps = np.tile(D * sc, (C, 1))
    size = (M * C if executor is None else 1) if batch_size is None else int(batch_size)
    if size < 1:
        raise ParameterError(f"`batch_size` must be >= 1 (or None), got {batch_size}")
    kw = {"s_max": float(s_max), "rtol": rtol, "t_final": t_final,
          "converge_tol": converge_tol, "options": run_kw, "lookahead": lookahead}
    jobs = [([plant] * len(rays_c[i : i + size]), rays_c[i : i + size], starts[i : i + size],
             steps[i : i + size], kw) for i in range(0, M * C, size)]
    from .campaign import map_samples

    results: Sequence[tuple[FloatArray, FloatArray]] = map_samples(
        _bisect_rays, jobs, executor, progress=progress, label="region of attraction"
    )
    radii = np.concatenate([r for r, _ in results])
    runs = np.concatenate([k for _, k in results])
    out = []
    for i, controller in enumerate(controllers):
        level, level_radii = (
            sublevel_estimate(plant, controller, D, sc, r_max=float(s_max), seed=seed)
            if certify
            else (float("nan"), np.full(M, np.nan))
        )
        out.append(RegionOfAttraction(
            directions=D,
            radii=radii[i * M : (i + 1) * M],
            scale=sc,
            s_max=float(s_max),
            level=level,
            level_radii=level_radii,
            n_simulations=int(np.sum(runs[i * M : (i + 1) * M])),
            settings={"t_final": t_final, "converge_tol": converge_tol, "rtol": rtol,
                      "seed": seed},
        ))
    return out
