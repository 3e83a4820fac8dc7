"""Controllers: the nonlinear H∞ tracking controller and the baselines, all ``ctrl(t, x) -> u``."""

from fjr_pin.control.base import Controller, TrackingController
from fjr_pin.control.baselines import (
    CompositeHinf,
    CompositePID,
    LinearHinf,
    MotorPD,
    tomei_margin,
)
from fjr_pin.control.hinf import HinfTrackingController, design_cache_clear
from fjr_pin.control.observers import (
    ExtendedKalmanFilter,
    HinfFilter,
    Observer,
    ObserverBased,
)
from fjr_pin.control.sp_composite import SPComposite
from fjr_pin.control.tuning import (
    BASELINE_SPACES,
    BaselineSpace,
    GainSearch,
    TuningResult,
    median_objective,
    tune_gain_scale,
    tune_gains,
)
from fjr_pin.control.weights import input_weights, weights

__all__ = [
    "BASELINE_SPACES",
    "BaselineSpace",
    "CompositeHinf",
    "CompositePID",
    "Controller",
    "ExtendedKalmanFilter",
    "GainSearch",
    "HinfFilter",
    "HinfTrackingController",
    "LinearHinf",
    "MotorPD",
    "Observer",
    "ObserverBased",
    "SPComposite",
    "TrackingController",
    "TuningResult",
    "design_cache_clear",
    "input_weights",
    "median_objective",
    "tomei_margin",
    "tune_gain_scale",
    "tune_gains",
    "weights",
]
