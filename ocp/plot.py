"""Figures of an :class:`~ocp.result.OcpResult` (matplotlib, Agg-safe; functions take ``ax=``)."""

from __future__ import annotations

import numpy as np

from .result import OcpResult

__all__ = ["plot_altitude", "plot_rates", "plot_rotor_speeds", "plot_duty", "plot_result"]


def _ax(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def plot_altitude(res: OcpResult, ax=None):
    """Altitude ``-(z - z0)`` (m, up positive) of the optimum and of the fine re-simulation."""
    ax = _ax(ax)
    iz = res.layout.position_ned.start + 2
    ax.plot(res.t, -(res.state[:, iz] - res.state[0, iz]), label="optimum")
    if res.resim_state is not None:
        ax.plot(res.t, -(res.resim_state[:, iz] - res.resim_state[0, iz]), "--", label="re-simulation")
    ax.axhline(-res.max_altitude_loss, color="0.5", lw=0.8, ls=":")
    ax.set_ylabel("altitude change [m]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_rates(res: OcpResult, ax=None):
    """Body rates p, q, r (rad/s, FRD)."""
    ax = _ax(ax)
    om = res.state[:, res.layout.omega_body]
    for i, n in enumerate("pqr"):
        ax.plot(res.t, om[:, i], label=n)
    ax.set_ylabel("body rates [rad/s]")
    ax.legend(loc="best", fontsize="small", ncol=3)
    return ax


def plot_rotor_speeds(res: OcpResult, ax=None):
    """Rotor speeds (rad/s), motors numbered from 1."""
    ax = _ax(ax)
    w = res.state[:, res.layout.rotor_speed]
    for i in range(w.shape[1]):
        ax.plot(res.t, w[:, i], label=f"motor {i + 1}")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(loc="best", fontsize="small", ncol=2)
    return ax


def plot_duty(res: OcpResult, ax=None):
    """Duty cycle of the remaining rotor(s), zero-order hold on the control grid."""
    ax = _ax(ax)
    failed = set(res.meta.get("failed", []))
    for i in range(res.duty.shape[1]):
        if i + 1 in failed:
            continue
        ax.step(res.t, np.append(res.duty[:, i], res.duty[-1, i]), where="post", label=f"motor {i + 1}")
    ax.set_ylabel("duty [-]")
    ax.set_xlabel("time after failure [s]")
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_result(res: OcpResult, path=None):
    """Four stacked panels (altitude, rates, rotor speeds, duty); saved as PNG if ``path`` is given."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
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
    fig.tight_layout()
    if path is not None:
        import io

        from relaxhover.io import atomic_write_bytes

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        atomic_write_bytes(path, buf.getvalue())
        plt.close(fig)
    return fig
