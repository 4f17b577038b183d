"""Inner-loop reference models, reference delays, body transformation, upset logic, yaw about n.

docs/model.md §M18 (paper Eqs. 10-11, 14, Fig. 5). Frames: ``n_g`` NED lean vector (unit thrust
direction), ``n_b = M_f n_g`` the same vector in the filtered body frame (FRD); body rates rad/s.
"""

from __future__ import annotations

import math

import casadi as ca

from .filters import clip, pt1_step, pt2_step
from .params import ControllerParams

__all__ = [
    "lean_reference",
    "yaw_reference",
    "vertical_reference",
    "attitude_delay",
    "lean_to_body",
    "upset_modification",
    "quat_from_dcm",
    "quat_multiply",
    "yaw_about_thrust_axis",
    "wrap_2pi",
    "wrap_pi",
]

TWO_PI = 2.0 * math.pi


def lean_reference(p: ControllerParams, n_cmd, st: dict):
    """Lean-vector reference model: PT2(leanfreq, leandamp) on n_cmd (NED), docs/model.md §M18.

    Returns ``(n_ref, n_ref_dot, n_ref_ddot, next_states)`` with ``n_ref = y/||y||`` (the derivatives
    are not re-projected). States: ``lean_y``, ``lean_yd`` (3 each).

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``leanfreq`` rad/s, ``leandamp``, ``ts`` s, ``eps``).
    n_cmd : SX (3,)
        Lean command (unit thrust direction), NED.
    st : dict
        States of step k: ``lean_y`` (dimensionless) and ``lean_yd`` (1/s), NED, 3 each.

    Returns
    -------
    n_ref : SX (3,)
        Unit lean reference, NED.
    n_ref_dot, n_ref_ddot : SX (3,)
        Its first (1/s) and second (1/s^2) time derivative, NED.
    next_states : dict
        ``lean_y``, ``lean_yd`` at step k+1.
    """
    ydd, y_next, yd_next = pt2_step(st["lean_y"], st["lean_yd"], n_cmd, p.leanfreq, p.leandamp, p.ts)
    y = st["lean_y"]
    n_ref = y / ca.fmax(ca.norm_2(y), p.eps)
    return n_ref, st["lean_yd"], ydd, {"lean_y": y_next, "lean_yd": yd_next}


def yaw_reference(p: ControllerParams, yaw_stick, st: dict):
    """Yaw reference (docs/model.md §M18): r_cmd = yawratemax*stick, PT1(yawratetc) -> r_ref, psi_ref = sum Ts r_ref.

    Returns ``(r_ref, r_ref_dot, psi_ref, next_states)`` (rad/s, rad/s^2, rad). States ``r_ref``,
    ``psi_ref``.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``yawratemax`` rad/s, ``yawratetc`` s, ``ts`` s).
    yaw_stick : SX
        Yaw-rate stick ch3 in [-1, 1], dimensionless.
    st : dict
        States of step k: ``r_ref`` (rad/s) and ``psi_ref`` (rad), about the thrust axis.

    Returns
    -------
    r_ref : SX
        Yaw-rate reference, rad/s.
    r_ref_dot : SX
        Its derivative (PT1 derivative output), rad/s^2.
    psi_ref : SX
        Yaw reference about the thrust axis, rad (not wrapped).
    next_states : dict
        ``r_ref``, ``psi_ref`` at step k+1.
    """
    rd_ref, r_next = pt1_step(st["r_ref"], p.yawratemax * yaw_stick, p.yawratetc, p.ts)
    psi_next = st["psi_ref"] + p.ts * st["r_ref"]
    return st["r_ref"], rd_ref, st["psi_ref"], {"r_ref": r_next, "psi_ref": psi_next}


def vertical_reference(p: ControllerParams, nu_sz, st: dict):
    """Vertical-acceleration reference model PT2(vertfreq, vertdamp) on nu_s,z (NED, m/s^2), docs/model.md §M18.

    Returns ``(nu_z_ref, next_states)``; states ``vert_y``, ``vert_yd``.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``vertfreq`` rad/s, ``vertdamp``, ``ts`` s).
    nu_sz : SX
        Vertical component of the commanded acceleration nu_s, NED down, m/s^2.
    st : dict
        States of step k: ``vert_y`` (m/s^2) and ``vert_yd`` (m/s^3), NED down.

    Returns
    -------
    nu_z_ref : SX
        Vertical-acceleration reference, NED down, m/s^2.
    next_states : dict
        ``vert_y``, ``vert_yd`` at step k+1.
    """
    _, y_next, yd_next = pt2_step(st["vert_y"], st["vert_yd"], nu_sz, p.vertfreq, p.vertdamp, p.ts)
    return st["vert_y"], {"vert_y": y_next, "vert_yd": yd_next}


def attitude_delay(p: ControllerParams, n_ref, nd_ref, ndd_ref, st: dict):
    """Delay the lean reference: three PT2(2/T_att, 1) on n_ref, its first and second derivative (docs/model.md §M18).

    The group delay 2/omega = T_att = T_mot + 2/omega_sens matches the motor lag plus the sensor-filter
    lag. Returns ``(n_d, nd_d, ndd_d, next_states)``; states ``att_delay_y``, ``att_delay_yd`` (9 each,
    order [n; n_dot; n_ddot]).

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``t_att = t_mot + 2/omega_sens``, s; ``ts``, s).
    n_ref : SX (3,)
        Unit lean reference, NED.
    nd_ref, ndd_ref : SX (3,)
        Its first (1/s) and second (1/s^2) time derivative, NED.
    st : dict
        States of step k: ``att_delay_y`` and ``att_delay_yd`` (9 each).

    Returns
    -------
    n_d, nd_d, ndd_d : SX (3,)
        Delayed lean reference (dimensionless) and its derivatives (1/s, 1/s^2), NED.
    next_states : dict
        ``att_delay_y``, ``att_delay_yd`` at step k+1.
    """
    u = ca.vertcat(n_ref, nd_ref, ndd_ref)
    _, y_next, yd_next = pt2_step(st["att_delay_y"], st["att_delay_yd"], u, 2.0 / p.t_att, 1.0, p.ts)
    y = st["att_delay_y"]
    return y[0:3], y[3:6], y[6:9], {"att_delay_y": y_next, "att_delay_yd": yd_next}


def lean_to_body(n_g, nd_g, ndd_g, m_f, om_f, omd_f):
    """Lean vector and derivatives in the rotating body frame (paper Eq. 14, docs/model.md §M18).

    With ``M_dot = -[om x] M``: ``n_b = M n_g``, ``n_b' = -om x n_b + M n_g'``,
    ``n_b'' = -om' x n_b - om x n_b' + M_dot n_g' + M n_g''``.

    Parameters
    ----------
    n_g, nd_g, ndd_g : SX (3,)
        Lean vector (dimensionless) and its first (1/s) and second (1/s^2) time derivative, NED.
    m_f : SX (3, 3)
        Filtered M_bg (NED to body FRD, dimensionless).
    om_f, omd_f : SX (3,)
        Filtered body rates (rad/s) and their backward difference (rad/s^2), FRD.

    Returns
    -------
    n_b, nd_b, ndd_b : SX (3,)
        Lean vector (dimensionless) and its first (1/s) and second (1/s^2) derivative seen in the rotating
        body frame, FRD.
    """
    n_b = ca.mtimes(m_f, n_g)
    m_nd = ca.mtimes(m_f, nd_g)
    nd_b = -ca.cross(om_f, n_b) + m_nd
    ndd_b = -ca.cross(omd_f, n_b) - ca.cross(om_f, nd_b) - ca.cross(om_f, m_nd) + ca.mtimes(m_f, ndd_g)
    return n_b, nd_b, ndd_b


def upset_modification(n_b, nd_b, ndd_b, eps: float):
    """Upset case of paper Eq. (11) (docs/model.md §M18): if ``n_b,z > 0`` mirror the xy-parts.

    ``n_xy <- 2 n_xy/||n_xy|| - n_xy``, ``n'_xy <- -n'_xy``, ``n''_xy <- -n''_xy``; z unchanged.
    Returns ``(n_fl, nd_fl, ndd_fl, upset)`` with ``upset`` 1/0.

    Parameters
    ----------
    n_b, nd_b, ndd_b : SX (3,)
        Body lean vector (dimensionless) and its first (1/s) and second (1/s^2) derivative, FRD.
    eps : float
        Guard of the normalisation of ``n_xy``.

    Returns
    -------
    n_fl, nd_fl, ndd_fl : SX (3,)
        The modified vectors (same units, FRD).
    upset : SX
        1.0 if the upset branch is active (``n_b,z > 0``), else 0.0.
    """
    upset = n_b[2] > 0
    nxy = n_b[0:2]
    nhat = nxy / ca.fmax(ca.norm_2(nxy), eps)
    n_fl = ca.vertcat(ca.if_else(upset, 2 * nhat - nxy, nxy), n_b[2])
    nd_fl = ca.vertcat(ca.if_else(upset, -nd_b[0:2], nd_b[0:2]), nd_b[2])
    ndd_fl = ca.vertcat(ca.if_else(upset, -ndd_b[0:2], ndd_b[0:2]), ndd_b[2])
    return n_fl, nd_fl, ndd_fl, ca.if_else(upset, 1.0, 0.0)


def quat_from_dcm(m, eps: float):
    """Quaternion (scalar first, normalised) of a DCM M_bg, largest-component (Shepperd) method.

    Branch-free (``if_else``); works for a slightly non-orthonormal filtered M. The overall sign is
    fixed so that the largest component used for the division is positive (irrelevant downstream).

    Parameters
    ----------
    m : SX (3, 3)
        DCM M_bg (NED to body FRD, dimensionless), possibly slightly non-orthonormal.
    eps : float
        Guard of the square roots and of the final normalisation.

    Returns
    -------
    SX (4,)
        Unit quaternion ``q_bg = [q0, q1, q2, q3]``, scalar first.
    """
    tr = m[0, 0] + m[1, 1] + m[2, 2]

    def root(x):
        return 0.5 * ca.sqrt(ca.fmax(x, eps))

    a = root(1 + tr)
    q_a = ca.vertcat(a, (m[1, 2] - m[2, 1]) / (4 * a), (m[2, 0] - m[0, 2]) / (4 * a), (m[0, 1] - m[1, 0]) / (4 * a))
    b = root(1 + 2 * m[0, 0] - tr)
    q_b = ca.vertcat((m[1, 2] - m[2, 1]) / (4 * b), b, (m[0, 1] + m[1, 0]) / (4 * b), (m[0, 2] + m[2, 0]) / (4 * b))
    c = root(1 + 2 * m[1, 1] - tr)
    q_c = ca.vertcat((m[2, 0] - m[0, 2]) / (4 * c), (m[0, 1] + m[1, 0]) / (4 * c), c, (m[1, 2] + m[2, 1]) / (4 * c))
    d = root(1 + 2 * m[2, 2] - tr)
    q_d = ca.vertcat((m[0, 1] - m[1, 0]) / (4 * d), (m[0, 2] + m[2, 0]) / (4 * d), (m[1, 2] + m[2, 1]) / (4 * d), d)
    # argmax over [tr, m00, m11, m22], first index on ties
    q = ca.if_else(
        ca.logic_and(tr >= m[0, 0], ca.logic_and(tr >= m[1, 1], tr >= m[2, 2])),
        q_a,
        ca.if_else(
            ca.logic_and(m[0, 0] >= m[1, 1], m[0, 0] >= m[2, 2]),
            q_b,
            ca.if_else(m[1, 1] >= m[2, 2], q_c, q_d),
        ),
    )
    return q / ca.fmax(ca.norm_2(q), eps)


def quat_multiply(q, r):
    """Hamilton product ``q (x) r`` (scalar first); ``M_bg(q (x) r) = M_bg(r) M_bg(q)`` (docs/model.md §M1).

    Parameters
    ----------
    q, r : SX (4,)
        Quaternions, scalar first (dimensionless).

    Returns
    -------
    SX (4,)
        The product ``q (x) r``, scalar first.
    """
    q0, qv = q[0], q[1:4]
    r0, rv = r[0], r[1:4]
    return ca.vertcat(q0 * r0 - ca.dot(qv, rv), q0 * rv + r0 * qv + ca.cross(qv, rv))


def yaw_about_thrust_axis(m_f, eps: float):
    """Yaw angle psi_meas in [0, 2 pi) about the thrust axis (``quatReduced``, docs/model.md §M18).

    Tilt ``phi = acos(clip(M33))``, direction ``delta = atan2(s sqrt(max(0, sin^2 phi - M31^2)), -M31)``
    with ``s = -1`` if ``M32 >= 0`` else ``+1``; ``q_red = [cos(phi/2), sin(delta) sin(phi/2),
    -cos(delta) sin(phi/2), 0]``; ``q_yaw = q_red^-1 (x) q`` is a rotation about body z such that
    ``M_bg = M(q_yaw) M(q_red)``; ``psi = 2 acos(q_yaw0)`` if ``q_yaw3 >= 0`` else ``2 acos(-q_yaw0)``.

    Parameters
    ----------
    m_f : SX (3, 3)
        Filtered M_bg (NED to body FRD, dimensionless).
    eps : float
        Guard of the normalisations (:func:`quat_from_dcm`).

    Returns
    -------
    SX
        psi_meas, rad, in [0, 2 pi).
    """
    phi = ca.acos(clip(m_f[2, 2], -1.0, 1.0))
    s = ca.if_else(m_f[2, 1] >= 0, -1.0, 1.0)
    delta = ca.atan2(s * ca.sqrt(ca.fmax(0.0, ca.sin(phi) ** 2 - m_f[2, 0] ** 2)), -m_f[2, 0])
    sh = ca.sin(phi / 2)
    q_red_inv = ca.vertcat(ca.cos(phi / 2), -ca.sin(delta) * sh, ca.cos(delta) * sh, 0.0)
    q_yaw = quat_multiply(q_red_inv, quat_from_dcm(m_f, eps))
    q_yaw = q_yaw / ca.fmax(ca.norm_2(q_yaw), eps)
    q0 = clip(q_yaw[0], -1.0, 1.0)
    return ca.if_else(q_yaw[3] >= 0, 2 * ca.acos(q0), 2 * ca.acos(-q0))


def wrap_2pi(x):
    """Fold an angle into [0, 2 pi)."""
    return x - TWO_PI * ca.floor(x / TWO_PI)


def wrap_pi(x):
    """Fold an angle difference into [-pi, pi)."""
    return x - TWO_PI * ca.floor((x + math.pi) / TWO_PI)
