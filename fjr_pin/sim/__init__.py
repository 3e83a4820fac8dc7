"""Stage 6, validation: closed-loop simulation, metrics, regions of attraction, campaigns."""

from fjr_pin.sim.batch import simulate_batch
from fjr_pin.sim.campaign import CampaignResult, map_samples, monte_carlo
from fjr_pin.sim.metrics import TrackingMetrics, tracking_metrics
from fjr_pin.sim.options import SimulationOptions
from fjr_pin.sim.result import STATUSES, SimulationResult
from fjr_pin.sim.roa import RegionOfAttraction, region_of_attraction
from fjr_pin.sim.sensors import Sensors
from fjr_pin.sim.simulate import simulate

__all__ = [
    "STATUSES",
    "CampaignResult",
    "RegionOfAttraction",
    "Sensors",
    "SimulationOptions",
    "SimulationResult",
    "TrackingMetrics",
    "map_samples",
    "monte_carlo",
    "region_of_attraction",
    "simulate",
    "simulate_batch",
    "tracking_metrics",
]
