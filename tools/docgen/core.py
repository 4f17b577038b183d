"""Generated fragments of the documentation: markers, sources, rendering, checking.

A *source* is a result file stored under ``docs/results/``, written by a ``relaxhover`` command (its JSON
output, or a file the command writes) and never edited by hand. A *fragment* is a piece of Markdown
computed from one or more sources by a render function: a block of lines between two marker comments::

    <!-- generated: NAME; do not edit by hand (python -m tools.docgen write) -->
    ...
    <!-- end generated: NAME -->

or an inline value inside a sentence or a table cell::

    ... spins at <!--gen:NAME-->41.2 rad/s<!--/gen--> ...

Markdown renders neither comment, so the reader sees only the value. ``check`` fails when a fragment's
text differs from what its render function makes of the stored sources (the docs are stale), when a
marker names no registered fragment, or when a registered fragment appears nowhere; ``write`` rewrites
every fragment in place; ``make`` re-runs the commands of the sources.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from relaxhover.io import atomic_write_bytes, atomic_write_text

__all__ = [
    "ROOT",
    "Source",
    "Fragment",
    "block_begin",
    "block_end",
    "find_fragments",
    "missing_sources",
    "render",
    "stale",
    "write_all",
    "make_source",
    "doc_files",
]

#: The repository root (this file is ``ROOT/tools/docgen/core.py``).
ROOT = Path(__file__).resolve().parents[2]

_BLOCK = re.compile(
    r"^<!-- generated: (?P<name>[\w.-]+); do not edit by hand \(python -m tools\.docgen write\) -->\n"
    r"(?P<body>.*?)"
    r"^<!-- end generated: (?P=name) -->$",
    re.S | re.M,
)
_INLINE = re.compile(r"<!--gen:(?P<name>[\w.-]+)-->(?P<body>.*?)<!--/gen-->")
_ANY_MARKER = re.compile(r"<!-- ?(end )?gen(erated)?[:]")


def block_begin(name: str) -> str:
    """The opening marker line of the block fragment ``name``."""
    return f"<!-- generated: {name}; do not edit by hand (python -m tools.docgen write) -->"


def block_end(name: str) -> str:
    """The closing marker line of the block fragment ``name``."""
    return f"<!-- end generated: {name} -->"


@dataclass(frozen=True)
class Source:
    """A stored result file and the command that writes it.

    Attributes
    ----------
    name : str
        Registry key.
    path : str
        Where it is stored, relative to the repository root (under ``docs/results/``).
    command : str
        The shell command that computes it, run from the repository root. ``{tmp}`` stands for a fresh
        temporary folder. Without ``produces`` the command's standard output is the file.
    produces : str or None
        The file the command writes, relative to ``{tmp}``; it is copied to ``path``.
    quick : bool
        True when the command takes seconds: the test suite re-runs it and checks that every fragment
        rendered from it is unchanged (the stored file is what the tool computes today).
    """

    name: str
    path: str
    command: str
    produces: str | None = None
    quick: bool = False

    def load(self, root: Path = ROOT):
        """The stored file: parsed JSON for ``.json``, text otherwise."""
        p = root / self.path
        text = p.read_text()
        return json.loads(text) if p.suffix == ".json" else text


@dataclass(frozen=True)
class Fragment:
    """A piece of documentation computed from sources.

    Attributes
    ----------
    name : str
        The name in the markers.
    sources : tuple of str
        Names of the sources, passed to ``render`` in this order (as loaded by :meth:`Source.load`).
    render : callable
        ``render(*loaded) -> str``: the Markdown between the markers (a block without its trailing
        newline; an inline value on one line).
    inline : bool
        True for a value inside a line, False for a block of lines.
    """

    name: str
    sources: tuple
    render: Callable[..., str]
    inline: bool = False


def doc_files(root: Path = ROOT) -> list[Path]:
    """The Markdown files that may hold fragments: README.md and docs/ (not the stored results in docs/results/)."""
    results = root / "docs" / "results"
    files = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    return [f for f in files if f.is_file() and results not in f.parents]


def find_fragments(text: str) -> list[tuple[str, bool, str]]:
    """``(name, inline, body)`` of every fragment marker pair in a Markdown text, in order."""
    found = [(m.start(), m.group("name"), False, m.group("body")) for m in _BLOCK.finditer(text)]
    found += [(m.start(), m.group("name"), True, m.group("body")) for m in _INLINE.finditer(text)]
    return [(n, i, b) for _, n, i, b in sorted(found)]


def _unpaired(text: str) -> int:
    """Marker comments that are not part of a complete block or inline pair (a broken edit)."""
    total = len(_ANY_MARKER.findall(text)) + text.count("<!--/gen-->")
    paired = 2 * (len(list(_BLOCK.finditer(text))) + len(list(_INLINE.finditer(text))))
    return total - paired


def missing_sources(fragment: Fragment, sources: dict, root: Path = ROOT) -> list[str]:
    """Paths of the stored sources of ``fragment`` that do not exist (yet)."""
    return [sources[n].path for n in fragment.sources if not (root / sources[n].path).is_file()]


def render(fragment: Fragment, sources: dict, root: Path = ROOT, cache: dict | None = None) -> str:
    """The text of a fragment from the stored sources (``sources``: name -> :class:`Source`)."""
    cache = {} if cache is None else cache
    loaded = []
    for s in fragment.sources:
        if s not in cache:
            cache[s] = sources[s].load(root)
        loaded.append(cache[s])
    out = fragment.render(*loaded)
    if fragment.inline and "\n" in out:
        raise ValueError(f"inline fragment {fragment.name} rendered more than one line")
    return out if fragment.inline else out.rstrip("\n") + "\n"


def _rewrite(text: str, expected: dict) -> str:
    def block(m):
        return f"{block_begin(m.group('name'))}\n{expected[m.group('name')]}{block_end(m.group('name'))}"

    def inline(m):
        return f"<!--gen:{m.group('name')}-->{expected[m.group('name')]}<!--/gen-->"

    text = _BLOCK.sub(lambda m: block(m) if m.group("name") in expected else m.group(0), text)
    return _INLINE.sub(lambda m: inline(m) if m.group("name") in expected else m.group(0), text)


def stale(fragments: dict, sources: dict, root: Path = ROOT) -> list[str]:
    """Every problem of the documentation's fragments, one line each; empty when all are fresh."""
    problems, seen, cache = [], set(), {}
    for f in doc_files(root):
        rel = f.relative_to(root)
        text = f.read_text()
        if _unpaired(text):
            problems.append(f"{rel}: a fragment marker without its partner")
        for name, inline, body in find_fragments(text):
            seen.add(name)
            frag = fragments.get(name)
            if frag is None:
                problems.append(f"{rel}: fragment {name!r} is not registered in tools/docgen")
                continue
            if frag.inline != inline:
                problems.append(f"{rel}: fragment {name!r} is {'inline' if frag.inline else 'a block'}")
                continue
            missing = missing_sources(frag, sources, root)
            if missing:
                problems.append(
                    f"{rel}: fragment {name!r}: source missing ({', '.join(missing)}; python -m tools.docgen make)"
                )
            elif body != render(frag, sources, root, cache):
                problems.append(f"{rel}: fragment {name!r} is stale (python -m tools.docgen write)")
    for name in sorted(set(fragments) - seen):
        problems.append(f"fragment {name!r} is registered but appears in no document")
    return problems


def write_all(fragments: dict, sources: dict, root: Path = ROOT, only=None) -> list[Path]:
    """Rewrite every fragment of every document (or of the files ``only``) from the stored sources.

    Returns the files changed.
    """
    changed, cache = [], {}
    keep = None if not only else {Path(p).resolve() for p in only}
    for f in doc_files(root):
        if keep is not None and f.resolve() not in keep:
            continue
        text = f.read_text()
        names = {n for n, _, _ in find_fragments(text) if n in fragments}
        for n in sorted(names):
            if missing_sources(fragments[n], sources, root):
                print(f"docgen: {n}: a source is missing, left as it is (python -m tools.docgen make)", file=sys.stderr)
                names.discard(n)
        if not names:
            continue
        new = _rewrite(text, {n: render(fragments[n], sources, root, cache) for n in names})
        if new != text:
            atomic_write_text(f, new)
            changed.append(f)
    return changed


def make_source(group, dest_root: Path = ROOT, verbose: bool = True) -> list[Path]:
    """Run the command of one or more sources (all with the same command) once and store their files.

    Each file is written atomically to ``dest_root / source.path``; a failed command writes nothing.
    """
    group = [group] if isinstance(group, Source) else list(group)
    if len({s.command for s in group}) != 1:
        raise ValueError("make_source: the sources of one call must share their command")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        cmd = group[0].command.replace("{tmp}", shlex.quote(tmp))
        if verbose:
            print(f"[{', '.join(s.name for s in group)}] {cmd}", file=sys.stderr, flush=True)
        env = {**os.environ, "MPLBACKEND": "Agg"}
        stdout = None if all(s.produces for s in group) else subprocess.PIPE
        proc = subprocess.run(cmd, shell=True, cwd=ROOT, env=env, stdout=stdout, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{group[0].name}: command failed with exit code {proc.returncode}: {cmd}")
        for source in group:
            dest = dest_root / source.path
            dest.parent.mkdir(parents=True, exist_ok=True)
            data = (Path(tmp) / source.produces).read_bytes() if source.produces else proc.stdout.encode()
            out.append(atomic_write_bytes(dest, data))
    return out
