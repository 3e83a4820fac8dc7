"""The spring, motor and damping parameters of a flexible-joint robot, validated once.

:class:`RobotParameters` is the one place where K, J, D_m, D_l and gravity are checked
(loaders, :meth:`~fjr_pin.robot.model.FlexibleJointRobot.perturbed`, the CLI and the
TOML files all build one), and :func:`read_parameters_file` reads the TOML beside a URDF.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

from numpy.typing import ArrayLike

from fjr_pin._validation import (
    MOTOR_INERTIA_RANGE,
    STIFFNESS_RANGE,
    FloatArray,
    as_vector,
    did_you_mean,
    per_joint,
    readonly,
)
from fjr_pin.exceptions import ArgumentError, ConfigError, ParameterError

__all__ = [
    "DEFAULT_GRAVITY",
    "PARAMETER_KEYS",
    "ParameterOptions",
    "RobotParameters",
    "read_parameters_file",
]

#: Gravity acceleration in the base frame [m/s²] when none is given.
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)
#: Largest accepted |gravity| [m/s²] (about 100 g).
MAX_GRAVITY = 1.0e3

#: Keys accepted in the TOML parameter file beside a URDF.
PARAMETER_KEYS = (
    "stiffness",
    "motor_inertia",
    "motor_damping",
    "link_damping",
    "gravity",
    "joints",
)

_NUMERIC_KEYS = ("stiffness", "motor_inertia", "motor_damping", "link_damping", "gravity")


class ParameterOptions(TypedDict, total=False):
    """The optional parameters every constructor takes as keywords (:class:`RobotParameters`)."""

    motor_damping: ArrayLike
    link_damping: ArrayLike
    gravity: ArrayLike | None




@dataclass(frozen=True)
class RobotParameters:
    """K, J, D_m, D_l and gravity of an n-joint Spong model; arrays read-only.

    Attributes
    ----------
    stiffness : (n,) ndarray
        K [N·m/rad] (N/m for prismatic joints), > 0.
    motor_inertia : (n,) ndarray
        J [kg·m²] reflected to the link side of the gearbox, > 0.
    motor_damping, link_damping : (n,) ndarray
        D_m, D_l [N·m·s/rad], ≥ 0.
    gravity : (3,) ndarray
        Gravity acceleration in the base frame [m/s²].
    """

    stiffness: FloatArray
    motor_inertia: FloatArray
    motor_damping: FloatArray
    link_damping: FloatArray
    gravity: FloatArray

    @classmethod
    def resolve(
        cls,
        joint_names: Sequence[str],
        stiffness: ArrayLike,
        motor_inertia: ArrayLike,
        *,
        motor_damping: ArrayLike = 0.0,
        link_damping: ArrayLike = 0.0,
        gravity: ArrayLike | None = None,
    ) -> RobotParameters:
        """Validate scalars or per-joint arrays for ``joint_names`` (errors name the joint)."""
        names = list(joint_names)
        n = len(names)

        def joint(value: ArrayLike, key: str, unit: str, positive: bool = True,
                  bounds: tuple[float, float] | None = None) -> FloatArray:
            return readonly(
                per_joint(value, key, n, joint_names=names, positive=positive, unit=unit,
                          bounds=bounds)
            )

        g = as_vector(DEFAULT_GRAVITY if gravity is None else gravity, "gravity", 3)
        g_norm = math.hypot(*(float(v) for v in g))  # no overflow for huge entries
        if not g_norm <= MAX_GRAVITY:
            raise ParameterError(
                f"`gravity` = {[float(v) for v in g]} has |g| = {g_norm:.4g} m/s², more than "
                f"{MAX_GRAVITY:g} m/s² (about 100 g): no robot is modelled there, and the "
                "equilibria and torques would be meaningless; give the acceleration in m/s², "
                "e.g. (0, 0, -9.81)"
            )
        return cls(
            stiffness=joint(stiffness, "stiffness", "N·m/rad", bounds=STIFFNESS_RANGE),
            motor_inertia=joint(motor_inertia, "motor_inertia", "kg·m²",
                                bounds=MOTOR_INERTIA_RANGE),
            motor_damping=joint(motor_damping, "motor_damping", "N·m·s/rad", positive=False),
            link_damping=joint(link_damping, "link_damping", "N·m·s/rad", positive=False),
            gravity=readonly(g),
        )

    def replace(self, joint_names: Sequence[str], **changes: ArrayLike | None) -> RobotParameters:
        """A validated copy with the given fields replaced (``None``: keep)."""
        current = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - set(current))
        if unknown:
            raise ArgumentError(
                f"unexpected keyword argument(s) {unknown}; valid: {sorted(current)}"
            )
        merged = {k: (current[k] if v is None else v) for k, v in {**current, **changes}.items()}
        return RobotParameters.resolve(joint_names, **merged)


    def hash_into(self, h: hashlib._Hash) -> None:
        """Feed K, J, D_m, D_l and gravity (17 significant digits) into the hash ``h``."""
        for f in dataclasses.fields(self):
            arr = getattr(self, f.name)
            h.update(" ".join(f"{v:.17g}" for v in arr).encode() + b"\n")


def read_parameters_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a TOML parameter file (keys :data:`PARAMETER_KEYS`)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"parameter file '{p.name}' is not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"parameter file '{p.name}' is not UTF-8 text: {exc}") from exc
    for key in data:
        if key not in PARAMETER_KEYS:
            raise ConfigError(
                f"unknown key '{key}' in parameter file '{p.name}'."
                f"{did_you_mean(key, PARAMETER_KEYS)}"
                f" Valid keys: {', '.join(PARAMETER_KEYS)}."
            )
    for key in _NUMERIC_KEYS:
        if key in data:
            v = data[key]
            items = v if isinstance(v, list) else [v]
            if not all(isinstance(i, int | float) and not isinstance(i, bool) for i in items):
                raise ConfigError(
                    f"`{key}` in '{p.name}' must be a number or a list of numbers, got {v!r}."
                )
    if "joints" in data and not (
        isinstance(data["joints"], list) and all(isinstance(j, str) for j in data["joints"])
    ):
        raise ConfigError(
            f"`joints` in '{p.name}' must be a list of joint names, got {data['joints']!r}."
        )
    return data
