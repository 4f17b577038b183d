"""Figures of the Floquet stability analysis: multipliers and sweeps.

Multipliers of :func:`analysis.stability.floquet.floquet`, sweeps of :func:`analysis.stability.relaxed_hover.sweep`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_multipliers", "plot_sweep"]


def plot_multipliers(res, ax=None):
    """Plot the Floquet multipliers per revolution in the complex plane with the unit circle.

    Parameters
    ----------
    res : analysis.stability.floquet.FloquetResult
        The analysis: ``multipliers`` and the ``neutral`` ones of the symmetries (dimensionless, per
        revolution of the spin), spectral radius, failed motors, gyro sign.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 5 x 5 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Equal axes: Im against Re of the multipliers.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(5, 5))
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), "k-", lw=0.8)
    mu = np.asarray(res.multipliers)
    ax.plot(mu.real, mu.imag, "o", ms=4, label="multipliers (per revolution)")
    nu = np.asarray(res.neutral)
    ax.plot(nu.real, nu.imag, "x", color="gray", label="neutral (symmetries)")
    ax.set_aspect("equal")
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    fl = ",".join(map(str, res.failed))
    ax.set_title(
        f"failed {fl}, {res.gyro_sign} gyro: rho = {res.spectral_radius:.4f} ({'stable' if res.stable else 'unstable'})"
    )
    ax.legend(loc="lower left", fontsize=8)
    return ax


def plot_sweep(result: dict, ax=None):
    """Plot the spectral radius over a one-parameter sweep; stable values shaded, diverged runs marked.

    Parameters
    ----------
    result : dict
        From :func:`analysis.stability.relaxed_hover.sweep`: ``values`` of ``parameter`` (its own unit),
        ``spectral_radius`` (dimensionless, per revolution), ``stable``, ``diverged``,
        ``limit_cycle_ptp`` (rad/s), ``nominal_value``, ``failed``, ``gyro_sign``, ``damping``
        (N m s/rad).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6.5 x 3.8 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Max ``|Floquet multiplier|`` against the parameter; the line at 1 is the stability limit.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.5, 3.8))
    x, rho = np.asarray(result["values"]), np.asarray(result["spectral_radius"])
    ax.plot(x, rho, "o-", label="spectral radius per revolution")
    ax.axhline(1.0, color="k", lw=0.8)
    stable = np.asarray(result["stable"], dtype=bool)
    lc = np.asarray(result["limit_cycle_ptp"]) > 0
    if np.any(lc):
        ax.plot(x[lc], rho[lc], "s", mfc="none", color="tab:red", label="limit cycle (orbit not attracting)")
    if np.any(stable):
        lo = np.nanmin(rho) if np.any(np.isfinite(rho)) else 0.0
        ax.fill_between(x, min(lo, 0.9), 1, where=stable, color="tab:green", alpha=0.15, step="mid", label="stable")
    div = np.asarray(result["diverged"])
    if np.any(div):
        ax.plot(x[div], np.ones(div.sum()), "rx", label="diverged (no relaxed hover)")
    ax.axvline(result["nominal_value"], color="gray", ls="--", lw=0.8, label="nominal")
    ax.set_xlabel(result["parameter"])
    ax.set_ylabel("max |Floquet multiplier|")
    fl = ",".join(map(str, result["failed"]))
    ax.set_title(f"passive controller, failed {fl}, {result['gyro_sign']} gyro, Gamma = {result['damping']:g}")
    ax.legend(fontsize=8)
    return ax
