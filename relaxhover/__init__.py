"""relaxhover: relaxed-hover equilibria, linearizations, optimal benchmarks and passive INDI/CA
fault-tolerant control for multirotors that lose rotors (Beyer et al., EuroGNC 2022)."""

from .errors import InputError, SolverError
from .plant import GYRO_SIGNS, Plant, StateLayout
from .trim import HoverTrim, hover_trim
from .vehicle import Motor, Rotors, Vehicle, bundled_vehicles, load_vehicle

__all__ = [
    "InputError",
    "SolverError",
    "GYRO_SIGNS",
    "Plant",
    "StateLayout",
    "HoverTrim",
    "hover_trim",
    "Motor",
    "Rotors",
    "Vehicle",
    "bundled_vehicles",
    "load_vehicle",
]

__version__ = "0.1.0"
