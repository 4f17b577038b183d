"""Controller design and its loops.

Feedback gains (LQR or pole placement) of the reference models, the
discrete inner loop's transfer functions and margins, and the basin of the failure-aware LQR.

Modules
-------
gains
    Gain design.
loop_model
    The discrete inner loop as transfer functions.
loops
    Loop margins and frequency responses.
lqr_basin
    The initial-spin basin of the failure-aware LQR.
lqr_plots
    Figures of the LQR basin and delays.
plots
    Bode, step and margin figures.
"""

from .gains import (
    CONTROLLER_OMEGA_SF,
    CONTROLLER_T_MOT,
    LEAN_TABLE2,
    POSITION_TABLE2,
    TABLE2_GAINS,
    YAW_TABLE2,
    ChainDesign,
    GainDesign,
    ReferenceModelDesign,
    chain_margins,
    chain_plant,
    characteristic_polynomial,
    closed_loop_poles,
    default_place_poles,
    derived_lag,
    design_gains,
    lqr_gains,
    motor_time_constants,
    place_gains,
)
from .loop_model import CHANNELS, LoopConfig, closed_loop, controller_model, loop_transfer, plant_model, step_output
from .loops import (
    LoopReport,
    bandwidth,
    feedback_poles,
    frequency_response,
    loop_report,
    margins_bisect,
    margins_control,
    margins_vs_lag,
    margins_vs_sensor_filter,
    with_discrete_margins,
)
from .lqr_basin import LqrBasin, lqr_basin, rollout, rollout_function
from .lqr_plots import plot_basin, plot_delays
from .plots import plot_bode, plot_margin_sweep, plot_step

__all__ = [
    "CHANNELS",
    "CONTROLLER_OMEGA_SF",
    "CONTROLLER_T_MOT",
    "ChainDesign",
    "GainDesign",
    "LEAN_TABLE2",
    "LoopConfig",
    "LoopReport",
    "LqrBasin",
    "POSITION_TABLE2",
    "ReferenceModelDesign",
    "TABLE2_GAINS",
    "YAW_TABLE2",
    "bandwidth",
    "chain_margins",
    "chain_plant",
    "characteristic_polynomial",
    "closed_loop",
    "closed_loop_poles",
    "controller_model",
    "default_place_poles",
    "derived_lag",
    "design_gains",
    "feedback_poles",
    "frequency_response",
    "loop_report",
    "loop_transfer",
    "lqr_basin",
    "lqr_gains",
    "margins_bisect",
    "margins_control",
    "margins_vs_lag",
    "margins_vs_sensor_filter",
    "motor_time_constants",
    "place_gains",
    "plant_model",
    "plot_basin",
    "plot_bode",
    "plot_delays",
    "plot_margin_sweep",
    "plot_step",
    "rollout",
    "rollout_function",
    "step_output",
    "with_discrete_margins",
]
