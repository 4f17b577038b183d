"""Floquet stability of the passive closed loop at the relaxed hover.

Modules
-------
closed_loop_model
    The one-step closed-loop map and its Jacobian.
floquet
    Monodromy and multipliers.
plots
    Multiplier figures.
relaxed_hover
    The analysis over damping and gyro sign (``analyse``).
"""

from .closed_loop_model import GAMMA_DEFAULT, ClosedLoopModel, yaw_rotation
from .floquet import FloquetResult, confirm_by_simulation, floquet, monodromy, refine_orbit
from .plots import plot_multipliers, plot_sweep
from .relaxed_hover import SWEEP_PARAMETERS, analyse, apply_parameter, sweep

__all__ = [
    "ClosedLoopModel",
    "FloquetResult",
    "GAMMA_DEFAULT",
    "SWEEP_PARAMETERS",
    "analyse",
    "apply_parameter",
    "confirm_by_simulation",
    "floquet",
    "monodromy",
    "plot_multipliers",
    "plot_sweep",
    "refine_orbit",
    "sweep",
    "yaw_rotation",
]
