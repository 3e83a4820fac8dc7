"""The experiment-file schema, derived from typed dataclasses and the controllers' signatures.

Each table of an experiment TOML is a frozen dataclass below (:class:`RobotTable`,
:class:`ReferenceTable`, ...), whose field annotations give the accepted TOML types and
whose defaults are the defaults.  The ``[controller]`` table is not written down at all:
its keys are the keyword-only parameters of each controller class's ``__init__``
(:data:`CONTROLLER_CLASSES`), with the TOML type read from the annotation.  A keyword added
to a controller is therefore accepted in experiment files with no second edit.

Annotations are read as text (the modules use ``from __future__ import annotations``):
``int``, ``float``, ``bool``, ``str``, ``None``, ``ArrayLike`` (a number or a list of
numbers), ``list[float]``, ``list[str]``, ``list[list[float]]`` and ``Literal`` aliases
(``HoldRule``) map to TOML kinds; a parameter annotated ``Any`` needs an entry in
:data:`TOML_KINDS`.  :data:`SCHEMA` is the resulting ``{table: {key: (kind, default)}}``
(``...`` = required, ``None`` = optional without default).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from fjr_pin.exceptions import ConfigError

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_CLASSES",
    "REFERENCES",
    "SCHEMA",
    "TOML_KINDS",
    "Kind",
    "REQUIRED",
    "kind_of",
]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _is_vector(v: Any) -> bool:
    return isinstance(v, list) and all(_is_number(x) for x in v)


#: TOML kinds: name -> (check, text for messages).
_KINDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "str": (lambda v: isinstance(v, str), "a string"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "number": (_is_number, "a number"),
    "vector": (_is_vector, "a list of numbers"),
    "matrix": (
        lambda v: isinstance(v, list) and bool(v) and all(_is_vector(r) for r in v),
        "a list of lists of numbers (matrix)",
    ),
    "strings": (
        lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
        "a list of strings",
    ),
}

#: Annotation tokens (text) -> TOML kinds they admit.
_TOKENS: dict[str, tuple[str, ...]] = {
    "int": ("int",),
    "float": ("number",),
    "bool": ("bool",),
    "str": ("str",),
    "ArrayLike": ("number", "vector"),
    "list[float]": ("vector",),
    "list[str]": ("strings",),
    "Sequence[str]": ("strings",),
    "list[list[float]]": ("matrix",),
}


@dataclass(frozen=True)
class Kind:
    """The TOML values a key admits: a union of base kinds and/or a set of allowed strings."""

    kinds: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (as read from TOML) has an admitted type / value."""
        if self.choices and isinstance(value, str) and value in self.choices:
            return True
        return any(_KINDS[k][0](value) for k in self.kinds)

    @property
    def text(self) -> str:
        """"a number or a list of numbers", 'one of "fixed", "reference"', ..."""
        parts = [_KINDS[k][1] for k in self.kinds]
        if self.choices:
            parts.append("one of " + ", ".join(f'"{c}"' for c in self.choices))
        return " or ".join(parts)


def _split_union(text: str) -> list[str]:
    """``"float | list[float] | None"`` -> its top-level members (brackets respected)."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "|" and depth == 0:
            parts.append(cur.strip())
            cur = ""
        else:
            cur += ch
    parts.append(cur.strip())
    return [p for p in parts if p]


def kind_of(annotation: Any, namespace: dict[str, Any], where: str) -> Kind:
    """The TOML :class:`Kind` of a parameter annotation (text or object), see the module doc.

    ``namespace`` resolves ``Literal`` aliases (the defining module's globals).  An
    annotation that maps to no TOML kind raises :class:`~fjr_pin.exceptions.ConfigError`
    naming ``where`` (a schema defect, caught by the tests).
    """
    text = annotation if isinstance(annotation, str) else inspect.formatannotation(annotation)
    kinds: list[str] = []
    choices: list[str] = []
    for token in _split_union(text):
        if token == "None":
            continue
        if token in _TOKENS:
            kinds += [k for k in _TOKENS[token] if k not in kinds]
            continue
        if token.startswith("Literal[") and token.endswith("]"):
            choices += [str(c) for c in ast.literal_eval("(" + token[8:-1] + ",)")]
            continue
        alias = namespace.get(token)
        if typing.get_origin(alias) is Literal:
            choices += [str(c) for c in typing.get_args(alias)]
            continue
        raise ConfigError(f"{where}: annotation {text!r} has no TOML kind; add it to TOML_KINDS")
    return Kind(tuple(kinds), tuple(choices))


# ------------------------------------------------------------------ the tables
#: Default of a key that must be given (for its type, in [reference]).
REQUIRED: Any = ...


@dataclass(frozen=True)
class RobotTable:
    """[robot]: exactly one of ``name`` / ``path``, and the joints to actuate.

    The physical parameters (``stiffness`` K [N·m/rad], ``motor_inertia`` J [kg·m²],
    ``motor_damping``, ``link_damping`` [N·m·s/rad], ``gravity`` [m/s²]) are the fields of
    :class:`~fjr_pin.robot.parameters.RobotParameters`, added to this table by
    :func:`_robot_schema`; each is a number or one value per joint (three for gravity) and
    overrides the TOML beside the URDF.

    Attributes
    ----------
    name : str, optional
        A robot known by name (``fjr-pin robots``: ``"spong_1dof"``, ``"ur5"``, ...).
    path : str, optional
        A URDF file (or the TOML beside it), relative to the experiment file.
    joints : list of str, optional
        The actuated joints, in order; the other movable joints are locked.
        Default: every movable joint.
    """

    name: str | None = None
    path: str | None = None
    joints: list[str] | None = None


@dataclass(frozen=True)
class ReferenceTable:
    """[reference]: ``type = "sin"`` (amplitude, omega, offset, phase) or ``"p2p"``.

    Attributes
    ----------
    type : {"sin", "p2p"}
        ``"sin"``: q_d = offset + amplitude·sin(omega·t + phase); ``"p2p"``: a C⁴
        rest-to-rest move from ``start`` to ``goal``.
    amplitude, omega, offset, phase : float or list of float
        Of ``"sin"``: [rad], [rad/s], [rad], [rad]; one value or one per joint.
    start, goal : float or list of float
        Of ``"p2p"``: the initial and final link positions [rad].
    duration : float
        Of ``"p2p"``: the length of the move [s].
    t_start : float
        Of ``"p2p"``: when the move starts [s].
    """

    type: Literal["sin", "p2p"] = REQUIRED
    amplitude: float | list[float] = REQUIRED
    omega: float | list[float] = REQUIRED
    offset: float | list[float] = 0.0
    phase: float | list[float] = 0.0
    start: float | list[float] = REQUIRED
    goal: float | list[float] = REQUIRED
    duration: float = REQUIRED
    t_start: float = 0.0


@dataclass(frozen=True)
class PlantTable:
    """[plant]: the simulated plant is ``robot.perturbed(relative_error, seed, parameters=...)``.

    Attributes
    ----------
    relative_error : float
        Each perturbed parameter is multiplied by a factor drawn uniformly from
        [1 − relative_error, 1 + relative_error] (0.1 = ±10 %; 0: the nominal robot).
    seed : int
        Seed of the draw.
    parameters : list of str, optional
        Which parameters to perturb (default: masses, inertias, centres of mass,
        springs and motor inertias).
    """

    relative_error: float = 0.0
    seed: int = 0
    parameters: list[str] | None = None


@dataclass(frozen=True)
class SimulationTable:
    """[simulation]: t_final [s], x0_offset (4n,) and the fields of SimulationOptions.

    The fields besides ``t_final`` and ``x0_offset`` map onto
    :class:`~fjr_pin.sim.options.SimulationOptions` (the run builds one from them; the
    unset ones take its defaults).

    Attributes
    ----------
    t_final : float
        Simulated time [s].
    control_period : float
        Zero-order-hold period of the controller [s].
    torque_limit : float or list of float, optional
        Saturation |u_j| ≤ limit [N·m], one value or one per joint.
    x0_offset : list of float, optional
        Initial state x(0) = x*(0) + offset, 4n values in the state order
        [q, q̇, θ, θ̇] (x*(0) is the desired state at t = 0).
    max_wall_time : float, optional
        Stop the run after this many seconds of wall-clock time.
    method, rtol, atol, max_step, divergence_threshold, record_every, max_steps
        As in :class:`~fjr_pin.sim.options.SimulationOptions`.
    """

    t_final: float = 10.0
    control_period: float = 1e-3
    torque_limit: float | list[float] | None = None
    x0_offset: list[float] | None = None
    max_wall_time: float | None = None
    method: Literal["DOPRI5", "RK4", "DOP853"] | None = None
    rtol: float | None = None
    atol: float | list[float] | None = None
    max_step: float | None = None
    divergence_threshold: float | None = None
    record_every: int | None = None
    max_steps: int | None = None


@dataclass(frozen=True)
class SensorsTable:
    """[sensors]: output feedback through :class:`~fjr_pin.control.ObserverBased`.

    Measured signals, noise std [rad, rad/s], encoder counts per revolution, noise seed,
    observer; without ``measure`` the controller reads the full state.

    Attributes
    ----------
    measure : list of str, optional
        Measured signals, any of ``"q"``, ``"theta"``, ``"qdot"``, ``"thetadot"``
        (at least one position).
    noise_std : float or list of float
        Standard deviation of the white measurement noise [rad, rad/s], one value or one
        per signal.
    resolution : float, optional
        Encoder counts per revolution of the positions (e.g. 131072).
    seed : int
        Seed of the noise.
    observer : {"auto", "ekf", "hinf"}
        The state observer: the H∞ filter when q and θ are both measured
        (``"auto"``), else the extended Kalman filter.
    """

    measure: list[str] | None = None
    noise_std: float | list[float] = 0.0
    resolution: float | None = None
    seed: int = 0
    observer: Literal["auto", "ekf", "hinf"] = "auto"


@dataclass(frozen=True)
class OutputTable:
    """[output]: the folder (relative to the experiment file's folder) and what to write.

    Attributes
    ----------
    dir : str, optional
        The result folder, relative to the experiment file's folder and inside it
        (default ``out/<file stem>``); a folder outside it needs the command line's
        ``--allow-outside-output``.
    animation : bool
        Write ``animation.html``.
    plots : bool
        Write the PNG plots.
    """

    dir: str | None = None
    animation: bool = True
    plots: bool = True


#: Controller parameters whose annotation says nothing a TOML file can hold.
TOML_KINDS: dict[str, str] = {
    "state_weight": "float | list[float] | list[list[float]]",
    "output": "list[str]",
    "input_weight": "float | list[float]",
    "operating_point": "list[float]",  # q [rad]; the builder turns it into robot.equilibrium(q)
    "design": "str",  # a design file; the builder loads it for the robot (load_design)
}

#: Keyword parameters the experiment runner sets itself, never read from a file.
_RUNNER_SET = ("progress", "horizon", "control_period")


def _controller_classes() -> dict[str, type]:
    from fjr_pin import control

    return {
        "hinf": control.HinfTrackingController,
        "linear": control.LinearHinf,
        "composite-pid": control.CompositePID,
        "composite-hinf": control.CompositeHinf,
        "motor-pd": control.MotorPD,
        "sp-composite": control.SPComposite,
    }


def _keywords(cls: type) -> dict[str, tuple[inspect.Parameter, dict[str, Any]]]:
    """Keyword-only parameters of ``cls.__init__`` and the namespace that annotates them.

    A ``**kwargs`` is followed to the base class, minus the names the class lists in
    ``fixed_keywords``.
    """
    params = inspect.signature(cls.__init__).parameters  # type: ignore[misc]
    namespace = vars(sys.modules[cls.__module__])
    out = {
        n: (p, namespace) for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY
    }
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        for base in cls.__mro__[1:]:
            if "__init__" in vars(base):
                inherited = _keywords(base)
                for name in getattr(cls, "fixed_keywords", ()):
                    inherited.pop(name, None)
                out = {**inherited, **out}
                break
    return {n: v for n, v in out.items() if n not in _RUNNER_SET}


def _controller_schema() -> tuple[dict[str, tuple[Kind, Any]], dict[str, dict[str, Any]]]:
    keys: dict[str, tuple[Kind, Any]] = {}
    per_type: dict[str, dict[str, Any]] = {}
    for type_name, cls in _controller_classes().items():
        names: dict[str, Any] = {}
        for name, (p, namespace) in _keywords(cls).items():
            annotation = TOML_KINDS.get(name, p.annotation)
            kind = kind_of(annotation, namespace, f"{cls.__name__}({name}=...)")
            if name in keys and keys[name][0] != kind:
                kind = Kind(
                    tuple(dict.fromkeys(keys[name][0].kinds + kind.kinds)),
                    tuple(dict.fromkeys(keys[name][0].choices + kind.choices)),
                )
            keys[name] = (kind, None)
            plain = isinstance(p.default, bool | int | float | str) and kind.accepts(p.default)
            names[name] = p.default if plain else None
        per_type[type_name] = names
    # defaults differ between classes (e.g. gains), so they live per type in CONTROLLERS
    return keys, per_type


def _table_schema(table: type) -> dict[str, tuple[Kind, Any]]:
    namespace = {"Literal": Literal}
    out: dict[str, tuple[Kind, Any]] = {}
    for f in dataclasses.fields(table):
        default = f.default if f.default is not dataclasses.MISSING else ...
        out[f.name] = (kind_of(f.type, namespace, f"{table.__name__}.{f.name}"), default)
    return out


def _robot_schema() -> dict[str, tuple[Kind, Any]]:
    """[robot]: :class:`RobotTable` plus one optional key per field of RobotParameters."""
    from fjr_pin.robot.parameters import RobotParameters

    numbers = Kind(("number", "vector"))
    return {
        **_table_schema(RobotTable),
        **{f.name: (numbers, None) for f in dataclasses.fields(RobotParameters)},
    }


_CONTROLLER_KEYS, _PER_TYPE = _controller_schema()

#: ``{type: {key: default}}`` of [controller]: each class's keyword parameters and their
#: defaults (``None``: the class computes it, e.g. from the robot).
CONTROLLERS: dict[str, dict[str, Any]] = _PER_TYPE
_CONTROLLER_KEYS = {
    "type": (Kind(choices=tuple(_controller_classes())), "hinf"),
    **_CONTROLLER_KEYS,
}

#: The controller class behind each ``[controller] type``.
CONTROLLER_CLASSES: dict[str, type] = _controller_classes()

#: ``{table: {key: (Kind, default)}}``; ``...`` = required, ``None`` = optional.
SCHEMA: dict[str, dict[str, tuple[Kind, Any]]] = {
    "robot": _robot_schema(),
    "controller": _CONTROLLER_KEYS,
    "reference": _table_schema(ReferenceTable),
    "plant": _table_schema(PlantTable),
    "simulation": _table_schema(SimulationTable),
    "sensors": _table_schema(SensorsTable),
    "output": _table_schema(OutputTable),
}

#: Keys of [reference] for each reference type (besides ``type``).
REFERENCES: dict[str, tuple[str, ...]] = {
    "sin": ("amplitude", "omega", "offset", "phase"),
    "p2p": ("start", "goal", "duration", "t_start"),
}
