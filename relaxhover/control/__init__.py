"""Passive INDI + WLS fault-tolerant controller of Beyer et al. (EuroGNC 2022), docs/model.md §M14-§M24.

One module per block of the paper's Figs. 3-5: :mod:`.filters` (§M15), :mod:`.position` (§M16),
:mod:`.lean` (§M17), :mod:`.reference` (§M18), :mod:`.attitude` (§M19), :mod:`.actuator` (§M20),
:mod:`.effectiveness` (§M21), :mod:`.allocation` (§M22), :mod:`.weighting` (§M23), :mod:`.params`
(Table 2) and :mod:`.controller` (the assembled CasADi step Function).
"""

from .allocation import wls_alloc_numpy, wls_alloc_sx, wls_function
from .controller import PassiveController
from .effectiveness import ControlEffectiveness, control_effectiveness
from .params import ControllerParams

__all__ = [
    "PassiveController",
    "ControllerParams",
    "ControlEffectiveness",
    "control_effectiveness",
    "wls_alloc_numpy",
    "wls_alloc_sx",
    "wls_function",
]
