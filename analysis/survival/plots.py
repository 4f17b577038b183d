"""Survival figures of a sweep: heat maps over delay x damping, the report's 2 x 2 maps, the Monte Carlo.

One heat map per combination of the other varied settings (gyro sign, controller, sensor settings, ...);
every cell shows the survival probability (colour, 0 red to 1 green), its value, the 95 % Wilson interval
and the number of runs. Input is the ``summary.json`` content of
:func:`analysis.survival.results.compute_summary`. Units: delay s, damping Gamma N m s/rad, altitude m.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

__all__ = ["map_axes", "map_groups", "plot_survival_map", "save_heatmaps", "plot_survival_maps", "plot_montecarlo"]

_DAMPING = ("damping", "damping_x", "damping_y", "damping_z")
_LABELS = {
    "delay": "delay of the third failure [s]",
    "damping": "rotational damping Gamma [N m s/rad]",
    "damping_x": "damping Gamma_x [N m s/rad]",
    "damping_y": "damping Gamma_y [N m s/rad]",
    "damping_z": "damping Gamma_z [N m s/rad]",
}


def map_axes(summary) -> tuple[str | None, str | None]:
    """Return the dimensions of the maps: ``(x, y)`` = ``delay`` and the varied damping.

    Parameters
    ----------
    summary : dict
        ``summary.json`` of a sweep (its ``grid``: ``[name, values]`` pairs).

    Returns
    -------
    x, y : str or None
        ``"delay"`` if the delay is varied, the first varied damping (``damping``, ``damping_x``, ...);
        None where not varied.
    """
    names = [n for n, _ in summary["grid"]]
    x = "delay" if "delay" in names else None
    y = next((n for n in _DAMPING if n in names), None)
    return x, y


def map_groups(summary) -> list[dict]:
    """Return the settings that tell the maps apart: one dict per map (gyro sign and controller always set).

    Parameters
    ----------
    summary : dict
        ``summary.json`` of a sweep.

    Returns
    -------
    list of dict
        Values of every varied setting other than the map axes, plus the base gyro sign and controller.
    """
    x, y = map_axes(summary)
    others = [(n, v) for n, v in summary["grid"] if n not in (x, y)]
    groups = []
    for combo in itertools.product(*[v for _, v in others]):
        g = {"gyro_sign": summary["base"]["gyro_sign"], "controller": summary["base"]["controller"]}
        g.update(dict(zip([n for n, _ in others], combo, strict=True)))
        groups.append(g)
    return groups


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def plot_survival_map(summary, group: dict | None = None, ax=None):
    """Plot the survival probability over delay (x) x damping (y) for the cells matching ``group``.

    Parameters
    ----------
    summary : dict
        ``summary.json`` of a sweep.
    group : dict, optional
        Values of the other varied settings (one of :func:`map_groups`); default the first group.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (a colour bar is added to its figure); a new 7 x 4.5 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The map: columns the delays (s), rows the dampings (N m s/rad), colour P(survive) in [0, 1]. Where only
        one of them is varied, a line of P(survive) against it with its Wilson 95 % band instead (no colour bar).
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 4.5))
    group = group or map_groups(summary)[0]
    x, y = map_axes(summary)
    if (x is None) != (y is None):
        return _plot_survival_line(summary, group, x or y, ax)
    grid = dict((n, v) for n, v in summary["grid"])
    xs = grid.get(x, [None])
    ys = grid.get(y, [None])
    prob = np.full((len(ys), len(xs)), np.nan)
    text = [["" for _ in xs] for _ in ys]
    for c in summary["cells"]:
        p = c["params"]
        if any(k in p and p[k] != v for k, v in group.items()):
            continue
        i = ys.index(p[y]) if y else 0
        j = xs.index(p[x]) if x else 0
        prob[i, j] = c["survival_probability"]
        lo, hi = c["wilson95"]
        text[i][j] = f"{prob[i, j]:.2f}\n[{lo:.2f}, {hi:.2f}]\nn={c['runs']}"
    im = ax.imshow(prob, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0, interpolation="nearest")
    small = 7 if len(xs) * len(ys) <= 30 else 5
    for i in range(len(ys)):
        for j in range(len(xs)):
            if text[i][j] and len(xs) * len(ys) <= 80:
                ax.text(j, i, text[i][j], ha="center", va="center", fontsize=small)
    ax.set_xticks(range(len(xs)), [_fmt(v) if v is not None else "" for v in xs], fontsize=8)
    ax.set_yticks(range(len(ys)), [_fmt(v) if v is not None else "" for v in ys], fontsize=8)
    ax.set_xlabel(_LABELS.get(x, "delay of the third failure [s] (base value)"))
    ax.set_ylabel(_LABELS.get(y, "damping Gamma [N m s/rad] (base value)"))
    ax.set_title("survival probability, " + ", ".join(f"{k} {_fmt(v)}" for k, v in group.items()), fontsize=9)
    ax.figure.colorbar(im, ax=ax, label="P(survive)")
    return ax


def _plot_survival_line(summary, group: dict, dim: str, ax):
    """One varied dimension (delay or a damping): P(survive) against it, the Wilson 95 % band, the run counts."""
    rows = []
    for c in summary["cells"]:
        p = c["params"]
        if any(k in p and p[k] != v for k, v in group.items()):
            continue
        lo, hi = c["wilson95"]
        rows.append((float(p[dim]), c["survival_probability"], lo, hi, c["runs"]))
    rows.sort()
    xv, pv, lo, hi, n = (np.array(col) for col in zip(*rows, strict=True))
    ax.fill_between(xv, lo, hi, color="tab:green", alpha=0.25, linewidth=0, label="Wilson 95 % interval")
    ax.plot(xv, pv, "o-", color="tab:green", label="P(survive)")
    for xi, pi, ni in zip(xv, pv, n, strict=True):
        ax.annotate(f"n={ni}", (xi, pi), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=7)
    ax.set_ylim(-0.03, 1.08)
    ax.set_xlabel(_LABELS[dim])
    ax.set_ylabel("P(survive)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("survival probability, " + ", ".join(f"{k} {_fmt(v)}" for k, v in group.items()), fontsize=9)
    return ax


def _file_name(group: dict) -> str:
    parts = [str(group["gyro_sign"]), str(group["controller"])]
    parts += [
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
        for k, v in group.items()
        if k not in ("gyro_sign", "controller")
    ]
    return "survival_" + "_".join(p.replace("/", "-") for p in parts) + ".png"


def save_heatmaps(summary, folder) -> list[Path]:
    """Write one heat map PNG per :func:`map_groups` entry into ``folder`` (110 dpi, atomically).

    Parameters
    ----------
    summary : dict
        ``summary.json`` of a sweep.
    folder : str or Path
        Output folder; files ``survival_<sign>_<controller>[_<setting>=<value>...].png``.

    Returns
    -------
    list of Path
        The files written; empty when neither the delay nor a damping is varied.
    """
    from matplotlib.figure import Figure

    from relaxhover.plotting import save_png

    x, y = map_axes(summary)
    if x is None and y is None:
        return []
    paths = []
    for g in map_groups(summary):
        fig = Figure(figsize=(7, 4.5))
        plot_survival_map(summary, g, ax=fig.subplots())
        fig.tight_layout()
        paths.append(save_png(fig, Path(folder) / _file_name(g), dpi=110))
    return paths


def plot_survival_maps(summary, axes=None):
    """Plot the report's 2 x 2 survival maps of the passive controller (rows: gyro sign; columns: gyro).

    Parameters
    ----------
    summary : dict
        ``summary.json`` of the ``map`` study of :func:`analysis.report.survival.survival_section`
        (varied: gyro range ``none`` / 2000 deg/s, gyro sign, damping, delay).
    axes : (2, 2) array of matplotlib.axes.Axes, optional
        Axes to draw into; a new 12 x 8.5 in figure when None. Rows: physical, paper gyro sign;
        columns: ideal gyro, gyro clipping at 2000 deg/s.

    Returns
    -------
    (2, 2) array of matplotlib.axes.Axes
        The maps (see :func:`plot_survival_map`).
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    for i, sign in enumerate(("physical", "paper")):
        for j, rng in enumerate(("none", 2000.0)):
            ax = axes[i, j]
            plot_survival_map(summary, {"gyro_sign": sign, "controller": "passive", "gyro_range": rng}, ax=ax)
            ax.set_title(
                f"{sign} gyro sign, {'ideal gyro' if rng == 'none' else 'gyro clips at 2000 deg/s'}", fontsize=9
            )
    return axes


def plot_montecarlo(result, ax=None):
    """Plot the max altitude loss of every Monte-Carlo run, sorted, per gyro sign (x = lost), log scale.

    Parameters
    ----------
    result : analysis.survival.results.SweepResult
        The Monte-Carlo sweep: columns ``gyro_sign``, ``max_altitude_loss`` (m), ``lost``; the lost
        criterion ``meta["plan"]["criteria"]["max_altitude_loss_m"]`` (m) is drawn dashed red.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new 7 x 4 in figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: altitude loss in m (log) against the fraction of runs.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 4))
    cols = result.columns
    for sign, color in (("physical", "C0"), ("paper", "C1")):
        sel = cols["gyro_sign"] == sign
        loss = np.where(np.isfinite(cols["max_altitude_loss"][sel]), cols["max_altitude_loss"][sel], np.nan)
        lost = cols["lost"][sel]
        order = np.argsort(np.where(np.isnan(loss), np.inf, loss), kind="stable")
        x = np.arange(order.size) / max(order.size - 1, 1)
        ax.plot(x, loss[order], "-", color=color, lw=1, label=f"{sign}: {int((~lost).sum())}/{lost.size} survived")
        ax.plot(x[lost[order]], loss[order][lost[order]], "x", color=color)
    limit = result.meta["plan"]["criteria"]["max_altitude_loss_m"]
    ax.axhline(limit, color="r", lw=0.8, ls="--")
    ax.text(0.0, limit * 1.1, f"lost above {limit:g} m", color="r", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("fraction of runs (sorted by altitude loss)")
    ax.set_ylabel("max altitude loss [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ax
