"""Figures of the one-rotor spin-up evidence (:mod:`analysis.spinup.evidence`).

The steady-spin family against duty, the basins of the constant-duty spins and the reachable yaw rate
from rest. Rates in rad/s (FRD body frame), rotor speed in rad/s, duty dimensionless, time in s.
"""

from __future__ import annotations

import numpy as np

from relaxhover.errors import InputError
from relaxhover.plotting import axes_or_new

__all__ = ["plot_family", "plot_basins", "plot_reachable"]

_QUANTITY = {"p": (0, "p [rad/s]"), "q": (1, "q [rad/s]"), "r": (2, "r [rad/s]"), "w": (3, "rotor speed [rad/s]")}


def plot_family(family, quantity: str = "r", ax=None):
    """Plot one coordinate of the steady-spin family against duty.

    Stable members solid, unstable dashed; the fold, the loss of stability and the relaxed hover marked.

    Parameters
    ----------
    family : analysis.spinup.family.SpinFamily
        The family of steady spins.
    quantity : {"r", "p", "q", "w", "max_real"}
        Body rate (rad/s), rotor speed ``w`` (rad/s), or the largest real part of the eigenvalues (1/s).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (the quantity against the steady duty).

    Raises
    ------
    InputError
        Unknown ``quantity``.
    """
    ax = axes_or_new(ax, (6, 4))
    if quantity == "max_real":
        y, label = family.eig.real.max(axis=1), "largest Re(eigenvalue) [1/s]"
        ax.axhline(0.0, color="k", lw=0.6)
    elif quantity in _QUANTITY:
        k, label = _QUANTITY[quantity]
        y = family.x[:, k]
    else:
        raise InputError(f"quantity must be one of max_real, {', '.join(_QUANTITY)}, got {quantity!r}")
    st = family.stable
    for b, name, cs, cu in ((0, "relaxed-hover branch", "C0-", "C3--"), (1, "rest branch", "C4-", "C1--")):
        m = family.branch == b
        if not m.any():
            continue
        d = np.where(m, family.duty, np.nan)
        if (st & m).any():
            ax.plot(d, np.where(st & m, y, np.nan), cs, label=f"{name}, stable")
        if (~st & m).any():
            ax.plot(d, np.where(~st & m, y, np.nan), cu, label=f"{name}, unstable")
    if np.isfinite(family.fold_duty):
        yf = 0.0 if quantity == "max_real" else family.fold[_QUANTITY[quantity][0]]
        ax.plot(family.fold_duty, yf, "ko", label=f"fold (duty {family.fold_duty:.4f})")
    lim = family.stability_limit()
    if lim is not None:
        yl = 0.0 if quantity == "max_real" else lim[0][_QUANTITY[quantity][0]]
        ax.plot(lim[1], yl, "C1s", label=f"stability lost (duty {lim[1]:.4f})")
    k = family.target_index
    ax.plot(family.duty[k], y[k], "C2*", ms=12, label="relaxed hover")
    ax.set_xlabel("steady duty")
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return ax


def plot_basins(basins, duty_index: int = 0, r0: float = 0.0, ax=None):
    """Plot the initial ``(q0, p0)`` that converge at one ``r0`` for one member; the member's (p, q) marked.

    Parameters
    ----------
    basins : analysis.spinup.basins.SpinBasins
        Convergence over the grid of initial rates (rad/s) for each duty of the family.
    duty_index : int
        Which member (index into ``basins.duty``).
    r0 : float
        Initial yaw rate, rad/s (the nearest value of the grid is shown).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 4 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        Image over q0 (x, rad/s) and p0 (y, rad/s), green where the spin converges; red star: the
        member's steady (q, p).
    """
    ax = axes_or_new(ax, (4, 4))
    i = int(np.argmin(np.abs(basins.r0 - r0)))
    c = basins.converged[duty_index, i].astype(float)
    dq = np.diff(basins.q0).mean() if basins.q0.size > 1 else 1.0
    dp = np.diff(basins.p0).mean() if basins.p0.size > 1 else 1.0
    ext = (basins.q0[0] - dq / 2, basins.q0[-1] + dq / 2, basins.p0[0] - dp / 2, basins.p0[-1] + dp / 2)
    ax.imshow(c, origin="lower", extent=ext, cmap="Greens", vmin=0, vmax=1.3, aspect="auto")
    t = basins.target[duty_index]
    ax.plot(t[1], t[0], "r*", ms=10)
    ax.set_title(f"duty {basins.duty[duty_index]:.3f}, r0 = {basins.r0[i]:.0f} rad/s", fontsize=8)
    ax.set_xlabel("q0 [rad/s]")
    ax.set_ylabel("p0 [rad/s]")
    return ax


def plot_reachable(reach, basins=None, family=None, ax=None):
    """Plot the most negative yaw rate found from rest against time.

    Parameters
    ----------
    reach : analysis.spinup.reach.ReachableYaw
        Beam-search result: time in s, most negative r in rad/s (any p, q and with bounded p, q).
    basins : analysis.spinup.basins.SpinBasins, optional
        Dashed: the largest ``r0`` (rad/s) from which each basin is entered with ``p0 = q0 = 0`` (the
        basin needs small p, q there, which the unbounded curve does not have).
    family : analysis.spinup.family.SpinFamily, optional
        Dotted: the relaxed hover's r (rad/s).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 6 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes (r in rad/s against the time from rest in s).
    """
    ax = axes_or_new(ax, (6, 4))
    ax.plot(reach.t, reach.r_min, "C0-", label="any p, q")
    ax.plot(reach.t, reach.r_min_bounded, "C1-", label=f"|p|, |q| <= {reach.meta['pq_bound']:g} rad/s")
    if family is not None:
        ax.axhline(family.x[family.target_index, 2], color="C2", ls=":", label="relaxed hover r")
    if basins is not None:
        for d in range(len(basins.duty)):
            thr = basins.threshold(d)
            if np.isfinite(thr):
                ax.axhline(thr, color="0.5", lw=0.6, ls="--")
                ax.annotate(
                    f"basin of duty {basins.duty[d]:.2f} from p0 = q0 = 0",
                    (reach.t[-1], thr),
                    fontsize=6,
                    ha="right",
                    va="bottom",
                    color="0.4",
                )
    ax.set_xlabel("time from rest [s]")
    ax.set_ylabel("most negative r found [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return ax
