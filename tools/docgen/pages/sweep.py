"""docs/sweep.md: survival of the passive controller on minnie, from the full report and small sweeps.

The survival maps and the Monte Carlo at the Fig. 7 point are the report's survivability section
(``docs/results/report/summary.json``, registered by :mod:`tools.docgen.pages.readme`); the one-parameter
Monte Carlos are ``relaxhover sweep`` runs whose ``summary.json`` is stored under ``docs/results/sweep/``.
"""

from __future__ import annotations

from ..core import Fragment, Source

__all__ = ["SOURCES", "FRAGMENTS", "survival_map", "results_block", "quantile"]

#: One uncertain parameter at a time at the Fig. 7 point, paper sign, the clipping gyro, 10 samples.
ONE_AT_A_TIME = (("mass", "1%"), ("mass", "5%"), ("k", "5%"), ("d", "10%"), ("inertia", "10%"))
_WHAT = {
    "mass": "the mass",
    "inertia": "the inertia tensor",
    "k": "the thrust coefficient",
    "d": "the drag coefficient",
    "rotor_inertia": "the rotor inertia",
    "torque_constant": "the motor torque constant",
    "resistance": "the motor resistance",
    "battery_voltage": "the battery voltage",
}


def _one(param: str, pct: str) -> Source:
    stem = f"{param}{pct.rstrip('%')}"
    return Source(
        f"sweep.mc.{stem}",
        f"docs/results/sweep/mc_{stem}.json",
        f"relaxhover sweep --gyro-sign paper --set gyro_range=2000 --samples 10 --uncertainty {param}={pct} "
        "--workers 1 --no-plots --progress off --out {tmp}/sw",
        produces="sw/summary.json",
        quick=stem == "mass1",  # the tests re-run one; python -m tools.docgen make re-runs all
    )


SOURCES = [_one(p, s) for p, s in ONE_AT_A_TIME]


def quantile(x) -> str:
    """An altitude-loss quantile in m at two significant digits (whole metres from 100 m; inf when null)."""
    if x is None:
        return "inf"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.2g}"


_MAPS = (("paper", "ideal"), ("paper", "clipping"), ("physical", "ideal"), ("physical", "clipping"))


def survival_map(surv: dict) -> list[str]:
    """Table lines: one row per Gamma, one column per (gyro sign, gyro), S/x per delay."""
    cells = surv["map"]["survived_by_cell"]
    first = cells["/".join(_MAPS[0])]
    delays = " / ".join(f"{d:g}" for d in first["delays"])
    head = [f"{s}, {g} gyro" + (f": {delays}" if i == 0 else "") for i, (s, g) in enumerate(_MAPS)]
    out = ["| Gamma \\ delay [s] | " + " | ".join(head) + " |", "|---|" + "---|" * len(_MAPS)]
    for i, gam in enumerate(first["dampings"]):
        row = [" ".join("S" if x else "x" for x in cells[f"{s}/{g}"]["survived"][i]) for s, g in _MAPS]
        out.append(f"| {gam:g} | " + " | ".join(row) + " |")
    return out


def _loss(x: float) -> str:
    return f"{x:.0f} m" if abs(x) >= 100 else f"{x:.2f} m"


def _fig7(surv: dict, rng: float) -> str:
    pts = surv["fig7_point"]
    parts = []
    for sign in ("paper", "physical"):
        ideal, clip = pts[f"{sign}/ideal"], pts[f"{sign}/clipping"]
        if ideal["survived"] == clip["survived"]:
            verb = "recovers" if ideal["survived"] else "is lost"
            parts.append(
                f"the {sign} sign {verb} with an ideal gyro (max altitude loss {_loss(ideal['loss_m'])}) and with the "
                f"{rng:g} deg/s clipping gyro ({_loss(clip['loss_m'])})"
            )
        else:
            parts.append(
                f"the {sign} sign {'recovers' if ideal['survived'] else 'is lost'} with an ideal gyro (max altitude "
                f"loss {_loss(ideal['loss_m'])}) and {'recovers' if clip['survived'] else 'is lost'} with the "
                f"{rng:g} deg/s clipping gyro ({_loss(clip['loss_m'])})"
            )
    return "; ".join(parts)


def _mc(cell: dict) -> str:
    lo, hi = cell["wilson95"]
    q = cell["altitude_loss_quantiles"]
    return (
        f"{cell['survived']} of {cell['runs']} survive, P = {cell['survival_probability']:.2f}, Wilson 95 % "
        f"[{lo:.3f}, {hi:.3f}], altitude-loss quantiles q05 / q50 / q95 = "
        f"{quantile(q['q05'])} / {quantile(q['q50'])} / {quantile(q['q95'])} m"
    )


def results_block(summary: dict, *one_at_a_time) -> str:
    """The survival map, the Fig. 7 point, the Monte Carlo (the report) and the one-parameter sweeps."""
    surv = summary["survivability"]
    cfg = surv["config"]
    rng = next(r for r in dict(surv["map"]["grid"])["gyro_range"] if r != "none")
    lines = ["Survival over delay x Gamma (S = survived, x = lost):", "", *survival_map(surv), ""]
    lines.append(f"* At the Fig. 7 point (delay 1 s, Gamma 0.0019): {_fig7(surv, rng)}.")
    unc = ", ".join(
        f"{k} {100 * v:g} %" + (" per axis" if k == "inertia" else "") for k, v in cfg["uncertainty"].items()
    )
    mc = surv["montecarlo"]
    lines.append(
        f"* Monte Carlo at the Fig. 7 point with the clipping gyro, {cfg['samples']} samples, true plant perturbed "
        f"({unc} relative standard deviation), seed {cfg['seed']}: paper sign {_mc(mc['paper'])}; physical sign "
        f"{_mc(mc['physical'])}."
    )
    parts, worst = [], None
    for s in one_at_a_time:
        ((param, sd),) = s["uncertainty"].items()
        c = s["overall"]
        parts.append(f"{param} {100 * sd:g} %: {c['survived']}/{c['runs']}")
        if worst is None or c["survival_probability"] < worst[1]:
            worst = (param, c["survival_probability"])
    s0 = one_at_a_time[0]
    lines.append(
        f"* One parameter at a time (paper sign, the clipping gyro, {s0['samples']} samples each, seed "
        f"{s0['seed']}; `relaxhover sweep --gyro-sign paper --set gyro_range={s0['base']['gyro_range']:g} "
        f"--samples {s0['samples']} --uncertainty P=S%`): {', '.join(parts)}; the recovery of Fig. 7 is most "
        f"sensitive to {_WHAT.get(worst[0], worst[0])}."
    )
    return "\n".join(lines)


FRAGMENTS = [Fragment("sweep.results", ("report.summary", *(s.name for s in SOURCES)), results_block)]
