r"""What a real flexible-joint arm measures: encoders, noise and quantisation.

A :class:`Sensors` object is the measurement model

.. math::  y_k = \mathcal Q\big(C x_k + v_k\big),\qquad
           v_k \sim \mathcal N\big(0, \operatorname{diag}(\sigma^2)\big)\ \text{i.i.d.},

of the state x = [q, q̇, θ, θ̇] ∈ ℝ⁴ⁿ sampled at the control instants t_k:

* ``C`` selects the measured signals, in the order given by ``measure`` (each signal is a
  block of n values, one per joint): ``"q"`` link encoders (after the gearbox), ``"theta"``
  motor encoders (θ is on the link side of the gearbox, so a motor encoder with c counts
  per motor revolution and gear ratio N has c·N counts per revolution of θ), ``"qdot"``
  and ``"thetadot"`` rate sensors;
* ``v_k`` is white Gaussian noise with standard deviation ``noise_std`` [rad or rad/s]
  (one value for every signal, or one per signal);
* :math:`\mathcal Q` is the encoder lattice of the position signals: with
  ``resolution = c`` counts per revolution, Δ = 2π/c [rad] and
  :math:`\mathcal Q(p) = \Delta\,\operatorname{round}(p/\Delta)`, so the error is at most
  Δ/2 (rate signals are not quantised).  For an observer this acts like extra white noise
  of variance Δ²/12 (:meth:`Sensors.noise_covariance`).

Observability
-------------
A set without any position signal is refused: velocities never show the rigid rotation
q = θ = c of a joint (the mode λ = 0 of a joint that gravity does not restore), so the
positions cannot be reconstructed.  The refusal comes from the PBH test — mode λ of A is
unobservable iff ``rank [A − λI; C] < 4n`` — run on the linearisation of a canonical
one-joint arm without gravity at construction, and on the robot's own linearisation by
:meth:`Sensors.check_observable` (which :class:`fjr_pin.control.ObserverBased` calls at its
design point).  Every set with ``"q"`` or ``"theta"`` passes: θ̈ = J⁻¹(u − K(θ − q) − D_mθ̇)
gives q from θ, and q̈ = M(q)⁻¹(K(θ − q) − …) gives θ from q.

Noise draws
-----------
:meth:`Sensors.sampler` returns a fresh measurement function whose generator is seeded by
``seed``, so every simulation with the same ``Sensors`` sees the same noise sequence.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import Controller
from fjr_pin.exceptions import DimensionError, ObservabilityError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot


__all__ = ["SIGNALS", "MeasurementLog", "Sensors", "measurement_log", "pbh_unobservable"]

#: The measurable signals, in the order of the state blocks of x = [q, q̇, θ, θ̇].
SIGNALS: Final = ("q", "qdot", "theta", "thetadot")
_BLOCK = {name: i for i, name in enumerate(SIGNALS)}
_POSITIONS = ("q", "theta")
_STATE_SYMBOLS = ("q", "q̇", "θ", "θ̇")


def pbh_unobservable(
    A: ArrayLike, C: ArrayLike, *, rtol: float = 1e-6
) -> list[tuple[complex, FloatArray]]:
    r"""Unobservable modes of (A, C) by the Popov–Belevitch–Hautus test.

    The mode λ of A is unobservable iff :math:`\operatorname{rank}\begin{bmatrix}A - \lambda I
    \\ C\end{bmatrix} < n`, i.e. iff the smallest singular value of that stacked matrix is 0.
    The test is made scale-aware by balancing A (a diagonal similarity), normalising the
    rows of C and comparing the smallest singular value with ``rtol``·‖A‖ (eigenvalues of
    a Jordan block are only accurate to about √eps·‖A‖, hence the default 1e-6).

    Returns
    -------
    list of (λ, v)
        Each distinct unobservable eigenvalue with a unit direction v (the null vector,
        real part if λ is real) of the stacked matrix; empty if (A, C) is observable.
    """
    AA = np.asarray(A, dtype=float)
    CC = np.asarray(C, dtype=float)
    n = AA.shape[0]
    # similarity and row scalings leave observability unchanged but make the rank test
    # meaningful when the entries span many decades (stiff springs: K/J ≫ 1)
    Ab, (T, _) = sla.matrix_balance(AA, permute=False, separate=True)
    Cb = CC * T[None, :]
    Cb = Cb / np.maximum(np.linalg.norm(Cb, axis=1, keepdims=True), 1e-300)
    scale = max(1.0, float(np.linalg.norm(Ab, 2)))
    out: list[tuple[complex, FloatArray]] = []
    seen: list[complex] = []
    for lam in np.linalg.eigvals(Ab):
        # eigenvalues of a Jordan block are only accurate to about √eps·‖A‖
        if any(abs(lam - s) <= 1e-6 * scale for s in seen):
            continue
        seen.append(complex(lam))
        stacked = np.vstack([Ab - lam * np.eye(n), Cb.astype(complex)])
        _, sv, vh = np.linalg.svd(stacked)
        if sv[-1] <= rtol * scale:
            v = T * vh[-1].conj()
            k = int(np.argmax(np.abs(v)))
            v = v * (abs(v[k]) / v[k])  # rotate so the largest entry is real
            re = np.real(v)
            out.append((complex(lam), re / max(float(np.linalg.norm(re)), 1e-300)))
    return out


def _canonical_linearisation() -> FloatArray:
    """A of a one-joint arm without gravity or damping, M = K = J = 1 (x = [q, q̇, θ, θ̇])."""
    return np.array(
        [[0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -1.0, 0.0]]
    )


def _fmt(lam: complex) -> str:
    """λ for messages: 0 when it is zero to the accuracy of a Jordan block's eigenvalues."""
    if abs(lam) < 1e-6:
        return "0"
    return f"{lam.real:.4g}" if abs(lam.imag) < 1e-9 * abs(lam) else f"{lam:.4g}"


def _refuse_unobservable(
    A: ArrayLike, C: FloatArray, names: Sequence[str], why: Callable[[str, str], str]
) -> None:
    """Raise :class:`ObservabilityError` for the first unobservable mode of (A, C), if any.

    A state carries the mode when its entry of the mode is ≥ 0.3 of the largest;
    ``why(λ, states)`` words the message from the mode's eigenvalue and those states'
    ``names`` (as text).
    """
    modes = pbh_unobservable(A, C)
    if not modes:
        return
    lam, v = modes[0]
    mag = np.abs(v)
    states = tuple(names[int(i)] for i in np.flatnonzero(mag >= 0.3 * float(mag.max())))
    raise ObservabilityError(why(_fmt(lam), ", ".join(states)), eigenvalue=lam, states=states)


class Sensors:
    r"""Encoders (and optional rate sensors) with white noise and quantisation.

    Parameters
    ----------
    measure : sequence of str, or str
        Measured signals, any of ``"q"``, ``"theta"``, ``"qdot"``, ``"thetadot"`` (a string
        is split at commas: ``"q,theta"``).  The measurement is their n-blocks stacked in
        this order, y ∈ ℝ^{n·len(measure)}.
    noise_std : float or sequence of float
        Standard deviation σ ≥ 0 of the white noise [rad for positions, rad/s for rates]:
        one value for every signal or one per signal of ``measure``.
    resolution : float, optional
        Encoder counts per revolution of the measured coordinate (> 0); position signals are
        rounded to the lattice Δ = 2π/resolution [rad].  ``None``: no quantisation.
    seed : int, optional
        Seed of the noise generator (each :meth:`sampler` restarts from it).

    Raises
    ------
    ParameterError
        Unknown or repeated signal names (with the closest valid name), an empty set, a
        negative or non-finite ``noise_std``, a non-positive ``resolution``, a bad ``seed``.
    ObservabilityError
        A set without position signals (the PBH test names the unobservable mode).
    """

    __slots__ = ("measure", "noise_std", "resolution", "seed")

    measure: tuple[str, ...]
    noise_std: tuple[float, ...]
    resolution: float | None
    seed: int | None

    def __init__(
        self,
        measure: Sequence[str] | str = ("q", "theta"),
        *,
        noise_std: float | Sequence[float] = 0.0,
        resolution: float | None = None,
        seed: int | None = None,
    ) -> None:
        object.__setattr__(self, "measure", self._check_measure(measure))
        object.__setattr__(self, "noise_std", self._check_noise(noise_std, self.measure))
        object.__setattr__(self, "resolution", self._check_resolution(resolution))
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise ParameterError(
                f"the sensor noise seed `Sensors(seed=)` must be a non-negative integer or "
                f"None, got {seed!r} (it seeds the measurement noise, not the plant's "
                f"parameter draw)."
            )
        object.__setattr__(self, "seed", None if seed is None else int(seed))
        self._check_structurally_observable()

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Sensors is immutable; build a new one instead of setting {name}")

    # immutable: copies share it, pickles rebuild it through the validating constructor
    def __copy__(self) -> Sensors:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> Sensors:
        return self

    def __reduce__(self) -> tuple[Any, ...]:
        return (_sensors, (self.measure, self.noise_std, self.resolution, self.seed))

    # ------------------------------------------------------------------ validation
    @staticmethod
    def _check_measure(measure: Sequence[str] | str) -> tuple[str, ...]:
        if isinstance(measure, str):
            items = [s.strip() for s in measure.split(",") if s.strip()]
        else:
            try:
                items = list(measure)
            except TypeError:
                raise ParameterError(
                    f"`measure` must be a sequence of signal names from {SIGNALS}, got "
                    f"{measure!r}."
                ) from None
        if not items:
            raise ParameterError(
                f"`measure` is empty; name at least one signal from {SIGNALS}, e.g. "
                "measure=('q', 'theta')."
            )
        out: list[str] = []
        for item in items:
            if not isinstance(item, str) or item not in _BLOCK:
                close = difflib.get_close_matches(str(item), SIGNALS, n=1)
                hint = f" Did you mean '{close[0]}'?" if close else ""
                raise ParameterError(
                    f"`measure` contains the unknown signal {item!r}; the signals are "
                    f"{', '.join(SIGNALS)}.{hint}"
                )
            if item in out:
                raise ParameterError(
                    f"`measure` names {item!r} twice; list every signal once, got {items!r}."
                )
            out.append(item)
        return tuple(out)

    @staticmethod
    def _check_noise(value: float | Sequence[float], measure: tuple[str, ...]) -> tuple[float, ...]:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"`noise_std` must be a number or one number per signal of {measure}, got "
                f"{value!r}."
            ) from None
        if arr.ndim == 0:
            arr = np.full(len(measure), float(arr))
        if arr.shape != (len(measure),):
            raise DimensionError(
                f"`noise_std` must be a scalar or have one entry per measured signal "
                f"({len(measure)}: {', '.join(measure)}), but has shape {arr.shape}."
            )
        for name, s in zip(measure, arr, strict=True):
            if not (math.isfinite(s) and s >= 0.0):
                unit = "rad" if name in _POSITIONS else "rad/s"
                raise ParameterError(
                    f"`noise_std` must be finite and >= 0 [{unit}] for every signal; "
                    f"{name!r} has {s}. Use 0 for a noise-free signal."
                )
        return tuple(float(s) for s in arr)

    @staticmethod
    def _check_resolution(value: float | None) -> float | None:
        if value is None:
            return None
        try:
            r = float(value)
        except (TypeError, ValueError):
            raise ParameterError(
                f"`resolution` must be encoder counts per revolution (> 0) or None, got "
                f"{value!r}."
            ) from None
        if isinstance(value, bool) or not (math.isfinite(r) and r > 0):
            raise ParameterError(
                f"`resolution` must be finite and > 0 [counts/rev], got {value!r}; for a "
                "17-bit encoder pass 2**17, for no quantisation None."
            )
        if r < 1.0:
            raise ParameterError(
                f"`resolution` = {value!r} counts per revolution is less than one count per "
                f"revolution (a step of {360.0 / r:.4g}°): every reading would round to 0; "
                "pass encoder counts per revolution (>= 1, e.g. 2**17 for a 17-bit "
                "encoder), or None for no quantisation."
            )
        return r

    def _check_structurally_observable(self) -> None:
        """PBH test on a canonical one-joint arm (no gravity): refuses sets without positions."""
        add = " or ".join(repr(s) for s in _POSITIONS if s not in self.measure)
        _refuse_unobservable(
            _canonical_linearisation(), self.output_matrix(1), _STATE_SYMBOLS,
            lambda lam, states: (
                f"measure={self.measure} leaves the state unobservable: the PBH test finds "
                f"the mode λ = {lam} in {states} (a rigid rotation q = θ = const of a joint "
                f"that gravity does not restore) invisible to these signals, so the positions "
                f"cannot be reconstructed; add {add} to `measure`."),
        )

    # ------------------------------------------------------------------ the model
    @property
    def quantum(self) -> float | None:
        """Encoder step Δ = 2π / resolution [rad], or ``None``."""
        return None if self.resolution is None else 2.0 * math.pi / self.resolution

    def n_outputs(self, n_joints: int) -> int:
        """Length of y for an n-joint robot: n · len(measure)."""
        return n_joints * len(self.measure)

    def output_matrix(self, n_joints: int) -> FloatArray:
        """C (n·len(measure), 4n): the selection y = C x (before noise and quantisation)."""
        n = int(n_joints)
        C = np.zeros((n * len(self.measure), 4 * n))
        for i, name in enumerate(self.measure):
            b = _BLOCK[name]
            C[i * n : (i + 1) * n, b * n : (b + 1) * n] = np.eye(n)
        return C

    def indices(self, n_joints: int) -> NDArray[np.intp]:
        """State indices of the measured entries, in the order of y."""
        n = int(n_joints)
        return np.concatenate([np.arange(_BLOCK[s] * n, (_BLOCK[s] + 1) * n) for s in self.measure])

    def channel_std(self, n_joints: int) -> FloatArray:
        """σ per entry of y, (n·len(measure),) [rad or rad/s]."""
        return np.repeat(np.asarray(self.noise_std, dtype=float), int(n_joints))

    def quantised(self, n_joints: int) -> NDArray[np.bool_]:
        """Which entries of y are rounded to the encoder lattice."""
        pos = np.array([s in _POSITIONS for s in self.measure])
        if self.resolution is None:
            pos[:] = False
        return np.repeat(pos, int(n_joints))

    def noise_covariance(self, n_joints: int) -> FloatArray:
        r"""Covariance an observer should assume: diag(σ² + Δ²/12 on quantised entries)."""
        var = self.channel_std(n_joints) ** 2
        dq = self.quantum
        if dq is not None:
            var = var + self.quantised(n_joints) * (dq * dq / 12.0)
        return np.diag(var)

    def sampler(self, n_joints: int) -> Callable[[FloatArray], FloatArray]:
        """A measurement function ``y = measure(x)`` with a fresh generator seeded by ``seed``.

        ``x`` is one state (4n,); each call draws new noise.
        """
        n = int(n_joints)
        idx = self.indices(n)
        std = self.channel_std(n)
        noisy = bool(np.any(std > 0))
        mask = self.quantised(n)
        lattice = bool(mask.any())
        dq = self.quantum or 1.0
        rng = np.random.default_rng(self.seed)

        def measure(x: FloatArray) -> FloatArray:
            y = x[idx]  # fancy indexing copies
            if noisy:
                y += std * rng.standard_normal(y.shape[0])
            if lattice:
                y[mask] = dq * np.round(y[mask] / dq)
            return y

        return measure

    def check_observable(
        self, robot: FlexibleJointRobot, x: ArrayLike, u: ArrayLike
    ) -> None:
        """PBH test on ``robot.linearize(x, u)``.

        Raises :class:`ObservabilityError` naming the first unobservable mode and the joints
        and states it lives in.
        """
        n = robot.n_joints
        names = [f"{s}[{j}]" for s in _STATE_SYMBOLS for j in robot.joint_names]
        more = ", ".join(repr(s) for s in SIGNALS if s not in self.measure)
        _refuse_unobservable(
            robot.linearize(x, u).A, self.output_matrix(n), names,
            lambda lam, states: (
                f"measure={self.measure} leaves the linearisation of '{robot.name}' "
                f"unobservable (PBH test): the mode λ = {lam} in {states} does not show in y; "
                f"measure more signals (one of {more}), or design about another operating "
                "point."),
        )

    # ------------------------------------------------------------------ dunder
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sensors):
            return NotImplemented
        return (self.measure, self.noise_std, self.resolution, self.seed) == (
            other.measure, other.noise_std, other.resolution, other.seed
        )

    def __hash__(self) -> int:
        return hash((self.measure, self.noise_std, self.resolution, self.seed))

    def describe(self) -> dict[str, object]:
        """Parameters for reports and run files."""
        return {
            "measure": list(self.measure),
            "noise_std": list(self.noise_std),
            "resolution": self.resolution,
            "seed": self.seed,
        }

    def __repr__(self) -> str:
        noise = self.noise_std[0] if len(set(self.noise_std)) == 1 else list(self.noise_std)
        return (
            f"Sensors(measure={self.measure}, noise_std={noise}, resolution={self.resolution}, "
            f"seed={self.seed})"
        )


class MeasurementLog:
    """The simulator's side of output feedback.

    :meth:`wrap` puts the sensors between the plant and the controller: its ``sampled(t,
    x, h)`` measures x_k, hands y_k to the controller and keeps y_k and the controller's
    estimate x̂_k (its ``estimate`` attribute, if any).  Without sensors it returns the
    controller itself and :meth:`result_fields` adds nothing, so the run is unchanged.
    """

    def __init__(self, sensors: Sensors | None, n_joints: int) -> None:
        self.sensors = sensors
        self.n = int(n_joints)
        self._measure = None if sensors is None else sensors.sampler(n_joints)
        self._rows: dict[float, int] = {}
        self._y: list[FloatArray] = []
        self._x_hat: list[FloatArray | None] = []
        self._controller: object = None

    def wrap(self, controller: Controller) -> Controller:
        """The controller as the simulator should call it."""
        return controller if self._measure is None else _Measured(controller, self)

    def measure(self, x: FloatArray) -> FloatArray:
        """y_k of the state x_k (new noise each call)."""
        assert self._measure is not None
        return self._measure(x)

    def keep(self, t: float, y: FloatArray, controller: object) -> None:
        """Store y_k and the controller's estimate at sample time t (a repeated t replaces)."""
        est = getattr(controller, "estimate", None)
        self._controller = controller
        self._rows[float(t)] = len(self._y)
        self._y.append(y)
        self._x_hat.append(None if est is None else np.array(est, dtype=float))

    def result_fields(self, t: FloatArray, x: FloatArray) -> dict[str, FloatArray]:
        """``y``, ``x_hat`` and ``estimation_error`` (x̂ − x) at the recorded times ``t``.

        ``y`` is NaN where no measurement was taken (the end state).  There ``x_hat`` is
        the controller's prediction from the last sample (``estimate_at(t)``, e.g.
        :meth:`~fjr_pin.control.ObserverBased.estimate_at`), so the estimates have no NaN
        row; NaN only for a controller that gives no estimate.  ``{}`` without sensors.
        """
        if self.sensors is None:
            return {}
        y = np.full((t.size, self.sensors.n_outputs(self.n)), np.nan)
        xh = np.full((t.size, 4 * self.n), np.nan)
        for i, ti in enumerate(t):
            k = self._rows.get(float(ti))
            if k is not None:
                y[i] = self._y[k]
                est = self._x_hat[k]
                if est is not None:
                    xh[i] = est
            else:
                ahead = getattr(self._controller, "estimate_at", None)
                if ahead is not None:
                    xh[i] = ahead(float(ti))
        return {"y": y, "x_hat": xh, "estimation_error": xh - x}


class _Measured(Controller):
    """A controller fed through the sensors (see :class:`MeasurementLog`)."""

    def __init__(self, inner: Controller, log: MeasurementLog) -> None:
        self.inner = inner
        self.log = log
        self.n_joints = inner.n_joints
        self.name = inner.name

    def __call__(self, t: float, x: FloatArray) -> FloatArray:
        return self.inner(t, self.log.measure(x))

    def sampled(self, t: float, x: FloatArray, period: float) -> FloatArray:
        y = self.log.measure(x)
        u = self.inner.sampled(t, y, period)
        self.log.keep(t, y, self.inner)
        return u

    def prepare(self, times: FloatArray, period: float | None) -> None:
        self.inner.prepare(times, period)

    def worst_disturbance(self, t: float, x: FloatArray) -> FloatArray:
        return self.inner.worst_disturbance(t, x)


def measurement_log(
    sensors: Sensors | None, controller: object, n_joints: int, control_period: float | None,
) -> MeasurementLog:
    """Check ``simulate(..., sensors=)`` against the controller and return the log.

    ``sensors=None`` with a controller over measurements (``takes_measurements``) uses the
    controller's own sensors.  A state-feedback tracking controller given ``sensors`` is
    refused (it would read y as a state), as is continuous control, and a controller
    designed for other sensors.
    """
    over_y = bool(getattr(controller, "takes_measurements", False))
    if sensors is None:
        if not over_y:
            return MeasurementLog(None, n_joints)
        sensors = getattr(controller, "sensors", None)
    if not isinstance(sensors, Sensors):
        raise ParameterError(
            f"`sensors` must be an fp.Sensors or None, got {type(sensors).__name__}; e.g. "
            "fp.Sensors(measure=('q', 'theta'), noise_std=1e-4)"
        )
    own = getattr(controller, "sensors", None)
    if over_y and own is not None and own.measure != sensors.measure:
        raise ParameterError(
            f"the controller observes {own.measure} but `sensors` measures {sensors.measure}; "
            "pass the Sensors the controller was built with"
        )
    if not over_y and hasattr(controller, "desired"):
        raise ParameterError(
            f"`sensors` was given but {type(controller).__name__} is a state-feedback "
            "controller (it would read y as the state); wrap it: "
            "fp.ObserverBased(ctrl, sensors)"
        )
    if control_period is None:
        raise ParameterError(
            "`sensors` needs sampled control: pass a control_period (e.g. 1e-3), not None"
        )
    return MeasurementLog(sensors, n_joints)


def _sensors(measure: tuple[str, ...], noise_std: tuple[float, ...], resolution: float | None,
             seed: int | None) -> Sensors:
    """Unpickle a :class:`Sensors` (through its checks)."""
    return Sensors(measure, noise_std=noise_std, resolution=resolution, seed=seed)
