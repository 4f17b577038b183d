"""docs/lqr.md: the relaxed hovers the LQR targets, its closed-loop runs and where it recovers.

Sources: ``relaxhover equilibrium --json`` (the target relaxed hovers), ``relaxhover simulate --controller
lqr --json`` (the LQR flying every failure phase from hover: minnie, minnie-heavy and a hexarotor, whose
vehicle file ``docs/results/lqr/hexarotor.toml`` is an input), a ``relaxhover sweep --set controller=lqr``
over the third-failure delay, and the full report's ``summary.json`` (the LQR taking over from the passive
controller's state, registered by :mod:`tools.docgen.pages.readme`).
"""

from __future__ import annotations

import math

from ..core import Fragment, Source

__all__ = [
    "SOURCES",
    "FRAGMENTS",
    "design_table",
    "runs_table",
    "vehicles_table",
    "delays_table",
    "scheduled_table",
    "smallest_table",
    "smallest_recovered",
]

_G = "--damping 0.0019"
_SIGNS = ("physical", "paper")
_R = "docs/results/lqr"
#: third failure 3 s after the double failure: the LQR's double-failure design has settled in its relaxed hover
_RUNS = {
    "minnie": ("minnie", "--fail 2@1 --fail 4@1 --fail 3@4"),
    "heavy": ("minnie-heavy", "--fail 2@1 --fail 4@1 --fail 3@4"),
    "hex1": (f"{_R}/hexarotor.toml", "--fail 1@1 --fail 4@4"),
    "hex3": (f"{_R}/hexarotor.toml", "--fail 2@1 --fail 4@1 --fail 6@1 --fail 1@4"),
}
_SCHEDULED = (
    "relaxhover sweep --set controller=lqr --vary delay=0,0.25,0.5,1,1.5,2 --vary failure_mode=brake,coast,prop-loss "
    "--gyro-sign both --workers 1 --no-plots --progress off --out {tmp}/sw"
)


def _eq(failed: str, sign: str) -> Source:
    stem = failed.replace(",", "")
    return Source(
        f"lqr.eq{stem}.{sign}",
        f"{_R}/equilibrium_{stem}_{sign}.json",
        f"relaxhover equilibrium --failed {failed} {_G} --gyro-sign {sign} --json",
        quick=True,
    )


def _run(key: str, sign: str) -> Source:
    vehicle, fails = _RUNS[key]
    return Source(
        f"lqr.run.{key}.{sign}",
        f"{_R}/simulate_{key}_{sign}.json",
        f"relaxhover simulate --vehicle {vehicle} {_G} --controller lqr --gyro-sign {sign} {fails} "
        "--duration 14 --json",
        quick=key == "minnie" and sign == "physical",
    )


SOURCES = [
    *(_eq(f, s) for f in ("2,3,4", "2,4") for s in _SIGNS),
    *(_run(k, s) for k in _RUNS for s in _SIGNS),
    Source("lqr.scheduled", f"{_R}/scheduled_sweep.json", _SCHEDULED, produces="sw/summary.json"),
]


def _m(x: float) -> str:
    return "lost" if x is None else f"{x:.2f} m"


# ---------------------------------------------------------------------------------------------- the target
def design_table(phys: dict, paper: dict) -> str:
    """The relaxed hover of the triple failure for both gyro signs (``relaxhover equilibrium --json``)."""
    names = ("relaxed hover `Omega_0` [rad/s]", "duty `u_0`, tilt of `n_0` from the thrust axis", "rotor speed `w_0`")
    cells = []
    for d in (phys, paper):
        om = ", ".join(f"{x:.2f}" for x in d["omega_body"])
        j = next(i for i, u in enumerate(d["duty"]) if u > 0)
        cells.append(
            (
                f"({om}), abs {d['spin_rate']:.2f}",
                f"{d['duty'][j]:.4f}, {d['tilt_deg']:.1f} deg",
                f"{d['rotor_speed'][j]:.0f} rad/s (rotor {j + 1})",
            )
        )
    out = ["| | physical sign | paper sign |", "|---|---|---|"]
    for k, name in enumerate(names):
        out.append(f"| {name} | {cells[0][k]} | {cells[1][k]} |")
    return "\n".join(out)


def spin_rate(phys: dict) -> str:
    """``~50 rad/s``: the triple-failure spin rate (physical sign)."""
    return f"~{phys['spin_rate']:.0f} rad/s"


def rotor_share(phys: dict) -> str:
    """The rotor-speed weight as a share of the relaxed hover's rotor speed."""
    from relaxhover.control import LqrWeights

    w = max(phys["rotor_speed"])
    return f"~{100 * LqrWeights().rotor_speed / w:.0f} % of the relaxed-hover rotor speed ({w:.0f} rad/s)"


def jump(double: dict, triple: dict) -> str:
    """Tilt and yaw-rate error the triple design sees when rotor 3 fails in the (2, 4) relaxed hover."""
    dot = sum(a * b for a, b in zip(double["thrust_axis_body"], triple["thrust_axis_body"], strict=True))
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, dot))))
    dr = abs(triple["omega_body"][2] - double["omega_body"][2])
    return f"tilt ~{tilt:.0f} deg, yaw rate ~{dr:.0f} rad/s off"


def double_rate(phys: dict, paper: dict) -> str:
    """Yaw rate of the (2, 4) relaxed hover, both signs."""
    return f"r = {phys['omega_body'][2]:.1f} rad/s (physical sign; {paper['omega_body'][2]:.1f} paper)"


# ------------------------------------------------------------------------------------------ closed-loop runs
def _verdict(run: dict) -> str:
    s = run["summary"]
    return "**lost**" if s["lost"] else f"recovered, {s['max_altitude_loss']:.2f} m"


def runs_table(phys: dict, paper: dict, eq_phys: dict, eq_paper: dict) -> str:
    """minnie, LQR in every phase: 2, 4 fail at 1 s, 3 at 4 s (``relaxhover simulate --controller lqr --json``)."""
    out = [
        "| gyro sign | outcome | max altitude loss [m] | peak abs p, q, r [rad/s] | steady spin rate (target) [rad/s] "
        "| final altitude offset [mm] |",
        "|---|---|---|---|---|---|",
    ]
    for sign, run, eq in (("physical", phys, eq_phys), ("paper", paper, eq_paper)):
        s = run["summary"]
        peak = ", ".join(f"{x:.0f}" for x in s["max_abs_rates"])
        out.append(
            f"| {sign} | {'lost' if s['lost'] else 'recovered'} | {s['max_altitude_loss']:.2f} | {peak} "
            f"| {s['steady_spin_rate']:.2f} ({eq['spin_rate']:.2f}) | {1e3 * s['final_altitude_offset']:+.1f} |"
        )
    return "\n".join(out)


def _failures(run: dict) -> str:
    by_t: dict = {}
    for f in run["options"]["failures"]:
        m, t = f.split("@")
        by_t.setdefault(float(t), []).append(m)
    return ", then ".join(f"{', '.join(ms)} at {t:g} s" for t, ms in sorted(by_t.items()))


_VEHICLES = (
    ("minnie-heavy (mass and inertia +20 %)", ""),
    ("hexarotor (`docs/results/lqr/hexarotor.toml`, 0.8 kg)", " (a static-hover target)"),
    ("hexarotor", ""),
)


def vehicles_table(*runs) -> str:
    """Vehicles nothing was tuned on, both signs (pairs physical, paper of ``relaxhover simulate --json``)."""
    out = ["| vehicle | failures | physical | paper |", "|---|---|---|---|"]
    for (name, note), (phys, paper) in zip(_VEHICLES, zip(runs[::2], runs[1::2], strict=True), strict=True):
        out.append(f"| {name} | {_failures(phys)}{note} | {_verdict(phys)} | {_verdict(paper)} |")
    return "\n".join(out)


# ---------------------------------------------------------------------------------------------- the delays
def smallest_recovered(delays, lost) -> float | None:
    """Smallest delay from which every larger delay recovers (None when the largest is lost)."""
    best = None
    for d, x in sorted(zip(delays, lost, strict=True), reverse=True):
        if x:
            break
        best = d
    return best


def _modes(summary: dict):
    for sign in _SIGNS:
        for mode, sw in summary["delay_sweep_modes"].get(sign, {}).items():
            yield sign, mode, sw


def delays_table(summary: dict) -> str:
    """Altitude loss after the third failure when the LQR takes over from the passive state (the report)."""
    rows = list(_modes(summary))
    delays = rows[0][2]["delay"]
    out = [
        "| d [s] | " + " | ".join(f"{d:g}" for d in delays) + " |",
        "|---|" + "---|" * len(delays),
    ]
    for sign, mode, sw in rows:
        cells = [None if lost else x for x, lost in zip(sw["lqr_loss_after_third"], sw["lqr_lost"], strict=True)]
        out.append(f"| {sign}, {mode} | " + " | ".join(_m(x) for x in cells) + " |")
    return "\n".join(out)


def _sched(sweep: dict) -> dict:
    """``{(sign, mode): {delay: (survived, loss)}}`` of the LQR sweep's cells."""
    out: dict = {}
    for c in sweep["cells"]:
        p = c["params"]
        key = (p["gyro_sign"], p.get("failure_mode", sweep["base"]["failure_mode"]))
        out.setdefault(key, {})[p["delay"]] = (c["survived"] == c["runs"], c["altitude_loss_quantiles"]["q50"])
    return out


def scheduled_table(sweep: dict) -> str:
    """Largest altitude loss of each run when the LQR flies every phase (``relaxhover sweep`` summary)."""
    cells = _sched(sweep)
    delays = sorted({d for v in cells.values() for d in v})
    out = [
        "| d [s] | " + " | ".join(f"{d:g}" for d in delays) + " |",
        "|---|" + "---|" * len(delays),
    ]
    for sign in _SIGNS:
        for (s, mode), v in cells.items():
            if s == sign:
                out.append(f"| {sign}, {mode} | " + " | ".join(_m(v[d][1] if v[d][0] else None) for d in delays) + " |")
    return "\n".join(out)


def smallest_table(summary: dict, sweep: dict) -> str:
    """Smallest delay from which every larger delay recovers: passive, LQR from the passive state, LQR throughout."""

    def fmt(best, delays):
        return f"{best:g} s" if best is not None else f"none of {min(delays):g} .. {max(delays):g} s"

    sched = _sched(sweep)
    out = [
        "| gyro sign, failure mode | passive (full report) | LQR from the passive state | LQR in every phase |",
        "|---|---|---|---|",
    ]
    seen = set()
    for sign, mode, sw in _modes(summary):
        d = sw["delay"]
        cells = [fmt(smallest_recovered(d, sw["passive_lost"]), d), fmt(smallest_recovered(d, sw["lqr_lost"]), d)]
        v = sched.get((sign, mode))
        if v:
            ds = sorted(v)
            cells.append(fmt(smallest_recovered(ds, [not v[x][0] for x in ds]), ds))
        else:
            cells.append("-")
        seen.add((sign, mode))
        out.append(f"| {sign}, {mode} | " + " | ".join(cells) + " |")
    for (sign, mode), v in sched.items():
        if (sign, mode) not in seen:
            ds = sorted(v)
            out.append(f"| {sign}, {mode} | - | - | {fmt(smallest_recovered(ds, [not v[x][0] for x in ds]), ds)} |")
    return "\n".join(out)


_EQ3 = ("lqr.eq234.physical", "lqr.eq234.paper")
FRAGMENTS = [
    Fragment("lqr.design", _EQ3, design_table),
    Fragment("lqr.spin_rate", ("lqr.eq234.physical",), spin_rate, inline=True),
    Fragment("lqr.rotor_share", ("lqr.eq234.physical",), rotor_share, inline=True),
    Fragment("lqr.jump", ("lqr.eq24.physical", "lqr.eq234.physical"), jump, inline=True),
    Fragment("lqr.double_rate", ("lqr.eq24.physical", "lqr.eq24.paper"), double_rate, inline=True),
    Fragment("lqr.runs", ("lqr.run.minnie.physical", "lqr.run.minnie.paper", *_EQ3), runs_table),
    Fragment(
        "lqr.vehicles", tuple(f"lqr.run.{k}.{s}" for k in ("heavy", "hex1", "hex3") for s in _SIGNS), vehicles_table
    ),
    Fragment("lqr.delays", ("report.summary",), delays_table),
    Fragment("lqr.scheduled", ("lqr.scheduled",), scheduled_table),
    Fragment("lqr.smallest", ("report.summary", "lqr.scheduled"), smallest_table),
]
