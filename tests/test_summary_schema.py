"""docs/reference/summary-json.md states the schema of a report's summary.json: checked both ways.

The stored full report (docs/results/report/summary.json) writes every documented key and no other, each
with a documented type; a key added to the report without a row on the page, or a row whose key the report
no longer writes, fails here. The small report of tests/test_report.py is checked for undocumented keys too.
"""

import json

import pytest

from tools.summary_schema import PAGE, check, documented, paths_of

STORED = PAGE.parents[1] / "results" / "report" / "summary.json"


def test_the_stored_full_report_follows_the_page_both_ways():
    assert check(json.loads(STORED.read_text())) == []


def test_a_new_key_a_missing_key_and_a_wrong_type_are_found():
    d = json.loads(STORED.read_text())
    d["passive"]["paper"]["fig7"]["new_key"] = 1.0
    d["options"]["quick"] = 1.5
    del d["timing"]["workers"]
    assert sorted(check(d)) == [
        "options.quick: float where the page says bool",
        "passive.paper.fig7.new_key: not documented (float)",
        "timing.workers: documented but not written",
    ]


@pytest.mark.parametrize(
    ("pattern", "alias"),
    [
        ("ocp.<sign>.<delay>.accuracy.loss_m", "ocp_modes.<sign>.<mode>.<delay>.accuracy.loss_m"),
        ("delay_sweep.<sign>.smallest_survived_delay", "delay_sweep_modes.<sign>.<mode>.smallest_survived_delay"),
        ("delay_sweep.<sign>.verdicts[].verdict", "metrics_table[].best_response.verdict"),
    ],
)
def test_the_per_mode_sections_reuse_the_documented_keys(pattern, alias):
    doc = documented()
    assert doc[pattern] == doc[alias]


def test_lists_of_objects_are_walked_per_element():
    paths = paths_of({"a": [{"x": 1}, {"x": None, "y": "s"}]})
    assert paths[("a[]", "x")] == {"int", "NoneType"} and paths[("a[]", "y")] == {"str"}
