"""Figures of the analysis package, one module per figure family (re-exports only).

Every plot function takes ``ax=`` (``axes=`` for several panels), draws into it and returns it; when it
is None a figure is created with ``matplotlib.pyplot.subplots``. Functions that write PNG files draw on a
figure of their own without pyplot (:func:`relaxhover.plotting.save_png`).
"""

from analysis.design.lqr_plots import plot_basin, plot_delays
from analysis.design.plots import plot_bode, plot_margin_sweep, plot_step
from analysis.report.plots import GYRO_RANGE_RAD_S, plot_delay_sweep, plot_gamma_sweep, plot_ocp_vs_passive
from analysis.spinup.plots import plot_basins, plot_family, plot_reachable
from analysis.stability.plots import plot_multipliers, plot_sweep
from analysis.survival.plots import (
    map_axes,
    map_groups,
    plot_montecarlo,
    plot_survival_map,
    plot_survival_maps,
    save_heatmaps,
)

__all__ = [
    "GYRO_RANGE_RAD_S",
    "map_axes",
    "map_groups",
    "plot_basin",
    "plot_basins",
    "plot_bode",
    "plot_delay_sweep",
    "plot_delays",
    "plot_family",
    "plot_gamma_sweep",
    "plot_margin_sweep",
    "plot_montecarlo",
    "plot_multipliers",
    "plot_ocp_vs_passive",
    "plot_reachable",
    "plot_step",
    "plot_survival_map",
    "plot_survival_maps",
    "plot_sweep",
    "save_heatmaps",
]
