"""The generated fragments of README.md and docs/: fresh against their stored sources, and reproducible.

Every number the toolkit computes that the documentation states sits in a fragment rendered from a stored
result (``docs/results/``) by ``tools/docgen``. These tests fail when a document is stale against its stored
result, when a marker is broken or unregistered, and, for the sources marked quick, when re-running the
command today renders different text (the stored result is no longer what the tool computes).
"""

import json

import pytest

from tools.docgen import (
    ROOT,
    Fragment,
    Source,
    block_begin,
    block_end,
    find_fragments,
    make_source,
    registry,
    render,
    stale,
    write_all,
)
from tools.docgen.pages.certificate import table_row
from tools.docgen.pages.readme import readme_block, scratch_block

FRAGMENTS, SOURCES = registry()
QUICK = sorted(name for name, s in SOURCES.items() if s.quick)


def test_every_fragment_is_fresh_registered_and_used():
    """``python -m tools.docgen check`` finds nothing: no stale, unregistered, unused or broken fragment."""
    assert stale(FRAGMENTS, SOURCES) == []


def test_every_source_is_stored_under_docs_results():
    for s in SOURCES.values():
        assert s.path.startswith("docs/results/"), s.name
        assert (ROOT / s.path).is_file(), f"{s.name}: {s.path} missing (python -m tools.docgen make {s.name})"
        assert s.command.startswith(("relaxhover ", "python benchmarks/")), s.name


@pytest.mark.slow
@pytest.mark.parametrize("name", QUICK)
def test_a_quick_source_recomputed_today_renders_the_same_text(name, tmp_path):
    """Re-run the source's command: every fragment that uses it renders exactly as stored (at the printed
    precision, so a change below the printed digits is not a failure, and one above it is)."""
    src = SOURCES[name]
    (path,) = make_source(src, dest_root=tmp_path, verbose=False)
    fresh = Source(src.name, str(path.relative_to(tmp_path)), src.command).load(tmp_path)
    users = [f for f in FRAGMENTS.values() if name in f.sources]
    assert users
    for f in users:
        assert render(f, SOURCES, cache={name: fresh}) == render(f, SOURCES), f.name


def _root(tmp_path, text):
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "docs" / "results" / "n.json").write_text(json.dumps({"x": 1.25}))
    (tmp_path / "README.md").write_text(text)
    frags = {
        "t.block": Fragment("t.block", ("n",), lambda d: f"| x |\n|---|\n| {d['x']:.1f} |"),
        "t.value": Fragment("t.value", ("n",), lambda d: f"{d['x']:.2f} m", inline=True),
    }
    return frags, {"n": Source("n", "docs/results/n.json", "relaxhover --version")}


def test_write_fills_blocks_and_inline_values_and_keeps_the_rest(tmp_path):
    text = f"top\n{block_begin('t.block')}\nold\n{block_end('t.block')}\nloss <!--gen:t.value-->9 m<!--/gen--> end\n"
    frags, srcs = _root(tmp_path, text)
    assert [n for n, _, _ in find_fragments(text)] == ["t.block", "t.value"]
    assert len(stale(frags, srcs, tmp_path)) == 2
    assert write_all(frags, srcs, tmp_path) == [tmp_path / "README.md"]
    new = (tmp_path / "README.md").read_text()
    assert new == (
        f"top\n{block_begin('t.block')}\n| x |\n|---|\n| 1.2 |\n{block_end('t.block')}\n"
        "loss <!--gen:t.value-->1.25 m<!--/gen--> end\n"
    )
    assert stale(frags, srcs, tmp_path) == [] and write_all(frags, srcs, tmp_path) == []


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("x <!--gen:t.other-->1<!--/gen-->\n", "not registered"),
        (f"{block_begin('t.block')}\nno end\n", "without its partner"),
        ("x <!--gen:t.block-->1<!--/gen-->\n", "is a block"),
        ("nothing here\n", "appears in no document"),
    ],
)
def test_broken_unregistered_or_unused_fragments_are_reported(tmp_path, text, problem):
    frags, srcs = _root(tmp_path, text)
    problems = stale(frags, srcs, tmp_path)
    assert any(problem in p for p in problems), problems


def _case(**kw):
    case = {
        "start_origin": "hover",
        "vehicle": "minnie",
        "gyro_sign": "physical",
        "damping": [0.0019] * 3,
        "failure_mode": "brake",
    }
    base = {"certified": False, "verdict": "not certified", "case": case, "degree": 4, "search": {}}
    return base | {"verification": None, "timing": {"search_s": 10.0}, "evidence": []} | kw


def test_certify_row_of_a_certificate_names_its_margins():
    """A certified answer: the verdict, the boxes and every margin of the rigorous check are in its row."""
    d = _case(
        certified=True,
        search={"status": "candidate", "eps": 0.5, "iterations": 3},
        verification={"ok": True, "boxes": 1234, "margins": {"initial": 0.2, "target": 0.01, "decrease": 1e-3}},
        timing={"search_s": 10.0, "verify_s": 5.5, "total_s": 15.6},
    )
    row = table_row(d)
    assert "certified: no recovery exists" in row
    assert "proven in 1234 boxes (margins: initial 0.2, target 0.01, decrease 0.001)" in row
    assert row.rstrip().endswith("| 16 |")  # the total of the stages, rounded to whole seconds


def test_certify_row_of_a_stalled_search_and_its_evidence():
    d = _case(
        search={"status": "no barrier", "eps": -1.7712, "iterations": 22, "stopped": "projection"},
        evidence=[
            {"horizon_s": 1.0, "exit": "reentry", "value_at_start": 0.379, "outside": True, "wall_s": 30.0},
            {"horizon_s": 2.0, "exit": "avoid", "value_at_start": -0.01, "outside": False, "wall_s": 40.0},
        ],
    )
    row = table_row(d)
    assert "margin eps = -1.77 < 0 after 22 iterations, projected < 0 at the cap" in row
    assert "1 s: outside the backward-reachable set (V = +0.38)" in row
    assert "2 s: a recovery in its domain (V = -0.01)" in row
    assert row.rstrip().endswith("| 80 |")  # 10 s of search and 70 s of evidence


def test_certify_row_of_a_witness_and_of_per_axis_damping():
    d = _case(search={"status": "recovery", "witness": {"closest_scaled_distance": 0.037}})
    d["case"]["damping"] = [0.001, 0.002, 0.003]
    row = table_row(d)
    assert "witness: a duty sequence enters the target (scaled distance 0.04)" in row
    assert "| 0.001, 0.002, 0.003 |" in row


REPORT_MD = """# relaxhover report: minnie

## Headline

- **paper** gyro sign: **optimum 3.94 m**.

| gyro sign | passive INDI/WLS [s] |
|---|---|
| paper | 1.00 |

## Metrics per scenario

| scenario | gyro sign |
|---|---|
| fig7 | paper |

Definitions: *x*: y

## Figures
"""


def test_readme_block_holds_headline_tables_and_provenance():
    opts = {"vehicle": "minnie", "quick": False, "damping": 0.0019, "delays": [0.0, 0.5, 1.0]}
    block = readme_block(REPORT_MD, {"options": opts, "versions": {"relaxhover": "9.9", "casadi": "3.8.2"}})
    assert "- **paper** gyro sign: **optimum 3.94 m**." in block
    assert "| paper | 1.00 |" in block and "| fig7 | paper |" in block
    assert "Definitions" not in block and "## Figures" not in block
    assert "the full sweep" in block and "delays 0, 0.5, 1 s" in block and "relaxhover 9.9" in block


def test_scratch_block_states_the_command_and_every_start():
    meta = {
        "from_scratch": True,
        "vehicle": "minnie",
        "failed": [2, 3, 4],
        "gyro_sign": "paper",
        "damping": [0.0019] * 3,
        "quick": True,
        "failure_mode": "brake",
        "starts": 3,
        "starts_converged": 2,
        "accuracy": {"loss_text": "4.2 +- 1.3 m", "digits": 1},
        "initialization": {
            "starts": [{"max_altitude_loss": 5.4}, {"max_altitude_loss": None}, {"max_altitude_loss": 4.196}]
        },
        "versions": {"relaxhover": "9.9", "casadi": "3.8.2"},
    }
    block = scratch_block(meta)
    assert "`relaxhover ocp --gyro-sign paper --damping 0.0019 --quick --from-scratch --starts 3`" in block
    assert "best of 3 deterministic starts **4.2 +- 1.3 m**" in block
    assert "start losses 5.4, -, 4.2 m; 2 converged" in block
    with pytest.raises(ValueError, match="not a from-scratch run"):
        scratch_block(meta | {"from_scratch": False})
