r"""The controller interface shared by the H∞ tracking controller and every baseline.

A controller is a callable ``ctrl(t, x) -> u`` (motor torques [N·m], shape ``(n,)``).
Tracking controllers also know their reference and the design model, so they expose
the desired trajectory :math:`x^*(t), u^*(t)` (exact inverse dynamics of the design
model, :class:`fjr_pin.InverseDynamics`) through :meth:`TrackingController.desired`.

Sampled (zero-order-hold) use
-----------------------------
A sampled controller computes ``u_k`` at ``t_k`` and holds it on ``[t_k, t_k + h)``.
Applying the feedforward ``u*(t_k)`` there makes the held input lag the desired one by
``h/2`` on average, which leaves a steady tracking error of order ``h·|u̇*|/K``.
:meth:`TrackingController.sampled` therefore applies the *interval-average*
feedforward (Simpson's rule on ``u*(t_k)``, ``u*(t_k + h/2)``, ``u*(t_k + h)``)
plus the feedback on ``x_k − x*(t_k)``; ``hold="start"`` restores the naive law.

Controllers of one design robot and one reference object share their feedforward
memo (x*, u* by time, the feedforward table, the held feedforward by hold rule, time and
period; :func:`shared_feedforward`): a gain search that builds many controllers, or the
per-loop copies of a stateful controller in a batch, compute the trajectory once.
"""

from __future__ import annotations

import abc
import copy
import weakref
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import FloatArray, as_vector
from fjr_pin.exceptions import ParameterError
from fjr_pin.robot.feedforward import FeedforwardTable, InverseDynamics
from fjr_pin.robot.reference import Reference, as_reference

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

HoldRule = Literal["average", "midpoint", "start"]
#: ``law(k, X) -> U``: the inputs held on ``[t_k, t_k + h_k)`` for states ``X`` (B, 4n),
#: shape (B, n) (or (n,) when B = 1); see :meth:`Controller.sampled_law`.
SampledLaw = Callable[[int, NDArray[np.float64]], NDArray[np.float64]]
#: ``law(k, X, pos) -> U``: the sampled law of a controller that keeps one state per loop
#: itself (the engine passes ``pos``); ``pos`` (B,) are the positions of the rows' loops among
#: the loops the law drives (0 … B₀−1, in the batch's order; None: every loop, in order).
PositionalLaw = Callable[[int, NDArray[np.float64], "NDArray[np.intp] | None"],
                         NDArray[np.float64]]

__all__ = [
    "Controller", "ErrorIntegral", "TrackingController", "HoldRule", "PositionalLaw",
    "SampledLaw", "clipped_law", "copy_sharing_feedforward", "hold_nodes",
]


def clipped_law(law: SampledLaw, limit: FloatArray) -> SampledLaw:
    """``law`` with its inputs clipped to ±``limit`` [N·m].

    ``law`` itself if no limit is finite; the clipped law takes, and ignores, a batch's
    loop positions.
    """
    if not np.any(np.isfinite(limit)):
        return law
    low = -limit
    minimum, maximum = np.minimum, np.maximum

    def clipped(k: int, X: NDArray[np.float64], pos: Any = None) -> NDArray[np.float64]:
        return minimum(maximum(law(k, X), low), limit)  # np.clip, without its overhead

    return clipped


def _readonly_pair(x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(x, u)`` made read-only in place: the feedforward memo's entries are shared."""
    x.setflags(write=False)
    u.setflags(write=False)
    return x, u


def hold_nodes(hold: HoldRule, t: float, period: float | None) -> tuple[FloatArray, FloatArray]:
    """Times tᵢ [s] and weights wᵢ of the hold rule on ``[t, t + period)``.

    The feedforward held there is ``Σ wᵢ f(tᵢ)`` (``"average"``: Simpson on t, t + h/2,
    t + h; ``"midpoint"``: f(t + h/2); ``"start"``, or no period: f(t)).
    """
    if period is None or hold == "start":
        return np.array([t]), np.ones(1)
    if hold == "midpoint":
        return np.array([t + 0.5 * period]), np.ones(1)
    return np.array([t, t + 0.5 * period, t + period]), np.array([1.0, 4.0, 1.0]) / 6.0


class Controller(abc.ABC):
    """Abstract controller: ``ctrl(t, x) -> u``.

    Subclasses implement :meth:`__call__` (the continuous-time law).  A sampled run asks
    for one thing, the batched law of :meth:`sampled_law` (by default :meth:`prepare`
    once with all sample times, then :meth:`sampled` with the hold period, row by row).
    How the loops of a batch share and group laws is the simulator's decision
    (:mod:`fjr_pin.sim.laws`), from the private ``_shares_loops``, ``_positional``,
    ``_group_key()`` and ``_group_law()`` of the package's controllers; a class that
    does not set them (a user's) shares nothing: each loop of a batch gets its own copy.
    """

    #: number of joints n (inputs)
    n_joints: int
    #: a short name for tables and plots
    name: str = "controller"
    # The engine's private protocol, read by fjr_pin.sim.laws only (see its module doc):
    #: whether one instance may drive several closed loops of a batch at once: True only
    #: for laws without an internal state that evolves during a run (an integral, an
    #: observer); each loop gets its own copy otherwise
    _shares_loops: bool = False
    #: whether the law of :meth:`sampled_law` keeps one state per loop itself and so also
    #: takes the positions of the rows' loops (:data:`PositionalLaw`)
    _positional: bool = False

    @abc.abstractmethod
    def __call__(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Continuous-time control law: motor torque ``u`` (n,) at time ``t`` [s], state ``x``."""

    def sampled(self, t: float, x: NDArray[np.float64], period: float) -> NDArray[np.float64]:
        """Input held on ``[t, t + period)``; default: the continuous law at ``t``."""
        return self(t, x)

    def prepare(self, times: NDArray[np.float64], period: float | None) -> None:  # noqa: B027
        """Called once by the simulator with every sample time (optional precomputation)."""

    def sampled_law(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
        """Prepare a sampled run and return its law ``law(k, X) -> U``.

        ``times`` (K,) are the sample times t_k [s] and ``periods`` (K,) the hold periods
        h_k [s]; ``law(k, X)`` returns the inputs held on ``[t_k, t_k + h_k)`` for the
        states ``X`` (B, 4n) of B loops at ``t_k``, shape (B, n).  The simulators call it
        once per run, then the law once per sample with finite, float64 states (no
        validation in the loop).  This default calls :meth:`prepare` and then
        :meth:`sampled` row by row; controllers override it to evaluate a batch at once.
        """
        self.prepare(times, float(periods[0]) if periods.size else None)
        sampled = self.sampled

        def law(k: int, X: NDArray[np.float64]) -> NDArray[np.float64]:
            t, h = float(times[k]), float(periods[k])
            return np.array([sampled(t, x, h) for x in X], dtype=float)

        return law

    def _group_key(self) -> Hashable | None:
        """Controllers of a batch with one equal key share one ``_group_law()`` (None: never).

        Part of the engine's private protocol (:func:`fjr_pin.sim.laws.group_key_of`).
        """
        return None

    def _group_law(self, ctrls: Sequence[Controller] | None, times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
        """One :data:`PositionalLaw` for loops of several controllers of this one's group.

        ``ctrls[p]`` drives position p; the engine (:func:`fjr_pin.sim.laws.group_law_of`)
        calls it for the controllers whose ``_group_key()`` is equal and not None.
        """
        raise NotImplementedError(f"{type(self).__name__} has no group law")

    def worst_disturbance(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The disturbance the design considers worst at ``(t, x)``, shape ``(2n,)``."""
        raise NotImplementedError(
            f"{type(self).__name__} has no worst-case disturbance; use an H∞ controller or "
            "pass `disturbance=` as a function of time"
        )


@dataclass
class FeedforwardMemo:
    """The feedforward memo of one (design robot, reference) pair, shared by controllers.

    ``states``: ``t -> (x*(t), u*(t))``; ``table``: the :class:`FeedforwardTable` covering
    the times asked so far; ``held``: ``(hold rule, t, h) -> held feedforward``.
    """

    states: dict[float, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    table: FeedforwardTable | None = None
    held: dict[tuple[str, float, float], FloatArray] = field(default_factory=dict)
    #: other hold-rule averages, ``(kind, hold rule, t, h) -> value`` (e.g. q̈_d, rigid u*)
    averages: dict[tuple[str, str, float, float | None], FloatArray] = field(
        default_factory=dict)
    #: x*(t_k) and the held feedforward on a sample grid, by hold rule and grid
    arrays: dict[tuple[Any, ...], tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    #: hold-rule averages on whole sample grids, ``(kind, hold rule, t, h bytes) -> rows``
    held_grids: dict[tuple[str, str, bytes, bytes], FloatArray] = field(default_factory=dict)
    #: the grids ``(hold rule, period, sample times)`` whose x*, u* are all in ``states``
    grids: set[tuple[str, float | None, bytes]] = field(default_factory=set)


_MEMOS: weakref.WeakKeyDictionary[Any, weakref.WeakKeyDictionary[Any, FeedforwardMemo]] = (
    weakref.WeakKeyDictionary())


def shared_feedforward(robot: FlexibleJointRobot, reference: Reference) -> FeedforwardMemo:
    """The memo shared by every controller of ``robot`` (the design model) and ``reference``.

    Keyed by the two objects themselves (weakly: the memo goes with them); robots and
    references are immutable, so equal keys mean equal trajectories.
    """
    per_robot = _MEMOS.get(robot)
    if per_robot is None:
        per_robot = _MEMOS[robot] = weakref.WeakKeyDictionary()
    memo = per_robot.get(reference)
    if memo is None:
        memo = per_robot[reference] = FeedforwardMemo()
    return memo


def copy_sharing_feedforward(controller: Controller) -> Controller:
    """A deep copy of ``controller`` that keeps its design robot, reference and feedforward memo.

    The robot and the reference are immutable and the memo (:class:`FeedforwardMemo`) is a
    pure cache of x*, u*, the table and the held feedforward, so the copy computes the
    same inputs; everything else (an integral state, an observer) is copied, so no state
    leaks between the copies.  Copies made this way — a campaign's batches, the per-loop
    copies of a stateful controller in :func:`fjr_pin.simulate_batch` — compute the
    trajectory once, where ``copy.deepcopy`` would rebuild the table for each copy.
    """
    memo: dict[int, Any] = {}
    for name in ("robot", "reference", "_ff"):
        obj = getattr(controller, name, None)
        if obj is not None:
            memo[id(obj)] = obj
    return copy.deepcopy(controller, memo)


class TrackingController(Controller):
    """A controller that tracks a joint reference with the design model's feedforward.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The design model (its inverse dynamics give x*, u*).
    reference : Reference
        q_d(t) and four derivatives; scalar references broadcast to every joint.
    hold : {"average", "midpoint", "start"}
        Feedforward used over a zero-order-hold interval (see module docstring).
    """

    def __init__(
        self, robot: FlexibleJointRobot, reference: Reference, *, hold: HoldRule = "average"
    ) -> None:
        if hold not in ("average", "midpoint", "start"):
            raise ParameterError(
                f"`hold` must be 'average', 'midpoint' or 'start', got {hold!r}"
            )
        from fjr_pin.robot.model import FlexibleJointRobot  # noqa: F811 - at run time

        if not isinstance(robot, FlexibleJointRobot):
            raise ParameterError(
                f"`robot` must be a FlexibleJointRobot (fjr_pin.load_robot(...)), got "
                f"{type(robot).__name__}.")
        self.robot = robot
        self.n_joints = robot.n_joints
        self.reference = as_reference(reference, robot.n_joints, "reference")
        self.hold: HoldRule = hold
        self._inverse = InverseDynamics(robot)
        self._ff = shared_feedforward(robot, self.reference)

    # ------------------------------------------------------------ feedforward
    def desired(self, t: float) -> tuple[FloatArray, FloatArray]:
        """``(x*(t)`` (4n,), ``u*(t))`` (n,) of the design model [rad, rad/s; N·m], memoised.

        The arrays are the memo's own and read-only (writing into them raises
        ``ValueError: ... read-only``): take a copy to change one, e.g. an initial state
        ``x0 = ctrl.desired(0.0)[0].copy(); x0[0] += 0.1`` or
        ``x0 = ctrl.desired(0.0)[0] + offset``.
        """
        key = float(t)
        hit = self._ff.states.get(key)
        if hit is None:
            hit = _readonly_pair(*self._inverse(self.reference, key))
            if len(self._ff.states) > 200_000:
                self._ff.states.clear()
                self._ff.grids.clear()
            self._ff.states[key] = hit
        return hit

    def prepare(self, times: NDArray[np.float64], period: float | None) -> None:
        """Start a run: precompute the feedforward (:meth:`precompute_feedforward`).

        Subclasses override it to reset their state or precompute less.
        """
        self.precompute_feedforward(times, period)

    def precompute_feedforward(self, times: NDArray[np.float64], period: float | None) -> None:
        """Precompute x*, u* at the sample times and the hold-rule nodes.

        For references of known structure a :class:`~fjr_pin.feedforward.FeedforwardTable`
        (piecewise Chebyshev, self-checked to 1e-9) is built once and interpolated; other
        references are evaluated exactly at every needed time.
        """
        samples = np.asarray(times, dtype=float)
        done = (self.hold, None if period is None else float(period), samples.tobytes())
        if done in self._ff.grids:  # a controller of this memo precomputed this grid
            return
        # x* at every sample time, u* also at the hold-rule nodes (offsets from each sample)
        nodes, _ = hold_nodes(self.hold, 0.0, period)
        allt = np.unique(np.concatenate([samples, (samples[:, None] + nodes[None, :]).ravel()]))
        todo = np.array([t for t in allt if float(t) not in self._ff.states])
        if todo.size == 0:
            self._ff.grids.add(done)
            return
        xs = us = None
        if todo.size > 64:
            try:
                table = self._ff.table
                if table is None or not (
                    table.period
                    or (table.edges[0] <= todo.min() and todo.max() <= table.edges[-1])
                ):
                    table = self._ff.table = FeedforwardTable(
                        self._inverse, self.reference, float(todo.min()), float(todo.max())
                    )
                xs, us = table(todo)
            except (ArithmeticError, ValueError):
                xs = us = None
        if xs is None or us is None:
            xs, us = self._inverse.feedforward(self.reference, todo)
        for t, xx, uu in zip(todo, xs, us, strict=True):
            self._ff.states[float(t)] = _readonly_pair(xx, uu)
        if period is not None:
            for t in samples.tolist():
                self.hold_feedforward(t, float(period))
        self._ff.grids.add(done)

    def hold_feedforward(self, t: float, period: float) -> FloatArray:
        """The feedforward to hold on ``[t, t + period)`` under the hold rule (memoised).

        ``Σ_i w_i u*(t + s_i)`` [N·m] over the nodes and weights of :func:`hold_nodes`; a
        read-only array, the shared memo's own (as :meth:`desired`'s).
        """
        key = (self.hold, float(t), float(period))
        held = self._ff.held
        hit = held.get(key)
        if hit is None:
            ts, wts = hold_nodes(self.hold, t, period)
            if ts.size == 1:
                hit = self.desired(float(ts[0]))[1]
            else:
                hit = cast(FloatArray, sum(w * self.desired(float(ti))[1]
                                           for ti, w in zip(ts, wts, strict=True)))
                hit.setflags(write=False)
            if len(held) > 200_000:
                held.clear()
            held[key] = hit
        return hit

    def reference_rows(self, t: NDArray[np.float64], period: float | None,
                       completed: bool) -> tuple[FloatArray, FloatArray]:
        """x*(t) (K, 4n) and the applied feedforward u* (K, n) at recorded times ``t`` [s].

        Sampled mode (``period`` = h): row k holds the hold-rule feedforward of
        ``[t_k, t_k + h)``; the end row of a completed run repeats the last held input, so
        it is compared with that interval's feedforward, not with the next (never
        applied) one.  Continuous mode (``None``): u*(t_k).
        """
        tt = np.asarray(t, dtype=float)
        self.precompute_feedforward(tt, period)
        K, n = tt.shape[0], self.n_joints
        x_star = np.empty((K, 4 * n))
        u_star = np.empty((K, n))
        for i, ti in enumerate(tt.tolist()):
            xs, us = self.desired(ti)
            x_star[i] = xs
            u_star[i] = us if period is None else self.hold_feedforward(ti, period)
        if period is not None and completed and K >= 2:
            t_end = float(tt[-1])
            t_last = max(t_end - period, 0.0)
            u_star[-1] = self.hold_feedforward(t_last, t_end - t_last)
        return x_star, u_star

    #: whether :meth:`feedback` accepts stacked states (B, 4n) -> (B, n) (read by
    #: :meth:`sampled_law`)
    _stacked_feedback: bool = False

    def sampled_law(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
        """Return the sampled law with the reference and feedforward precomputed.

        The sampled law with x*(t_k) and the hold-rule feedforward of every interval
        precomputed as arrays: ``law(k, X) = u*_hold[k] + feedback(t_k, X, x*(t_k))``,
        one :meth:`feedback` call for the whole batch when the feedback takes stacked states.
        """
        if not self._stacked_feedback:
            return super().sampled_law(times, periods)
        tt = np.asarray(times, dtype=float)
        self.prepare(tt, float(periods[0]) if periods.size else None)
        xs, ff = self.sample_arrays(tt, periods)
        feedback = self.feedback
        ts = tt.tolist()

        def law(k: int, X: NDArray[np.float64]) -> NDArray[np.float64]:
            if X.shape[0] == 1:
                return ff[k] + feedback(ts[k], X[0], xs[k])  # type: ignore[no-any-return]
            return ff[k] + feedback(ts[k], X, xs[k])  # type: ignore[no-any-return]

        return law

    def sample_arrays(self, times: NDArray[np.float64], periods: NDArray[np.float64]
                      ) -> tuple[FloatArray, FloatArray]:
        """x*(t_k) (K, 4n) and the hold-rule feedforward of every interval (K, n), read-only.

        Memoised in the shared feedforward memo by the hold rule and the sample grid, so the
        controllers of one robot and reference (a batch's candidates, a bisection's rounds)
        build them once.
        """
        key = (self.hold, times.tobytes(), periods.tobytes())
        hit = self._ff.arrays.get(key)
        if hit is None:
            if len(self._ff.arrays) > 64:
                self._ff.arrays.clear()
            xs = np.array([self.desired(t)[0] for t in times.tolist()]).reshape(times.size, -1)
            ff = np.array([self.hold_feedforward(t, p) for t, p in
                           zip(times.tolist(), periods.tolist(), strict=True)]
                          ).reshape(times.size, -1)
            xs.setflags(write=False)
            ff.setflags(write=False)
            hit = self._ff.arrays[key] = (xs, ff)
        return hit

    # ---------------------------------------------------------------- control
    @abc.abstractmethod
    def feedback(self, t: float, x: FloatArray, x_star: FloatArray) -> FloatArray:
        """Feedback part α (n,) given the state and the desired state at ``t``."""

    def __call__(self, t: float, x: ArrayLike) -> FloatArray:
        """Motor torque ``u = u*(t) + α(t, x, x*(t))`` (n,) at ``t`` [s] for the state ``x`` (4n,).

        ``x`` is validated (a finite vector of length 4n).
        """
        xx = as_vector(x, "x", 4 * self.n_joints)
        x_star, u_star = self.desired(t)
        return u_star + self.feedback(t, xx, x_star)

    def sampled(self, t: float, x: ArrayLike, period: float) -> FloatArray:
        """Input held on ``[t, t + period)``: hold-rule feedforward plus feedback at the sample.

        Called by the simulator with a finite ``(4n,)`` float array, so the
        state is not re-validated here (use ``ctrl(t, x)`` for checked calls).
        """
        xx = x if type(x) is np.ndarray else as_vector(x, "x", 4 * self.n_joints)
        x_star, _ = self.desired(t)
        return self.hold_feedforward(t, period) + self.feedback(t, xx, x_star)

    def describe(self) -> dict[str, Any]:
        """Parameters for reports (override to add gains)."""
        return {"name": self.name, "hold": self.hold}


class ErrorIntegral(TrackingController):
    r"""The integral state ξ = ∫(q − q_d) dt [rad·s] of a tracking controller (a mixin).

    ξ is internal and advances along the times the controller is called: at a call at a
    time t later than the last update,

    .. math::  \xi \leftarrow \xi + (t - t_{last})\, r,\qquad r = e_{last}
               \ \text{(plus any correction of} \ :meth:`_integral_rate`\text{)},

    the left-rectangle rule, then ``(t, e(t))`` is stored.  Calls at the same or an earlier
    time do not change ξ; they replace the stored error only if
    :attr:`_refresh_error`.  Under ``sampled`` (zero-order hold with period h) ξ therefore
    advances by exactly h·e_k per sample, the discrete-time integral; in continuous use it
    is a rectangle-rule approximation along the times the integrator asks for.
    :meth:`reset` (also called by :meth:`prepare`, i.e. at the start of each simulation)
    clears it.  List this class before the controller's other bases.
    """

    #: whether a call at the same or an earlier time replaces the stored error
    _refresh_error: bool = False

    def reset(self) -> None:
        """Clear the integral state ξ (and forget the last update)."""
        n = self.n_joints
        self._xi = np.zeros(n)
        self._t_last: float | None = None
        self._e_last = np.zeros(n)

    @property
    def integral(self) -> FloatArray:
        """Current ξ = ∫(q − q_d)dt [rad·s], shape (n,) (a copy)."""
        return self._xi.copy()

    def prepare(self, times: NDArray[np.float64], period: float | None) -> None:
        """Precompute the feedforward and :meth:`reset` the integral (start of a run)."""
        super().prepare(times, period)
        self.reset()

    def _integral_rate(self) -> FloatArray:
        """dξ/dt over the interval since the last update: the stored error e_last."""
        return self._e_last

    def _advance(self, t: float, e: FloatArray) -> None:
        """Advance ξ to ``t`` [s] and store the link error ``e`` = q − q_d(t) (n,)."""
        if self._t_last is None:
            self._t_last, self._e_last = t, e.copy()
        elif t > self._t_last:
            self._xi = self._xi + (t - self._t_last) * self._integral_rate()
            self._t_last, self._e_last = t, e.copy()
        elif self._refresh_error:
            self._e_last = e.copy()

