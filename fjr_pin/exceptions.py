"""The exception hierarchy of fjr_pin.

Every error raised on purpose by the library derives from :class:`FjrPinError`
*and* from the builtin that fits it, so ``except ValueError`` keeps working for
callers that do not know this library.  Messages name the parameter, the rule
that was broken, the offending value and the fix.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ArgumentError",
    "CampaignError",
    "CommandLineError",
    "ConfigError",
    "DegreeError",
    "DesignFileError",
    "DesignMismatchError",
    "DimensionError",
    "ExpressionError",
    "FjrPinError",
    "GammaError",
    "MemoryBudgetError",
    "ModelError",
    "NotFoundError",
    "ObservabilityError",
    "OutputError",
    "ParameterError",
    "ResultFolderError",
    "SamplingError",
    "SolverError",
    "StabilizabilityError",
    "TimeBudgetError",
    "URDFNotFoundError",
    "UnsupportedJointError",
    "UserCodeError",
]


class FjrPinError(Exception):
    """Base class of every error raised on purpose by fjr_pin."""


class ModelError(FjrPinError, ValueError):
    """A robot description (URDF, joint, parameter file) cannot be used."""


class NotFoundError(FjrPinError, FileNotFoundError):
    """A file the user named (design, experiment, campaign folder, result folder) does not exist."""


class URDFNotFoundError(NotFoundError):
    """A URDF (or robot name) does not exist."""


class ArgumentError(FjrPinError, TypeError):
    """An argument has the wrong type, or a keyword is unknown."""


class UnsupportedJointError(ModelError):
    """A joint type the flexible-joint model cannot represent (floating, planar, ...).

    Attributes
    ----------
    joint : str
        Name of the offending joint.
    joint_type : str
        Its type as written in the URDF / Pinocchio short name.
    """

    def __init__(self, message: str, *, joint: str, joint_type: str) -> None:
        super().__init__(message)
        self.joint = joint
        self.joint_type = joint_type


class ParameterError(FjrPinError, ValueError):
    """A physical or numerical parameter breaks its rule (sign, finiteness, length)."""


class DimensionError(FjrPinError, ValueError):
    """An array has the wrong shape."""


class DegreeError(FjrPinError, ValueError):
    """A requested polynomial degree is invalid for the object it is applied to."""


class GammaError(FjrPinError, ValueError):
    """The attenuation level γ is not admissible (γ ≤ γ* or not positive).

    Attributes
    ----------
    gamma : float
        The requested γ.
    gamma_star : float
        γ* of the linearisation (``nan`` if not computed).
    """

    def __init__(self, message: str, *, gamma: float, gamma_star: float) -> None:
        super().__init__(message)
        self.gamma = gamma
        self.gamma_star = gamma_star


class StabilizabilityError(FjrPinError, ValueError):
    """The linearisation has a mode that the control input cannot stabilise.

    Attributes
    ----------
    eigenvalue : complex
        The offending open-loop eigenvalue.
    """

    def __init__(self, message: str, *, eigenvalue: complex) -> None:
        super().__init__(message)
        self.eigenvalue = eigenvalue


class ObservabilityError(FjrPinError, ValueError):
    """A sensor set leaves part of the state unobservable (PBH test).

    No observer can reconstruct that part.

    Attributes
    ----------
    eigenvalue : complex
        The unobservable mode λ of the linearisation.
    states : tuple of str
        The states the mode lives in (largest components of the unobservable direction).
    """

    def __init__(self, message: str, *, eigenvalue: complex, states: tuple[str, ...]) -> None:
        super().__init__(message)
        self.eigenvalue = eigenvalue
        self.states = states


class SolverError(FjrPinError, ArithmeticError):
    """A numerical solve failed (Riccati without stabilising solution, singular degree).

    Attributes
    ----------
    degree : int | None
        The degree of the HJI expansion at which the failure happened.
    problem : Any
        The problem object that was being solved (for inspection).
    """

    def __init__(self, message: str, *, degree: int | None = None, problem: Any = None) -> None:
        super().__init__(message)
        self.degree = degree
        self.problem = problem


class MemoryBudgetError(FjrPinError, MemoryError):
    """A computation would need more memory than allowed; it was refused before allocating.

    Attributes
    ----------
    required_bytes : int
        The estimate.
    available_bytes : int
        The budget it was compared against.
    """

    def __init__(self, message: str, *, required_bytes: int, available_bytes: int) -> None:
        super().__init__(message)
        self.required_bytes = required_bytes
        self.available_bytes = available_bytes


class TimeBudgetError(FjrPinError, ValueError):
    """A computation would take longer than allowed; it was refused before it started.

    Attributes
    ----------
    estimated_seconds : float
        The O(1) estimate of its duration [s].
    limit_seconds : float
        The time budget it was compared against [s].
    """

    def __init__(self, message: str, *, estimated_seconds: float,
                 limit_seconds: float) -> None:
        super().__init__(message)
        self.estimated_seconds = estimated_seconds
        self.limit_seconds = limit_seconds


class DesignMismatchError(FjrPinError, ValueError):
    """A saved design does not belong to the robot or problem it is loaded against."""


class DesignFileError(DesignMismatchError):
    """A design file cannot be trusted.

    It is not a design, damaged, oversized, or inconsistent (shapes, degrees, non-finite
    numbers, γ ≤ γ*, a P that does not solve the Riccati equation).  Raised by the one
    validated load path, :func:`fjr_pin.designio.read_design`.

    Attributes
    ----------
    path : str
        The file.
    """

    def __init__(self, message: str, *, path: str = "") -> None:
        super().__init__(message)
        self.path = path


class ExpressionError(ParameterError):
    """A polynomial written as text is outside the restricted grammar or its limits.

    Attributes
    ----------
    text : str
        The text.
    column : int
        1-based column of the offending character (0 if the whole text is at fault).
    """

    def __init__(self, message: str, *, text: str, column: int) -> None:
        super().__init__(message)
        self.text = text
        self.column = column


class CampaignError(ParameterError):
    """A campaign folder cannot be used.

    It is locked by another campaign, holds samples of another campaign, or holds a
    damaged sample file.

    Attributes
    ----------
    out_dir : str
        The folder.
    """

    def __init__(self, message: str, *, out_dir: str = "") -> None:
        super().__init__(message)
        self.out_dir = out_dir


class ConfigError(FjrPinError, ValueError):
    """An experiment / parameter file has unknown keys or wrong types."""


class SamplingError(FjrPinError, ValueError):
    """A design is unstable when run at its control period (zero-order hold).

    Attributes
    ----------
    period : float
        The control period h [s].
    frequency : float
        Frequency [rad/s] of the offending closed-loop mode.
    spectral_radius : float
        Spectral radius of the discretised linear closed loop (≥ 1).
    """

    def __init__(
        self, message: str, *, period: float, frequency: float, spectral_radius: float
    ) -> None:
        super().__init__(message)
        self.period = period
        self.frequency = frequency
        self.spectral_radius = spectral_radius


class OutputError(FjrPinError, OSError):
    """A file or folder cannot be written (an ``OSError``).

    The disk is full, no permission, a read-only file system, or a folder where a file
    is expected.

    Attributes
    ----------
    path : str
        The file or folder that could not be written.
    """

    def __init__(self, message: str, *, path: str = "") -> None:
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class UserCodeError(FjrPinError, RuntimeError):
    """The user's own code (controller, disturbance or reference) raised inside a run.

    The original exception is this error's ``__cause__``.

    Attributes
    ----------
    where : str
        ``"controller"``, ``"disturbance"`` or ``"reference"`` (the controller's
        precomputation of x*, u* from its reference).
    t : float | None
        Simulated time [s] of the failing call (None if not at one time).
    x : numpy.ndarray | None
        The state (4n,) at that call, or at the last sample before it.
    result : SimulationResult | None
        The run up to the failure (None if it failed before the first step).
    """

    def __init__(self, message: str, *, where: str, t: float | None = None, x: Any = None,
                 result: Any = None) -> None:
        super().__init__(message)
        self.where = where
        self.t = t
        self.x = x
        self.result = result


class ResultFolderError(FjrPinError, ValueError):
    """A result folder is incomplete, damaged, or holds a symlink (see ``fjr_pin._io``)."""


class CommandLineError(FjrPinError, ValueError):
    """A command line of ``fjr-pin`` that cannot be parsed (unknown option, bad value)."""
