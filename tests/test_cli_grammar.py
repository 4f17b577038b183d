"""The command-line grammar (docs/reference/cli.md), checked on every subcommand's parser."""

import argparse
import re

import pytest

from relaxhover.cli import build_parser, main
from relaxhover.cli.common import OUTPUT_KINDS


def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


SUB = _subparsers()


def _options(p):
    return {a.dest: a for a in p._actions if a.option_strings}


def test_every_subcommand_is_registered():
    """All eleven subcommands are installed (none silently missing from the parser)."""
    expected = {"equilibrium", "simulate", "ocp", "gains", "stability", "report", "sweep", "export-controller"}
    assert set(SUB) == expected | {"spinup-evidence", "lqr-basin", "certify"}


@pytest.mark.parametrize("name", sorted(SUB))
def test_grammar_of(name):
    """One grammar: no abbreviations, help on every option, declared outputs, --force, PNG plots, --jit/--no-jit."""
    p = SUB[name]
    assert p.allow_abbrev is False
    opts = _options(p)
    for a in opts.values():
        assert a.help, f"{name} {a.option_strings} has no help"
    outputs = p.get_default("outputs") or {}
    assert set(outputs.values()) <= set(OUTPUT_KINDS)
    for dest in ("out", "plot", "plots"):
        if dest in opts:
            assert dest in outputs, f"{name} --{dest} is not a declared output"
    for dest, kind in outputs.items():
        meta = opts[dest].metavar
        if kind == "file":
            assert meta.startswith("FILE.") and meta.count(".") == 1, f"{name} --{dest} {meta}"
        else:
            assert meta == "DIR", f"{name} --{dest} {meta}"
    if dest_plot := opts.get("plot"):
        assert dest_plot.metavar == "FILE.png", "--plot is one PNG file; several figures are --plots DIR"
    if "plots" in opts:
        assert outputs["plots"] == "dir"
    if any(k != "cache" for k in outputs.values()):
        assert "force" in opts, f"{name} can refuse an output but has no --force"
    assert "no_jit" not in opts, "compilation is switched by --jit/--no-jit"
    if "jit" in opts:
        assert isinstance(opts["jit"], argparse.BooleanOptionalAction) and opts["jit"].default is True


def test_commands_that_compile_have_the_switch():
    """The commands that compile CasADi functions take --jit/--no-jit (on by default)."""
    for name in ("simulate", "ocp", "sweep", "spinup-evidence"):
        assert "jit" in _options(SUB[name])


def test_an_existing_output_file_is_refused_before_any_work(tmp_path, capsys):
    """An existing --out file: exit 2 with one line, the file untouched; --force is accepted by the check."""
    out = tmp_path / "run.npz"
    out.write_bytes(b"keep")
    assert main(["simulate", "--duration", "0.01", "--no-jit", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exists (--force replaces it)" in err
    assert out.read_bytes() == b"keep"


def test_a_non_empty_output_folder_is_refused(tmp_path, capsys):
    """A non-empty --out folder (sweep) or --plots folder (gains): exit 2 with one line, nothing written."""
    d = tmp_path / "full"
    d.mkdir()
    (d / "other.txt").write_text("x")
    assert main(["sweep", "--vary", "delay=0.5", "--out", str(d)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["gains", "--plots", str(d)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert sorted(p.name for p in d.iterdir()) == ["other.txt"]


def test_a_folder_where_a_file_is_expected(tmp_path, capsys):
    """--out naming a folder where a file is written: exit 2 with one line."""
    assert main(["certify", "--out", str(tmp_path), "--no-stored"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_the_grammar_table_of_the_reference_matches_the_parsers():
    """docs/reference/cli.md lists, per option, exactly the subcommands whose parser has it."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "reference" / "cli.md").read_text()
    section = text.split("## The grammar", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| `")]
    assert len(rows) >= 10
    seen = {}
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        commands = {c.strip() for c in cells[-1].split(",")}
        for opt in re.findall(r"--[a-z][a-z0-9-]*", cells[0]):
            seen.setdefault(opt, set()).update(commands)
    for opt, commands in seen.items():
        have = {n for n, p in SUB.items() if any(opt in a.option_strings for a in p._actions)}
        assert commands == have, f"{opt}: table {sorted(commands)}, parsers {sorted(have)}"
