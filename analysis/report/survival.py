"""The survivability section of the comparison report: survival maps and a small Monte Carlo.

Three studies of the passive controller on the successive triple failure of the paper's Fig. 7 (motors 2 and
4 fail at 1 s, motor 3 ``delay`` seconds later; see :mod:`analysis.survival.plan`), for both gyro signs:

1. ``map``: survival over delay x rotational damping Gamma, with an ideal gyro (the controller sees the true
   rates) and with a gyro that clips at 2000 deg/s (the controller sees clipped rates); one deterministic
   run per cell (the nominal vehicle), so each cell is survived or lost.
2. ``montecarlo``: at the Fig. 7 point (delay 1 s, Gamma 0.0019 N m s/rad) with the clipping gyro,
   ``samples`` runs whose true plant is perturbed (mass 5 %, inertia 10 % per axis, k 5 %, d 10 %, relative
   standard deviations), the controller keeping the nominal model: survival probability with its 95 %
   Wilson interval and altitude-loss quantiles.

Each study is a sweep folder under ``<out>/survival/`` (``sweep.npz``, ``sweep.csv``, ``summary.json``, heat
maps); a study is recomputed only when its plan or the code changed (key file ``<study>.key``).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SurvivalConfig", "SurvivalSection", "survival_section"]

FIG7_DELAY_S = 1.0
FIG7_GAMMA = 0.0019


@dataclass(frozen=True)
class SurvivalConfig:
    """Sizes of the survivability studies (defaults: the full report; :meth:`quick`: CI-sized).

    Attributes
    ----------
    delays : tuple of float
        Third-failure delays of the map, s.
    dampings : tuple of float
        Gamma of the map, N m s/rad.
    samples : int
        Monte-Carlo runs per gyro sign at the Fig. 7 point.
    uncertainty : dict
        Relative standard deviations of the true plant (:data:`analysis.survival.plan.UNCERTAIN_PARAMETERS`).
    seed : int
    duration : float
        Run length, s.
    jit : bool
        gcc-compile the closed loop (cached on disk; VM fallback with a warning). The first report on a
        machine pays the compile of the two sensor structures (ideal and clipping gyro) once.
    """

    delays: tuple = (0.0, 0.5, 1.0, 1.5, 2.0)
    dampings: tuple = (0.001, 0.0015, FIG7_GAMMA, 0.0025, 0.003)
    samples: int = 20
    uncertainty: dict = field(default_factory=lambda: {"mass": 0.05, "inertia": 0.1, "k": 0.05, "d": 0.1})
    seed: int = 0
    duration: float = 10.0
    jit: bool = True

    @classmethod
    def quick(cls) -> SurvivalConfig:
        """Return a small version (3 x 3 map, 6 samples, 8 s runs)."""
        return cls(delays=(0.0, 1.0, 2.0), dampings=(0.001, FIG7_GAMMA, 0.003), samples=6, duration=8.0)


@dataclass(frozen=True)
class SurvivalSection:
    """The section: Markdown text, figure paths (relative to the report folder) and a summary dict."""

    markdown: str
    figures: list
    summary: dict


def _plans(vehicle, cfg: SurvivalConfig) -> dict:
    from analysis.survival.plan import make_plan

    common = {"vehicle": vehicle, "duration": cfg.duration, "seed": cfg.seed, "jit": cfg.jit}
    # one task per gyro (ideal / clipping) in the map and per sign in the Monte Carlo: each worker builds
    # (or compiles) a sensor structure once and no two workers compile the same one at the same time
    n_map = 2 * len(cfg.delays) * len(cfg.dampings)
    return {
        "map": make_plan(
            vary=[
                ("gyro_range", (math.inf, 2000.0)),
                ("gyro_sign", ("physical", "paper")),
                ("damping", tuple(cfg.dampings)),
                ("delay", tuple(cfg.delays)),
            ],
            chunk_size=n_map,
            **common,
        ),
        "montecarlo": make_plan(
            vary=[("gyro_sign", ("physical", "paper"))],
            samples=cfg.samples,
            uncertainty=dict(cfg.uncertainty),
            base={"delay": FIG7_DELAY_S, "damping": FIG7_GAMMA, "gyro_range": 2000.0},
            chunk_size=int(cfg.samples),
            **common,
        ),
    }


def _key(plan) -> str:
    from analysis.report.tasks import code_fingerprint
    from relaxhover.io import to_jsonable

    blob = json.dumps({"plan": to_jsonable(plan.to_dict()), "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def _cells(summary, **match) -> list:
    return [c for c in summary["cells"] if all(c["params"].get(k) == v for k, v in match.items())]


def _fmt_cell(c) -> str:
    if c is None:
        return "-"
    return (
        "survived" if c["survived"] == c["runs"] else "lost" if c["survived"] == 0 else f"{c['survived']}/{c['runs']}"
    )


def survival_section(out, vehicle="minnie", *, quick=False, config=None, executor=None, progress=None):
    """Run (or reuse) the survivability studies and return the report section.

    Parameters
    ----------
    out : str or Path
        Report folder; writes ``survival/map/``, ``survival/montecarlo/`` and ``figures/survival_*.png``.
    vehicle : str, Path or Vehicle
        Nominal vehicle (bundled name, vehicle file or object).
    quick : bool
        :meth:`SurvivalConfig.quick` sizes (ignored when ``config`` is given).
    config : SurvivalConfig, optional
        Sizes of the studies (default :class:`SurvivalConfig`, or its ``quick`` version).
    executor : executor of :mod:`analysis.survival.executors`, optional
        The report's executor (local pool or Dask); default a local pool over every CPU.
    progress : callable, optional
        Receives progress lines.

    Returns
    -------
    SurvivalSection
        Markdown, figure paths relative to ``out`` and the section's summary.
    """
    from matplotlib.figure import Figure

    from analysis.survival.executors import make_executor
    from analysis.survival.plots import plot_montecarlo, plot_survival_maps
    from analysis.survival.results import SweepResult, run_sweep
    from relaxhover.io import atomic_write_text
    from relaxhover.plotting import save_png

    cfg = config or (SurvivalConfig.quick() if quick else SurvivalConfig())
    out = Path(out)
    (out / "survival").mkdir(parents=True, exist_ok=True)
    plans = _plans(vehicle, cfg)
    own = executor is None
    results, computed = {}, {}
    try:
        for name, plan in plans.items():
            folder, key_file = out / "survival" / name, out / "survival" / f"{name}.key"
            key = _key(plan)
            if key_file.exists() and key_file.read_text().strip() == key and (folder / "sweep.npz").exists():
                results[name], computed[name] = SweepResult.from_npz(folder / "sweep.npz"), False
                continue
            if executor is None:
                executor = make_executor()
            mode = "off" if progress is None else progress
            results[name] = run_sweep(plan, executor=executor, out=folder, progress=mode)
            atomic_write_text(key_file, key + "\n")
            computed[name] = True
    finally:
        if own and executor is not None:
            executor.close()
    smap, smc = results["map"].summary, results["montecarlo"].summary
    fig = Figure(figsize=(12, 8.5))
    plot_survival_maps(smap, fig.subplots(2, 2))
    fig.tight_layout()
    figs = [save_png(fig, out / "figures" / "survival_maps.png", dpi=100)]
    fig = Figure(figsize=(7, 4))
    plot_montecarlo(results["montecarlo"], ax=fig.subplots())
    fig.tight_layout()
    figs.append(save_png(fig, out / "figures" / "survival_montecarlo.png", dpi=100))
    summary = _summary(smap, smc, cfg, computed, results)
    md = _markdown(summary, cfg)
    return SurvivalSection(md, [str(p.relative_to(out)) for p in figs], summary)


def _summary(smap, smc, cfg, computed, results) -> dict:
    d, g = list(cfg.delays), list(cfg.dampings)
    neigh = {}
    for sign in ("physical", "paper"):
        for rng, label in (("none", "ideal"), (2000.0, "clipping")):
            rows = []
            for gam in g:
                rows.append(
                    [_cells(smap, gyro_sign=sign, gyro_range=rng, damping=gam, delay=x)[0]["survived"] for x in d]
                )
            neigh[f"{sign}/{label}"] = {"delays": d, "dampings": g, "survived": rows}
    fig7 = {
        f"{s}/{lab}": (_cells(smap, gyro_sign=s, gyro_range=r, damping=FIG7_GAMMA, delay=FIG7_DELAY_S) or [None])[0]
        for s in ("physical", "paper")
        for r, lab in (("none", "ideal"), (2000.0, "clipping"))
    }
    keys = ("runs", "survived", "survival_probability", "wilson95", "altitude_loss_quantiles", "lost_reasons")
    point = {
        k: None if v is None else {"survived": bool(v["survived"]), "loss_m": v["altitude_loss_quantiles"]["q50"]}
        for k, v in fig7.items()
    }
    return {
        "map": {"grid": smap["grid"], "survived_by_cell": neigh},
        "fig7_point": point,
        "montecarlo": {c["params"]["gyro_sign"]: {k: c[k] for k in keys} for c in smc["cells"]},
        "config": {
            "delays": d,
            "dampings": g,
            "samples": cfg.samples,
            "uncertainty": dict(cfg.uncertainty),
            "seed": cfg.seed,
            "duration": cfg.duration,
        },
        "computed": computed,
        "timing": {k: r.meta["timing"]["wall_s"] for k, r in results.items()},
        "files": {"map": "survival/map/sweep.csv", "montecarlo": "survival/montecarlo/sweep.csv"},
    }


def _markdown(s, cfg) -> str:
    d, g = s["config"]["delays"], s["config"]["dampings"]
    lines = [
        "## Survivability",
        "",
        "Successive triple failure of the paper's Fig. 7: motors 2 and 4 fail at 1 s, motor 3 after a delay; "
        f"passive controller, {cfg.duration:g} s runs, lost criterion of `relaxhover.metrics` "
        "(altitude loss above 10 m, thrust axis below the horizon for 0.5 s, non-finite state, or still sinking). "
        "*Ideal gyro*: the controller sees the true body rates; *clipping gyro*: it sees rates clipped at "
        "2000 deg/s.",
        "",
        "### Survival over delay and damping (nominal vehicle, one run per cell)",
        "",
        "![survival maps](figures/survival_maps.png)",
        "",
        "*Survival of the passive controller over the delay of the third failure (x) and the damping Gamma (y), "
        "one run of the nominal vehicle per cell (green: survived, red: lost); rows: physical and paper gyro "
        "sign; columns: ideal gyro and gyro clipping at 2000 deg/s.*",
        "",
    ]
    for key, tab in s["map"]["survived_by_cell"].items():
        sign, label = key.split("/")
        lines += [
            f"**{sign} gyro sign, {label} gyro** (S = survived, x = lost; rows Gamma N m s/rad, columns delay s)",
            "",
            "| Gamma \\ delay | " + " | ".join(f"{x:g}" for x in d) + " |",
            "|---" * (len(d) + 1) + "|",
        ]
        for gam, row in zip(g, tab["survived"], strict=True):
            mark = " (Fig. 7)" if gam == FIG7_GAMMA else ""
            lines.append(f"| {gam:g}{mark} | " + " | ".join("S" if v else "x" for v in row) + " |")
        lines.append("")
    lines += ["At the Fig. 7 point (delay 1 s, Gamma 0.0019):", ""]
    for k, v in s["fig7_point"].items():
        if v is not None:
            state = "survived" if v["survived"] else "lost"
            lines.append(f"- {k.replace('/', ' sign, ')} gyro: {state}, max altitude loss {v['loss_m']:.2f} m")
    unc = ", ".join(f"{k} {100 * v:g} %" for k, v in s["config"]["uncertainty"].items())
    lines += [
        "",
        f"### Monte Carlo at the Fig. 7 point (clipping gyro; true plant perturbed: {unc}; seed {s['config']['seed']})",
        "",
        "![Monte Carlo](figures/survival_montecarlo.png)",
        "",
        "*Maximum altitude loss of every Monte-Carlo run at the Fig. 7 point (clipping gyro), sorted, per gyro "
        "sign (x: lost); dashed red: the altitude loss above which a run counts as lost.*",
        "",
        "| gyro sign | runs | survived | P(survive) | Wilson 95 % | loss q05 / q50 / q95 [m] | lost reasons |",
        "|---|---|---|---|---|---|---|",
    ]
    for sign, c in s["montecarlo"].items():
        q = c["altitude_loss_quantiles"]
        qs = " / ".join("inf" if q[k] is None else f"{q[k]:.2f}" for k in ("q05", "q50", "q95"))
        lo, hi = c["wilson95"]
        reasons = ", ".join(f"{k} {n}" for k, n in c["lost_reasons"].items()) or "-"
        lines.append(
            f"| {sign} | {c['runs']} | {c['survived']} | {c['survival_probability']:.2f} | [{lo:.2f}, {hi:.2f}] "
            f"| {qs} | {reasons} |"
        )
    lines += ["", "Run tables: `survival/map/sweep.csv`, `survival/montecarlo/sweep.csv`.", ""]
    return "\n".join(lines)
