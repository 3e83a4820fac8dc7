"""Stage 7, seeing: meshcat scenes and matplotlib plots.

:mod:`~fjr_pin.viz.scene` draws the robot in meshcat; :mod:`~fjr_pin.viz.plots` writes figures.
"""

from fjr_pin.viz.plots import (
    curve_spread,
    plot_comparison,
    plot_effort,
    plot_effort_comparison,
    plot_estimation_error,
    plot_level_slice,
    plot_roa,
    plot_spring_twist,
    plot_tracking_error,
    plot_value,
    save_all_plots,
)
from fjr_pin.viz.scene import (
    LAYERS,
    VisualPart,
    animate,
    build_animation,
    close_servers,
    load_robot_geometry,
    offline_visualizer,
    save_html,
    serve,
)

__all__ = [
    "LAYERS",
    "VisualPart",
    "animate",
    "build_animation",
    "close_servers",
    "load_robot_geometry",
    "curve_spread",
    "offline_visualizer",
    "plot_comparison",
    "plot_effort",
    "plot_effort_comparison",
    "plot_estimation_error",
    "plot_level_slice",
    "plot_roa",
    "plot_spring_twist",
    "plot_tracking_error",
    "plot_value",
    "save_all_plots",
    "save_html",
    "serve",
]
