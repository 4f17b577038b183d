"""Control effectiveness G1, G2 of the inner INDI loop from the vehicle parameters (docs/model.md §M21).

Paper Eqs. (17)-(18). The authors' code uses two constant trim Jacobians (``ny_du_red``, ``ny_du_dt``)
and scales the first by the motor-model state::

    G2 = ny_du_dt / Ts
    G1 = ny_du_red @ diag(max(x_ref, u_min) / u_trim) + G2

relaxhover computes the two matrices from the vehicle (any vehicle file, any number of rotors) with
the analytic reconstruction of docs/model.md §M21, linearised at the healthy hover trim
(:func:`relaxhover.trim.hover_trim`: rotor speeds w_h, duties u_h):

* steady-state motor gain ``D_i = dw/du = (K_T V_bat / R) / (K_T^2/R + 2 d_i w_h,i)`` (rad/s), from
  paper Eq. (7) with w_dot = 0;
* ``dT/du = 2 k_i w_h,i D_i`` (N), ``dtau/du = 2 d_i w_h,i D_i`` (N m);
* ``ny_du_red[0:3, i] = P I^-1 [-y_i dT/du, x_i dT/du, a_i dtau/du]``, ``ny_du_red[3, i] = -dT/du / m``,
  with ``P = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]`` mapping [p', q', r'] to the pseudo-controls
  [-q', p', r'] and ``a_i = -spin_i`` (the authors' propDir: +1 = counter-clockwise seen from above);
* ``ny_du_dt[0:3, i] = I^-1 (a_i J_i D_i e_z)`` in **[p', q', r'] row order, not P-mapped** -- the
  row-order quirk of the authors' file, replicated as coded (docs/model.md §M21; G2 has ~27.6 in row
  nu_1 where a consistent ordering would put it in nu_2; both are tiny next to G1 ~ 1e3); row 4 = 0.

``u_trim`` (the scaling reference) is the steady duty of the same hover trim, so that G1 at
x_ref = u_trim equals ``ny_du_red + G2`` exactly and the ``u/u_trim`` scaling models dT/du ~ u
(T ~ w^2, w ~ u). The authors' file uses 0.2830 (their map-based propeller needs a little more torque
than d w_h^2, docs/model.md §M5); pass ``u_trim=0.2830`` to use that value. Units: rows nu_1..nu_3 in
1/s^2 per unit duty, row nu_4 in m/s^2 per unit duty; ny_du_dt in the same units times s.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..trim import hover_trim
from ..vehicle import Vehicle

__all__ = ["ControlEffectiveness", "control_effectiveness", "g1_g2", "PSEUDO_CONTROL_SELECTOR"]

PSEUDO_CONTROL_SELECTOR = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class ControlEffectiveness:
    """Trim Jacobians of the pseudo-controls w.r.t. the duty cycles (columns = motors, 0-based).

    Attributes
    ----------
    ny_du_red : (4, n) ndarray
        d nu / d u at the hover trim.
    ny_du_dt : (4, n) ndarray
        d nu / d u_dot (rotor-acceleration reaction), rows [p', q', r', 0] as coded.
    u_trim : (n,) ndarray
        Duty used to scale G1.
    rotor_speed : (n,) ndarray
        Hover rotor speeds w_h, rad/s.
    domega_du, dthrust_du, dtorque_du : (n,) ndarray
        D (rad/s), dT/du (N), dtau/du (N m) at the trim.
    """

    ny_du_red: np.ndarray
    ny_du_dt: np.ndarray
    u_trim: np.ndarray
    rotor_speed: np.ndarray
    domega_du: np.ndarray
    dthrust_du: np.ndarray
    dtorque_du: np.ndarray


def control_effectiveness(vehicle: Vehicle, u_trim=None) -> ControlEffectiveness:
    """Compute ``ny_du_red``, ``ny_du_dt`` and ``u_trim`` from the vehicle parameters (docs/model.md §M21).

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (mass, inertia, rotor geometry and coefficients, motor constants).
    u_trim : None, float or (n,) array, optional
        Scaling duty (dimensionless); default the steady duty of the vehicle's hover trim.

    Returns
    -------
    ControlEffectiveness
        The trim Jacobians, the scaling duty and the trim quantities (read-only arrays, columns in motor
        order).

    Raises
    ------
    InputError
        The vehicle has no static hover with all rotors (from :func:`relaxhover.trim.hover_trim`).
    """
    trim = hover_trim(vehicle)
    r, mot = vehicle.rotors, vehicle.motor
    n = r.count
    kt, res, vb = mot.torque_constant, mot.resistance, mot.battery_voltage
    w_h = trim.rotor_speed
    dw_du = (kt * vb / res) / (kt**2 / res + 2.0 * r.drag_coefficient * w_h)
    dT = 2.0 * r.thrust_coefficient * w_h * dw_du
    dtau = 2.0 * r.drag_coefficient * w_h * dw_du
    a = -r.spin
    inv_i = np.linalg.inv(vehicle.inertia)
    moments = np.vstack([-r.position[:, 1] * dT, r.position[:, 0] * dT, a * dtau])  # (3, n), N m per duty
    red = np.vstack([PSEUDO_CONTROL_SELECTOR @ inv_i @ moments, -dT / vehicle.mass])
    e_z_moment = np.vstack([np.zeros(n), np.zeros(n), a * r.inertia * dw_du])
    dt = np.vstack([inv_i @ e_z_moment, np.zeros(n)])  # row-order quirk: [p', q', r'] not P-mapped
    if u_trim is None:
        ut = trim.duty.copy()
    else:
        ut = np.broadcast_to(np.asarray(u_trim, dtype=float), (n,)).copy()
    for arr in (red, dt, ut, w_h, dw_du, dT, dtau):
        arr.setflags(write=False)
    return ControlEffectiveness(red, dt, ut, w_h, dw_du, dT, dtau)


def g1_g2(eff: ControlEffectiveness, x_ref, ts: float, u_min: float):
    """G1 and G2 of the allocation at the motor-model state x_ref (docs/model.md §M21, paper Eqs. 16-18).

    Parameters
    ----------
    eff : ControlEffectiveness
        Trim Jacobians of :func:`control_effectiveness`.
    x_ref : SX or DM (n,)
        Motor-model state (dimensionless duty), motor order.
    ts : float
        Sample time, s.
    u_min : float
        Lower duty limit used in ``max(x_ref, u_min)`` (dimensionless).

    Returns
    -------
    G1 : SX or DM (4, n)
        ``ny_du_red diag(max(x_ref, u_min)/u_trim) + G2``; rows nu_1..nu_3 in 1/s^2, nu_4 in m/s^2 per
        unit duty.
    G2 : DM (4, n)
        ``ny_du_dt / Ts``, same units.
    """
    g2 = ca.DM(eff.ny_du_dt) / ts
    scale = ca.fmax(x_ref, u_min) / ca.DM(eff.u_trim)
    g1 = ca.DM(eff.ny_du_red) * ca.repmat(scale.T, 4, 1) + g2
    return g1, g2
