r"""Fair tuning of the baselines: one protocol for every controller.

The protocol (issue "controllers that win", *fair baselines*):

1. **Same actuators.**  Every candidate runs with the same torque limits |u_j| ≤ ū_j [N·m]
   (the simulator saturates), on the same plants and references.
2. **Its own gains, optimised for the median tracking error.**  A controller family is a
   map from a few gains g = (g_1, …, g_m) > 0 to a controller
   (:class:`BaselineSpace`); its objective is

   .. math::  J(g) = \operatorname{median}_{p \in P} \|e_p(g)\|_2,
              \qquad \|e\|_2 = \Big(\int |q - q_d|^2 dt\Big)^{1/2}\ [\mathrm{rad\,s^{1/2}}],

   over the nominal plant and the perturbed plants P (a failed or diverged run counts as
   J = ∞ for that plant, so a family that fails on more than half the plants has J = ∞).
   :func:`tune_gains` minimises J by a log-spaced coordinate search.
3. **Interior optima or an honest "at edge".**  When the best value of a gain lies on the
   edge of its search range, the range is widened beyond that edge (by the grid step,
   ``points − 1`` new values at a time) up to ``max_widen`` times; a gain still optimal on
   the edge after that is reported in :attr:`GainSearch.at_edge`.
4. **Chosen gains reported** (:meth:`GainSearch.describe`), with every evaluation.

:func:`tune_gain_scale` is the older *same effort budget* rule of the paper study (one
gain multiplier, the best ‖e‖₂ among those within a peak-effort budget); it is kept for
Table III of the 1-DOF study.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fjr_pin.exceptions import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.control.base import TrackingController
    from fjr_pin.robot.model import FlexibleJointRobot
    from fjr_pin.robot.reference import Reference

__all__ = [
    "BASELINE_SPACES",
    "BaselineSpace",
    "GainSearch",
    "TuningResult",
    "median_objective",
    "tune_gain_scale",
    "tune_gains",
    "tune_gains_together",
]


# --------------------------------------------------------------------------- search
@dataclass(frozen=True)
class GainSearch:
    """Outcome of :func:`tune_gains`.

    Attributes
    ----------
    gains : Mapping[str, float]
        The best gains found.
    value : float
        J at ``gains`` (∞ if no evaluation was finite).
    initial_ranges, ranges : Mapping[str, (float, float)]
        The search range of each gain before and after widening.
    widened : Mapping[str, int]
        How many times each range was widened.
    at_edge : Mapping[str, str]
        Gains whose optimum is still on the edge of the widened range: ``"lower"`` or
        ``"upper"``.  Empty when every optimum is interior.
    evaluations : tuple of (gains, J)
        Every distinct evaluation, in order.
    """

    gains: Mapping[str, float]
    value: float
    initial_ranges: Mapping[str, tuple[float, float]]
    ranges: Mapping[str, tuple[float, float]]
    widened: Mapping[str, int]
    at_edge: Mapping[str, str]
    evaluations: tuple[tuple[Mapping[str, float], float], ...] = field(repr=False)

    @property
    def interior(self) -> bool:
        """True if no gain's optimum lies on the edge of its (widened) range."""
        return not self.at_edge

    def describe(self) -> str:
        """Summary of each gain with its search range and whether it ended at an edge.

        E.g. ``omega = 6.3 (interior of [0.75, 12])`` or
        ``kp = 40 (at edge: upper end of [0.1, 40] after 3 widenings)``.
        """
        parts = []
        for k, v in self.gains.items():
            lo, hi = self.ranges[k]
            if k in self.at_edge:
                parts.append(f"{k} = {v:.4g} (at edge: {self.at_edge[k]} end of "
                             f"[{lo:.4g}, {hi:.4g}] after {self.widened[k]} widenings)")
            else:
                parts.append(f"{k} = {v:.4g} (interior of [{lo:.4g}, {hi:.4g}])")
        return "; ".join(parts)


def _check_ranges(ranges: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    if not ranges:
        raise ParameterError("`ranges` is empty; give at least one gain as name: (low, high)")
    out = {}
    for k, r in ranges.items():
        try:
            lo, hi = (float(v) for v in r)
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"`ranges[{k!r}]` must be a pair (low, high) of gains, got {r!r}"
            ) from exc
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ParameterError(
                f"`ranges[{k!r}]` must satisfy 0 < low < high < ∞ (a log-spaced search), "
                f"got ({lo}, {hi}); give positive bounds with low < high"
            )
        out[str(k)] = (lo, hi)
    return out


def _check_search(ranges: Mapping[str, tuple[float, float]], points: int, rounds: int,
                  max_widen: int, start: Mapping[str, float] | None
                  ) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """Checked ranges and the start point of a search (see :func:`tune_gains`)."""
    rng = _check_ranges(ranges)
    for name, val, low in (("points", points, 3), ("rounds", rounds, 1),
                           ("max_widen", max_widen, 0)):
        if isinstance(val, bool) or int(val) != val or val < low:
            raise ParameterError(f"`{name}` must be an integer >= {low}, got {val!r}")
    cur = {k: math.sqrt(lo * hi) for k, (lo, hi) in rng.items()}
    if start is not None:
        for k, v in start.items():
            if k not in rng:
                raise ParameterError(f"`start` names {k!r}, which is not in `ranges` "
                                     f"({sorted(rng)})")
            if not (v > 0 and math.isfinite(v)):
                raise ParameterError(f"`start[{k!r}]` must be a gain > 0, got {v}")
            cur[k] = float(v)
    return rng, cur


#: the search's requests: each ``yield`` hands out gain sets and receives their values
_Search = Generator[list[dict[str, float]], Sequence[float], GainSearch]
_Ask = Generator[list[dict[str, float]], Sequence[float], list[float]]


def _coordinate_search(rng: dict[str, tuple[float, float]], cur: dict[str, float],
                       points: int, rounds: int, max_widen: int, speculate: bool) -> _Search:
    """The search of :func:`tune_gains` as a generator: it yields the gain sets it needs.

    Every yielded list is evaluated by the driver, which sends back one value per set.
    With ``speculate`` a sweep's request also holds the ``points − 1`` values a first
    widening past each edge of the grid would try (only while widening is allowed): the
    same search (every decision reads the same cached values), in fewer rounds of requests
    and with more evaluations.
    """
    initial = dict(rng)
    cache: dict[tuple[float, ...], float] = {}
    order: list[tuple[Mapping[str, float], float]] = []
    widened = dict.fromkeys(rng, 0)

    def key(g: Mapping[str, float]) -> tuple[float, ...]:
        return tuple(float(f"{g[k]:.12g}") for k in rng)

    def J_many(gs: Sequence[Mapping[str, float]],
               extra: Sequence[Mapping[str, float]] = ()) -> _Ask:
        todo: dict[tuple[float, ...], dict[str, float]] = {}
        for g in [*gs, *extra]:
            if key(g) not in cache:
                todo.setdefault(key(g), dict(g))
        if todo:
            new = list(todo.values())
            vals = [float(v) for v in (yield new)]
            for g, v in zip(new, vals, strict=True):
                cache[key(g)] = v if math.isfinite(v) else math.inf
                order.append((g, cache[key(g)]))
        return [cache[key(g)] for g in gs]

    def extension(k: str, edge_value: float, edge: str) -> list[float]:
        return [edge_value * step[k] ** (i if edge == "upper" else -i)
                for i in range(1, int(points))]

    step = {k: (hi / lo) ** (1.0 / (int(points) - 1)) for k, (lo, hi) in rng.items()}
    for r in range(int(rounds)):
        for k in rng:
            lo, hi = rng[k]
            if r == 0:
                grid = list(np.geomspace(lo, hi, int(points)))
            else:
                rho = step[k] ** (1.0 / 2 ** (r - 1))
                a, b = max(lo, cur[k] / rho), min(hi, cur[k] * rho)
                grid = list(np.geomspace(a, b, int(points))) if b > a else [cur[k]]
            guess: list[float] = []
            if speculate and widened[k] < max_widen:
                if math.isclose(grid[0], lo, rel_tol=1e-9):
                    guess += extension(k, grid[0], "lower")
                if math.isclose(grid[-1], hi, rel_tol=1e-9):
                    guess += extension(k, grid[-1], "upper")
            got = yield from J_many([{**cur, k: g} for g in grid],
                                    [{**cur, k: g} for g in guess])
            vals = dict(zip(grid, got, strict=True))
            while True:
                best = min(vals, key=lambda g: (vals[g], abs(math.log(g / cur[k]))))
                lo, hi = rng[k]
                edge = ("lower" if math.isclose(best, lo, rel_tol=1e-9) else
                        "upper" if math.isclose(best, hi, rel_tol=1e-9) else None)
                if edge is None or widened[k] >= max_widen or not math.isfinite(vals[best]):
                    break
                widened[k] += 1
                ext = extension(k, best, edge)
                rng[k] = (lo, ext[-1]) if edge == "upper" else (ext[-1], hi)
                more = []
                if speculate and widened[k] < max_widen:
                    more = [{**cur, k: g} for g in extension(k, ext[-1], edge)]
                got = yield from J_many([{**cur, k: g} for g in ext], more)
                vals.update(zip(ext, got, strict=True))
            if math.isfinite(vals[best]):
                cur[k] = float(best)
    value = (yield from J_many([cur]))[0]
    at_edge = {}
    for k, (lo, hi) in rng.items():
        if math.isfinite(value) and math.isclose(cur[k], lo, rel_tol=1e-9):
            at_edge[k] = "lower"
        elif math.isfinite(value) and math.isclose(cur[k], hi, rel_tol=1e-9):
            at_edge[k] = "upper"
    return GainSearch(gains=dict(cur), value=value, initial_ranges=initial, ranges=dict(rng),
                      widened=widened, at_edge=at_edge, evaluations=tuple(order))


def tune_gains(
    objective: Callable[[Any], Any],
    ranges: Mapping[str, tuple[float, float]],
    *,
    points: int = 5,
    rounds: int = 2,
    max_widen: int = 3,
    start: Mapping[str, float] | None = None,
    vectorized: bool = False,
    speculate: bool = False,
) -> GainSearch:
    r"""Minimise ``objective(gains)`` over positive gains by a log-spaced coordinate search.

    Round 1 sweeps each gain in turn over ``points`` log-spaced values of its range, the
    other gains held at their current best (start: ``start`` or the geometric mean of each
    range).  If the best value lies on an edge of the range, the range is extended past that
    edge by ``points − 1`` further grid steps (ratio ρ = (high/low)^{1/(points−1)}) and the
    sweep continues, at most ``max_widen`` times per gain.  Each later round refines every
    gain on ``points`` values over [g/ρ_r, g·ρ_r] (clipped to the widened range), with
    ρ_r = ρ^{1/2^{r−1}}, widening again if the optimum moves to an edge.

    Non-finite objective values count as +∞.  Evaluations are cached (gains rounded to 12
    significant digits), so repeated points cost nothing.  With ``vectorized=True``
    ``objective`` takes a list of gain mappings and returns a list of values: each sweep's
    new points are evaluated in one call (e.g. one batched simulation).  At most about
    ``m·points·(rounds + max_widen)`` evaluations for m gains.  ``speculate=True`` also
    evaluates, with each sweep, the points of a first widening past an edge of its grid:
    the same gains, value and ranges, in fewer calls of more points (see
    :func:`tune_gains_together`, which runs several searches with one call per round).

    Returns
    -------
    GainSearch
        The gains, J, the ranges before and after widening and the gains left at an edge.
    """
    def joint(requests: Sequence[tuple[int, Mapping[str, float]]]) -> list[float]:
        gs = [g for _, g in requests]
        if not vectorized:
            return [float(objective(g)) for g in gs]
        vals = [float(v) for v in objective(gs)]
        if len(vals) != len(gs):
            raise ParameterError(
                f"a vectorized `objective` must return one value per gain set: got "
                f"{len(vals)} values for {len(gs)} sets")
        return vals

    return tune_gains_together(joint, [ranges], points=points, rounds=rounds,
                               max_widen=max_widen, starts=[start], speculate=speculate)[0]


def tune_gains_together(
    objective: Callable[[Sequence[tuple[int, Mapping[str, float]]]], Sequence[float]],
    ranges: Sequence[Mapping[str, tuple[float, float]]],
    *,
    points: int = 5,
    rounds: int = 2,
    max_widen: int = 3,
    starts: Sequence[Mapping[str, float] | None] | None = None,
    speculate: bool = False,
) -> list[GainSearch]:
    """Run one :func:`tune_gains` search per entry of ``ranges``, their requests together.

    ``objective(requests)`` receives ``(search index, gains)`` pairs — the pending gain
    sets of every search still running, e.g. to simulate them as one batch — and returns
    one value per pair.  Each search is exactly its own :func:`tune_gains` (same options,
    its ``starts[i]``); only the calls are shared, so a round of requests costs one call
    whatever the number of searches.
    """
    st = list(starts) if starts is not None else [None] * len(ranges)
    if len(st) != len(ranges):
        raise ParameterError(f"`starts` must have one entry per search ({len(ranges)}), "
                             f"got {len(st)}")
    searches = []
    for rg, s0 in zip(ranges, st, strict=True):
        rng, cur = _check_search(rg, points, rounds, max_widen, s0)
        searches.append(_coordinate_search(rng, cur, int(points), int(rounds),
                                           int(max_widen), speculate))
    done: dict[int, GainSearch] = {}
    pending: dict[int, list[dict[str, float]]] = {}
    for i, gen in enumerate(searches):
        try:
            pending[i] = next(gen)
        except StopIteration as stop:
            done[i] = stop.value
    while pending:
        requests = [(i, g) for i, gs in pending.items() for g in gs]
        vals = [float(v) for v in objective(requests)]
        if len(vals) != len(requests):
            raise ParameterError(f"`objective` must return one value per request: got "
                                 f"{len(vals)} values for {len(requests)}")
        at = 0
        for i in list(pending):
            n_i = len(pending[i])
            try:
                pending[i] = searches[i].send(vals[at : at + n_i])
            except StopIteration as stop:
                done[i] = stop.value
                del pending[i]
            at += n_i
    return [done[i] for i in range(len(searches))]


def median_objective(values: Iterable[float | None]) -> float:
    """Median of per-plant errors, a failed run (None or non-finite) counting as +∞."""
    arr = np.array([math.inf if v is None or not math.isfinite(v) else float(v)
                    for v in values], dtype=float)
    if arr.size == 0:
        raise ParameterError("`values` is empty; evaluate at least one plant")
    return float(np.median(arr))


# --------------------------------------------------------------------------- baselines
@dataclass(frozen=True)
class BaselineSpace:
    r"""A baseline family as a function of a few positive gains, with their search ranges.

    ``build(robot, reference, gains, horizon)`` returns the controller; ``ranges`` are the
    initial search ranges of :func:`tune_gains`; ``defaults`` reproduce the class's documented
    default tuning (where there is one) and start the search.
    """

    name: str
    build: Callable[[FlexibleJointRobot, Reference, Mapping[str, float], float | None],
                    TrackingController]
    ranges: Mapping[str, tuple[float, float]]
    defaults: Mapping[str, float]
    law: str


def _motor_pd(robot: FlexibleJointRobot, ref: Reference, g: Mapping[str, float],
              horizon: float | None) -> TrackingController:
    from fjr_pin.control.baselines import MotorPD

    k, J = robot.stiffness, robot.motor_inertia
    kp = g["kp_ratio"] * k
    kd = 2.0 * g["zeta"] * np.sqrt(J * (k + kp))
    return MotorPD(robot, ref, proportional_gain=kp, derivative_gain=kd)


def _composite_pid(robot: FlexibleJointRobot, ref: Reference, g: Mapping[str, float],
                   horizon: float | None) -> TrackingController:
    from fjr_pin.control.baselines import CompositePID, auto_fast_damping

    w = g["omega"]
    return CompositePID(robot, ref, proportional_gain=3.0 * w**2, derivative_gain=3.0 * w,
                        integral_gain=w**3,
                        fast_damping=auto_fast_damping(robot, ratio=g["zeta_fast"]))


def _sp_composite(robot: FlexibleJointRobot, ref: Reference, g: Mapping[str, float],
                  horizon: float | None) -> TrackingController:
    from fjr_pin.control.baselines import auto_fast_damping
    from fjr_pin.control.sp_composite import SPComposite

    w = g["omega"]
    return SPComposite(robot, ref, proportional_gain=w**2, derivative_gain=2.0 * w,
                       fast_damping=auto_fast_damping(robot, ratio=g["zeta_fast"]))


def _composite_hinf(robot: FlexibleJointRobot, ref: Reference, g: Mapping[str, float],
                    horizon: float | None) -> TrackingController:
    from fjr_pin.control.baselines import CompositeHinf, auto_fast_damping

    n = robot.n_joints
    w = g["omega"]
    Mbar = np.diag(robot.mass_matrix(np.zeros(n))) + robot.motor_inertia
    # Q_e = (ω² M̄)², Q_ė = 2(ω M̄)², R = 1: per joint, ė-feedback ≈ √2 ω M̄, e-feedback ≈ ω² M̄
    Q = np.r_[(w**2 * Mbar) ** 2, 2.0 * (w * Mbar) ** 2]
    return CompositeHinf(robot, ref, state_weight=Q, horizon=horizon,
                         fast_damping=auto_fast_damping(robot, ratio=g["zeta_fast"]))


def _linear_hinf(robot: FlexibleJointRobot, ref: Reference, g: Mapping[str, float],
                 horizon: float | None) -> TrackingController:
    from fjr_pin.control.baselines import LinearHinf

    n = robot.n_joints
    w = g["weight"]
    Q = np.concatenate([np.full(n, w**2), np.full(n, (w / 10.0) ** 2),
                        np.full(n, w**2), np.full(n, (w / 10.0) ** 2)])
    return LinearHinf(robot, ref, state_weight=Q, input_weight=1.0, horizon=horizon)


def _omega_zeta_space(name: str, build: Any, law: str) -> BaselineSpace:
    """A family tuned by a bandwidth and a twist damping ratio.

    The bandwidth ω ∈ [0.5, 20] rad/s starts at 3, the ratio ζ_fast ∈ [0.2, 2] at 0.7.
    """
    return BaselineSpace(name, build, {"omega": (0.5, 20.0), "zeta_fast": (0.2, 2.0)},
                         {"omega": 3.0, "zeta_fast": 0.7}, law)


#: The baseline families of the tracking suite and their tuning parameters.
BASELINE_SPACES: dict[str, BaselineSpace] = {
    "motor PD": BaselineSpace(
        "motor PD", _motor_pd, {"kp_ratio": (0.1, 10.0), "zeta": (0.2, 2.0)},
        {"kp_ratio": 1.0, "zeta": 0.7},
        "u = u* + K_p(θ* − θ) + K_d(θ̇* − θ̇), K_p = kp_ratio·k, "
        "K_d = 2ζ√(J(k + K_p))",
    ),
    "composite PID": _omega_zeta_space(
        "composite PID", _composite_pid,
        "rigid computed torque, triple pole at −ω (K_p = 3ω², K_d = 3ω, K_i = ω³), "
        "twist damping ratio ζ_fast",
    ),
    "SP composite": _omega_zeta_space(
        "SP composite", _sp_composite,
        "computed torque on the rigid model with rotor inertia, double pole at −ω "
        "(K_p = ω², K_d = 2ω), flexible feedforward J K⁻¹τ̈_d, twist damping ratio ζ_fast "
        "about K⁻¹τ̇_d",
    ),
    "composite H∞": _omega_zeta_space(
        "composite H∞", _composite_hinf,
        "rigid feedforward + slow-model H∞ with Q = [(ω²M̄)², 2(ωM̄)²], R = 1, γ = 2γ*; "
        "twist damping ratio ζ_fast",
    ),
    "linear H∞ (tuned weight)": BaselineSpace(
        "linear H∞ (tuned weight)", _linear_hinf, {"weight": (1.0, 1000.0)},
        {"weight": 30.0},
        "degree-1 H∞ with h = [w q, (w/10) q̇, w θ, (w/10) θ̇], R = 1, γ = 2γ*",
    ),
}


# --------------------------------------------------------------------------- budget rule
@dataclass(frozen=True)
class TuningResult:
    """Outcome of :func:`tune_gain_scale`.

    Attributes
    ----------
    scale : float
        The chosen gain multiplier.
    controller : Any
        The controller built with it.
    metrics : Mapping[str, float]
        Its evaluation.
    table : tuple of (scale, metrics, admissible)
        Every scale tried, in order, and whether it met the budget.
    budget : float
        The ‖Δu‖∞ budget [N·m].
    """

    scale: float
    controller: Any
    metrics: Mapping[str, float]
    table: tuple[tuple[float, Mapping[str, float], bool], ...]
    budget: float

    @property
    def at_edge(self) -> bool:
        """True if the chosen scale is the smallest or largest one tried."""
        ss = [s for s, _, _ in self.table]
        return len(ss) > 1 and (self.scale == min(ss) or self.scale == max(ss))


def tune_gain_scale(
    make_controller: Callable[[float], Any],
    evaluate: Callable[[Any], Mapping[str, float]],
    *,
    budget: float,
    scales: Iterable[float] = tuple(np.geomspace(0.25, 4.0, 9)),
    effort: str = "du_linf",
    objective: str = "e_l2",
) -> TuningResult:
    r"""The study's *same effort budget* rule: best gain multiplier within a peak-effort budget.

    For each multiplier s in ``scales``, builds ``ctrl = make_controller(s)`` (typically the
    default gains times s) and ``m = evaluate(ctrl)`` (typically the metrics of a simulation,
    e.g. ``lambda c: fp.simulate(plant, c, t_final).metrics``).  A multiplier is admissible
    if the run succeeded (``m.get("success", True)``), ``m[objective]`` is finite and the peak
    effort ``m[effort]`` = ‖Δu‖∞ = max_{t, i}|u_i − u*_i| [N·m] is ≤ ``budget``.  Among the
    admissible ones the smallest ``m[objective]`` (default ‖e‖₂) wins, so every baseline is
    compared at its best tracking for the same peak effort.

    Raises
    ------
    ParameterError
        If ``budget`` is not positive, ``scales`` is empty or non-positive, or no multiplier
        is admissible (the message gives the smallest peak effort seen).
    """
    if not (budget > 0):
        raise ParameterError(f"`budget` must be a peak effort > 0 [N·m], got {budget}")
    ss: Sequence[float] = [float(s) for s in scales]
    if not ss:
        raise ParameterError("`scales` is empty; pass at least one gain multiplier")
    if any(not (s > 0 and math.isfinite(s)) for s in ss):
        raise ParameterError(f"`scales` must be finite and > 0, got {list(ss)}")
    table: list[tuple[float, Mapping[str, float], bool]] = []
    best: tuple[float, float, Any, Mapping[str, float]] | None = None
    for s in ss:
        ctrl = make_controller(s)
        m = evaluate(ctrl)
        try:
            peak, obj = float(m[effort]), float(m[objective])
        except KeyError as exc:
            raise ParameterError(
                f"`evaluate` must return a mapping with {effort!r} and {objective!r}; "
                f"got keys {sorted(m)}"
            ) from exc
        ok = bool(m.get("success", True)) and math.isfinite(obj) and math.isfinite(peak) \
            and peak <= budget
        table.append((s, m, ok))
        if ok and (best is None or obj < best[0]):
            best = (obj, s, ctrl, m)
    if best is None:
        peaks = [float(m[effort]) for _, m, _ in table if math.isfinite(float(m[effort]))]
        seen = f"{min(peaks):.4g}" if peaks else "none finite"
        raise ParameterError(
            f"no gain multiplier in {list(ss)} keeps `{effort}` within budget = {budget:.4g} "
            f"N·m (smallest peak effort seen: {seen}); raise the budget or try smaller scales"
        )
    return TuningResult(scale=best[1], controller=best[2], metrics=best[3],
                        table=tuple(table), budget=float(budget))
