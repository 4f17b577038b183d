"""Figures of a closed-loop run (the four panels of the paper's Fig. 7) and the PNG writer of the package.

Plotting convention of relaxhover, ocp and analysis: every plot function takes ``ax=`` (``axes=`` for a
figure of several panels), draws into it and returns it; when it is None, a new figure is created with
``matplotlib.pyplot.subplots`` (the user's backend). Functions that write files never use pyplot: they
draw on a :class:`matplotlib.figure.Figure` of their own and write it with :func:`save_png` (Agg, no
display, no global figure state). Failure times are marked with dashed vertical lines labelled with
the 1-based motor numbers. Units: m, rad/s, dimensionless duty; positions in NED, rates in FRD.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .io import atomic_write_bytes

__all__ = [
    "axes_or_new",
    "plot_position",
    "plot_rates",
    "plot_motor_speeds",
    "plot_duty",
    "plot_ground_track",
    "mark_failures",
    "plot_fig7",
    "save_fig7",
    "png_bytes",
    "save_png",
]


def axes_or_new(ax=None, figsize=None):
    """Return ``ax``, or the axes of a new pyplot figure of ``figsize`` (inches) when ``ax`` is None.

    The one place where the plot functions of relaxhover, ocp and analysis create a figure for a caller that
    passed no axes; writers of files draw on a ``matplotlib.figure.Figure`` of their own instead.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; None creates a new pyplot figure.
    figsize : (float, float), optional
        Width and height of the new figure, inches (matplotlib's default when None).

    Returns
    -------
    matplotlib.axes.Axes
        ``ax`` or the new axes.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=figsize)
    return ax


def png_bytes(fig, *, dpi: float = 110, tight: bool = False) -> bytes:
    """Render a figure as PNG bytes (Agg) and release it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A figure of pyplot (closed afterwards) or a plain ``Figure`` (no backend needed).
    dpi : float
        Resolution, dots per inch.
    tight : bool
        Crop to the drawn content (``bbox_inches="tight"``).

    Returns
    -------
    bytes
        The PNG file.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    if fig.canvas.manager is not None:  # a pyplot figure: drop it from pyplot's registry
        import matplotlib.pyplot as plt

        plt.close(fig)
    return buf.getvalue()


def save_png(fig, path, *, dpi: float = 110, tight: bool = False) -> Path:
    """Write a figure as a PNG file atomically (temporary file, then rename); see :func:`png_bytes`.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (a pyplot figure is closed afterwards).
    path : str or Path
        Output file; its folder is created.
    dpi : float
        Resolution, dots per inch.
    tight : bool
        Crop to the drawn content.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, png_bytes(fig, dpi=dpi, tight=tight))


def mark_failures(ax, result):
    """Draw dashed vertical lines at the failure times of a run, labelled with the failed motors.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose x axis is time, s.
    result : relaxhover.simulate.SimulationResult
        The run; failure times and 1-based motors from ``meta["failures"]``.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax``.
    """
    by_time: dict[float, list[int]] = {}
    for f in result.meta.get("failures", []):
        by_time.setdefault(float(f["time"]), []).append(int(f["motor"]))
    for t, motors in sorted(by_time.items()):
        if t > result.t[-1]:
            continue
        ax.axvline(t, color="0.4", ls="--", lw=0.8)
        label = "fail " + ",".join(str(m) for m in sorted(motors))
        ax.text(t, 1.0, label, transform=ax.get_xaxis_transform(), fontsize=7, ha="left", va="bottom")
    return ax


def plot_position(result, ax=None):
    """Plot the NED position x, y, z versus time (paper Fig. 7a).

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run: time ``t`` in s, ``position_ned`` in m.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (time in s, position in m).
    """
    ax = axes_or_new(ax)
    for i, name in enumerate(("x (North)", "y (East)", "z (Down)")):
        ax.plot(result.t, result.position_ned[:, i], label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position NED [m]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_rates(result, ax=None):
    """Plot the body rates p, q, r (FRD) versus time (paper Fig. 7b).

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run: time in s, ``omega_body`` in rad/s.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (time in s, rates in rad/s).
    """
    ax = axes_or_new(ax)
    for i, name in enumerate("pqr"):
        ax.plot(result.t, result.omega_body[:, i], label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("body rates [rad/s]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_motor_speeds(result, ax=None):
    """Plot the rotor speeds versus time (paper Fig. 7c), motors numbered from 1.

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run: time in s, ``motor_speed`` in rad/s.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (time in s, rotor speed in rad/s).
    """
    ax = axes_or_new(ax)
    for i in range(result.motor_speed.shape[1]):
        ax.plot(result.t, result.motor_speed[:, i], label=f"motor {i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_duty(result, ax=None):
    """Plot the commanded duty cycles versus time (paper Fig. 7d).

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run: time in s, ``duty_command`` (controller output before the failure factor, 0..1).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (time in s, dimensionless duty).
    """
    ax = axes_or_new(ax)
    for i in range(result.duty_command.shape[1]):
        ax.plot(result.t, result.duty_command[:, i], label=f"u{i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("duty command [-]")
    ax.set_ylim(-0.02, 1.05)
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_ground_track(result, ax=None):
    """Plot North versus East of the position, equal axes (the square of the paper's Fig. 9).

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run: ``position_ned`` in m.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (East in m on x, North in m on y).
    """
    ax = axes_or_new(ax)
    ax.plot(result.position_ned[:, 1], result.position_ned[:, 0], label="measured")
    ax.plot(result.position_ned[0, 1], result.position_ned[0, 0], "ko", ms=4, label="start")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_fig7(result, axes=None):
    """Plot the four panels of the paper's Fig. 7 (position, rates, rotor speeds, duty) in a 2 x 2 grid.

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run (time in s, position in m, rates and rotor speeds in rad/s, duty 0..1).
    axes : (2, 2) array of matplotlib.axes.Axes, optional
        Axes to draw into (sharing the time axis); a new 10 x 7 in figure when None. The figure gets a
        title (vehicle, scenario, gyro sign, Gamma in N m s/rad) and a tight layout.

    Returns
    -------
    (2, 2) array of matplotlib.axes.Axes
        The axes; ``axes[0, 0].figure`` is the figure.
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(2, 2, sharex=True, figsize=(10, 7))
    plot_position(result, axes[0, 0])
    plot_rates(result, axes[0, 1])
    plot_motor_speeds(result, axes[1, 0])
    plot_duty(result, axes[1, 1])
    meta = result.meta
    opts = meta.get("options", {})
    title = (
        f"{meta.get('vehicle', {}).get('name', '')} {opts.get('scenario', '')}: gyro sign "
        f"{meta.get('gyro_sign', '?')}, Gamma {np.round(meta.get('damping', [np.nan])[0], 5)} N m s/rad"
    )
    fig = axes[0, 0].figure
    fig.suptitle(title.strip())
    fig.tight_layout()
    return axes


def save_fig7(result, path) -> Path:
    """Draw :func:`plot_fig7` on a figure of its own and write it atomically as PNG (110 dpi).

    Parameters
    ----------
    result : relaxhover.simulate.SimulationResult
        The run.
    path : str or Path
        Output PNG file.

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 7))
    plot_fig7(result, fig.subplots(2, 2, sharex=True))
    return save_png(fig, path, dpi=110)
