"""Relative perturbations of the plant parameters: names, aliases, validation and the scaled vehicle.

The uncertain plant (:class:`relaxhover.plant.ParametricPlant`) and the Monte Carlo of a sweep perturb the
true plant by relative factors (true value = nominal value times factor) while the controller keeps the
nominal vehicle.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .errors import InputError
from .vehicle import Vehicle

__all__ = ["PARAMETER_FACTORS", "PARAM_ALIASES", "resolve_param_scale", "scaled_vehicle"]

#: Relative factors of :class:`relaxhover.plant.ParametricPlant` (true plant = nominal value times factor).
PARAMETER_FACTORS = (
    "mass",
    "inertia_x",
    "inertia_y",
    "inertia_z",
    "thrust_coefficient",
    "drag_coefficient",
    "rotor_inertia",
    "torque_constant",
    "resistance",
    "battery_voltage",
)


#: Short names accepted in ``RunSpec.param_scale`` (``inertia`` scales all three axes).
PARAM_ALIASES = {
    "k": ("thrust_coefficient",),
    "d": ("drag_coefficient",),
    "inertia": ("inertia_x", "inertia_y", "inertia_z"),
    "J": ("rotor_inertia",),
    "kt": ("torque_constant",),
    "R": ("resistance",),
    "vbat": ("battery_voltage",),
}


def resolve_param_scale(scale) -> dict:
    """Resolve ``{"mass": 1.05, "inertia": 0.9}`` to factors by :data:`PARAMETER_FACTORS` name.

    Aliases (:data:`PARAM_ALIASES`) are expanded; factors of a name given twice multiply.
    """
    out: dict = {}
    items = scale.items() if isinstance(scale, Mapping) else tuple(scale or ())
    for name, value in items:
        names = PARAM_ALIASES.get(name, (name,))
        for n in names:
            if n not in PARAMETER_FACTORS:
                allowed = ", ".join([*PARAM_ALIASES, *PARAMETER_FACTORS])
                raise InputError(f"unknown plant parameter {name!r} (one of {allowed})")
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise InputError(f"plant parameter {name}: expected a number, got {value!r}") from None
            if not np.isfinite(v) or v <= 0:
                raise InputError(f"plant parameter {name}: factor must be a finite number > 0, got {value!r}")
            out[n] = out.get(n, 1.0) * v
    return out


def scaled_vehicle(vehicle: Vehicle, factors=None, damping=None) -> Vehicle:
    """Numeric vehicle with the relative factors of :data:`PARAMETER_FACTORS` applied.

    Parameters
    ----------
    vehicle : Vehicle
        Nominal vehicle (not modified).
    factors : mapping name -> float, optional
        Relative factors (> 0); missing names are 1. The inertia tensor becomes ``D I D`` with
        ``D = diag(sqrt(f_x), sqrt(f_y), sqrt(f_z))`` (diagonal entries scale by ``f_i``; the tensor stays
        symmetric positive definite).
    damping : float or 3 floats, optional
        Gamma, N m s/rad (replaces the vehicle's).

    Returns
    -------
    Vehicle
        A new vehicle with mass, inertia tensor, rotor coefficients and inertias and motor constants scaled.
    """
    import dataclasses

    f = {name: 1.0 for name in PARAMETER_FACTORS}
    for name, value in dict(factors or {}).items():
        if name not in f:
            raise InputError(f"unknown plant parameter {name!r} (one of {', '.join(PARAMETER_FACTORS)})")
        v = float(value)
        if not np.isfinite(v) or v <= 0:
            raise InputError(f"plant parameter factor {name} must be a finite number > 0, got {value!r}")
        f[name] = v
    if damping is not None:
        vehicle = vehicle.with_damping(damping)
    dsq = np.sqrt([f["inertia_x"], f["inertia_y"], f["inertia_z"]])
    r, m = vehicle.rotors, vehicle.motor

    def frozen(a):
        a = np.array(a, dtype=float)
        a.setflags(write=False)
        return a

    rotors = dataclasses.replace(
        r,
        thrust_coefficient=frozen(r.thrust_coefficient * f["thrust_coefficient"]),
        drag_coefficient=frozen(r.drag_coefficient * f["drag_coefficient"]),
        inertia=frozen(r.inertia * f["rotor_inertia"]),
        bell_inertia=frozen(r.bell_inertia * f["rotor_inertia"]),
    )
    motor = dataclasses.replace(
        m,
        torque_constant=m.torque_constant * f["torque_constant"],
        resistance=m.resistance * f["resistance"],
        battery_voltage=m.battery_voltage * f["battery_voltage"],
    )
    return dataclasses.replace(
        vehicle,
        mass=vehicle.mass * f["mass"],
        inertia=frozen(dsq[:, None] * vehicle.inertia * dsq[None, :]),
        rotors=rotors,
        motor=motor,
    )
