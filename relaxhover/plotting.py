"""Figures of a closed-loop run: the four panels of the paper's Fig. 7 (matplotlib, Agg).

Each panel function takes ``ax=`` (created if None) and returns it; failure times are marked with
dashed vertical lines labelled with the 1-based motor numbers. Units: m, rad/s, dimensionless duty.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import atomic_write_bytes  # noqa: E402

__all__ = [
    "plot_position",
    "plot_rates",
    "plot_motor_speeds",
    "plot_duty",
    "plot_ground_track",
    "mark_failures",
    "plot_fig7",
    "save_fig7",
]


def _ax(ax):
    if ax is None:
        _, ax = plt.subplots()
    return ax


def mark_failures(ax, result):
    """Dashed vertical lines at the failure times of ``result`` (from ``meta["failures"]``)."""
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
    """NED position x, y, z (m) versus time (Fig. 7a)."""
    ax = _ax(ax)
    for i, name in enumerate(("x (North)", "y (East)", "z (Down)")):
        ax.plot(result.t, result.position_ned[:, i], label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position NED [m]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_rates(result, ax=None):
    """Body rates p, q, r (rad/s) versus time (Fig. 7b)."""
    ax = _ax(ax)
    for i, name in enumerate("pqr"):
        ax.plot(result.t, result.omega_body[:, i], label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("body rates [rad/s]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_motor_speeds(result, ax=None):
    """Rotor speeds (rad/s) versus time (Fig. 7c), motors numbered from 1."""
    ax = _ax(ax)
    for i in range(result.motor_speed.shape[1]):
        ax.plot(result.t, result.motor_speed[:, i], label=f"motor {i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_duty(result, ax=None):
    """Commanded duty cycles (controller output before the failure factor) versus time (Fig. 7d)."""
    ax = _ax(ax)
    for i in range(result.duty_command.shape[1]):
        ax.plot(result.t, result.duty_command[:, i], label=f"u{i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("duty command [-]")
    ax.set_ylim(-0.02, 1.05)
    ax.legend(fontsize=7, loc="best")
    return mark_failures(ax, result)


def plot_ground_track(result, ax=None):
    """North versus East (m) of the measured position, equal axes (the square of the paper's Fig. 9)."""
    ax = _ax(ax)
    ax.plot(result.position_ned[:, 1], result.position_ned[:, 0], label="measured")
    ax.plot(result.position_ned[0, 1], result.position_ned[0, 0], "ko", ms=4, label="start")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_fig7(result, fig=None):
    """All four panels in a 2x2 figure; returns the figure."""
    if fig is None:
        fig = plt.figure(figsize=(10, 7))
    axes = fig.subplots(2, 2, sharex=True)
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
    fig.suptitle(title.strip())
    fig.tight_layout()
    return fig


def save_fig7(result, path) -> None:
    """Draw :func:`plot_fig7` and write it atomically as PNG."""
    import io

    fig = plot_fig7(result)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
