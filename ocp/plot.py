"""Figures of an :class:`~ocp.result.OcpResult`.

Plot functions take ``ax=`` (``axes=`` for the four-panel figure) and return it, creating a figure with
``matplotlib.pyplot.subplots`` when it is None; :func:`save_result` writes a PNG without pyplot (Agg).
Time is in s after the failure, altitude in m (up positive), rates in rad/s (FRD body frame).
"""

from __future__ import annotations

import numpy as np

from relaxhover.plotting import axes_or_new

from .result import OcpResult

__all__ = ["plot_altitude", "plot_rates", "plot_rotor_speeds", "plot_duty", "plot_result", "save_result"]


def plot_altitude(res: OcpResult, ax=None):
    """Plot the altitude change of the optimum and of its fine re-simulation.

    Parameters
    ----------
    res : OcpResult
        The optimum (time in s, NED position in m).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: ``-(z - z0)`` in m (up positive) against time in s; dotted: the max altitude loss.
    """
    ax = axes_or_new(ax)
    iz = res.layout.position_ned.start + 2
    ax.plot(res.t, -(res.state[:, iz] - res.state[0, iz]), label="optimum")
    if res.resim_state is not None:
        ax.plot(res.t, -(res.resim_state[:, iz] - res.resim_state[0, iz]), "--", label="re-simulation")
    ax.axhline(-res.max_altitude_loss, color="0.5", lw=0.8, ls=":")
    ax.set_ylabel("altitude change [m]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_rates(res: OcpResult, ax=None):
    """Plot the body rates p, q, r (FRD) of the optimum.

    Parameters
    ----------
    res : OcpResult
        The optimum (time in s, rates in rad/s).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (rates in rad/s against time in s).
    """
    ax = axes_or_new(ax)
    om = res.state[:, res.layout.omega_body]
    for i, n in enumerate("pqr"):
        ax.plot(res.t, om[:, i], label=n)
    ax.set_ylabel("body rates [rad/s]")
    ax.legend(loc="best", fontsize="small", ncol=3)
    return ax


def plot_rotor_speeds(res: OcpResult, ax=None):
    """Plot the rotor speeds of the optimum, motors numbered from 1.

    Parameters
    ----------
    res : OcpResult
        The optimum (time in s, rotor speeds in rad/s).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (rotor speed in rad/s against time in s).
    """
    ax = axes_or_new(ax)
    w = res.state[:, res.layout.rotor_speed]
    for i in range(w.shape[1]):
        ax.plot(res.t, w[:, i], label=f"motor {i + 1}")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(loc="best", fontsize="small", ncol=2)
    return ax


def plot_duty(res: OcpResult, ax=None):
    """Plot the duty cycle of the working rotor(s), zero-order hold on the control grid.

    Parameters
    ----------
    res : OcpResult
        The optimum (time in s, duty 0..1 per control interval).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (dimensionless duty against time in s).
    """
    ax = axes_or_new(ax)
    failed = set(res.meta.get("failed", []))
    for i in range(res.duty.shape[1]):
        if i + 1 in failed:
            continue
        ax.step(res.t, np.append(res.duty[:, i], res.duty[-1, i]), where="post", label=f"motor {i + 1}")
    ax.set_ylabel("duty [-]")
    ax.set_xlabel("time after failure [s]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_result(res: OcpResult, axes=None):
    """Plot four stacked panels: altitude, body rates, rotor speeds and duty, with a title.

    Parameters
    ----------
    res : OcpResult
        The optimum.
    axes : sequence of 4 matplotlib.axes.Axes, optional
        Axes to draw into (sharing the time axis); a new 8 x 10 in figure when None. The figure gets a
        tight layout.

    Returns
    -------
    sequence of matplotlib.axes.Axes
        The four axes (see :func:`plot_altitude`, :func:`plot_rates`, :func:`plot_rotor_speeds`,
        :func:`plot_duty` for the units).
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    plot_altitude(res, axes[0])
    plot_rates(res, axes[1])
    plot_rotor_speeds(res, axes[2])
    plot_duty(res, axes[3])
    m = res.meta
    axes[0].set_title(
        f"{m.get('vehicle', '')}: motors {m.get('failed', '')} fail at t = 0, {m.get('gyro_sign', '')} gyro; "
        f"max altitude loss {res.max_altitude_loss:.3f} m",
        fontsize="medium",
    )
    axes[0].figure.tight_layout()
    return axes


def save_result(res: OcpResult, path):
    """Draw :func:`plot_result` on a figure of its own and write it atomically as PNG (110 dpi).

    Parameters
    ----------
    res : OcpResult
        The optimum.
    path : str or Path
        Output PNG file.

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib.figure import Figure

    from relaxhover.plotting import save_png

    fig = Figure(figsize=(8, 10))
    plot_result(res, fig.subplots(4, 1, sharex=True))
    return save_png(fig, path, dpi=110)
