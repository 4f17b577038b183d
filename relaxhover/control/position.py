"""Outer loop: NDI position control with stick inputs (docs/model.md §M16, paper Eqs. 26-27).

Frames: all vectors NED (x North, y East, z Down), SI units. Sticks in [-1, 1]:
``[ch1 lateral, ch2 pitch, ch3 yaw rate, ch4 throttle]``; the forward command is ``-ch2``.
"""

from __future__ import annotations

import casadi as ca

from .filters import clip, pt1_step, pt2_step
from .params import ControllerParams

__all__ = ["velocity_command", "position_loop"]


def velocity_command(p: ControllerParams, sticks):
    """NED velocity command from the sticks (docs/model.md §M16), m/s.

    ``V_xy = [fwd, lat] * velxymax * sqrt(fwd^2 + lat^2)`` (quadratic stick shaping, fwd = -ch2,
    lat = ch1); ``V_z = interp(thr; [-1, 0, 1] -> [+veldmax, 0, -velumax])`` (NED: up is negative).

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``velxymax``, ``velumax``, ``veldmax``, m/s).
    sticks : SX (4,)
        Stick inputs ``[ch1 lateral, ch2 pitch, ch3 yaw rate, ch4 throttle]``, dimensionless, already
        clipped to [-1, 1].

    Returns
    -------
    SX (3,)
        Velocity command, NED, m/s.
    """
    lat, fwd, thr = sticks[0], -sticks[1], sticks[3]
    mag = p.velxymax * ca.sqrt(fwd**2 + lat**2)
    vz = ca.if_else(thr < 0, -p.veldmax * thr, -p.velumax * thr)
    return ca.vertcat(fwd * mag, lat * mag, vz)


def position_loop(p: ControllerParams, sticks, s_f, v_f, sdd_f, st: dict):
    """Commanded NED acceleration nu_s of the position loop, paper Eqs. (26)-(27), docs/model.md §M16.

    Velocity reference (PT1, T = veltc, slope limits), position reference (forward-Euler integral of
    V_ref), inner-loop reference delay (PT2, omega = 2/T_inner, zeta = 1) on [s_ref; V_ref; a_ref],
    errors delayed-reference minus filtered measurement, ``nu_c = clip(k_s e_s + k_v e_v + k_a e_a,
    +-acccntrlmax)`` with ``e_s`` clipped to ``+-eposmax``, and ``nu_s = a_ref + nu_c``.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (position-loop gains and limits, docs/model.md §M16).
    sticks : SX (4,)
        Stick inputs clipped to [-1, 1], dimensionless.
    s_f, v_f, sdd_f : SX (3,)
        Filtered NED position (m), velocity (m/s) and acceleration (m/s^2, backward difference of v_f).
    st : dict
        States of step k: ``v_ref`` (3, NED, m/s), ``s_ref`` (3, NED, m), ``pos_delay_y`` and
        ``pos_delay_yd`` (9 each: delayed ``[s_ref; v_ref; a_ref]`` in m, m/s, m/s^2 and their derivatives).

    Returns
    -------
    nu_s : SX (3,)
        Commanded acceleration, NED, m/s^2.
    nxt : dict
        Next states (same keys as ``st``).
    diag : dict
        ``s_ref_delayed``: the delayed position reference (SX (3,), NED, m).
    """
    v_cmd = velocity_command(p, sticks)
    lo = ca.DM([-p.accxymax, -p.accxymax, -p.accumax])
    hi = ca.DM([p.accxymax, p.accxymax, p.accdmax])
    a_ref, v_ref_next = pt1_step(st["v_ref"], v_cmd, p.veltc, p.ts, lo, hi)
    s_ref_next = st["s_ref"] + p.ts * st["v_ref"]
    ref = ca.vertcat(st["s_ref"], st["v_ref"], a_ref)
    _, dly_next, dlyd_next = pt2_step(st["pos_delay_y"], st["pos_delay_yd"], ref, 2.0 / p.t_inner, 1.0, p.ts)
    dly = st["pos_delay_y"]
    e_s = clip(dly[0:3] - s_f, -p.eposmax, p.eposmax)
    e_v = dly[3:6] - v_f
    e_a = dly[6:9] - sdd_f
    nu_c = clip(p.k_s * e_s + p.k_v * e_v + p.k_a * e_a, -p.acccntrlmax, p.acccntrlmax)
    nu_s = a_ref + nu_c
    nxt = {"v_ref": v_ref_next, "s_ref": s_ref_next, "pos_delay_y": dly_next, "pos_delay_yd": dlyd_next}
    return nu_s, nxt, {"s_ref_delayed": dly[0:3]}
