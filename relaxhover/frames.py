"""Attitude conventions (docs/model.md §M1), usable with CasADi SX/MX and with NumPy.

``q_bg = [q0, q1, q2, q3]`` (scalar first, Hamilton product) and ``M_bg`` maps NED
g-frame coordinates to FRD body coordinates: ``v_b = M_bg @ v_g``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["dcm_from_quat", "quat_rate_matrix", "dcm_from_quat_np", "quat_from_dcm_np", "euler_321_dcm_np"]


def dcm_from_quat(q):
    """Passive DCM ``M_bg`` of a quaternion (normalised inside). CasADi SX/MX/DM."""
    q = q / ca.norm_2(q)
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 + q0 * q3), 2 * (q1 * q3 - q0 * q2)),
        ca.horzcat(2 * (q1 * q2 - q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 + q0 * q1)),
        ca.horzcat(2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0**2 - q1**2 - q2**2 + q3**2),
    )


def quat_rate_matrix(w):
    """Omega(w) with ``q_dot = 0.5 * Omega(w) @ q`` for body rates ``w = [p, q, r]`` (paper Eq. 3)."""
    p, q, r = w[0], w[1], w[2]
    return ca.vertcat(
        ca.horzcat(0, -p, -q, -r),
        ca.horzcat(p, 0, r, -q),
        ca.horzcat(q, -r, 0, p),
        ca.horzcat(r, q, -p, 0),
    )


def dcm_from_quat_np(q) -> np.ndarray:
    """NumPy version of :func:`dcm_from_quat`; ``q`` may have a leading batch axis."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    m = np.stack(
        [
            np.stack([q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 + q0 * q3), 2 * (q1 * q3 - q0 * q2)], -1),
            np.stack([2 * (q1 * q2 - q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 + q0 * q1)], -1),
            np.stack([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0**2 - q1**2 - q2**2 + q3**2], -1),
        ],
        -2,
    )
    return m


def quat_from_dcm_np(m) -> np.ndarray:
    """Quaternion ``q_bg`` (scalar first, q0 >= 0) of a passive DCM ``M_bg`` (Shepperd's method)."""
    m = np.asarray(m, dtype=float)
    tr = np.trace(m)
    cand = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    i = int(np.argmax(cand))
    if i == 0:
        q0 = 0.5 * np.sqrt(1 + tr)
        q = [q0, (m[1, 2] - m[2, 1]) / (4 * q0), (m[2, 0] - m[0, 2]) / (4 * q0), (m[0, 1] - m[1, 0]) / (4 * q0)]
    elif i == 1:
        q1 = 0.5 * np.sqrt(1 + 2 * m[0, 0] - tr)
        q = [(m[1, 2] - m[2, 1]) / (4 * q1), q1, (m[0, 1] + m[1, 0]) / (4 * q1), (m[0, 2] + m[2, 0]) / (4 * q1)]
    elif i == 2:
        q2 = 0.5 * np.sqrt(1 + 2 * m[1, 1] - tr)
        q = [(m[2, 0] - m[0, 2]) / (4 * q2), (m[0, 1] + m[1, 0]) / (4 * q2), q2, (m[1, 2] + m[2, 1]) / (4 * q2)]
    else:
        q3 = 0.5 * np.sqrt(1 + 2 * m[2, 2] - tr)
        q = [(m[0, 1] - m[1, 0]) / (4 * q3), (m[0, 2] + m[2, 0]) / (4 * q3), (m[1, 2] + m[2, 1]) / (4 * q3), q3]
    q = np.array(q)
    if q[0] < 0:
        q = -q
    return q / np.linalg.norm(q)


def euler_321_dcm_np(phi, theta, psi) -> np.ndarray:
    """Passive DCM ``M_bg = R_x(phi) R_y(theta) R_z(psi)`` of Euler 3-2-1 angles (rad).

    Parameters
    ----------
    phi : float
        Roll angle about the body x axis, rad.
    theta : float
        Pitch angle about the intermediate y axis, rad.
    psi : float
        Yaw (heading) angle about the NED z axis, rad.

    Returns
    -------
    (3, 3) ndarray
        ``M_bg``, maps NED world coordinates to FRD body coordinates (``v_b = M_bg v_g``).
    """
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(phi), s(phi)], [0, -s(phi), c(phi)]])
    ry = np.array([[c(theta), 0, -s(theta)], [0, 1, 0], [s(theta), 0, c(theta)]])
    rz = np.array([[c(psi), s(psi), 0], [-s(psi), c(psi), 0], [0, 0, 1]])
    return rx @ ry @ rz
