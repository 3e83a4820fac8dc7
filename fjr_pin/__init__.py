"""fjr_pin: flexible-joint robots from any URDF and nonlinear H∞ tracking control.

The pipeline, one subpackage per stage (``ls fjr_pin/``)::

    robot/    FlexibleJointRobot (Spong model on Pinocchio), loaders, Taylor expansions,
              references, inverse-dynamics feedforward
      →  hinf/     Polynomial, PolynomialSystem, game Riccati, HinfProblem → solve_hji → HinfDesign
      →  control/  HinfTrackingController and the baselines (ctrl(t, x) -> u)
      →  sim/      simulate → SimulationResult, metrics, regions of attraction, campaigns
      →  viz/      meshcat scenes and matplotlib plots
      →  studies/  the paper's studies;  cli/  the ``fjr-pin`` command and experiment files

The top level holds the pipeline's nouns and verbs; everything else lives in its
subpackage (``fjr_pin.control.MotorPD``, ``fjr_pin.exceptions.GammaError``, ...).
Conventions (state layout, HJI signs, what "degree" means) are those of the user guide
(docs/guide/model.md, docs/guide/hji.md).
"""

from __future__ import annotations

from typing import Any

from fjr_pin import exceptions
from fjr_pin.control import HinfTrackingController, ObserverBased, input_weights, weights
from fjr_pin.exceptions import FjrPinError
from fjr_pin.hinf import (
    HinfDesign,
    HinfProblem,
    Polynomial,
    PolynomialSystem,
    optimal_gamma,
    solve_hji,
)
from fjr_pin.robot import (
    CallableReference,
    Constant,
    FlexibleJointRobot,
    InverseDynamics,
    PointToPoint,
    Reference,
    Sinusoid,
    Superposition,
    available_robots,
    load_robot,
)
from fjr_pin.sim import (
    CampaignResult,
    RegionOfAttraction,
    Sensors,
    SimulationOptions,
    SimulationResult,
    map_samples,
    monte_carlo,
    region_of_attraction,
    simulate,
    simulate_batch,
    tracking_metrics,
)

__version__ = "0.1.0"

__all__ = [
    "CallableReference",
    "CampaignResult",
    "Constant",
    "FjrPinError",
    "FlexibleJointRobot",
    "HinfDesign",
    "HinfProblem",
    "HinfTrackingController",
    "InverseDynamics",
    "ObserverBased",
    "PointToPoint",
    "Polynomial",
    "PolynomialSystem",
    "Reference",
    "RegionOfAttraction",
    "Sensors",
    "SimulationOptions",
    "SimulationResult",
    "Sinusoid",
    "Superposition",
    "available_robots",
    "input_weights",
    "load_robot",
    "map_samples",
    "monte_carlo",
    "optimal_gamma",
    "region_of_attraction",
    "simulate",
    "simulate_batch",
    "solve_hji",
    "tracking_metrics",
    "weights",
]


def __getattr__(name: str) -> Any:
    """Keep the exception classes reachable as ``fp.GammaError`` etc.

    They live in :mod:`fjr_pin.exceptions`, outside the top-level list.
    """
    if name in exceptions.__all__:
        return getattr(exceptions, name)
    raise AttributeError(f"module 'fjr_pin' has no attribute {name!r}")
