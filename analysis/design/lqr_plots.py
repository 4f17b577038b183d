"""Figures of the relaxed-hover LQR's basin (:class:`analysis.design.lqr_basin.LqrBasin`).

Rates in rad/s (FRD body frame), delays in s, altitude loss in m.
"""

from __future__ import annotations

import numpy as np

from relaxhover.plotting import axes_or_new

__all__ = ["plot_basin", "plot_delays"]


def plot_basin(result, ax=None):
    """Plot the fraction of the ``q0`` values that recover over the ``(r0, p0)`` grid, with the target's r.

    Parameters
    ----------
    result : analysis.design.lqr_basin.LqrBasin
        The basin: initial rates ``r0``, ``p0``, ``q0`` (rad/s) and ``recovered`` per grid point.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (a colour bar is added to its figure); a new 6 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Image over initial yaw rate r0 (x, rad/s) and roll rate p0 (y, rad/s); dashed: the relaxed
        hover's yaw rate.
    """
    ax = axes_or_new(ax, (6, 4))
    frac = np.mean(result.recovered, axis=2).T  # (np, nr)
    r, p = result.r0, result.p0
    dr = np.diff(r).min() if r.size > 1 else 1.0
    dp = np.diff(p).min() if p.size > 1 else 1.0
    im = ax.imshow(
        frac,
        origin="lower",
        aspect="auto",
        vmin=0,
        vmax=1,
        cmap="viridis",
        extent=(r[0] - dr / 2, r[-1] + dr / 2, p[0] - dp / 2, p[-1] + dp / 2),
    )
    ax.figure.colorbar(im, ax=ax, label=f"fraction of q0 in [{result.q0.min():g}, {result.q0.max():g}] recovered")
    ax.axvline(result.target_rates[2], color="C3", ls="--", lw=1.5, label="relaxed-hover r")
    ax.set_xlabel("initial yaw rate r0 [rad/s]")
    ax.set_ylabel("initial roll rate p0 [rad/s]")
    ax.set_title(f"LQR basin, failed {tuple(result.meta['failed'])}, {result.gyro_sign} sign")
    ax.legend(loc="upper right", fontsize=8)
    return ax


def plot_delays(result, ax=None):
    """Plot the altitude loss after the third failure against its delay; recovered (o) or lost (x).

    Two series: the LQR from the passive controller's double-failure state, and the LQR in every phase
    (when the basin has them).

    Parameters
    ----------
    result : analysis.design.lqr_basin.LqrBasin
        The basin with its delay sweep (``delays`` in s, altitude losses in m).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Altitude loss in m (log, floored at 1 mm) against the delay in s.
    """
    ax = axes_or_new(ax, (6, 4))
    d = result.delays
    series = [("from the passive double-failure state", result.delay_altitude_loss, result.delay_recovered, "C0")]
    if result.scheduled_recovered.size:
        series.append(("LQR in every phase", result.scheduled_altitude_loss, result.scheduled_recovered, "C2"))
    for label, loss, ok, col in series:
        shown = np.where(np.isfinite(loss), np.maximum(loss, 1e-3), np.nan)  # log axis: floor 1 mm
        ax.plot(d, shown, "-", color=col, lw=1, alpha=0.5)
        ax.plot(d[ok], shown[ok], "o", color=col, label=f"{label}: recovered")
        ax.plot(d[~ok], shown[~ok], "x", color=col, label=f"{label}: lost")
    ax.set_xlabel("third-failure delay d [s]")
    ax.set_yscale("log")
    ax.set_ylabel("altitude loss [m]")
    ax.set_title(f"LQR after the third failure, {result.gyro_sign} sign")
    ax.legend(fontsize=8)
    return ax
