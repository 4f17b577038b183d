"""Figures of the discrete inner loops: Bode plot, command step, margin sweeps.

The loop models of :mod:`analysis.design.loop_model`, the metrics of :mod:`analysis.design.loops`.

Frequencies in rad/s, time in s, gain in dB, phase in deg.
"""

from __future__ import annotations

import math

import control
import numpy as np

from analysis.design.loop_model import closed_loop, loop_transfer, step_output
from analysis.design.loops import frequency_response

__all__ = ["plot_bode", "plot_step", "plot_margin_sweep"]


def plot_bode(cfg, gains=None, ax=None):
    """Plot the Bode magnitude and phase of the loop transfer at the plant input, up to Nyquist.

    Parameters
    ----------
    cfg : analysis.design.loop_model.LoopConfig
        The loop (channel, sample time ``ts`` in s).
    gains : array_like of 3, optional
        Feedback gains; default those of ``cfg``.
    ax : pair of matplotlib.axes.Axes, optional
        ``(ax_mag, ax_phase)`` sharing the frequency axis; a new 6 x 5 in figure when None.

    Returns
    -------
    pair of matplotlib.axes.Axes
        ``|L|`` in dB and ``arg L`` in deg against the frequency in rad/s (log).
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    loop = loop_transfer(cfg, gains)
    w = np.geomspace(1.0, math.pi / cfg.ts * 0.999, 800)
    resp = frequency_response(loop, w)
    ax[0].semilogx(w, 20 * np.log10(np.abs(resp)), label=cfg.channel)
    ax[0].axhline(0.0, color="k", lw=0.5)
    ax[0].set_ylabel("|L| [dB]")
    ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(resp))), label=cfg.channel)
    ax[1].axhline(-180.0, color="k", lw=0.5)
    ax[1].set_ylabel("arg L [deg]")
    ax[1].set_xlabel("frequency [rad/s]")
    ax[0].legend()
    ax[0].set_title(f"loop at the plant input, Ts = {cfg.ts * 1e3:g} ms")
    return ax


def plot_step(cfg, gains=None, ax=None, t_final: float = 1.0):
    """Plot the response to a unit command step (lean: n_cmd -> y, yaw: r_cmd -> r).

    Parameters
    ----------
    cfg : analysis.design.loop_model.LoopConfig
        The loop (channel, sample time ``ts`` in s).
    gains : array_like of 3, optional
        Feedback gains; default those of ``cfg``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6 x 3.5 in figure when None.
    t_final : float
        Length of the response, s.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (dimensionless response against time in s).
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 3.5))
    cl = closed_loop(cfg, gains)
    t = np.arange(0.0, t_final + 0.5 * cfg.ts, cfg.ts)
    out = step_output(cfg)
    resp = control.step_response(cl[out, 0], timepts=t)
    ax.plot(resp.time, np.squeeze(resp.outputs), label=f"{cfg.channel} ({'y' if out == 0 else 'r'})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("response to unit command step")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_margin_sweep(sweep: dict, ax=None):
    """Plot the gain and phase margins over a sweep; unstable points marked.

    Parameters
    ----------
    sweep : dict
        From :func:`analysis.design.loops.margins_vs_lag` (``lag``, s) or
        :func:`analysis.design.loops.margins_vs_sensor_filter` (``omega_sf``, rad/s), with the margins (dB, deg),
        the spectral radius and the open-loop stability per point.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6 x 3.5 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Upper gain margin in dB and phase margin in deg against the swept value (x at 0: unstable).
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 3.5))
    name = "lag" if "lag" in sweep else "omega_sf"
    x = sweep[name]
    ok = (sweep["spectral_radius"] < 1) & (sweep["open_loop_unstable"] == 0)
    gm = np.where(ok, sweep["gain_margin_db"], np.nan)
    pm = np.where(ok, sweep["phase_margin_deg"], np.nan)
    ax.plot(x, gm, "o-", label="gain margin (upper) [dB]")
    ax.plot(x, pm, "s-", label="phase margin [deg]")
    if not np.all(ok):
        ax.plot(x[~ok], np.zeros(np.sum(~ok)), "rx", label="unstable (closed or open loop)")
    ax.set_xlabel("T_h [s]" if name == "lag" else "sensor-filter omega [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax
