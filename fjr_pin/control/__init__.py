"""Controllers: the nonlinear H∞ tracking controller and the baselines, all ``ctrl(t, x) -> u``."""

from .base import Controller, TrackingController
from .hinf import HinfTrackingController, design_cache_clear

__all__ = ["Controller", "HinfTrackingController", "TrackingController", "design_cache_clear"]
