"""Figures of the comparison report: spin rate over damping, the delay sweep, optimal against passive.

Inputs are the report's ``summary.json`` content (:func:`analysis.report.summary.compute_summary`) and its result
files. Units: s, m, rad/s, N m s/rad.
"""

from __future__ import annotations

import math

import numpy as np

from relaxhover.plotting import axes_or_new

__all__ = ["GYRO_RANGE_RAD_S", "plot_gamma_sweep", "plot_delay_sweep", "plot_ocp_vs_passive"]

#: The 2000 deg/s range of the vehicle's gyro, rad/s (drawn as a red line).
GYRO_RANGE_RAD_S = math.radians(2000.0)


def plot_gamma_sweep(summary, ax=None):
    """Plot the relaxed-hover spin rate against the rotational damping, with the 2000 deg/s gyro range.

    Parameters
    ----------
    summary : dict
        Report summary; ``summary["gamma_sweep"][sign][failed]`` holds ``gamma`` (N m s/rad) and
        ``spin_rate`` (rad/s, None where no relaxed hover exists).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 7 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Log-log axes: ``|Omega|`` in rad/s against Gamma in N m s/rad; dotted: the Gamma of Table 1 and
        of Fig. 7.
    """
    import matplotlib.ticker

    ax = axes_or_new(ax, (7, 4))
    styles = {"physical": "-", "paper": "--"}
    for g, sets in summary["gamma_sweep"].items():
        for label, d in sets.items():
            gam, spin = np.array(d["gamma"]), np.array(d["spin_rate"], dtype=float)
            ax.plot(gam, spin, styles.get(g, "-"), marker=".", label=f"failed {label}, {g}")
    gmin = min(min(d["gamma"]) for sets in summary["gamma_sweep"].values() for d in sets.values())
    ax.axhline(GYRO_RANGE_RAD_S, color="r", lw=1)
    ax.text(gmin, GYRO_RANGE_RAD_S * 1.05, "gyro range 2000 deg/s", color="r", fontsize=8)
    for gv, name in ((1.0e-3, "Table 1"), (0.0019, "Fig. 7")):
        ax.axvline(gv, color="0.6", lw=0.8, ls=":")
        ax.text(gv, GYRO_RANGE_RAD_S * 3, f" {name}", fontsize=8, rotation=90, va="bottom")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("rotational damping Gamma [N m s/rad]")
    ax.set_ylabel("relaxed-hover spin rate |Omega| [rad/s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_delay_sweep(summary, ax=None):
    """Plot the altitude loss after the third failure against its delay: passive (x = lost) and optimal.

    Parameters
    ----------
    summary : dict
        Report summary; ``summary["delay_sweep"][sign]`` holds ``delay`` (s),
        ``passive_loss_after_third`` (m), ``passive_lost`` and ``optimal_loss`` (m, None without an
        optimum).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 7 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: max altitude loss in m (symmetric log, linear below 0.1 m) against the delay in s.
    """
    ax = axes_or_new(ax, (7, 4))
    colors = {"physical": "C0", "paper": "C1"}
    for g, sw in summary["delay_sweep"].items():
        d = np.array(sw["delay"])
        p = np.array([v if v is not None and math.isfinite(v) else np.nan for v in sw["passive_loss_after_third"]])
        lost = np.array(sw["passive_lost"], dtype=bool)
        c = colors.get(g, "C2")
        ax.plot(d, p, "-", color=c, alpha=0.5)
        ax.plot(d[~lost], p[~lost], "o", color=c, label=f"passive, {g} (recovered)")
        shown = np.where(np.isfinite(p[lost]), p[lost], np.nanmax(p) if np.any(np.isfinite(p)) else 1.0)
        ax.plot(d[lost], shown, "x", color=c, ms=9, mew=2, label=f"passive, {g} (lost)")
        opt = np.array([np.nan if v is None else v for v in sw["optimal_loss"]], dtype=float)
        ax.plot(d, opt, "s--", color=c, mfc="none", label=f"optimal (IPOPT), {g}")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_xlabel("delay of the third failure after the double failure [s]")
    ax.set_ylabel("max altitude loss after the third failure [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_ocp_vs_passive(ocp_res, sim_res, t_fail, axes=None):
    """Plot the optimum against the passive controller after a simultaneous failure, in four panels.

    Panels: altitude change (m, up positive), body rates (rad/s, FRD, with the 2000 deg/s gyro range),
    rotor speeds (rad/s) and applied duty; passive solid, optimal dashed; time in s after the failure.

    Parameters
    ----------
    ocp_res : ocp.OcpResult or dict
        The optimum, or its :meth:`~ocp.OcpResult.arrays` (``t``, ``position_ned``, ``omega_body``,
        ``motor_speed``, ``duty``).
    sim_res : relaxhover.simulate.SimulationResult
        The passive closed-loop run with the same failure.
    t_fail : float
        Failure time of ``sim_res``, s (the optimum starts at the failure).
    axes : sequence of 4 matplotlib.axes.Axes, optional
        Axes to draw into (sharing the time axis); a new 8 x 10 in figure when None.

    Returns
    -------
    sequence of matplotlib.axes.Axes
        The four axes.
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    ocp_res = ocp_res.arrays() if hasattr(ocp_res, "arrays") else ocp_res
    ts = sim_res.t - t_fail
    keep = ts >= -0.2
    to = ocp_res["t"] - ocp_res["t"][0]
    z0s = sim_res.position_ned[np.searchsorted(sim_res.t, t_fail - 1e-9), 2]
    axes[0].plot(ts[keep], -(sim_res.position_ned[keep, 2] - z0s), label="passive INDI/WLS")
    axes[0].plot(to, -(ocp_res["position_ned"][:, 2] - ocp_res["position_ned"][0, 2]), "--", label="optimal (IPOPT)")
    axes[0].set_ylabel("altitude change [m]")
    for i, lab in enumerate("pqr"):
        axes[1].plot(ts[keep], sim_res.omega_body[keep, i], color=f"C{i}", label=f"{lab} passive")
        axes[1].plot(to, ocp_res["omega_body"][:, i], "--", color=f"C{i}", label=f"{lab} optimal")
    axes[1].axhline(GYRO_RANGE_RAD_S, color="r", lw=0.8)
    axes[1].axhline(-GYRO_RANGE_RAD_S, color="r", lw=0.8)
    axes[1].set_ylabel("body rates [rad/s]")
    n = sim_res.motor_speed.shape[1]
    for i in range(n):
        axes[2].plot(ts[keep], sim_res.motor_speed[keep, i], color=f"C{i}", label=f"motor {i + 1} passive")
        axes[2].plot(to, ocp_res["motor_speed"][:, i], "--", color=f"C{i}")
    axes[2].set_ylabel("rotor speed [rad/s]")
    duty = np.asarray(ocp_res["duty"])
    for i in range(n):
        if np.any(np.asarray(sim_res.duty_applied)[keep, i] > 0) or np.any(duty[:, i] > 0):
            axes[3].plot(ts[keep], sim_res.duty_applied[keep, i], color=f"C{i}", label=f"motor {i + 1} passive")
            label = f"motor {i + 1} optimal"
            axes[3].step(to[: duty.shape[0]], duty[:, i], "--", where="post", color=f"C{i}", label=label)
    axes[3].set_ylabel("duty (applied)")
    axes[3].set_xlabel("time after the failure [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=3)
    return axes
