"""docs/model.md: derived controller constants, hover and relaxed-hover states, and the sensor studies.

Sources, all under ``docs/results/model/``:

* ``relaxhover gains --json``: the LQR gains and poles of §M25, the reference-model delays ``T_att`` and
  ``T_inner``, the sensor-filter frequency and the motor time constants;
* ``relaxhover equilibrium --json``: the hover of ``minnie`` (§M6) and the relaxed hover after the Fig. 7 failures
  (the estimator-bias estimate of the Sensors section);
* ``relaxhover certify ... --json`` (slow): only the start state it reports, the state at the third failure 0.25 s
  after the double failure, per failure mode (§M11);
* ``relaxhover simulate --scenario fig7 ... --json``: the Fig. 7 runs with the sensor options of the tables;
* ``relaxhover sweep ... --json``: the gyro-range and estimator-gain sweeps of the same run.
"""

from __future__ import annotations

import math
import re

from ..core import Fragment, Source

__all__ = [
    "SOURCES",
    "FRAGMENTS",
    "loss_cell",
    "outcome",
    "lost_times",
    "sensor_table",
    "estimator_table",
    "range_table",
    "gain_table",
    "relaxed_axis",
    "bias_angle",
    "poles_text",
]

_DIR = "docs/results/model"
_F7 = "relaxhover simulate --scenario fig7 --gyro-sign {sign} {opts}--json"
_GAINS = [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 1.25, 1.5, 1.75, 2, 3]
_RANGES = [1000, 1200, 1400, 1500, 1600, 1700, 1800, 1900, 2000, 2500]
_SWEEP = "relaxhover sweep --gyro-sign paper {opts} --workers 1 --no-plots --progress off --out {{tmp}}/sweep --json"
_START = "relaxhover certify --damping 0.0019 --delay 0.25 --failure-mode {mode} --degree 2 --iterations 1 --json"

#: (name, extra simulate options): the Fig. 7 runs of the Sensors section, for both gyro signs.
_RUNS = (
    ("ideal", ""),
    ("g2000", "--gyro-range 2000 "),
    ("g2000_cf1", "--gyro-range 2000 --attitude complementary "),
    ("g2000_cf05", "--gyro-range 2000 --attitude complementary --attitude-gain 0.5 "),
    ("g2000_cf2", "--gyro-range 2000 --attitude complementary --attitude-gain 2 "),
    ("cf1", "--attitude complementary "),
)
#: Paper-sign runs that only the clipping table and its prose use.
_EXTRA = (
    ("g2000_noise", "--gyro-range 2000 --sensor-noise gyro=0.01,accel=0.05 "),
    ("g2000_30s", "--gyro-range 2000 --duration 30 "),
)


def _sim(name: str, sign: str, opts: str) -> Source:
    """One Fig. 7 run; the tests re-run three paper-sign runs (ideal, clipping, estimator), the rest only
    ``python -m tools.docgen make`` (the tests' time budget)."""
    tag = "paper" if sign == "paper" else "phys"
    return Source(
        f"model.fig7_{tag}_{name}",
        f"{_DIR}/fig7_{tag}_{name}.json",
        _F7.format(sign=sign, opts=opts),
        quick=sign == "paper" and name in ("ideal", "g2000", "cf1"),
    )


SOURCES = [
    Source("model.gains", f"{_DIR}/gains.json", "relaxhover gains --json", quick=True),
    Source("model.hover", f"{_DIR}/hover.json", "relaxhover equilibrium --json", quick=True),
    Source(
        "model.relaxed_hover",
        f"{_DIR}/relaxed_hover_234_paper.json",
        "relaxhover equilibrium --failed 2,3,4 --gyro-sign paper --damping 0.0019 --json",
        quick=True,
    ),
    *(
        Source(f"model.start_{m.replace('-', '_')}", f"{_DIR}/start_{m.replace('-', '_')}.json", _START.format(mode=m))
        for m in ("brake", "coast", "prop-loss")
    ),
    *(_sim(n, "paper", o) for n, o in _RUNS + _EXTRA),
    *(_sim(n, "physical", o) for n, o in _RUNS),
    Source(
        "model.sweep_range",
        f"{_DIR}/sweep_gyro_range.json",
        _SWEEP.format(opts="--vary gyro_range=" + ",".join(map(str, _RANGES))),
        quick=False,
    ),
    Source(
        "model.sweep_gain",
        f"{_DIR}/sweep_attitude_gain.json",
        _SWEEP.format(
            opts="--set attitude=complementary --vary gyro_range=2000,none --vary attitude_gain="
            + ",".join(f"{g:g}" for g in _GAINS)
        ),
        quick=False,
    ),
]

_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine", 10: "ten"}


# ---------------------------------------------------------------- formatting helpers


def loss_cell(x) -> str:
    """An altitude loss in a sweep table, m: one decimal below 10 m, whole metres above."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.0f}" if x >= 10 else f"{x:.1f}"


def _m(x: float) -> str:
    """An altitude in the run tables, m: two decimals below 10 m, one above."""
    return f"{x:.2f} m" if abs(x) < 10 else f"{x:.1f} m"


def _lost_at(summary: dict) -> tuple[str, float | None]:
    """``(reason, time)`` of a lost run from its ``lost_reason`` ("... (from t = 3.480 s)")."""
    reason = summary.get("lost_reason") or "lost"
    m = re.match(r"^(.*) \(from t = ([-+\d.eE]+) s\)$", reason)
    return (m.group(1), float(m.group(2))) if m else (reason, None)


def outcome(summary: dict) -> str:
    """``recovered`` or ``lost from T s`` for one ``relaxhover simulate --json`` summary."""
    if not summary["lost"]:
        return "recovered"
    _, t = _lost_at(summary)
    return "lost" if t is None else f"lost from {t:.2f} s"


def lost_times(*runs) -> str:
    """What the lost runs have in common: "altitude loss above 10 m from t = A to B s" (or "from t = A s")."""
    reasons = {_lost_at(d["summary"])[0] for d in runs}
    times = sorted(t for d in runs if (t := _lost_at(d["summary"])[1]) is not None)
    text = "; ".join(sorted(reasons))
    if not times:
        return text
    if times[0] == times[-1]:
        return f"{text} from t = {times[0]:.3f} s"
    return f"{text} from t = {times[0]:.3f} to {times[-1]:.3f} s"


def _rates(s: dict) -> str:
    return ", ".join(f"{x:.1f}" for x in s["max_abs_rates"]) + " rad/s"


def _sensors(d: dict) -> dict:
    """The sensor settings of a simulate run (``None`` in its options = the ideal set)."""
    return d["options"].get("sensors") or {}


def _gyro_label(d: dict, ideal: str = "none") -> str:
    s = _sensors(d)
    rng = s.get("gyro_range_deg_s")
    text = ideal if rng is None else f"{rng:g} deg/s"
    noise = []
    if s.get("gyro_noise"):
        noise.append(f"gyro {s['gyro_noise']:g} rad/s")
    if s.get("accel_noise"):
        noise.append(f"accel {s['accel_noise']:g} m/s^2")
    return text + (", noise " + ", ".join(noise) if noise else "")


def _attitude_label(d: dict) -> str:
    s = _sensors(d)
    if s.get("attitude", "ideal") == "ideal":
        return "ideal (true)"
    return f"complementary, k_P = {s['attitude_gain']:g}"


def _saturation(s: dict) -> str:
    t0 = s.get("first_gyro_saturation_time")
    if t0 is None:
        return "never"
    return f"from {t0:.2f} s, {s['gyro_saturated_time']:.1f} s in total"


# ---------------------------------------------------------------- sensors section: the Fig. 7 run tables


def sensor_table(*runs) -> str:
    """The table of the Fig. 7 run with a clipping gyro: one row per ``relaxhover simulate --json`` answer."""
    dur = runs[0]["options"]["duration"]
    rng = runs[0]["summary"]["gyro_range_deg_s"]
    lines = [
        f"| gyro | outcome ({dur:g} s) | max altitude loss | final altitude offset | max p, q, r (true) "
        f"| true rate beyond {rng:g} deg/s |",
        "|---|---|---|---|---|---|",
    ]
    for d in runs:
        s = d["summary"]
        lines.append(
            f"| {_gyro_label(d, 'ideal (no clipping)')} | {outcome(s)} | {_m(s['max_altitude_loss'])} "
            f"| {_m(s['final_altitude_offset'])} | {_rates(s)} | {_saturation(s)} |"
        )
    return "\n".join(lines)


def estimator_table(*runs) -> str:
    """The table of the Fig. 7 run with the attitude estimator: one row per ``relaxhover simulate --json``."""
    lines = [
        "| gyro | attitude | outcome | max altitude loss | final altitude offset | max p, q, r (true) | steady spin |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in runs:
        s = d["summary"]
        lines.append(
            f"| {_gyro_label(d)} | {_attitude_label(d)} | {outcome(s)} | {_m(s['max_altitude_loss'])} "
            f"| {_m(s['final_altitude_offset'])} | {_rates(s)} | {s['steady_spin_rate']:.1f} rad/s |"
        )
    return "\n".join(lines)


def relaxed_spin(d: dict) -> str:
    """The steady spin rate of a run, rad/s and deg/s."""
    w = d["summary"]["steady_spin_rate"]
    return f"{w:.1f} rad/s ({math.degrees(w):.0f} deg/s)"


def long_run(d: dict) -> str:
    """How a long run ends: its outcome, final altitude offset and steady spin."""
    s = d["summary"]
    dur = d["options"]["duration"]
    state = "ends recovered" if not s["lost"] else f"is {outcome(s)}"
    return (
        f"the {dur:g} s run {state} (final altitude offset {_m(s['final_altitude_offset'])}, "
        f"steady spin {s['steady_spin_rate']:.1f} rad/s)"
    )


def physical_pair(ideal: dict, clipped: dict) -> str:
    """The physical-sign Fig. 7 run with and without clipping."""
    lost = [d["summary"]["lost"] for d in (ideal, clipped)]
    if all(lost):
        return f"is lost with or without clipping ({lost_times(ideal, clipped)})"
    if not any(lost):
        return "recovers with or without clipping"
    which = "without" if lost[0] else "with"
    return f"is lost {which} clipping only ({lost_times(ideal if lost[0] else clipped)})"


def physical_all(*runs) -> str:
    """How many of the physical-sign estimator runs are lost, and from when."""
    n = len(runs)
    lost = [d for d in runs if d["summary"]["lost"]]
    word = _WORDS.get(n, str(n))
    if len(lost) == n:
        return f"every one of these {word} runs is lost ({lost_times(*lost)})"
    if not lost:
        return f"none of these {word} runs is lost"
    return f"{len(lost)} of these {word} runs are lost ({lost_times(*lost)})"


def spinup(d: dict) -> str:
    """When the true body rates of a run first exceed the gyro range."""
    return f"{d['summary']['first_gyro_saturation_time']:.2f} s"


def steady_spin(d: dict) -> str:
    """The steady spin rate of a run, rad/s."""
    return f"{d['summary']['steady_spin_rate']:.1f} rad/s"


# ---------------------------------------------------------------- sensors section: the sweeps


def _cells(sweep: dict, dim: str) -> list[tuple]:
    """``(value of dim, other params, survived, median loss)`` per cell of a one-sample sweep."""
    out = []
    for c in sweep["cells"]:
        if c["runs"] != 1:
            raise ValueError("the model page expects one run per sweep cell")
        rest = {k: v for k, v in c["params"].items() if k != dim}
        out.append((c["params"][dim], rest, c["survived"] == 1, c["altitude_loss_quantiles"]["q50"]))
    return out


def range_table(sweep: dict, run: dict) -> str:
    """The gyro-range sweep: outcome and altitude loss per range; the loss criteria from a simulate ``run``."""
    cells = _cells(sweep, "gyro_range")
    head = "| gyro range, deg/s | " + " | ".join(f"{v:g}" for v, *_ in cells) + " |"
    rule = "|---|" + "---|" * len(cells)
    out = "| outcome | " + " | ".join("recovered" if ok else "lost" for _, _, ok, _ in cells) + " |"
    loss = "| max altitude loss, m | " + " | ".join(loss_cell(x) for *_, x in cells) + " |"
    crit = run["summary"]["criteria"]
    names = {"altitude-loss": f"altitude loss above {crit['max_altitude_loss_m']:g} m"}
    reasons = set()
    for c in sweep["cells"]:
        reasons |= set(c.get("lost_reasons", {}))
    note = "(lost = " + ", ".join(names.get(r, r) for r in sorted(reasons)) if reasons else "(no run is lost"
    saved = [(v, x) for v, _, ok, x in cells if ok]
    if saved:
        v, x = min(saved)
        note += f"; the lowest range that recovers, {v:g} deg/s, does so with a {loss_cell(x)} m dip"
    return "\n".join([head, rule, out, loss, "", note + ".)"])


def range_lost(sweep: dict) -> str:
    """The ranges at which the run is lost: "from 1800 deg/s down" when they are the lowest ones."""
    cells = sorted(_cells(sweep, "gyro_range"))
    lost = [v for v, _, ok, _ in cells if not ok]
    if not lost:
        return "recovers at every range of the sweep"
    if [v for v, *_ in cells[: len(lost)]] == lost:
        return f"is lost from {lost[-1]:g} deg/s down"
    return "is lost at " + ", ".join(f"{v:g}" for v in lost) + " deg/s"


def range_margin(sweep: dict) -> str:
    """How much lower than 2000 deg/s the highest range that loses the run is, in per cent."""
    lost = [v for v, _, ok, _ in _cells(sweep, "gyro_range") if not ok and v < 2000]
    if not lost:
        raise ValueError("no gyro range below 2000 deg/s loses the run")
    return f"{100 * (2000 - max(lost)) / 2000:.0f} %"


def _gain_rows(sweep: dict) -> dict:
    rows: dict = {}
    for gain, rest, ok, loss in _cells(sweep, "attitude_gain"):
        rows.setdefault(str(rest.get("gyro_range")), []).append((gain, ok, loss))
    return rows


def gain_table(sweep: dict) -> str:
    """The estimator-gain sweep: altitude loss per gain, one row per gyro range, recovered runs in bold."""
    rows = _gain_rows(sweep)
    gains = [g for g, _, _ in next(iter(rows.values()))]
    lines = [
        "| k_P, rad/s | " + " | ".join(f"{g:g}" for g in gains) + " |",
        "|---|" + "---|" * len(gains),
    ]
    for rng, cells in rows.items():
        label = "no clipping" if rng == "none" else f"{float(rng):g} deg/s"
        vals = [f"**{loss_cell(x)}**" if ok else loss_cell(x) for _, ok, x in cells]
        lines.append(f"| {label} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def gain_unclipped_upto(sweep: dict) -> str:
    """The largest gain up to which every gain of the sweep recovers with an unclipped gyro."""
    cells = sorted(_gain_rows(sweep)["none"])
    top = None
    for g, ok, _ in cells:
        if not ok:
            break
        top = g
    if top is None:
        raise ValueError("the unclipped gyro loses the run at the smallest gain")
    return f"{top:g} rad/s"


def gain_clipped(sweep: dict) -> str:
    """Where the clipping gyro's run recovers over the gain."""
    cells = sorted(_gain_rows(sweep)["2000.0"])
    saved = [(g, x) for g, ok, x in cells if ok]
    if not saved:
        return "is lost at every gain"
    if len(saved) == 1:
        g, x = saved[0]
        return f"is lost at every gain but {g:g} rad/s, where it recovers with a {loss_cell(x)} m dip"
    return "recovers only at " + ", ".join(f"{g:g}" for g, _ in saved) + " rad/s"


def gain_clipped_count(sweep: dict, default: dict) -> str:
    """The clipping gyro's run at the default gain and how many gains of the sweep lose it."""
    cells = _gain_rows(sweep)["2000.0"]
    lost = sum(not ok for _, ok, _ in cells)
    at_default = "lost at the default gain" if default["summary"]["lost"] else "recovered at the default gain"
    return f"{at_default} and at {lost} of the {len(cells)} gains above"


# ---------------------------------------------------------------- estimator bias, gains, states


def _spin_axis(eq: dict) -> tuple[list, float, float]:
    """``(Omega_b, |Omega|, beta)`` of a relaxed hover (equilibrium JSON); beta = angle from body z, rad."""
    w = eq["omega_body"]
    mag = math.sqrt(sum(x * x for x in w))
    return w, mag, math.acos(abs(w[2]) / mag)


def relaxed_axis(eq: dict) -> str:
    """The spin-axis angle from body z and the spin rate of a relaxed hover."""
    _, mag, beta = _spin_axis(eq)
    return f"`beta` = {math.degrees(beta):.0f} deg, `|Omega|` = {mag:.1f} rad/s"


def bias_angle(eq: dict, gain: float = 1.0, range_deg_s: float = 2000.0) -> str:
    """The closed form ``delta ~ sin(beta) sqrt(k_P^2 + dr^2) / |y|`` at a relaxed hover (equilibrium JSON).

    Unclipped, ``dr = 0`` and ``y = Omega``; clipped, ``y`` is ``Omega`` clipped per axis at the range.
    """
    w, mag, beta = _spin_axis(eq)
    lim = math.radians(range_deg_s)
    y = [max(-lim, min(lim, x)) for x in w]
    dr = abs(w[2]) - abs(y[2])
    ymag = math.sqrt(sum(x * x for x in y))
    free = math.degrees(math.sin(beta) * gain / mag)
    clip = math.degrees(math.sin(beta) * math.hypot(gain, dr) / ymag)
    return (
        f"~ {free:.1f} deg with an unclipped gyro and ~ {clip:.1f} deg with the {range_deg_s:g} deg/s gyro "
        f"(`dr` = {dr:.1f} rad/s)"
    )


def _vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x:.{digits}f}" for x in v) + "]"


def lqr_bullets(g: dict) -> str:
    """The two design bullets of §M25: lag, error/input limits and the LQR gains."""
    out = []
    for ch in ("lean", "yaw"):
        inp = g["design_inputs"][ch]
        lim = ", ".join(f"{e / inp['nu_max']:g}" for e in inp["e_max"])
        out.append(f"* {ch}: `T_h = {inp['lag']:g} s`, `e_max / Delta nu_max = [{lim}]` -> `K = {_vec(g[ch])}`;")
    out[-1] = out[-1][:-1] + "."
    return "\n".join(out)


def lqr_vs_table(g: dict) -> str:
    """Whether the designed gains round to the printed Table 2 values."""
    same = all(round(a, 4) == b for ch in ("lean", "yaw") for a, b in zip(g[ch], g["table2"][ch], strict=True))
    return "Both reproduce Table 2 to its printed digits" if same else "They differ from Table 2"


def poles_text(g: dict) -> str:
    """The closed-loop poles of both designs, conjugate pairs as ``a +- bj``."""
    parts = []
    for ch in ("lean", "yaw"):
        seen, terms = set(), []
        for re_, im in sorted(g["poles"][ch], key=lambda p: (p[0], abs(p[1]))):
            key = (round(re_, 6), round(abs(im), 6))
            if key in seen:
                continue
            seen.add(key)
            terms.append(f"{re_:.2f} +- {abs(im):.2f}j" if abs(im) > 1e-9 else f"{re_:.2f}")
        parts.append(f"{ch} " + ", ".join(terms))
    return "; ".join(parts)


def _ms(x: float, digits: int) -> str:
    return f"{1e3 * x:.{digits}f} ms"


def start_states(brake: dict, coast: dict, prop: dict) -> str:
    """The state at the third failure per failure mode (the ``case.start`` of ``relaxhover certify --json``)."""
    parts = []
    for d in (brake, coast, prop):
        c = d["case"]
        if c["failed"] != [2, 3, 4]:
            raise ValueError("expected the Fig. 7 failure set 2, 3, 4")
        r, w2, w4 = c["start"][2], c["start"][4], c["start"][6]
        what = "the bells of 2 and 4" if c["failure_mode"] == "prop-loss" else "rotors 2 and 4"
        if max(w2, w4) < 1:
            speed = "at rest"
        elif f"{w2:.0f}" == f"{w4:.0f}":
            speed = f"at {w2:.0f} rad/s"
        else:
            speed = f"at {w2:.0f} and {w4:.0f} rad/s"
        parts.append(f"`{c['failure_mode']}` r = {r:.1f} rad/s with {what} {speed}")
    return "; ".join(parts)


def _paper(*names):
    return tuple(f"model.fig7_paper_{n}" for n in names)


def _phys(*names):
    return tuple(f"model.fig7_phys_{n}" for n in names)


FRAGMENTS = [
    # §M5, §M6, §M11: hover states, motor time constants, states at the third failure
    Fragment(
        "model.hover",
        ("model.hover",),
        lambda e: f"{e['rotor_speed'][0]:.0f} rad/s at duty {e['duty'][0]:.3f}",
        inline=True,
    ),
    Fragment(
        "model.tau_brake",
        ("model.gains",),
        lambda g: _ms(g["design_inputs"]["lag_sources"]["motor_time_constants_s"]["paper"], 0),
        inline=True,
    ),
    Fragment(
        "model.tau_hover",
        ("model.gains",),
        lambda g: _ms(g["design_inputs"]["lag_sources"]["motor_time_constants_s"]["linearized"], 1),
        inline=True,
    ),
    Fragment(
        "model.start_states", ("model.start_brake", "model.start_coast", "model.start_prop_loss"), start_states, True
    ),
    # §M15, §M16, §M18, §M25, §M26: controller constants and the gain design
    Fragment(
        "model.omega_sens",
        ("model.gains",),
        lambda g: f"{g['reference_model']['sensor_filter']['omega']:.2f} rad/s",
        inline=True,
    ),
    Fragment(
        "model.t_inner",
        ("model.gains",),
        lambda g: f"{g['reference_model']['position_delay']['T_inner']:.6g} s",
        inline=True,
    ),
    Fragment(
        "model.t_att",
        ("model.gains",),
        lambda g: f"{g['reference_model']['attitude_delay']['T_att']:.6g} s",
        inline=True,
    ),
    Fragment("model.lqr", ("model.gains",), lqr_bullets),
    Fragment("model.lqr_vs_table", ("model.gains",), lqr_vs_table, inline=True),
    Fragment("model.lqr_poles", ("model.gains",), poles_text, inline=True),
    # Sensors: the clipping gyro
    Fragment("model.clip_table", _paper("ideal", "g2000", "g2000_noise"), sensor_table),
    Fragment("model.relaxed_spin", _paper("ideal"), relaxed_spin, inline=True),
    Fragment("model.clip_long", _paper("g2000_30s"), long_run, inline=True),
    Fragment("model.range_table", ("model.sweep_range", *_paper("ideal")), range_table),
    Fragment("model.range_lost", ("model.sweep_range",), range_lost, inline=True),
    Fragment("model.range_margin", ("model.sweep_range",), range_margin, inline=True),
    Fragment("model.physical_clip", _phys("ideal", "g2000"), physical_pair, inline=True),
    # Sensors: the attitude estimator
    Fragment("model.relaxed_axis", ("model.relaxed_hover",), relaxed_axis, inline=True),
    Fragment("model.bias_angle", ("model.relaxed_hover",), bias_angle, inline=True),
    Fragment(
        "model.estimator_table",
        _paper("g2000", "g2000_cf1", "g2000_cf05", "g2000_cf2", "ideal", "cf1"),
        estimator_table,
    ),
    Fragment(
        "model.estimator_physical",
        _phys("g2000", "g2000_cf1", "g2000_cf05", "g2000_cf2", "ideal", "cf1"),
        physical_all,
        inline=True,
    ),
    Fragment("model.gain_table", ("model.sweep_gain",), gain_table),
    Fragment("model.gain_unclipped_upto", ("model.sweep_gain",), gain_unclipped_upto, inline=True),
    Fragment("model.gain_clipped", ("model.sweep_gain",), gain_clipped, inline=True),
    Fragment("model.gain_clipped_count", ("model.sweep_gain", *_paper("g2000_cf1")), gain_clipped_count, inline=True),
    Fragment("model.spinup", _paper("g2000_cf1"), spinup, inline=True),
    Fragment("model.cf2_spin", _paper("g2000_cf2"), steady_spin, inline=True),
]
