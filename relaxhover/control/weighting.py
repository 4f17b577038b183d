"""Adaptive weight of the vertical pseudo-control, paper Eq. (28) (docs/model.md §M23, ``caWlsDeltaWz.m``).

W_v,44 = w_z + Delta W_z raises the priority of the vertical acceleration when the vehicle spins about
its thrust axis (after a failure), so that altitude is held at the cost of roll/pitch errors.
"""

from __future__ import annotations

import casadi as ca

from .params import ControllerParams

__all__ = ["delta_w_z"]


def delta_w_z(p: ControllerParams, om_f, m_f):
    """Delta W_z of paper Eq. (28), s^2/m.

    ``n_g = M_f^T [0, 0, -1]``, ``n_b = M_f n_g`` (~ [0, 0, -1], computed as coded),
    ``f = |n_b . om_f| / max(||om_f||, eps)`` (~ |r|/||om||), and, if ``n_g,z < 0`` (thrust has an
    upward component; else 0):
    ``Delta W_z = dwz_max/2 (1 + tanh(dwz_slope/r_range (f |r_f| - r_mid)))``.
    In hover (r = 0) this is 150 (1 + tanh(-3.063)) = 0.655, not 0 (docs/model.md §M23).

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``dwz_max``, ``dwz_slope``, ``r_range``, ``r_mid``, ``eps``).
    om_f : SX (3,)
        Filtered body rates, FRD, rad/s.
    m_f : SX (3, 3)
        Filtered M_bg (NED to body FRD, dimensionless).

    Returns
    -------
    SX
        Delta W_z, s^2/m.
    """
    n_g = ca.mtimes(m_f.T, ca.DM([0.0, 0.0, -1.0]))
    n_b = ca.mtimes(m_f, n_g)
    f = ca.fabs(ca.dot(n_b, om_f)) / ca.fmax(ca.norm_2(om_f), p.eps)
    w = 0.5 * p.dwz_max * (1.0 + ca.tanh(p.dwz_slope / p.r_range * (f * ca.fabs(om_f[2]) - p.r_mid)))
    return ca.if_else(n_g[2] < 0, w, 0.0)
