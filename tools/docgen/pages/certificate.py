"""docs/certificate.md: the results table, one row per stored ``relaxhover certify --evidence --json`` answer."""

from __future__ import annotations

from ..core import Fragment, Source

__all__ = ["SOURCES", "FRAGMENTS", "table_row", "render_table"]

_D = "relaxhover certify --damping 0.0019 --json"
#: (file stem, options after the common ones): the documented cases, in table order.
_CASES = (
    ("01_hover_brake", " --evidence"),
    ("02_hover_coast", " --evidence --failure-mode coast"),
    ("03_hover_proploss", " --evidence --failure-mode prop-loss"),
    ("04_d025_brake", " --evidence --delay 0.25"),
    ("05_d05_brake", " --evidence --delay 0.5"),
    ("06_h24_G003", " --evidence --from-relaxed-hover 2,4 --damping 0.003"),
    ("07_heavy_hover", " --evidence --vehicle minnie-heavy"),
    ("08_paper_hover", " --evidence --gyro-sign paper"),
    ("09_d1_brake", " --evidence --delay 1.0"),
    ("10_h24_G0019", " --evidence --from-relaxed-hover 2,4"),
    ("11_hover_brake_deg6", " --degree 6 --iterations 3"),
)

SOURCES = [Source(f"certify.{stem}", f"docs/results/certify/{stem}.json", _D + opts) for stem, opts in _CASES]

_HEADER = (
    "| start | vehicle | gyro sign | Gamma [N m s/rad] | failure mode | verdict | where the method stopped | degree "
    "| rigorous check | Hamilton-Jacobi evidence (not a proof) | time [s] |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|\n"
)


def _stopped(d: dict) -> str:
    s = d["search"]
    if "stored" in s:
        return "stored certificate"
    status = s.get("status", "")
    if status == "recovery":
        w = s.get("witness", {})
        return f"witness: a duty sequence enters the target (scaled distance {w['closest_scaled_distance']:.2f})"
    if status == "domain":
        return "domain: no invariant domain"
    if status == "no barrier" and s.get("eps") is None:
        return "seed: no separating polynomial (the sample sets overlap)"
    if status == "no barrier":
        why = {"stall": ", stalled", "projection": ", projected < 0 at the cap", "cap": ", at the cap"}
        return (
            f"SOS: margin eps = {s['eps']:.2f} < 0 after {s['iterations']} iterations"
            f"{why.get(s.get('stopped'), '')} (stopped subsystem)"
        )
    if status == "lift failed":
        return f"lift: SOS eps = {s['eps']:.2f} > 0, no lift to the braking transient"
    if status == "candidate":
        return f"candidate: SOS eps = {s['eps']:.2f} > 0, lifted"
    return status or "-"


def _check(d: dict) -> str:
    v = d.get("verification")
    if not v:
        return "-"
    if v.get("ok"):
        m = ", ".join(f"{k} {x:.2g}" for k, x in v["margins"].items() if x is not None)
        return f"proven in {v['boxes']} boxes (margins: {m})"
    f = v.get("failed_at") or {}
    what = "refuted" if f.get("counterexample") else "not resolved"
    return f"{f.get('condition', '?')} {what} ({v['boxes']} boxes)"


def _evidence(d: dict) -> str:
    parts = []
    for e in d.get("evidence", []):
        h, v = e["horizon_s"], e["value_at_start"]
        if e["exit"] == "avoid":
            txt = "no recovery in its domain" if e["outside"] else "a recovery in its domain"
        else:
            txt = "outside the backward-reachable set" if e["outside"] else "inside the backward-reachable set"
        parts.append(f"{h:g} s: {txt} (V = {v:+.2f})")
    return "; ".join(parts) or "-"


def table_row(d: dict) -> str:
    """Return the Markdown row of one ``relaxhover certify --json`` answer."""
    c = d["case"]
    damping = c["damping"]
    gam = f"{damping[0]:g}" if len(set(damping)) == 1 else ", ".join(f"{g:g}" for g in damping)
    verdict = "certified: no recovery exists" if d["certified"] else "not certified"
    timing = d.get("timing", {})
    run = timing["total_s"] if "total_s" in timing else sum(timing.values())
    wall = float(run) + sum(e["wall_s"] for e in d.get("evidence", []))
    cells = [
        c["start_origin"],
        c["vehicle"],
        c["gyro_sign"],
        gam,
        c["failure_mode"],
        verdict,
        _stopped(d),
        str(d["degree"]),
        _check(d),
        _evidence(d),
        f"{wall:.0f}",
    ]
    return "| " + " | ".join(x.replace("|", "/") for x in cells) + " |\n"


def render_table(*results) -> str:
    """Return the Markdown table (header and one row per answer) of ``results``."""
    return _HEADER + "".join(table_row(d) for d in results)


FRAGMENTS = [Fragment("certify.results", tuple(s.name for s in SOURCES), render_table)]
