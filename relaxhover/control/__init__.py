"""Passive INDI + WLS fault-tolerant controller of Beyer et al. (EuroGNC 2022), docs/model.md §M14-§M24.

One module per block of the paper's Figs. 3-5: :mod:`.filters` (§M15), :mod:`.position` (§M16),
:mod:`.lean` (§M17), :mod:`.reference` (§M18), :mod:`.attitude` (§M19), :mod:`.actuator` (§M20),
:mod:`.effectiveness` (§M21), :mod:`.allocation` (§M22), :mod:`.weighting` (§M23), :mod:`.params`
(Table 2) and :mod:`.controller` (the assembled CasADi step Function); :mod:`.lqr` is the failure-aware
relaxed-hover LQR (Mueller & D'Andrea 2014) with the same interface, :mod:`.lqr_schedule` its switching
at each rotor failure. The controllers by name are :mod:`relaxhover.controllers`.
"""

from .allocation import wls_alloc_numpy, wls_alloc_sx, wls_function
from .controller import PassiveController
from .effectiveness import ControlEffectiveness, control_effectiveness
from .lqr import ErrorLimits, LqrController, LqrDesign, LqrWeights, OuterLoop, design_lqr
from .lqr_schedule import ScheduledLqrController
from .params import ControllerParams

__all__ = [
    "PassiveController",
    "LqrController",
    "ScheduledLqrController",
    "LqrDesign",
    "LqrWeights",
    "ErrorLimits",
    "OuterLoop",
    "design_lqr",
    "ControllerParams",
    "ControlEffectiveness",
    "control_effectiveness",
    "wls_alloc_numpy",
    "wls_alloc_sx",
    "wls_function",
]
