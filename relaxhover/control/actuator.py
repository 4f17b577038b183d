"""Motor model inside the controller and the synchronised u0 (docs/model.md §M20, paper Eq. 21, Fig. 3).

The model is a PT1 on the dimensionless duty command, ``x_ref,k+1 = x_ref,k + (Ts/T_mot)(u_k -
x_ref,k)``: the "estimated actuator state" used (undelayed) for G1 and the allocation box. u0 (``u_bar``)
is x_ref delayed by one sample and filtered by the same PT2 as the sensors, so it carries the same lag
as the filtered plant signals. Command: ``u_k = clip(Delta u_k + u_bar_k, u_min, u_max)``.
"""

from __future__ import annotations

from .filters import clip, pt2_step
from .params import ControllerParams

__all__ = ["u0_output", "duty_command", "actuator_update"]


def u0_output(st: dict):
    """u_bar_k: the y-state of the u0 PT2 filter (no feedthrough), dimensionless (n,)."""
    return st["u0_y"]


def duty_command(p: ControllerParams, du, u_bar):
    """Saturated duty command ``clip(du + u_bar, u_min, u_max)``, (n,).

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``u_min``, ``u_max``: duty limits).
    du : SX (n,)
        Allocation increment Delta u of step k (dimensionless duty), motor order.
    u_bar : SX (n,)
        Synchronised u0 of step k (:func:`u0_output`, dimensionless duty), motor order.

    Returns
    -------
    SX (n,)
        Duty command u_k in ``[u_min, u_max]``, motor order.
    """
    return clip(du + u_bar, p.u_min, p.u_max)


def actuator_update(p: ControllerParams, u_cmd, st: dict) -> dict:
    """Next states of the motor model, the one-sample delay and the u0 PT2 filter.

    Parameters
    ----------
    p : ControllerParams
        Controller parameters (``ts``, ``t_mot``, ``omega_sens``, ``zeta_sens``).
    u_cmd : SX (n,)
        Saturated duty command of step k (dimensionless), motor order.
    st : dict
        Controller states of step k: ``x_ref``, ``u0_delay``, ``u0_y`` (dimensionless duty) and ``u0_yd``
        (1/s), n entries each.

    Returns
    -------
    dict
        Next states (same keys). The u0 filter input at step k is the delay output ``x_ref,k-1``.
    """
    x_next = st["x_ref"] + (p.ts / p.t_mot) * (u_cmd - st["x_ref"])
    _, y_next, yd_next = pt2_step(st["u0_y"], st["u0_yd"], st["u0_delay"], p.omega_sens, p.zeta_sens, p.ts)
    return {"x_ref": x_next, "u0_delay": st["x_ref"], "u0_y": y_next, "u0_yd": yd_next}
