"""docs/ocp.md and docs/ocp-from-hover.md: the optimal benchmark's measured results and the spin-up evidence.

Sources, under ``docs/results/ocp/`` unless named otherwise:

* the full report's ``summary.json`` (``report.summary``, registered in :mod:`.readme`): the OCPs from every
  state of its delay sweep (quick grid, one start; delay 0 is the simultaneous failure from hover), the
  passive controller on the same sweep, and the spin-up evidence at the report's damping;
* the from-scratch multi-start OCP from hover (``ocp.scratch``, registered in :mod:`.readme`);
* ``python benchmarks/bench_ocp.py table --case N`` (slow): the OCP from the double-failure relaxed hover
  (the convergence table's cases that are not in the report);
* ``relaxhover ocp --gyro-sign paper --damping 0.001 --intervals 380 --json`` (slow): the bundled optimum from
  hover at Gamma = 1e-3, re-converged from its stored guess;
* ``relaxhover spinup-evidence ... --json``: the evidence at Gamma = 1e-3 (full grids, slow) and with the paper
  gyro sign (``--quick``).
"""

from __future__ import annotations

import re

from ..core import Fragment, Source

__all__ = [
    "SOURCES",
    "FRAGMENTS",
    "fmt_small",
    "ocp_rows",
    "measurements_table",
    "accuracy_table",
    "bias_summary",
    "cli_output",
    "scratch_output",
    "scratch_summary",
    "scratch_starts",
    "scratch_vs_stored",
    "passive_sweep",
    "hover_summary",
    "spins_table",
    "basins_table",
    "reach_table",
    "paper_contrast",
]

_DIR = "docs/results/ocp"
_BENCH = "python benchmarks/bench_ocp.py table --case {case}"
#: (source suffix, case index of ``bench_ocp.py table`` with both signs, extra options, state label)
_BENCH_CASES = (
    ("h24_G0.001_physical", 5, "", "(2,4) relaxed hover, Gamma = 1e-3"),
    ("h24_G0.0019_physical_starts2", 6, " --starts 2", "(2,4) relaxed hover, Gamma = 0.0019"),
    ("heavy_h24_physical", 8, "", "minnie-heavy, (2,4) relaxed hover"),
)
_HOVER_G001 = "relaxhover ocp --gyro-sign paper --damping 0.001 --intervals 380 --json"
_SPINUP_G001 = "relaxhover spinup-evidence --damping 1e-3 --json --out {tmp}/evidence"
_SPINUP_PAPER = "relaxhover spinup-evidence --gyro-sign paper --damping 1e-3 --quick --json --out {tmp}/evidence"

SOURCES = [
    *(Source(f"ocp.{n}", f"{_DIR}/{n}.json", _BENCH.format(case=c) + o) for n, c, o, _ in _BENCH_CASES),
    Source("ocp.hover_paper_G0.001", f"{_DIR}/hover_paper_G0.001.json", _HOVER_G001),
    Source("ocp.spinup_G0.001", f"{_DIR}/spinup_G0.001.json", _SPINUP_G001),
    Source("ocp.spinup_paper", f"{_DIR}/spinup_paper_quick.json", _SPINUP_PAPER),
]
_BENCH_SOURCES = tuple(f"ocp.{n}" for n, *_ in _BENCH_CASES)
_LABELS = {f"ocp.{n}": label for n, _, _, label in _BENCH_CASES}


# ------------------------------------------------------------------ helpers
def fmt_small(x, digits: int = 2) -> str:
    """A small non-negative quantity in m to ``digits`` significant digits (``0``, ``0.00058``, ``1.5e-06``)."""
    if x is None:
        return "-"
    return "0" if x == 0 else f"{x:.{digits}g}"


def _at(value, digits) -> str:
    from ocp.result import format_at

    return format_at(value, digits)


def _reason(error: str) -> str:
    """The one-line answer of a start that found no first guess (the physics sentence is in the prose)."""
    text = error.replace("no start converged: ", "")
    if "none found" in text:
        text = text[text.index("none found") :].split(";")[0]
    return text.replace("|", "/")


def ocp_rows(summary: dict, *bench) -> list[dict]:
    """One record per OCP of the tables: the report's delay sweep (brake mode), then the benchmark rows.

    Every record has ``state``, ``sign``, ``converged``, and when converged ``loss_text``, ``accuracy`` (with
    ``pure_stage``), ``iterations``, ``intervals``, ``strategy``, ``agreeing`` and ``converged_starts``;
    otherwise ``reason``.
    """
    rows = []
    for sign in ("physical", "paper"):
        for key in sorted(summary["ocp"][sign], key=float):
            r = summary["ocp"][sign][key]
            d = float(key)
            state = "from hover (delay 0 s)" if d == 0 else f"delay {d:g} s"
            row = {"state": state, "sign": sign, "converged": bool(r["converged"]), "source": "report"}
            if r["converged"]:
                row.update(
                    loss_text=r["loss_text"],
                    accuracy=r["accuracy"],
                    iterations=r["iterations"],
                    intervals=r["intervals"],
                    strategy=r["initialization"],
                    agreeing=r["starts_agreeing"],
                    converged_starts=r["starts_converged"],
                )
            else:
                row["reason"] = _reason(r["error"])
            rows.append(row)
    for name, b in bench:
        row = {"state": _LABELS.get(name, b["case"]), "sign": b["gyro_sign"], "converged": bool(b["converged"])}
        row["source"] = "bench"
        if b["converged"]:
            row.update(
                loss_text=b["accuracy"]["loss_text"],
                accuracy={**b["accuracy"], "pure_stage": b["pure_stage"]},
                iterations=b["iterations"],
                intervals=b["intervals"],
                strategy=b["strategy"],
                agreeing=b["starts_agreeing"],
                converged_starts=b["starts_converged"],
            )
        else:
            row["reason"] = _reason(b["error"])
        rows.append(row)
    return rows


def _bench_pairs(bench) -> list:
    return list(zip(_BENCH_SOURCES, bench, strict=True))


# ------------------------------------------------------------------ docs/ocp.md
def measurements_table(summary: dict, *bench) -> str:
    """The convergence table: every OCP of the report's delay sweep and of the benchmark's relaxed-hover rows."""
    out = [
        "| state (motor 3 fails) | gyro sign | converged | optimal loss | iterations | starts agreeing "
        "| first guess (intervals) / reason |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ocp_rows(summary, *_bench_pairs(bench)):
        head = f"| {r['state']} | {r['sign']} |"
        if r["converged"]:
            out.append(
                f"{head} yes, re-simulation passed | {r['loss_text']} | {r['iterations']} | "
                f"{r['agreeing']}/{r['converged_starts']} | {r['strategy']} ({r['intervals']}) |"
            )
        else:
            out.append(f"{head} no | - | - | - | {r['reason']} |")
    return "\n".join(out)


def _accuracy_rows(summary, g001, bench):
    rows = [r for r in ocp_rows(summary, *_bench_pairs(bench)) if r["converged"]]
    hover = {
        "state": "from hover, Gamma = 1e-3 (stored optimum)",
        "sign": g001["gyro_sign"],
        "converged": True,
        "loss_text": g001["accuracy"]["loss_text"],
        "accuracy": g001["accuracy"],
    }
    for r in rows:
        if r["state"].startswith("from hover") and r.get("strategy") == "stored":
            r["state"] = "from hover (stored optimum)"
    return rows + [hover]


def accuracy_table(summary: dict, g001: dict, *bench) -> str:
    """The parts of the stated accuracy of every converged OCP of the tables (and the stored Gamma = 1e-3 one)."""
    out = [
        "| state | sign | loss | re-simulation difference [m] | secondary bias [m] | pure stage [it] "
        "| secondary terms at the optimum [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in _accuracy_rows(summary, g001, bench):
        a = r["accuracy"]
        pure = a.get("pure_stage") or {}
        if pure.get("converged") and not pure.get("within_bounds"):  # the page says every bias is inside them
            raise ValueError(f"{r['state']}, {r['sign']}: the measured bias is outside its bounds")
        out.append(
            f"| {r['state']} | {r['sign']} | {r['loss_text']} | {fmt_small(a['resim_difference_m'], 1)} | "
            f"{fmt_small(a['secondary_bias_m'])} | {pure.get('iterations', '-')} | "
            f"{fmt_small(a['secondary_terms_m']['total'])} |"
        )
    return "\n".join(out)


def bias_summary(summary: dict, g001: dict, *bench) -> str:
    """What the table says about the bias of the secondary terms: the largest one, and the bound of the others."""
    rows = [r for r in _accuracy_rows(summary, g001, bench) if r["accuracy"]["secondary_bias_m"] is not None]
    rows.sort(key=lambda r: abs(r["accuracy"]["secondary_bias_m"]), reverse=True)
    top, rest = rows[0], rows[1:]
    a = top["accuracy"]
    share = abs(a["secondary_bias_m"]) / a["resim_tolerance_m"]
    text = (
        f"The secondary terms bias the loss by at most {abs(rest[0]['accuracy']['secondary_bias_m']) * 1e3:.2g} mm "
        f"on every row but one: on {top['state']} ({top['sign']} sign) the pure stage moves the loss from "
        f"{a['loss_m']:.4f} to {a['loss_pure_m']:.4f} m, a bias of {a['secondary_bias_m'] * 100:.1f} cm, "
        f"{100 * share:.0f} % of the re-simulation tolerance."
    )
    accs = [r["accuracy"] for r in rows]
    if all(a["resim_tolerance_m"] >= abs(a["secondary_bias_m"]) + (a["starts_spread_m"] or 0) for a in accs):
        text += " The re-simulation tolerance is the largest part of the stated uncertainty on every row."
    return text


def heavy_bias(heavy: dict) -> str:
    """Inline: the measured bias of the minnie-heavy optimum against its secondary terms ``S(x*)``."""
    a = heavy["accuracy"]
    return f"{a['secondary_bias_m'] * 100:.1f} cm with `S(x*)` = {a['secondary_terms_m']['total'] * 1e3:.1f} mm"


def heavy_fallback(summary: dict, g001: dict, *bench) -> str:
    """Inline: the fallback bound at the minnie-heavy loss, and the largest bias measured in the tables."""
    heavy = bench[_BENCH_SOURCES.index("ocp.heavy_h24_physical")]["accuracy"]
    biggest = max(abs(r["accuracy"]["secondary_bias_m"] or 0) for r in _accuracy_rows(summary, g001, bench))
    from ocp.accuracy import FALLBACK_BIAS_FACTOR, LOSS_ABS, LOSS_REL

    fallback = FALLBACK_BIAS_FACTOR * (LOSS_ABS + LOSS_REL * heavy["loss_m"])
    return (
        f"{fallback * 100:.1f} cm at {_at(heavy['loss_m'], heavy['digits'])} m, where the largest bias measured "
        f"is {biggest * 100:.1f} cm"
    )


_TIMES = re.compile(r", \d+(?:\.\d+)? s(?=;|$)", re.M)


def cli_output(meta: dict) -> str:
    """What ``relaxhover ocp`` prints for ``meta`` (``relaxhover.cli.ocp.summary_text``), without the wall times."""
    from relaxhover.cli.ocp import summary_text

    return _TIMES.sub("", summary_text(meta))


def accuracy_example(meta: dict) -> str:
    """A code block: the command of the stored Gamma = 1e-3 optimum and what it prints."""
    return f"```\n$ {_HOVER_G001.replace(' --json', '')}\n{cli_output(meta)}\n```"


def starts_example(b: dict) -> str:
    """One sentence: the two starts from the (2,4) relaxed hover (``bench_ocp.py table --case 6 --starts 2``)."""
    a = b["accuracy"]
    d = a["digits"]
    shown = [_at(x, d) for x in b["losses"]]
    losses = f"both {shown[0]} m" if len(set(shown)) == 1 else " and ".join(f"{x} m" for x in shown)
    agree = "both converge and agree" if b["starts_agreeing"] == b["starts"] == 2 else "converge"
    return (
        "Example, from the physical-sign (2,4) relaxed hover at Gamma = 0.0019 (`relaxhover ocp --failed 2,3,4 "
        "--damping 0.0019 --x0 x0.npy --quick --starts 2`, `x0.npy` the state of `Equilibrium.plant_state()`; the "
        f"same solve as `{_BENCH.format(case=6)} --starts 2`): "
        f"the LQR rollout and the state continuation {agree} (start losses {losses} on the quick grid, spread "
        f"{_at(a['starts_spread_m'], d)} m; the best, refined onto {b['intervals']} intervals, "
        f"**{a['loss_text']}**), {b['iterations']} iterations of the best start."
    )


def spin0(b: dict) -> str:
    """Inline: the spin rate of the initial state of a benchmark row."""
    return f"{b['spin0']:.1f} rad/s"


def loss_text_at(sign: str, delay: str):
    """Inline render: the report's optimal loss from the delay sweep state ``delay`` (e.g. ``"0.25"``)."""

    def render(summary: dict) -> str:
        return summary["ocp"][sign][delay]["loss_text"]

    return render


def iterations_at(sign: str, delay: str):
    """Inline render: the iterations of the report's OCP from the delay sweep state ``delay``."""

    def render(summary: dict) -> str:
        return str(summary["ocp"][sign][delay]["iterations"])

    return render


def passive_sweep(summary: dict) -> str:
    """One sentence: the passive controller on the report's delay sweep, per gyro sign."""
    parts = []
    lead = "Passive controller on the same sweep (the report's delay sweep, `relaxhover.simulate`): "
    for sign in ("physical", "paper"):
        s = summary["delay_sweep"][sign]
        runs = list(zip(s["delay"], s["passive_loss_after_third"], s["passive_lost"], strict=True))
        lost = [d for d, _, x in runs if x]
        kept = [(d, v) for d, v, x in runs if not x]
        falls = [v for _, v, x in runs if x]
        if not kept:
            text = (
                f"{sign} sign lost at every delay {lost[0]:g}-{lost[-1]:g} s (falls {min(falls):.0f}-"
                f"{max(falls):.0f} m)"
            )
        else:
            text = f"{sign} sign lost for d <= {lost[-1]:g} s" if lost else f"{sign} sign never lost"
            text += (
                f", recovered from {kept[0][0]:g} s ("
                + ", ".join(f"{v:.2f}" for _, v in kept)
                + " m at "
                + ", ".join(f"{d:g}" for d, _ in kept)
                + " s)"
            )
        parts.append(text)
    return lead + "; ".join(parts) + "."


def scratch_command(meta: dict) -> str:
    """The from-scratch command as the reader types it."""
    cmd = f"relaxhover ocp --gyro-sign {meta['gyro_sign']} --damping {meta['damping'][0]:g}"
    cmd += " --quick" if meta.get("quick") else ""
    cmd += f" --from-scratch --starts {meta['starts']}"
    ex = meta.get("start_executor") or {}
    if ex.get("kind") == "local" and ex.get("workers", 1) > 1:
        cmd += f" --workers {ex['workers']}"
    return cmd


def scratch_output(meta: dict) -> str:
    """A code block: the from-scratch command and what it prints (wall times left out)."""
    return f"```\n$ {scratch_command(meta)}\n{cli_output(meta)}\n```"


def scratch_grid(meta: dict) -> str:
    """Inline: the grid of the from-scratch solve."""
    return f"{meta['intervals']} intervals, {meta['rk4_substeps']} RK4 sub-steps"


def _losses(meta):
    return [s["max_altitude_loss"] for s in meta["initialization"]["starts"] if s["converged"]]


def scratch_range(meta: dict, word: str = "to") -> str:
    """Inline: the range of the from-scratch starts' losses, at the accuracy of the result."""
    d = meta["accuracy"]["digits"]
    ls = _losses(meta)
    return f"{_at(min(ls), d)} {word} {_at(max(ls), d)} m"


def scratch_loss(meta: dict) -> str:
    """Inline: the from-scratch result with its accuracy."""
    return meta["accuracy"]["loss_text"]


def scratch_summary(meta: dict) -> str:
    """The paragraph under the from-scratch output: the best start and the spread that the accuracy counts."""
    a = meta["accuracy"]
    d = a["digits"]
    n = meta["starts_converged"]
    text = (
        f"The best of the {meta['starts']} starts is start {meta['best_start']}, stated as **{a['loss_text']}**: "
        f"the {n} converged starts end in local optima between {scratch_range(meta, 'and')}, and the uncertainty "
        f"rule counts that spread ({_at(a['starts_spread_m'], d)} m)"
    )
    zero = _at(0.0, d)
    if _at(a["resim_difference_m"], d) == zero and _at(abs(a["secondary_bias_m"] or 0.0), d) == zero:
        text += "; its re-simulation difference and the bias of the secondary terms round to zero at this accuracy"
    return text + "."


def scratch_starts(meta: dict) -> str:
    """The table of the from-scratch starts, and the stages of the best one."""
    d = meta["accuracy"]["digits"]
    out = ["| start | first guess | converged | iterations | loss |", "|---|---|---|---|---|"]
    for i, s in enumerate(meta["initialization"]["starts"], 1):
        best = " (best)" if i == meta["best_start"] else ""
        loss = "-" if s["max_altitude_loss"] is None else f"{_at(s['max_altitude_loss'], d)} m{best}"
        out.append(
            f"| {i} | {s['strategy']} | {'yes' if s['converged'] else 'no'} | {s['iterations_total']} | {loss} |"
        )
    stages = meta["initialization"]["stages"]
    parts = []
    guess = ""
    for st in stages:
        kind = "the hard stage" if st["hard"] else f"a soft stage at weight {st['value']:g}"
        parts.append(f"{kind} ({st['iterations']} iterations)")
        lqr = (st.get("pulse") or {}).get("lqr_after_pulse") or {}
        if lqr.get("reached"):
            guess = (
                f"its spin-up profile, then the LQR from {lqr['switch_time_s']:.2f} s (a "
                f"{lqr['max_altitude_loss']:.1f} m rollout)"
            )
    text = f"Start {meta['best_start']}" + (f" begins with {guess}:" if guess else ":") + " " + ", then ".join(parts)
    return "\n".join(out) + "\n\n" + text + "."


def scratch_vs_stored(meta: dict, summary: dict) -> str:
    """The paragraph that compares the from-scratch result with the bundled optimum (the report's from-hover row)."""
    st = summary["ocp"][meta["gyro_sign"]]["0.00"]
    if st.get("initialization") != "stored":
        raise ValueError("the report's from-hover OCP did not start from the stored optimum")
    sa, a = st["accuracy"], meta["accuracy"]
    own = a["uncertainty_m"] - (a["starts_spread_m"] or 0)  # the best start's accuracy without the spread
    diff = a["loss_m"] - sa["loss_m"]
    d = 2
    verdict = "more than" if diff > sa["uncertainty_m"] + own else "within"
    return (
        "**The bundled optimum is not reproduced from scratch.** "
        f"Without `--from-scratch`, `auto` starts from the bundled optimum (`ocp/data/guess-*.npz`, found by the "
        f"pulse strategy): its hard stage re-converges in {st['iterations']} iterations to **{sa['loss_text']}** "
        f"(re-simulation passed; the report's row from hover), a validated local optimum of the model. The best "
        f"from-scratch start is {_at(diff, d)} m above it, {verdict} the two optima's own accuracies together "
        f"({_at(sa['uncertainty_m'], d)} m + {_at(own, d)} m)."
    )


# ------------------------------------------------------------------ docs/ocp-from-hover.md
def hover_summary(g001: dict, meta: dict, summary: dict) -> str:
    """The table at the top of docs/ocp-from-hover.md: the optimum from hover per gyro sign and damping."""
    st = summary["ocp"]["paper"]["0.00"]
    ph = summary["ocp"]["physical"]["0.00"]
    rng = scratch_range(meta)
    lines = [
        "| gyro sign | Gamma [N m s/rad] | optimal max altitude loss | notes |",
        "|---|---|---|---|",
        f"| paper | {g001['damping'][0]:g} | **{g001['accuracy']['loss_text']}** | the bundled optimum "
        f"({g001['intervals']} intervals), re-converged from its stored guess, re-simulation passed; not "
        f"re-computed from scratch (`{_HOVER_G001.replace(' --json', '')}`) |",
        f"| paper | {meta['damping'][0]:g} | **{meta['accuracy']['loss_text']}** from scratch | the best of "
        f"{meta['starts']} ranked starts; their local optima span {rng} (`{scratch_command(meta)}`; "
        '`docs/ocp.md`, "From hover, paper sign, from scratch") |',
        f"| paper | {meta['damping'][0]:g} | {st['loss_text']}, stored | the bundled optimum ({st['intervals']} "
        "intervals): it re-converges and validates, but the from-scratch starts do not find it |",
    ]
    opts = summary["options"]
    verdict = summary["delay_sweep"]["physical"]["verdicts"][0]
    if ph["converged"]:
        lines.append(f"| physical | {opts['damping']:g} | **{ph['loss_text']}** | the report's optimum from hover |")
    else:
        lines.append(
            f"| physical | {opts['damping']:g} | **{verdict['text']}** | the report's answer from hover: no spin-up "
            "from rest into the relaxed hover is known; the rotor resonance blocks the ones tried (below) |"
        )
    return "\n".join(lines)


def _col(*evidence):
    return [f"Gamma = {e['damping'][2]:g}" for e in evidence]


def spins_table(g001: dict, summary: dict) -> str:
    """The steady-spin branches at Gamma = 1e-3 (``ocp.spinup_G0.001``) and at the report's damping."""
    evs = (g001, summary["spinup_evidence"])
    rows = [
        ("relaxed hover (duty, (p, q, r) rad/s)",
         lambda e: f"{e['target']['duty']:.3f}, ({', '.join(f'{x:.2f}' for x in e['target']['omega'])})"),
        ("relaxed-hover branch: stable down to duty (r, w)",
         lambda e: f"{e['stability_limit']['duty']:.4f} ({e['stability_limit']['r']:.2f} rad/s, "
                   f"{e['stability_limit']['w']:.0f} rad/s)"),
        ("fold (duty, r, w)",
         lambda e: f"**{e['fold']['duty']:.4f}, {e['fold']['r']:.2f} rad/s, {e['fold']['w']:.1f} rad/s**"),
        ("beyond the fold", lambda e: "unstable: it runs off to a fast spin about body x"),
        ("branch through rest",
         lambda e: f"{'stable at every duty' if e['rest_branch']['all_stable'] else 'not stable everywhere'} "
                   f"from 0 to {e['rest_branch']['duty_max']:.2f}: a flat spin about body y, abs(Omega) up to "
                   f"{e['rest_branch']['omega_max']:.0f} rad/s, r between {e['rest_branch']['r_range'][0]:.1f} and "
                   f"{e['rest_branch']['r_range'][1]:+.1f} rad/s"),
    ]  # fmt: skip
    out = ["| | " + " | ".join(_col(*evs)) + " |", "|---|" + "---|" * len(evs)]
    out += [f"| {name} | " + " | ".join(f(e) for e in evs) + " |" for name, f in rows]
    return "\n".join(out)


def basins_table(g001: dict, summary: dict) -> str:
    """The basins of the stable members at Gamma = 1e-3 and at the report's damping."""
    out = [
        "| Gamma | duty | steady r [rad/s] | converges from r0 <= (p0 = q0 = 0) | (p0, q0 at the steady values) "
        "| share of the grid |",
        "|---|---|---|---|---|---|",
    ]
    for e in (g001, summary["spinup_evidence"]):
        target = e["target"]["duty"]
        for b in e["basins"]:
            duty = f"{b['duty']:.3f}" + (" (relaxed hover)" if abs(b["duty"] - target) < 1e-9 else "")
            out.append(
                f"| {e['damping'][2]:g} | {duty} | {b['r']:.1f} | {b['r0_pq0']:.0f} | {b['r0_pq_steady']:.0f} | "
                f"{100 * b['fraction']:.0f} % |"
            )
    return "\n".join(out)


def reach_table(g001: dict, summary: dict) -> str:
    """The most negative yaw rate reached from rest, at Gamma = 1e-3 and at the report's damping."""
    evs = (g001, summary["spinup_evidence"])
    head = "| horizon | " + " | ".join(
        f"{c}: any p, q | {c}: abs(p), abs(q) <= {e['pq_bound']:g} rad/s" for c, e in zip(_col(*evs), evs, strict=True)
    )
    out = [head + " |", "|---|" + "---|---|" * len(evs)]
    for rows in zip(*(e["reachable"] for e in evs), strict=True):
        cells = " | ".join(f"{r['r_any']:.1f} | {r['r_bounded']:.1f}" for r in rows)
        out.append(f"| {rows[0]['t']:g} s | {cells} |")
    return "\n".join(out)


def paper_contrast(e: dict) -> str:
    """The paragraph on the paper sign (``relaxhover spinup-evidence --gyro-sign paper --quick --json``)."""
    f, rb, bs = e["fold"], e["rest_branch"], e["basins"]
    r0 = [b["r0_pq0"] for b in bs]
    share = [100 * b["fraction"] for b in bs]
    first = e["reachable"][0]
    lo, hi = (0.0 if abs(x) < 0.5 else x for x in rb["r_range"])  # no "-0"
    return (
        f"**The paper sign, for contrast** (`--gyro-sign paper --quick`, Gamma = {e['damping'][2]:g}): the same two "
        f"branches exist (fold at duty {f['duty']:.4f}, r = {f['r']:.2f} rad/s; the branch through rest spins the "
        f"wrong way, r from {lo:.0f} to {hi:+.0f} rad/s), but the basins of the "
        f"relaxed-hover branch are wide: at p0 = q0 = 0 they start at r0 <= {max(r0):.0f} to {min(r0):.0f} rad/s "
        f"(duty {bs[0]['duty']:.2f} to the relaxed hover, {min(share):.0f}-{max(share):.0f} % of the grid), and "
        f"the beam search reaches r = {first['r_any']:.0f} rad/s within {first['t']:g} s. Without the resonance "
        "the tumble hands the body to the right branch; the optimum above does exactly that."
    )


_ALL_BENCH = _BENCH_SOURCES
_ACC = ("report.summary", "ocp.hover_paper_G0.001", *_ALL_BENCH)

FRAGMENTS = [
    Fragment("ocp.measurements", ("report.summary", *_ALL_BENCH), measurements_table),
    Fragment("ocp.accuracy_table", _ACC, accuracy_table),
    Fragment("ocp.bias_summary", _ACC, bias_summary),
    Fragment("ocp.heavy_bias", ("ocp.heavy_h24_physical",), heavy_bias, inline=True),
    Fragment("ocp.heavy_fallback", _ACC, heavy_fallback, inline=True),
    Fragment("ocp.accuracy_example", ("ocp.hover_paper_G0.001",), accuracy_example),
    Fragment("ocp.starts_example", ("ocp.h24_G0.0019_physical_starts2",), starts_example),
    Fragment("ocp.resolved_case_spin", ("ocp.h24_G0.0019_physical_starts2",), spin0, inline=True),
    Fragment("ocp.paper_d025_loss", ("report.summary",), loss_text_at("paper", "0.25"), inline=True),
    Fragment("ocp.hover_stored_loss", ("report.summary",), loss_text_at("paper", "0.00"), inline=True),
    Fragment("ocp.passive_sweep", ("report.summary",), passive_sweep),
    Fragment("ocp.scratch_loss", ("ocp.scratch",), scratch_loss, inline=True),
    Fragment("ocp.scratch_range", ("ocp.scratch",), scratch_range, inline=True),
    Fragment("ocp.scratch_grid", ("ocp.scratch",), scratch_grid, inline=True),
    Fragment("ocp.scratch_output", ("ocp.scratch",), scratch_output),
    Fragment("ocp.scratch_summary", ("ocp.scratch",), scratch_summary),
    Fragment("ocp.scratch_starts", ("ocp.scratch",), scratch_starts),
    Fragment("ocp.scratch_vs_stored", ("ocp.scratch", "report.summary"), scratch_vs_stored),
    Fragment("ocp-from-hover.summary", ("ocp.hover_paper_G0.001", "ocp.scratch", "report.summary"), hover_summary),
    Fragment("ocp-from-hover.spins", ("ocp.spinup_G0.001", "report.summary"), spins_table),
    Fragment("ocp-from-hover.basins", ("ocp.spinup_G0.001", "report.summary"), basins_table),
    Fragment("ocp-from-hover.reach", ("ocp.spinup_G0.001", "report.summary"), reach_table),
    Fragment("ocp-from-hover.paper", ("ocp.spinup_paper",), paper_contrast),
]
