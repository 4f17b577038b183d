"""Discrete filters of the controller: forward-Euler PT2/PT1 and the discrete derivative (docs/model.md §M14-§M15).

All discrete integrators are forward Euler (Simulink Discrete-Time Integrator default): the output at
step k is the state x_k, then ``x_{k+1} = x_k + Ts * input_k``. Hence the ``y`` (and ``y_dot``)
outputs have no direct feedthrough; ``y_ddot`` (PT2) or ``y_dot`` (PT1) depends on the current input.

The functions work element-wise on CasADi SX/MX column vectors (and on plain floats where noted).
:func:`pt2_transition` gives the 2x2 state-transition matrix used in the closed-form tests.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["clip", "pt2_step", "pt1_step", "discrete_derivative", "pt2_transition", "pt2_poles"]


def clip(x, lo, hi):
    """Element-wise saturation ``min(max(x, lo), hi)`` (CasADi).

    Parameters
    ----------
    x : SX, MX, DM or float
        Value to saturate, any unit.
    lo, hi : SX, MX, DM or float
        Lower and upper limit, unit of ``x`` (scalars or of the shape of ``x``).

    Returns
    -------
    SX, MX or DM
        The saturated value, shape of ``x``.
    """
    return ca.fmin(ca.fmax(x, lo), hi)


def pt2_step(y, yd, u, omega: float, zeta: float, ts: float):
    """One step of the forward-Euler PT2 ("PT2 discrete with saturation", no limits active).

    ``y_ddot_k = omega^2 (u_k - y_k - (2 zeta/omega) y_dot_k)``,
    ``y_{k+1} = y_k + Ts y_dot_k``, ``y_dot_{k+1} = y_dot_k + Ts y_ddot_k`` (docs/model.md §M14). The
    continuous counterpart is paper Eq. (15), H(s) = omega^2 / (s^2 + 2 zeta omega s + omega^2).

    Parameters
    ----------
    y, yd : SX, MX, DM or float
        States (output and its derivative) at step k, any unit [x] and [x]/s.
    u : SX, MX, DM or float
        Input at step k, unit [x].
    omega : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    ts : float
        Sample time, s.

    Returns
    -------
    ydd : SX, MX, DM or float
        Second-derivative output at step k, [x]/s^2 (depends on u_k).
    y_next, yd_next : SX, MX, DM or float
        States at step k+1, [x] and [x]/s.
    """
    ydd = omega**2 * (u - y) - 2.0 * zeta * omega * yd
    return ydd, y + ts * yd, yd + ts * ydd


def pt1_step(y, u, t_const: float, ts: float, yd_min=-np.inf, yd_max=np.inf):
    """One step of the forward-Euler PT1 with derivative limits ("PT1 discrete with saturations").

    ``y_dot_k = sat((u_k - y_k)/T, yd_min, yd_max)``, ``y_{k+1} = y_k + Ts y_dot_k``.

    Parameters
    ----------
    y : SX, MX or DM
        State (output) at step k, any unit [x].
    u : SX, MX or DM
        Input at step k, unit [x].
    t_const : float
        Time constant T, s.
    ts : float
        Sample time, s.
    yd_min, yd_max : float or vector
        Limits of the derivative output, [x]/s (default none).

    Returns
    -------
    yd : SX, MX or DM
        Derivative output at step k, [x]/s (depends on u_k).
    y_next : SX, MX or DM
        State at step k+1, [x].
    """
    yd = (u - y) / t_const
    if np.any(np.isfinite(np.asarray(yd_min, dtype=float))) or np.any(np.isfinite(np.asarray(yd_max, dtype=float))):
        yd = clip(yd, ca.DM(yd_min), ca.DM(yd_max))
    return yd, y + ts * yd


def discrete_derivative(x, x_prev, ts: float):
    """Backward difference ``(x_k - x_{k-1}) / Ts`` (Simulink Discrete Derivative, gain 1).

    Parameters
    ----------
    x : SX, MX, DM or float
        Signal at step k, any unit [x].
    x_prev : SX, MX, DM or float
        Signal at step k-1, [x].
    ts : float
        Sample time, s.

    Returns
    -------
    SX, MX, DM or float
        The derivative estimate, [x]/s.
    """
    return (x - x_prev) / ts


def pt2_transition(omega: float, zeta: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """State-space matrices of :func:`pt2_step`: ``[y, y_dot]_{k+1} = Phi [y, y_dot]_k + b u_k``.

    Parameters
    ----------
    omega : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    ts : float
        Sample time, s.

    Returns
    -------
    phi : (2, 2) ndarray
        ``[[1, Ts], [-omega^2 Ts, 1 - 2 zeta omega Ts]]``.
    b : (2,) ndarray
        ``[0, omega^2 Ts]``.
    """
    phi = np.array([[1.0, ts], [-(omega**2) * ts, 1.0 - 2.0 * zeta * omega * ts]])
    return phi, np.array([0.0, omega**2 * ts])


def pt2_poles(omega: float, zeta: float, ts: float) -> np.ndarray:
    """Eigenvalues of the forward-Euler PT2 transition matrix.

    For zeta = 1 there is a double pole at ``1 - omega Ts`` (sensor filter: 1 - 502.65*0.0025 =
    -0.2566, docs/model.md §M15: stable, DC gain 1, alternating impulse response).

    Parameters
    ----------
    omega : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    ts : float
        Sample time, s.

    Returns
    -------
    (2,) ndarray
        The two eigenvalues, dimensionless (a complex-conjugate pair for zeta < 1, real for zeta >= 1).
    """
    return np.linalg.eigvals(pt2_transition(omega, zeta, ts)[0])
