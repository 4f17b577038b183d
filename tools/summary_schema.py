"""The schema of a report's ``summary.json``, read from its reference page, and a checker.

``docs/reference/summary-json.md`` is the one statement of the schema: a Markdown table per section, whose
heading names the path prefix in backticks (no backticks: the top level) and whose rows name the key, its type
and its unit. Placeholders (``<sign>``, ``<delay>``, ...) stand for families of keys; ``ocp_modes``,
``delay_sweep_modes`` and ``metrics_table[].best_response`` reuse the keys of ``ocp``, ``delay_sweep`` and a
verdict, as the page says.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["PAGE", "PLACEHOLDERS", "documented", "paths_of", "check"]

PAGE = Path(__file__).resolve().parents[1] / "docs" / "reference" / "summary-json.md"

#: What each placeholder segment matches.
PLACEHOLDERS = {
    "<sign>": r"physical|paper",
    "<scenario>": r"double|fig7|triple",
    "<delay>": r"\d+\.\d\d",
    "<mode>": r"brake|coast|prop-loss",
    "<failed>": r"\d+(,\d+)*",
    "<cell>": r"(physical|paper)/(ideal|clipping)",
    "<stage>": r"[a-z_]+",
    "<name>": r"[\w.,-]+",
    "<reason>": r"[\w-]+",
}
_ALIASES = (
    ("delay_sweep.<sign>.", "delay_sweep_modes.<sign>.<mode>."),
    ("ocp.<sign>.<delay>", "ocp_modes.<sign>.<mode>.<delay>"),
    ("delay_sweep.<sign>.verdicts[].", "metrics_table[].best_response."),
)
_ROW = re.compile(r"^\| `(?P<key>[^`]+)` \| (?P<type>[^|]+) \|")
_HEAD = re.compile(r"^#{2,3} `(?P<prefix>[^`]+)`")


def documented(page: Path = PAGE) -> dict[str, str]:
    """``{path pattern: type text}`` of every row of the reference page (aliases expanded)."""
    out, prefix = {}, ""
    for line in page.read_text().splitlines():
        if line.startswith(("## ", "### ")):
            m = _HEAD.match(line)
            prefix = m.group("prefix") if m else ""
            continue
        m = _ROW.match(line)
        if m and not m.group("key").startswith("<"):
            sep = "" if not prefix or m.group("key").startswith("[") else "."
            out[f"{prefix}{sep}{m.group('key')}"] = m.group("type").strip()
    for old, new in _ALIASES:
        for k, t in list(out.items()):
            if k.startswith(old):
                out[new + k[len(old) :]] = t
    return out


def paths_of(summary: dict) -> dict[tuple, set]:
    """``{segments: {type names}}`` of every key of ``summary`` (lists of objects add a ``[]`` segment)."""
    out: dict[tuple, set] = {}

    def walk(x, segs):
        objects = isinstance(x, list) and x and all(isinstance(v, dict) for v in x)
        if segs:
            out.setdefault(segs, set()).add("objects" if objects else type(x).__name__)
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, (*segs, str(k)))
        elif objects:
            for v in x:
                for k, w in v.items():
                    walk(w, (*segs[:-1], segs[-1] + "[]", str(k)))

    walk(summary, ())
    return out


def _segments(pattern: str) -> list[str]:
    return pattern.split(".")


def _matches(pattern: list[str], segs: tuple) -> bool:
    if len(pattern) != len(segs):
        return False
    for p, s in zip(pattern, segs, strict=True):
        if p.startswith("<") and p.endswith(">"):
            if not re.fullmatch(PLACEHOLDERS[p], s):
                return False
        elif p.startswith("<") and "[]" in p:
            if not (s.endswith("[]") and re.fullmatch(PLACEHOLDERS[p[:-2]], s[:-2])):
                return False
        elif p != s:
            return False
    return True


def _allowed(type_text: str) -> set:
    t = type_text.lower()
    if t.startswith("list"):
        allowed = {"list", "objects"} if "object" in t else {"list"}
    else:
        allowed = {
            n for word, n in (("float", "float"), ("int", "int"), ("bool", "bool"), ("str", "str"), ("object", "dict"))
            if re.search(rf"\b{word}\b", t)
        }  # fmt: skip
        if "float" in allowed:
            allowed.add("int")
    if "null" in t:
        allowed.add("NoneType")
    return allowed


def check(summary: dict, complete: bool = True, page: Path = PAGE) -> list[str]:
    """Problems of ``summary`` against the page, one line each (empty: it follows the schema).

    Every leaf key written must be documented with a type that admits its values; with ``complete`` every
    documented key must also be written (a full report writes them all).
    """
    doc = {k: (_segments(k), t) for k, t in documented(page).items()}
    found = paths_of(summary)
    problems, used = [], set()
    for segs, types in found.items():
        hits = [k for k, (pat, _) in doc.items() if _matches(pat, segs)]
        leaf = not (types <= {"dict", "objects"})
        if not hits:
            if leaf:
                problems.append(f"{'.'.join(segs)}: not documented ({', '.join(sorted(types))})")
            continue
        used.update(hits)
        bad = types - _allowed(doc[hits[0]][1])
        if bad and leaf:
            problems.append(f"{'.'.join(segs)}: {', '.join(sorted(bad))} where the page says {doc[hits[0]][1]}")
    if complete:
        problems += [f"{k}: documented but not written" for k in sorted(set(doc) - used)]
    return problems
