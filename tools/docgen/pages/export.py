"""docs/export.md: sizes, self-check and cost of the exported C controller step.

Sources: the JSON summary of ``relaxhover export-controller --json`` for the default (early-exit WLS) export
and for the unrolled one (parameter file ``docs/results/export/unrolled.toml``, an input), and the Markdown
block that ``benchmarks/bench_export.py`` prints (timings on the machine it ran on, the operation counts and
the Cortex-M4F estimate), stored as text.
"""

from __future__ import annotations

import re

from ..core import Fragment, Source

__all__ = ["SOURCES", "FRAGMENTS", "bench_value", "m4f", "replay_value"]

_R = "docs/results/export"
SOURCES = [
    Source(
        "export.default",
        f"{_R}/export_default.json",
        "relaxhover export-controller --out {tmp}/ctrl --json",
        quick=False,  # the export itself is checked by tests/test_export.py
    ),
    Source(
        "export.unrolled",
        f"{_R}/export_unrolled.json",
        f"relaxhover export-controller --params {_R}/unrolled.toml --out {{tmp}}/ctrl --json",
    ),
    Source(
        "export.bench",
        f"{_R}/bench_export.txt",
        "python benchmarks/bench_export.py --out {tmp}/bench_export.txt",
        produces="bench_export.txt",
    ),
]


# --------------------------------------------------------------------------------- the export's summary
def work(d: dict) -> str:
    """Work sizes of the nested functions."""
    w = d["work"]
    return f"{w['sz_w']} reals, {w['sz_arg']} argument and {w['sz_res']} result pointers"


def work_reals(d: dict) -> str:
    """Size of the work array of the nested functions."""
    return f"{d['work']['sz_w']} reals"


def symbols(d: dict) -> str:
    """Undefined symbols of the double-precision object (``nm -u``)."""
    return "`" + " ".join(d["check"]["double"]["undefined_symbols"]) + "`"


def replay_value(d: dict, real: str, what: str) -> float:
    """A deviation of the export's self-check replay (``what``: ``abs`` or ``scaled``)."""
    text = " ".join(d["check"][real]["replay"])
    m = re.search(rf"max {what} deviation ([0-9.eE+-]+)", text)
    if m is None:
        raise ValueError(f"no max {what} deviation in the {real} replay: {text!r}")
    return float(m.group(1))


def double_deviation(d: dict) -> str:
    """Largest absolute deviation of the C double step from the Python step."""
    return f"{replay_value(d, 'double', 'abs'):g}"


def float_deviation(d: dict) -> str:
    """Largest scaled deviation of the C float step (relative to each output's largest magnitude)."""
    return f"{replay_value(d, 'float', 'scaled'):.2g}"


def iterations(d: dict) -> str:
    """WLS iterations of the test-vector run: mean, largest, and whether one reached the cap."""
    c = d["cost_cases"]
    t, cap = c["typical"], c["worst"]["iterations"]
    capped = "no step reaches the cap" if t["max_iterations"] < cap else "some steps reach the cap"
    return f"{t['iterations']:.2f} iterations on average and at most {t['max_iterations']}; {capped}"


def unrolled_ops(unrolled: dict, default: dict) -> str:
    """Instructions of the unrolled step against the early-exit worst case."""
    return f"{unrolled['ops']['total']} SX instructions, against {default['ops']['total']} in the early-exit worst case"


def unrolled_size(unrolled: dict, default: dict) -> str:
    """Text sizes of the unrolled export against the early-exit one (the export's self-check build)."""
    u = {r: unrolled["check"][r]["size"]["text"] for r in ("double", "float")}
    e = {r: default["check"][r]["size"]["text"] for r in ("double", "float")}
    ratio = sum(u.values()) / sum(e.values())
    return (
        f"about {ratio:.0f} times larger ({u['double'] / 1e3:.0f} kB in double, {u['float'] / 1e3:.0f} kB in float, "
        f"against {e['double'] / 1e3:.0f} kB and {e['float'] / 1e3:.0f} kB; gcc -O2 on x86-64, the export's "
        "self-check build)"
    )


# -------------------------------------------------------------------------------------- the benchmark
def bench_block(text: str) -> str:
    """The benchmark's Markdown block as it printed it."""
    return text.rstrip("\n")


def bench_value(text: str, pattern: str) -> tuple:
    """The groups of the first match of ``pattern`` in the benchmark's block (an error when it is missing)."""
    m = re.search(pattern, text)
    if m is None:
        raise ValueError(f"bench_export block: no match for {pattern!r}")
    return m.groups()


def m4f(text: str, case: str, real: str) -> tuple[float, float]:
    """``(us, percent of the period)`` of one row of the benchmark's Cortex-M4F table."""
    num = r"[0-9.e+]+"
    us1, p1, us2, p2 = bench_value(
        text, rf"\| {case} \| {num} \| {num} \| (\d+) \((\d+) %\) \| {num} \| (\d+) \((\d+) %\) \|"
    )
    return (float(us1), float(p1)) if real == "float" else (float(us2), float(p2))


def _ms(text: str, case: str, real: str, period: bool = False) -> str:
    us, pct = m4f(text, case, real)
    return f"{us / 1e3:.2f} ms ({pct:.0f} %{' of the period' if period else ''})"


def m4f_verdict(text: str) -> str:
    """Which build fits the period in its worst case."""
    fits = {r: m4f(text, "worst", r)[1] < 100 for r in ("float", "double")}
    words = {True: "fits the period", False: "overruns it"}
    return f"the single-precision build {words[fits['float']]}, the double build {words[fits['double']]}"


def wls_share(text: str) -> str:
    """Operations per WLS iteration and the share of the iterations in the worst-case step."""
    per, pct = bench_value(text, r"WLS: (\d+) operations per active-set iteration.*?\((\d+) % of the worst-case step\)")
    return f"{per} operations per iteration, {pct} % of the worst-case step"


def stack(text: str) -> str:
    """Stack of the whole call chain in double and float (gcc -fstack-usage)."""
    d, f = bench_value(text, r"at most (\d+) B in double and (\d+) B in float")
    return f"{int(d) / 1e3:.1f} kB in double and {int(f) / 1e3:.1f} kB in float"


def text_size(text: str) -> str:
    """Range of the text sizes of the gcc builds of the benchmark table."""
    sizes = [int(s) for s in re.findall(r"^\| gcc -O\d \w+ \| [^|]+ \| [^|]+ \| (\d+) \|", text, re.M)]
    if not sizes:
        raise ValueError("bench_export block: no build rows")
    lo, hi = min(sizes) / 1e3, max(sizes) / 1e3
    return f"{lo:.0f}-{hi:.0f} kB" if round(lo) != round(hi) else f"{lo:.0f} kB"


def _inline(name: str, sources: tuple, fn) -> Fragment:
    return Fragment(name, sources, fn, inline=True)


_B = ("export.bench",)
FRAGMENTS = [
    _inline("export.work", ("export.default",), work),
    _inline("export.work_reals", ("export.default",), work_reals),
    _inline("export.symbols", ("export.default",), symbols),
    _inline("export.double_deviation", ("export.default",), double_deviation),
    _inline("export.float_deviation", ("export.default",), float_deviation),
    _inline("export.iterations", ("export.default",), iterations),
    _inline("export.unrolled_ops", ("export.unrolled", "export.default"), unrolled_ops),
    _inline("export.unrolled_size", ("export.unrolled", "export.default"), unrolled_size),
    Fragment("export.bench", _B, bench_block),
    _inline("export.m4f_float_worst", _B, lambda t: _ms(t, "worst", "float", period=True)),
    _inline("export.m4f_float_typical", _B, lambda t: _ms(t, "typical", "float")),
    _inline("export.m4f_double_best", _B, lambda t: _ms(t, "best", "double")),
    _inline("export.m4f_double_typical", _B, lambda t: _ms(t, "typical", "double")),
    _inline("export.m4f_double_worst", _B, lambda t: _ms(t, "worst", "double")),
    _inline("export.m4f_verdict", _B, m4f_verdict),
    _inline("export.wls_share", _B, wls_share),
    _inline("export.stack", _B, stack),
    _inline("export.text_size", _B, text_size),
]
