"""Tests of analysis.certificate.table: the rows it renders and the freshness of the generated block."""

import json
from pathlib import Path

import pytest

from analysis.certificate.table import BEGIN, END, load_results, render_table, table_row, update_table
from analysis.certificate.table import main as table_main
from relaxhover.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
RESULTS = sorted((ROOT / "docs" / "results" / "certify").glob("*.json"))


def _case(**kw):
    case = {"start_origin": "hover", "vehicle": "minnie", "gyro_sign": "physical", "damping": [0.0019] * 3,
            "failure_mode": "brake"}  # fmt: skip
    return {"certified": False, "verdict": "not certified", "reason": "", "case": case, "degree": 4,
            "search": {}, "verification": None, "timing": {"search_s": 10.0}, "evidence": []} | kw  # fmt: skip


def test_row_of_a_certificate_names_its_margins():
    """A certified answer: the verdict, the boxes and every margin of the rigorous check are in its row."""
    d = _case(
        certified=True,
        verdict="certified: no recovery exists",
        search={"status": "candidate", "eps": 0.5, "iterations": 3},
        verification={"ok": True, "boxes": 1234, "margins": {"initial": 0.2, "target": 0.01, "decrease": 1e-3}},
        timing={"search_s": 10.0, "verify_s": 5.5, "total_s": 15.6},
    )
    row = table_row(d)
    assert "certified: no recovery exists" in row
    assert "proven in 1234 boxes (margins: initial 0.2, target 0.01, decrease 0.001)" in row
    assert row.rstrip().endswith("| 16 |")  # the total of the stages, rounded to whole seconds


def test_row_of_a_stalled_search_and_its_evidence():
    """A stalled search names its margin and iterations; the evidence is labelled with its horizon and sign."""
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


def test_row_of_a_witness_and_of_per_axis_damping():
    """A recovery found by the witness search is named as such; unequal damping is printed per axis."""
    d = _case(search={"status": "recovery", "witness": {"closest_scaled_distance": 0.037}})
    d["case"]["damping"] = [0.001, 0.002, 0.003]
    row = table_row(d)
    assert "witness: a duty sequence enters the target (scaled distance 0.04)" in row
    assert "| 0.001, 0.002, 0.003 |" in row


def test_bad_input_is_one_error(tmp_path, capsys):
    """A file that is not a certify answer, or a document without markers: exit 2 and one line."""
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"x": 1}))
    with pytest.raises(InputError, match="not the output of relaxhover certify"):
        load_results([bad])
    doc = tmp_path / "doc.md"
    doc.write_text("no markers\n")
    good = tmp_path / "good.json"
    good.write_text(json.dumps(_case()))
    assert table_main([str(doc), str(good)]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert doc.read_text() == "no markers\n"


def test_update_writes_between_the_markers(tmp_path):
    """The table replaces what is between the markers, and a second run changes nothing."""
    good = tmp_path / "good.json"
    good.write_text(json.dumps(_case()))
    doc = tmp_path / "doc.md"
    doc.write_text(f"before\n{BEGIN}\nold\n{END}\nafter\n")
    assert update_table(doc, [good]) is True
    assert doc.read_text() == f"before\n{BEGIN}\n{render_table(load_results([good]))}{END}\nafter\n"
    assert update_table(doc, [good]) is False


def test_the_results_table_of_the_docs_is_fresh():
    """docs/certificate.md holds the table generated from docs/results/certify/*.json, unchanged."""
    assert RESULTS, "docs/results/certify/ holds the certify answers of the documented cases"
    text = (ROOT / "docs" / "certificate.md").read_text()
    block = text.split(BEGIN + "\n", 1)[1].split(END, 1)[0]
    assert block == render_table(load_results(RESULTS))
