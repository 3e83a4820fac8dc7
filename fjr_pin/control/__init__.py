"""Controllers: the nonlinear H∞ tracking controller and the baselines, all ``ctrl(t, x) -> u``."""

from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.control.baselines import (
    CompositeHinf,
    CompositePID,
    LinearHinf,
    MotorPD,
    TuningResult,
    tomei_margin,
    tune_gain_scale,
)
from fjr_pin.control.hinf import HinfTrackingController, design_cache_clear

__all__ = [
    "CompositeHinf",
    "CompositePID",
    "Controller",
    "HinfTrackingController",
    "LinearHinf",
    "MotorPD",
    "TrackingController",
    "TuningResult",
    "design_cache_clear",
    "tomei_margin",
    "tune_gain_scale",
]
