"""fjr_pin: flexible-joint robots from any URDF and nonlinear H∞ tracking control.

The pipeline, one module per stage::

    model (FlexibleJointRobot)  →  taylor / polynomials / systems (PolynomialSystem)
      →  riccati / hji (HinfProblem, solve_hji, HinfDesign)
      →  reference / feedforward (Sinusoid, InverseDynamics)  →  control, sim, viz, cli

Conventions (state layout, HJI signs, what "degree" means) are those of DESIGN.md.
"""

from .campaign import CampaignResult, map_samples, monte_carlo
from .control import HinfTrackingController
from .exceptions import (
    ConfigError,
    DegreeError,
    DesignMismatchError,
    DimensionError,
    FjrPinError,
    GammaError,
    MemoryBudgetError,
    ModelError,
    ParameterError,
    SimulationError,
    SolverError,
    StabilizabilityError,
    UnsupportedJointError,
    URDFNotFoundError,
)
from .feedforward import InverseDynamics
from .hji import HinfDesign, HinfProblem, optimal_gamma, solve_hji
from .model import FlexibleJointRobot
from .polynomials import Polynomial
from .reference import CallableReference, Constant, PointToPoint, Reference, Sinusoid
from .roa import RegionOfAttraction, region_of_attraction
from .robots import available_robots, load_robot
from .sim import SimulationResult, simulate, tracking_metrics
from .systems import PolynomialSystem

__version__ = "0.1.0"

__all__ = [
    "CallableReference",
    "CampaignResult",
    "ConfigError",
    "Constant",
    "DegreeError",
    "DesignMismatchError",
    "DimensionError",
    "FjrPinError",
    "FlexibleJointRobot",
    "GammaError",
    "HinfDesign",
    "HinfProblem",
    "HinfTrackingController",
    "InverseDynamics",
    "MemoryBudgetError",
    "ModelError",
    "ParameterError",
    "PointToPoint",
    "Polynomial",
    "PolynomialSystem",
    "Reference",
    "RegionOfAttraction",
    "SimulationError",
    "SimulationResult",
    "Sinusoid",
    "SolverError",
    "StabilizabilityError",
    "URDFNotFoundError",
    "UnsupportedJointError",
    "available_robots",
    "load_robot",
    "map_samples",
    "monte_carlo",
    "optimal_gamma",
    "region_of_attraction",
    "simulate",
    "solve_hji",
    "tracking_metrics",
]
