"""relaxhover: multirotors that lose rotors.

Relaxed-hover equilibria, linearizations, optimal benchmarks and the passive INDI + WLS fault-tolerant
controller of Beyer et al. (EuroGNC 2022), with CasADi models of the vehicle. Frames, equations and
modelling decisions: ``docs/model.md``.

Main API
--------
load_vehicle
    A bundled vehicle (``"minnie"``) or a TOML vehicle file -> :class:`Vehicle`.
solve_equilibrium
    Relaxed-hover equilibrium after a set of rotor failures -> :class:`Equilibrium`.
linearize
    Linearization about an equilibrium -> :class:`Linearization`.
simulate
    Closed-loop run of the passive controller with rotor failures -> :class:`SimulationResult`.

The name ``relaxhover.simulate`` (and ``relaxhover.linearize``) is the function; import other names of
those modules from the modules themselves, e.g. ``from relaxhover.simulate import build_run_function``.
"""

import os

# One BLAS thread unless the user asks for more (set before CasADi's bundled OpenBLAS loads): the KKT
# systems of the OCPs are too small for threads to pay (no faster, more CPU time; benchmarks/bench_ocp.py),
# and the report runs several solves side by side.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .equilibrium import Equilibrium, solve_equilibrium  # noqa: E402
from .errors import InputError, SolverError
from .linearize import Linearization, linearize
from .plant import GYRO_SIGNS, Plant, StateLayout
from .simulate import SimulationResult, simulate
from .trim import HoverTrim, hover_trim
from .vehicle import Motor, Rotors, Vehicle, bundled_vehicles, load_vehicle

__all__ = [
    "load_vehicle",
    "solve_equilibrium",
    "linearize",
    "simulate",
    "Vehicle",
    "Equilibrium",
    "Linearization",
    "SimulationResult",
    "InputError",
    "SolverError",
    "GYRO_SIGNS",
    "Plant",
    "StateLayout",
    "HoverTrim",
    "hover_trim",
    "Motor",
    "Rotors",
    "bundled_vehicles",
]

__version__ = "0.1.0"
