"""Static hover trim of a healthy vehicle (all rotors working, no rotation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .plant import StateLayout, steady_duty
from .vehicle import Vehicle

__all__ = ["HoverTrim", "hover_trim"]


@dataclass(frozen=True, eq=False)
class HoverTrim:
    """Static hover: level attitude, zero rates and velocity, position at the NED origin.

    Attributes
    ----------
    state : (13+n,) ndarray
        Plant state (layout of :class:`relaxhover.plant.StateLayout`).
    duty : (n,) ndarray
        Steady duty cycles.
    rotor_speed : (n,) ndarray
        rad/s.
    thrust : (n,) ndarray
        N.
    """

    state: np.ndarray
    duty: np.ndarray
    rotor_speed: np.ndarray
    thrust: np.ndarray


def hover_trim(vehicle: Vehicle, failed=()) -> HoverTrim:
    """Compute the static hover with the smallest sum of squared thrusts that balances weight and moments.

    Solves ``sum T_i = m g``, ``sum r_i x (-T_i e_z) = 0`` and the yaw balance
    ``sum spin_i (d_i/k_i) T_i = 0`` over the working rotors (least-norm solution when
    under-determined; exact for a quadrotor).

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (mass, rotor geometry and coefficients, motor constants).
    failed : iterable of int, optional
        1-based motor numbers of rotors held at zero speed.

    Returns
    -------
    HoverTrim
        State, duty cycles, rotor speeds (rad/s) and thrusts (N) of the hover.

    Raises
    ------
    InputError
        The working rotors cannot balance the vehicle without rotation, or need
        negative thrust or a duty cycle outside the motor range.
    """
    r = vehicle.rotors
    n = r.count
    work = np.array([i for i in range(n) if i + 1 not in set(failed)], dtype=int)
    a = np.vstack(
        [
            np.ones(n),
            -r.position[:, 1],
            r.position[:, 0],
            -r.spin * r.drag_coefficient / r.thrust_coefficient,
        ]
    )[:, work]
    b = np.array([vehicle.mass * vehicle.gravity, 0.0, 0.0, 0.0])
    t_work, *_ = np.linalg.lstsq(a, b, rcond=None)
    if np.max(np.abs(a @ t_work - b)) > 1e-9 * b[0] or np.any(t_work <= 0):
        raise InputError(f"vehicle {vehicle.name}: no static hover with rotors {[int(i) + 1 for i in work]}")
    thrust = np.zeros(n)
    thrust[work] = t_work
    w = np.sqrt(thrust / r.thrust_coefficient)
    duty = steady_duty(vehicle, w)
    if np.any(duty[work] > vehicle.motor.duty_max) or np.any(duty[work] < vehicle.motor.duty_min):
        raise InputError(f"vehicle {vehicle.name}: hover duty {np.round(duty, 4).tolist()} outside the motor range")
    lay = StateLayout(n)
    x = np.zeros(lay.nx)
    x[lay.quaternion_bg] = [1.0, 0.0, 0.0, 0.0]
    x[lay.rotor_speed] = w
    return HoverTrim(state=x, duty=duty, rotor_speed=w, thrust=thrust)
