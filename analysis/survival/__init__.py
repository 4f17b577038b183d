"""Survivability sweeps.

A grid of settings times a seeded Monte Carlo, run in batches on local worker
processes or a Dask cluster, with the survival probability, its Wilson interval and loss quantiles.

Modules
-------
controllers
    The controllers a sweep can fly.
executors
    Serial, process-pool and Dask executors.
plan
    Sweep plans: dimensions, grids and samples.
plots
    Survival maps and lines.
results
    Running a sweep and its files.
runs
    Batched runs of a plan's chunks.
stats
    Wilson intervals and quantiles.
"""

from .controllers import CONTROLLERS, controller_factory, passive_controller
from .executors import DaskExecutor, LostWorkersError, ProcessExecutor, SerialExecutor, make_executor, run_tasks
from .plan import (
    DIMENSIONS,
    SENSOR_DIMENSIONS,
    UNCERTAIN_PARAMETERS,
    Dimension,
    RunPoint,
    SweepPlan,
    base_failure_times,
    make_plan,
    parse_uncertainty,
    parse_vary,
    sample_factors,
    sample_seed,
    sensor_config,
)
from .plots import map_axes, map_groups, plot_montecarlo, plot_survival_map, plot_survival_maps, save_heatmaps
from .results import PARAM_COLUMNS, Progress, SweepResult, compute_summary, prepare_output, run_sweep
from .runs import ROW_METRICS, SweepContext, param_scale, run_chunk, run_specs
from .stats import QUANTILES, Z95, cell_statistics, loss_quantiles, lost_kind, wilson_interval

__all__ = [
    "CONTROLLERS",
    "DIMENSIONS",
    "DaskExecutor",
    "Dimension",
    "LostWorkersError",
    "PARAM_COLUMNS",
    "ProcessExecutor",
    "Progress",
    "QUANTILES",
    "ROW_METRICS",
    "RunPoint",
    "SENSOR_DIMENSIONS",
    "SerialExecutor",
    "SweepContext",
    "SweepPlan",
    "SweepResult",
    "UNCERTAIN_PARAMETERS",
    "Z95",
    "base_failure_times",
    "cell_statistics",
    "compute_summary",
    "controller_factory",
    "loss_quantiles",
    "lost_kind",
    "make_executor",
    "make_plan",
    "map_axes",
    "map_groups",
    "param_scale",
    "parse_uncertainty",
    "parse_vary",
    "passive_controller",
    "plot_montecarlo",
    "plot_survival_map",
    "plot_survival_maps",
    "prepare_output",
    "run_chunk",
    "run_specs",
    "run_sweep",
    "run_tasks",
    "sample_factors",
    "sample_seed",
    "save_heatmaps",
    "sensor_config",
    "wilson_interval",
]
