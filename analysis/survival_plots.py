"""Heat maps of a sweep's survival probability over the third-failure delay and the damping (Agg).

One map per combination of the other varied settings (gyro sign, controller, sensor settings, ...); every
cell shows the survival probability (colour, 0 red to 1 green), its value, the 95 % Wilson interval and the
number of runs. Input is the ``summary.json`` content of :func:`analysis.sweep_results.compute_summary`.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["map_axes", "map_groups", "plot_survival_map", "save_heatmaps"]

_DAMPING = ("damping", "damping_x", "damping_y", "damping_z")
_LABELS = {
    "delay": "delay of the third failure [s]",
    "damping": "rotational damping Gamma [N m s/rad]",
    "damping_x": "damping Gamma_x [N m s/rad]",
    "damping_y": "damping Gamma_y [N m s/rad]",
    "damping_z": "damping Gamma_z [N m s/rad]",
}


def map_axes(summary) -> tuple[str | None, str | None]:
    """``(x, y)`` dimensions of the maps: ``delay`` and the varied damping (None where not varied)."""
    names = [n for n, _ in summary["grid"]]
    x = "delay" if "delay" in names else None
    y = next((n for n in _DAMPING if n in names), None)
    return x, y


def map_groups(summary) -> list[dict]:
    """Return the settings that tell the maps apart: one dict per map (gyro sign and controller always set)."""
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
    """Survival probability over delay (x) x damping (y) for the cells matching ``group``.

    Parameters
    ----------
    summary : dict
        ``summary.json`` of a sweep.
    group : dict, optional
        Values of the other varied settings (one of :func:`map_groups`); default the first group.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.5))
    group = group or map_groups(summary)[0]
    x, y = map_axes(summary)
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


def _file_name(group: dict) -> str:
    parts = [str(group["gyro_sign"]), str(group["controller"])]
    parts += [
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
        for k, v in group.items()
        if k not in ("gyro_sign", "controller")
    ]
    return "survival_" + "_".join(p.replace("/", "-") for p in parts) + ".png"


def save_heatmaps(summary, folder) -> list[Path]:
    """Write one heat map PNG per :func:`map_groups` entry into ``folder``; return the paths.

    Nothing is written when neither the delay nor a damping is varied.
    """
    from relaxhover.io import atomic_write_bytes

    x, y = map_axes(summary)
    if x is None and y is None:
        return []
    paths = []
    for g in map_groups(summary):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        plot_survival_map(summary, g, ax=ax)
        fig.tight_layout()
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        paths.append(atomic_write_bytes(Path(folder) / _file_name(g), buf.getvalue()))
    return paths
