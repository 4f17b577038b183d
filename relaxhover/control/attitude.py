"""Inner-loop INDI pseudo-control increments: reduced attitude, yaw and vertical channel.

docs/model.md §M19, paper Eqs. (10), (13), (22)-(23). The pseudo-control vector is
``nu = [nu_1, nu_2, nu_3, nu_4]`` = [body-x component of the lean-vector second derivative (~ -q_dot),
body-y component (~ +p_dot), r_dot, body-z acceleration (FRD, positive down)], units 1/s^2 (nu_1..3)
and m/s^2 (nu_4).
"""

from __future__ import annotations

import casadi as ca

from .filters import clip
from .params import ControllerParams
from .reference import wrap_2pi, wrap_pi

__all__ = ["attitude_increment", "vertical_increment"]


def attitude_increment(p: ControllerParams, ndd_ff, n_fl, nd_fl, ndd_fl, psi_ref, psi_meas, r_ref, rd_ref, r_f, rd_f):
    """Attitude pseudo-control increment Delta nu_att (3), docs/model.md §M19, paper Eqs. (22)-(23).

    ``nu_xy = n''_b,xy(undelayed reference, feed-forward) + k_n e_n + k_nd e_n' + k_ndd e_n''`` with
    ``e_n = n_fl,xy`` etc. (the measured body lean vector is [0, 0, -1], so its xy-part is zero; the
    measured angular acceleration enters through the feed-forward term ``-om' x n_b``);
    ``nu_z = r'_ref + k_psi e_psi + k_r e_r + k_rd e_r'`` with ``e_psi = wrap_pi(wrap_2pi(psi_ref) -
    wrap_2pi(psi_meas))``, ``e_r = r_ref - r_f``, ``e_r' = r'_ref - r'_f``; then
    ``Delta nu_att = [nu_xy; nu_z] - [0; 0; r'_f]``.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (gains ``k_n``, ``k_nd``, ``k_ndd``, ``k_psi``, ``k_r``, ``k_rd``).
    ndd_ff : SX (3,)
        Second derivative of the undelayed reference lean vector in body axes (FRD), 1/s^2.
    n_fl, nd_fl, ndd_fl : SX (3,)
        Delayed, upset-modified body lean reference (dimensionless, unit vector) and its first (1/s) and
        second (1/s^2) derivatives, body axes (FRD).
    psi_ref, psi_meas : SX
        Yaw reference and measured yaw about the thrust axis, rad.
    r_ref, rd_ref : SX
        Yaw-rate reference (rad/s) and its derivative (rad/s^2).
    r_f, rd_f : SX
        Filtered yaw rate (rad/s, body z, FRD) and its backward difference (rad/s^2).

    Returns
    -------
    dnu_att : SX (3,)
        Attitude pseudo-control increment ``[Delta nu_1, Delta nu_2, Delta nu_3]``, 1/s^2.
    e_psi : SX
        Wrapped yaw error, rad.
    """
    nu_xy = ndd_ff[0:2] + p.k_n * n_fl[0:2] + p.k_nd * nd_fl[0:2] + p.k_ndd * ndd_fl[0:2]
    e_psi = wrap_pi(wrap_2pi(psi_ref) - wrap_2pi(psi_meas))
    nu_z = rd_ref + p.k_psi * e_psi + p.k_r * (r_ref - r_f) + p.k_rd * (rd_ref - rd_f)
    return ca.vertcat(nu_xy, nu_z - rd_f), e_psi


def vertical_increment(nu_z_ref, sdd_fz, n_fl_z, m33):
    """Vertical pseudo-control increment Delta nu_4 along body z (docs/model.md §M19), m/s^2.

    ``Delta nu_z,g = nu_z,ref - s''_f,z`` (NED, positive down), zero in the upset case
    ``n_fl,z >= 0``; mapped to the body axis by ``/cos(phi_m)`` with ``phi_m = acos(clip(M_f,33))``
    when ``cos(phi_m) > 0.1``, otherwise passed unchanged.

    Parameters
    ----------
    nu_z_ref : SX
        Vertical-acceleration reference (output of the reference model), NED down, m/s^2.
    sdd_fz : SX
        Filtered vertical acceleration (backward difference of the filtered velocity), NED down, m/s^2.
    n_fl_z : SX
        z component of the delayed, upset-modified body lean reference (FRD, dimensionless).
    m33 : SX
        Element (3, 3) of the filtered M_bg (dimensionless).

    Returns
    -------
    SX
        Delta nu_4, body-z acceleration increment (FRD, positive down), m/s^2.
    """
    dnu = ca.if_else(n_fl_z >= 0, 0.0, nu_z_ref - sdd_fz)
    cphi = ca.cos(ca.acos(clip(m33, -1.0, 1.0)))
    return ca.if_else(cphi > 0.1, dnu / ca.fmax(cphi, 0.1), dnu)
