"""Markdown and HTML of the comparison report and its figures (PNG via Agg; every file written atomically)."""

from __future__ import annotations

import base64
import html
import json
import math
import time
from pathlib import Path

__all__ = [
    "bracket_text",
    "closing_lines",
    "publish",
    "render_html",
    "figure_caption",
    "metrics_table_md",
    "survival_md",
    "EXTRA_SECTIONS",
    "add_section",
]


def _fmt(v, nd=2):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{nd}f}"
    return str(v)


def metrics_table_md(summary) -> str:
    """Render the per-scenario metrics table as Markdown."""
    rows = [
        "| scenario | gyro sign | passive loss [m] | passive | best possible response | ratio | settle passive [s] | "
        "peak p,q,r passive [deg/s] | > 2000 deg/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary["metrics_table"]:
        peak = ", ".join(f"{v:.0f}" for v in r["passive_peak_rates_deg_s"])
        best = (r.get("best_response") or {}).get("text", "-")
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.2g}"
        rows.append(
            f"| {r['label']} | {r['gyro_sign']} | {_fmt(r['passive_loss_after_last_failure'])} | "
            f"{'lost' if r['passive_lost'] else 'recovered'} | {best} | {ratio} | "
            f"{_fmt(r['passive_settle_time'])} | {peak} | {_fmt(r['passive_above_gyro_range'])} |"
        )
    return "\n".join(rows)


def _equilibria_md(summary) -> str:
    rows = [
        "| failed | gyro sign | exists | feasible | spin rate [rad/s] | [deg/s] | > gyro range | tilt [deg] | duty |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for g, eqs in summary["equilibria"].items():
        for e in eqs:
            duty = " ".join(f"{v:.3f}" for v in e["duty"]) if e["exists"] else "-"
            rows.append(
                f"| {','.join(map(str, e['failed'])) or '-'} | {g} | {_fmt(e['exists'])} | {_fmt(e['feasible'])} | "
                f"{_fmt(e['spin_rate'])} | {_fmt(e['spin_rate_deg_s'], 0)} | {_fmt(e['above_gyro_range'])} | "
                f"{_fmt(e['tilt_deg'], 1)} | {duty} |"
            )
    return "\n".join(rows)


def _delay_md(summary) -> str:
    rows = [
        "| delay [s] | gyro sign | failure mode | passive loss after 3rd failure [m] | passive | LQR loss [m] | "
        "LQR | best possible response |",
        "|---|---|---|---|---|---|---|---|",
    ]
    modes = summary.get("delay_sweep_modes") or {g: {"brake": sw} for g, sw in summary["delay_sweep"].items()}
    for g, by_mode in modes.items():
        for mode, sw in by_mode.items():
            lq = sw.get("lqr_loss_after_third") or [None] * len(sw["delay"])
            ll = sw.get("lqr_lost") or [None] * len(sw["delay"])
            verdicts = sw.get("verdicts") or [None] * len(sw["delay"])
            for d, p, lost, lql, lqlost, v in zip(
                sw["delay"], sw["passive_loss_after_third"], sw["passive_lost"], lq, ll, verdicts, strict=True
            ):
                lqs = "-" if lqlost is None else ("lost" if lqlost else "recovered")
                rows.append(
                    f"| {d:.2f} | {g} | {mode} | {_fmt(p)} | {'lost' if lost else 'recovered'} | {_fmt(lql)} | "
                    f"{lqs} | {v['text'] if v else '-'} |"
                )
    return "\n".join(rows)


def bracket_text(bracket: dict) -> str:
    """Say what is known of the smallest third-failure delay the best possible response survives."""
    lo, hi = bracket.get("certified_lost_up_to"), bracket.get("optimum_from")
    parts = []
    if lo is not None:
        parts.append(f"certified lost up to {_fmt(lo)} s")
    if hi is not None:
        parts.append(f"optimum found from {_fmt(hi)} s")
    return "; ".join(parts) if parts else "not bracketed (no optimum and no certificate at the ends of the sweep)"


def closing_lines(summary: dict) -> list[str]:
    """Return the lines ``relaxhover report`` prints when it finishes: the verdicts by sign and failure mode.

    Parameters
    ----------
    summary : dict
        The report's ``summary.json`` (docs/reference/summary-json.md).

    Returns
    -------
    list of str
        Per gyro sign and failure mode the smallest survived third-failure delay (passive, LQR) and the best
        possible response; per sign the simultaneous triple failure.
    """

    def fmt(v):
        return "none of the sweep" if v is None else f"{v:g} s"

    out = []
    for g, by_mode in summary["delay_sweep_modes"].items():
        for mode, sw in by_mode.items():
            out.append(
                f"smallest survived third-failure delay, {g}, {mode}: passive "
                f"{fmt(sw['smallest_survived_delay'])}, LQR {fmt(sw.get('smallest_survived_delay_lqr'))}; "
                f"best possible response: {bracket_text(sw['optimal_bracket'])}"
            )
    for row in summary["metrics_table"]:
        if row["scenario"] == "triple":
            best = (row.get("best_response") or {}).get("text", "-")
            out.append(
                f"simultaneous triple failure, {row['gyro_sign']}: passive "
                f"{'lost' if row['passive_lost'] else 'recovered'}, "
                f"loss {row['passive_loss_after_last_failure']:.2f} m; best possible response: {best}"
            )
    return out


def survival_md(summary) -> str:
    """Headline table: smallest third-failure delay of the sweep each controller survives, per gyro sign and mode."""
    rows = [
        "| gyro sign | failure mode | passive INDI/WLS [s] | failure-aware LQR [s] | best possible response |",
        "|---|---|---|---|---|",
    ]
    modes = summary.get("delay_sweep_modes") or {g: {"brake": sw} for g, sw in summary["delay_sweep"].items()}
    for g, by_mode in modes.items():
        for mode, sw in by_mode.items():

            def cell(v):
                return "none in the sweep" if v is None else _fmt(v)

            best = bracket_text(sw["optimal_bracket"]) if "optimal_bracket" in sw else "-"
            rows.append(
                f"| {g} | {mode} | {cell(sw['smallest_survived_delay'])} | "
                f"{cell(sw.get('smallest_survived_delay_lqr'))} | {best} |"
            )
    return "\n".join(rows)


#: Extra report sections: callables ``section(summary, cfg, vehicle) -> (title, markdown)`` appended after the
#: delay sweep (e.g. a survivability or a spin-up evidence section); register with :func:`add_section`.
EXTRA_SECTIONS: list = []


def add_section(fn):
    """Register an extra report section (see :data:`EXTRA_SECTIONS`); returns ``fn``."""
    if fn not in EXTRA_SECTIONS:
        EXTRA_SECTIONS.append(fn)
    return fn


def _motors(motors) -> str:
    m = [str(v) for v in motors]
    return f"motor {m[0]}" if len(m) == 1 else f"motors {', '.join(m[:-1])} and {m[-1]}"


def figure_caption(name: str, cfg) -> str:
    """Say what a figure of the report shows.

    Parameters
    ----------
    name : str
        Figure name (file ``figures/NAME.png``): ``gamma_sweep``, ``delay_sweep``,
        ``ocp_vs_passive_<sign>`` or ``passive_<scenario>_<sign>`` with scenario ``double``, ``fig7``
        or ``triple``; or one of the spin-up evidence figures ``spinup_spin_family``,
        ``spinup_spin_basins``, ``spinup_reachable_yaw``.
    cfg : analysis.report.build.ReportConfig
        The failure sets, the time of the first failure (s) and the damping Gamma (N m s/rad).

    Returns
    -------
    str
        One or two sentences (Markdown inline text).

    Raises
    ------
    ValueError
        ``name`` is not a figure of the report.
    """
    dbl, trp = _motors(cfg.failed_double), _motors(cfg.failed_triple)
    third = _motors([m for m in cfg.failed_triple if m not in cfg.failed_double])
    t1 = cfg.first_failure_s
    signs = " and ".join(cfg.gyro_signs) + (" gyro signs" if len(cfg.gyro_signs) > 1 else " gyro sign")
    fixed = {
        "gamma_sweep": f"Relaxed-hover spin rate against the rotational damping Gamma after the double failure "
        f"({dbl}) and the triple failure ({trp}), {signs}; the red line is the 2000 deg/s gyro range (the paper's "
        "flight test lost the vehicle when the yaw gyro saturated); dotted: the Gamma of Table 1 and of Fig. 7.",
        "delay_sweep": f"Altitude loss after the third failure ({third}) against its delay after the double failure "
        f"({dbl}): passive controller (x: lost) and the optimal response from the state the vehicle is in at the "
        "third failure.",
        "spinup_spin_family": "Steady spins of the vehicle on its one working rotor at constant duty: body rates "
        "r, p, q and the largest eigenvalue real part against the duty; stable solid, unstable dashed, with the "
        "fold, the loss of stability and the relaxed hover marked.",
        "spinup_spin_basins": "Initial roll and pitch rates (p0, q0) from which the one-rotor spin converges (green) "
        "under the constant duty, at four initial yaw rates r0, rotor at its steady speed; star: the steady spin.",
        "spinup_reachable_yaw": "Most negative yaw rate reached from rest over time by a bounded search over duty "
        "sequences, with and without a bound on |p|, |q|; dashed: the yaw rate from which each basin is entered, "
        "dotted: the relaxed hover's yaw rate.",
    }
    if name in fixed:
        return fixed[name]
    kind, _, sign = name.rpartition("_")
    gam = f"Gamma = {cfg.damping:g} N m s/rad"
    if kind == "ocp_vs_passive":
        return (
            f"Altitude change, body rates, rotor speeds and applied duty after the simultaneous failure of {trp} "
            f"from hover, {sign} gyro sign, {gam}: the optimal response (IPOPT, dashed) against the passive "
            "controller (solid); red lines: the 2000 deg/s gyro range."
        )
    scenario = {
        "passive_double": f"the double failure of {dbl} at {t1:g} s",
        "passive_fig7": f"the successive triple failure of the paper's Fig. 7 ({dbl} at {t1:g} s, {third} at "
        f"{t1 + 1.0:g} s)",
        "passive_triple": f"the simultaneous failure of {trp} at {t1:g} s",
    }
    if kind in scenario:
        return (
            f"Position (NED), body rates, rotor speeds and duty commands of the passive controller after "
            f"{scenario[kind]}, {sign} gyro sign, {gam}."
        )
    raise ValueError(f"no caption for the report figure {name!r}")


def _markdown(cfg, veh, summary, figures) -> str:
    lines = [
        f"# relaxhover report: {veh.name}",
        "",
        f"Passive INDI/WLS fault-tolerant controller (Beyer et al., EuroGNC 2022) against the optimal (IPOPT) "
        f"response, vehicle `{veh.name}`, damping Gamma = {cfg.damping:g} N m s/rad in the closed-loop runs and OCPs, "
        f"gyro signs: {', '.join(cfg.gyro_signs)}{' (quick settings)' if cfg.quick else ''}; OCPs on the "
        f"{cfg.ocp_grid} grid ({'8' if cfg.ocp_grid == 'quick' else '10'} intervals per terminal revolution, refined "
        "where the fine re-simulation asks for it).",
        "",
        "## Headline",
        "",
    ]
    for g, sw in summary["delay_sweep"].items():
        trip = next(r for r in summary["metrics_table"] if r["scenario"] == "triple" and r["gyro_sign"] == g)
        best = (trip.get("best_response") or {}).get("text", "-")
        if sw["smallest_survived_delay"] is not None:
            survives = (
                f"smallest delay of the third failure the passive controller survives in the sweep: "
                f"{_fmt(sw['smallest_survived_delay'])} s (survives every delay from "
                f"{_fmt(sw['survives_all_delays_from'])} s)."
            )
        else:
            survives = (
                f"the passive controller survives none of the delays of the sweep "
                f"({', '.join(_fmt(d) for d in sw['delay'])} s)."
            )
        lines.append(
            f"- **{g}** gyro sign (failure mode brake): simultaneous triple failure: passive "
            f"{'lost' if trip['passive_lost'] else 'recovered'} "
            f"(altitude loss {_fmt(trip['passive_loss_after_last_failure'])} m), best possible response: {best}; "
            + survives
        )
    lines += [
        "",
        "Smallest delay of the third failure (after the double failure) that each controller survives; "
        "the LQR and the optimum take over at the third failure from the passive controller's state. For the "
        "best possible response the delay is bracketed: certified lost (no duty signal recovers, "
        "docs/certificate.md) up to one delay, an optimum found from another:",
        "",
        survival_md(summary),
    ]
    lines += [
        "",
        "## Metrics per scenario",
        "",
        metrics_table_md(summary),
        "",
        "Definitions: " + "; ".join(f"*{k}*: {v}" for k, v in summary["definitions"].items()),
        "",
    ]
    lines += ["## Figures", ""]
    for name in figures:
        lines += [f"![{name}](figures/{name}.png)", "", f"*{figure_caption(name, cfg)}*", ""]
    lines += [
        "## Relaxed-hover equilibria (vehicle damping)",
        "",
        _equilibria_md(summary),
        "",
        "## Delay sweep",
        "",
        _delay_md(summary),
        "",
    ]
    if summary.get("from_hover_physical_md"):
        lines += ["## From hover, physical gyro sign", "", summary["from_hover_physical_md"], ""]
    for section in EXTRA_SECTIONS:
        title, body = section(summary, cfg, veh)
        lines += [f"## {title}", "", body, ""]
    for body in summary.get("extra_sections_md", []):
        lines += [body.strip(), ""]
    lines += ["## Optimal benchmark (IPOPT) and certificates", ""]
    modes = summary.get("ocp_modes") or {g: {"brake": runs} for g, runs in summary["ocp"].items()}
    for g, by_mode in modes.items():
        for mode, runs in by_mode.items():
            sw = summary["delay_sweep_modes"][g][mode] if "delay_sweep_modes" in summary else {}
            verdicts = dict(zip((f"{d:.2f}" for d in sw.get("delay", [])), sw.get("verdicts", []), strict=True))
            for d, o in runs.items():
                v = verdicts.get(d) or {}
                head = f"- {g}, {mode}, delay {d} s: "
                if not o["converged"]:
                    lines.append(head + f"**{v.get('text', 'no optimum found')}** ({v.get('reason') or o['error']})")
                    continue
                acc = o.get("accuracy") or {}
                spread = f", spread {_fmt(o['starts_spread'], 3)} m" if o.get("starts_spread") is not None else ""
                resim = ""
                if acc:
                    resim = (
                        f"; re-simulation {_fmt(acc.get('resim_difference_m'), 3)} m, secondary terms "
                        f"{_fmt(acc.get('secondary_bias_m'), 3)} m"
                    )
                lines.append(
                    head + f"{v.get('text', 'loss ' + _fmt(o['max_altitude_loss']) + ' m')}, status "
                    f"{o['status']}, {o['iterations']} iterations, {_fmt(o['wall_time_s'], 1)} s, "
                    f"initialization: {o['initialization']} (a local optimum; {o.get('starts_agreeing')} of "
                    f"{o.get('starts_converged')} converged starts agree{spread}{resim})"
                )
    lines += [
        "",
        f"Result files: `results/*.npz` (+ `.meta.json`); all numbers: `summary.json`. "
        f"Total wall time {_fmt(summary['timing']['total_wall_s'], 1)} s.",
        "",
    ]
    return "\n".join(lines)


_STYLE = (
    "body{font-family:sans-serif;max-width:70em;margin:2em auto}table{border-collapse:collapse;"
    "font-size:0.85em}td,th{border:1px solid #bbb;padding:2px 6px}"
)


def _markdown_parser():
    """CommonMark with GitHub tables; raw HTML in the text is escaped, never passed through."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")

    def image(renderer, tokens, idx, options, env):
        tok = tokens[idx]
        src = tok.attrGet("src") or ""
        alt = html.escape(renderer.renderInlineAsText(tok.children or [], options, env))
        data = env.get("pngs", {}).get(Path(src).stem)
        shown = f"data:image/png;base64,{base64.b64encode(data).decode()}" if data is not None else src
        return f'<img alt="{alt}" title="{html.escape(src)}" src="{shown}" style="max-width:100%">'

    md.add_render_rule("image", image)
    return md


def _only(inline, first: str, last: str | None = None) -> bool:
    kids = inline.children or []
    return bool(kids) and kids[0].type == first and (last is None or kids[-1].type == last)


def _figures(tokens) -> list:
    """Turn a paragraph that starts with an image into ``<figure>``: the image, then a ``<figcaption>``.

    The caption is the rest of that paragraph, or the next paragraph when it is all emphasis
    (``*caption*`` on its own line after the image), followed by a link to the figure's file.
    """
    from markdown_it.token import Token

    out, i = [], 0
    while i < len(tokens):
        tok = tokens[i]
        if not (tok.type == "paragraph_open" and not tok.hidden and _only(tokens[i + 1], "image")):
            out.append(tok)
            i += 1
            continue
        inline, close = tokens[i + 1], tokens[i + 2]
        image, rest = inline.children[0], inline.children[1:]
        while rest and rest[0].type in ("softbreak", "hardbreak"):
            rest = rest[1:]
        i += 3
        if not rest and i + 2 < len(tokens) and tokens[i].type == "paragraph_open":
            if _only(tokens[i + 1], "em_open", "em_close"):
                rest = tokens[i + 1].children
                i += 3
        src = html.escape(image.attrGet("src") or "")
        link = f'<a href="{src}">{src}</a>'
        cap = [Token("html_inline", "", 0, content="<figcaption>"), *rest]
        cap.append(Token("html_inline", "", 0, content=(f" ({link})" if rest else link) + "</figcaption>"))
        inline.children = [image, *cap]
        tok.tag = close.tag = "figure"
        out += [tok, inline, close]
    return out


def render_html(md_text: str, pngs: dict) -> str:
    """Render the report's Markdown as one self-contained HTML page.

    Parameters
    ----------
    md_text : str
        The report in CommonMark with GitHub-style tables (``report.md``).
    pngs : dict
        PNG bytes by figure name; an image ``figures/NAME.png`` whose ``NAME`` is a key is embedded
        (base64), any other image stays a link to its file.

    Returns
    -------
    str
        The HTML page: headings, lists, emphasis, tables; every figure in a ``<figure>`` with its
        caption and a link to its PNG file.
    """
    md = _markdown_parser()
    env = {"pngs": pngs}
    tokens = _figures(md.parse(md_text, env))
    body = md.renderer.render(tokens, md.options, env)
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>relaxhover report</title>"
        f"<style>{_STYLE}</style></head><body>\n{body}</body></html>\n"
    )


def _from_hover_physical(cfg, veh, summary, pngs) -> str | None:
    """Render the simultaneous-failure-from-hover result (physical sign) when no optimum was found.

    A short plain result for the simultaneous failure from hover with the physical sign, with the spin-up
    evidence of :func:`analysis.spinup.evidence.evidence_section` (its figures are added to ``pngs`` as
    ``spinup_*``). None when the case is not in the report or an optimum exists.
    """
    import tempfile

    if "physical" not in cfg.gyro_signs or summary["ocp"]["physical"]["0.00"]["converged"]:
        return None
    reason = summary["ocp"]["physical"]["0.00"].get("error") or "no start converged"
    head = (
        f"**None found.** No optimal transition from hover into the relaxed hover was found with the physical "
        f"gyro sign ({reason})."
    )
    try:
        from analysis.spinup.evidence import evidence_section

        with tempfile.TemporaryDirectory() as td:
            md, figs, ev = evidence_section(
                td,
                vehicle=veh,
                gyro_sign="physical",
                damping=cfg.damping,
                quick=cfg.quick,
                failed=tuple(cfg.failed_triple),
            )
            for f in figs:
                f = Path(f)
                pngs[f"spinup_{f.stem}"] = f.read_bytes()
                name = f"spinup_{f.stem}"
                md = md.replace(
                    f"![{f.name}]({f.name})", f"\n![{name}](figures/{name}.png)\n\n*{figure_caption(name, cfg)}*\n"
                )
        summary["spinup_evidence"] = ev
        return head + "\n\nThe evidence (steady-spin family, basins, reachable yaw rate):\n\n" + md
    except Exception as exc:  # noqa: BLE001 - the evidence is supplementary; say why it is missing
        return head + f"\n\n(The spin-up evidence could not be computed: {' '.join(str(exc).split())[:200]}.)"


def publish(out: Path, cfg, veh, plan, summary, t0, extra=None):
    """Render everything in memory, then write each file atomically (results, figures, md, html, json).

    ``extra``: an optional section with ``markdown`` (its own ``##`` heading, figure links
    ``figures/NAME.png``) and ``figures`` (paths of PNGs already written under ``out/figures``), e.g. the
    survivability section of :func:`analysis.report.survival.survival_section`.

    Parameters
    ----------
    out : Path
        Report folder: ``results/``, ``figures/``, ``report.md``, ``report.html`` and ``summary.json`` go here.
    cfg : analysis.report.build.ReportConfig
        The report options (gyro signs, failure sets, first failure time in s, damping in N m s/rad).
    veh : relaxhover.vehicle.Vehicle
        The vehicle.
    plan : plan of :func:`analysis.report.build.build_plan`
        Its tasks, all run: each task's ``path`` is its result file, copied to ``results/<name>.npz``.
    summary : dict
        Content of ``summary.json`` (:func:`analysis.report.summary.compute_summary` plus options, versions and
        timing); completed in place with ``total_wall_s``, the figure list and the extra sections.
    t0 : float
        ``time.perf_counter()`` at the start of the report, s (for the total wall time).
    extra : analysis.report.survival.SurvivalSection, optional
        The extra section described above.
    """
    from matplotlib.figure import Figure

    import ocp
    from analysis.report.plots import plot_delay_sweep, plot_gamma_sweep, plot_ocp_vs_passive
    from relaxhover.io import atomic_write_bytes, meta_path, to_jsonable
    from relaxhover.plotting import plot_fig7, png_bytes
    from relaxhover.simulate import SimulationResult

    files: dict = {}
    for t in plan.tasks.values():
        src = Path(t.path)
        files[f"results/{t.name}.npz"] = src.read_bytes()
        if meta_path(src).exists():
            files[f"results/{t.name}.meta.json"] = meta_path(src).read_bytes()
    pngs: dict = {}
    fig = Figure(figsize=(7, 4.5))
    plot_gamma_sweep(summary, ax=fig.subplots())
    pngs["gamma_sweep"] = png_bytes(fig, dpi=110, tight=True)
    fig = Figure(figsize=(7, 4.5))
    plot_delay_sweep(summary, ax=fig.subplots())
    pngs["delay_sweep"] = png_bytes(fig, dpi=110, tight=True)
    for g in cfg.gyro_signs:
        if summary["ocp"][g]["0.00"]["converged"]:
            sim = SimulationResult.from_npz(plan.tasks[f"sim_triple_{g}"].path)
            opt = ocp.OcpResult.from_npz(plan.tasks[f"ocp_0.00_{g}"].path)
            fig = Figure(figsize=(8, 10))
            plot_ocp_vs_passive(opt, sim, cfg.first_failure_s, axes=fig.subplots(4, 1, sharex=True))
            fig.suptitle(f"simultaneous triple failure {cfg.failed_triple}, {g} gyro sign: optimal vs passive")
            pngs[f"ocp_vs_passive_{g}"] = png_bytes(fig, dpi=110, tight=True)
        for sc in ("double", "fig7", "triple"):
            res = SimulationResult.from_npz(plan.tasks[f"sim_{sc}_{g}"].path)
            fig = Figure(figsize=(10, 7))
            plot_fig7(res, axes=fig.subplots(2, 2, sharex=True))
            fig.suptitle(f"passive controller, {sc}, {g} gyro sign")
            pngs[f"passive_{sc}_{g}"] = png_bytes(fig, dpi=110, tight=True)
    main_figures = list(pngs)
    summary["from_hover_physical_md"] = _from_hover_physical(cfg, veh, summary, pngs)
    if extra is not None:
        for f in extra.figures:
            f = Path(out) / f if not Path(f).is_absolute() else Path(f)
            pngs[f.stem] = f.read_bytes()
        summary["extra_sections_md"] = [extra.markdown]
    for name, data in pngs.items():
        files[f"figures/{name}.png"] = data
    summary["timing"]["total_wall_s"] = time.perf_counter() - t0
    summary["figures"] = [f"figures/{n}.png" for n in pngs]
    md = _markdown(cfg, veh, summary, main_figures)
    files["report.md"] = md.encode()
    files["report.html"] = render_html(md, pngs).encode()
    files["summary.json"] = (json.dumps(to_jsonable(summary), indent=2) + "\n").encode()
    for rel, data in files.items():
        atomic_write_bytes(out / rel, data)
