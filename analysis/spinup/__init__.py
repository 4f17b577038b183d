"""The one-rotor spin-up from rest (physical gyro sign).

The steady-spin family with its fold and stability, the basins of its stable part, the yaw rate
reachable from rest, the basin of a quasi-static spin-up law, and the evidence section drawn from them
(docs/ocp-from-hover.md).

Modules
-------
basin_law
    Precession and polhode diagnostics, the basin of a quasi-static spin-up law.
basins
    Basins of the stable members of the steady-spin family.
evidence
    The evidence section (``relaxhover spinup-evidence``).
family
    The steady-spin family.
plots
    Figures.
reach
    The reachable yaw rate.
"""

from .basin_law import SpinupBasin, polhode_ratio, precession_frequency, quasi_static_speed, spinup_basin
from .basins import SpinBasins, spin_basins
from .evidence import evidence_section
from .family import FAMILY_TOL, RateSubsystem, SpinFamily, rate_subsystem, steady_spin_family
from .plots import plot_basins, plot_family, plot_reachable
from .reach import ReachableYaw, reachable_yaw

__all__ = [
    "FAMILY_TOL",
    "RateSubsystem",
    "ReachableYaw",
    "SpinBasins",
    "SpinFamily",
    "SpinupBasin",
    "evidence_section",
    "plot_basins",
    "plot_family",
    "plot_reachable",
    "polhode_ratio",
    "precession_frequency",
    "quasi_static_speed",
    "rate_subsystem",
    "reachable_yaw",
    "spin_basins",
    "spinup_basin",
    "steady_spin_family",
]
