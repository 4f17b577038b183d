"""Outer-loop INDI: commanded acceleration -> desired thrust (lean) direction (paper Eqs. 24-25, docs/model.md §M17).

The lean vector ``n`` is the thrust direction (``-z_b``) expressed in NED. ``M_f`` is the element-wise
filtered M_bg (not re-orthonormalised, docs/model.md §M15), so ``n_meas = M_f^T [0, 0, -1]``.
"""

from __future__ import annotations

import casadi as ca

from .filters import clip
from .params import ControllerParams

__all__ = ["measured_lean", "lean_command", "tilt_limit"]

E_UP_BODY = ca.DM([0.0, 0.0, -1.0])


def measured_lean(m_f):
    """Measured lean vector ``n = M_f^T [0, 0, -1]`` (NED), the thrust direction of the body."""
    return ca.mtimes(m_f.T, E_UP_BODY)


def tilt_limit(p: ControllerParams, n_des):
    """Clip the tilt of a unit NED lean vector to ``leanmax`` (docs/model.md §M17).

    ``phi = acos(clip(-n_z, -1, 1))``, ``delta = atan2(n_y, n_x)``, ``phi <- clip(phi, 0, leanmax)``,
    returns ``[sin(phi) cos(delta), sin(phi) sin(delta), -cos(phi)]``.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``leanmax``: tilt limit, rad).
    n_des : SX (3,)
        Desired lean vector (unit thrust direction), NED.

    Returns
    -------
    SX (3,)
        Unit lean vector in NED with tilt from the vertical at most ``leanmax``.
    """
    phi = ca.acos(clip(-n_des[2], -1.0, 1.0))
    delta = ca.atan2(n_des[1], n_des[0])
    phi = clip(phi, 0.0, p.leanmax)
    return ca.vertcat(ca.sin(phi) * ca.cos(delta), ca.sin(phi) * ca.sin(delta), -ca.cos(phi))


def lean_command(p: ControllerParams, nu_s, sdd_f, m_f):
    """Lean command n_cmd (NED, unit) from the commanded acceleration, paper Eqs. (24)-(25).

    ``Delta n = (nu_s - sdd_f) / ||sdd_f - [0, 0, g]||`` (denominator: measured specific force),
    ``n_des = (n_meas + Delta n) / ||n_meas + Delta n||``, then :func:`tilt_limit`.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``gravity``, ``leanmax``, ``eps``).
    nu_s : SX (3,)
        Commanded acceleration, NED, m/s^2.
    sdd_f : SX (3,)
        Filtered acceleration, NED, m/s^2.
    m_f : SX (3, 3)
        Filtered M_bg (NED to body FRD, dimensionless).

    Returns
    -------
    n_cmd : SX (3,)
        Unit lean command, NED.
    """
    specific_force = ca.fmax(ca.norm_2(sdd_f - ca.vertcat(0, 0, p.gravity)), p.eps)
    n_sum = measured_lean(m_f) + (nu_s - sdd_f) / specific_force
    n_des = n_sum / ca.fmax(ca.norm_2(n_sum), p.eps)
    return tilt_limit(p, n_des)
