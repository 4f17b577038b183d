"""Passive INDI + WLS fault-tolerant controller of Beyer et al. (EuroGNC 2022), spec section 3.

One module per block of the paper's Figs. 3-5: :mod:`.filters` (3.0-3.1), :mod:`.position` (3.2),
:mod:`.lean` (3.3), :mod:`.reference` (3.4-3.5), :mod:`.attitude` (3.6-3.7), :mod:`.actuator` (3.8),
:mod:`.effectiveness` (3.9), :mod:`.allocation` (3.10), :mod:`.weighting` (3.11), :mod:`.params`
(Table 2) and :mod:`.controller` (the assembled CasADi step Function); :mod:`.lqr` is the failure-aware
relaxed-hover LQR (Mueller & D'Andrea 2014) with the same interface, :mod:`.lqr_schedule` its switching
at each rotor failure.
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
