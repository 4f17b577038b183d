"""The report's verdicts on the best possible response and the bracket of the smallest survivable delay."""

from analysis.report.render import bracket_text, survival_md
from analysis.report.summary import VERDICTS, delay_bracket, verdict


def test_verdict_prefers_a_validated_optimum_then_a_certificate():
    opt = {"converged": True, "max_altitude_loss": 5.456, "uncertainty": 0.14, "loss_text": "5.46 +- 0.14 m"}
    none = {"converged": False, "error": "no start converged: none found"}
    cert = {"certified": True, "reason": "every condition proven"}
    nocert = {"certified": False, "reason": "no certificate stored for this state"}
    assert verdict(opt, nocert) == {"verdict": "optimum", "text": "optimum 5.46 +- 0.14 m", "loss": 5.456,
                                    "uncertainty": 0.14, "reason": None}  # fmt: skip
    v = verdict(none, cert)
    assert v["verdict"] == "certified" and v["text"].startswith("no recovery exists (certified")
    v = verdict(none, nocert)
    assert v["verdict"] == "none found" and v["text"] == "none found (not certified)"
    assert "none found" in v["reason"] and "no certificate stored" in v["reason"]
    assert {verdict(opt, nocert)["verdict"], verdict(none, cert)["verdict"], v["verdict"]} == set(VERDICTS)


def test_delay_bracket_and_its_text():
    delays = [0.0, 0.25, 0.5, 1.0, 1.5, 2.0]
    vs = ["certified", "certified", "none found", "optimum", "optimum", "optimum"]
    b = delay_bracket(delays, vs)
    assert b == {"certified_lost_up_to": 0.25, "optimum_from": 1.0}
    assert bracket_text(b) == "certified lost up to 0.25 s; optimum found from 1.00 s"
    # an optimum at a small delay but none at a larger one: no "from" claim; no certificate at 0: no "up to"
    assert delay_bracket(delays, ["none found", "certified", "optimum", "optimum", "none found", "optimum"]) == {
        "certified_lost_up_to": None,
        "optimum_from": 2.0,
    }
    assert bracket_text({"certified_lost_up_to": None, "optimum_from": None}).startswith("not bracketed")
    # order of the sweep does not matter
    assert delay_bracket(delays[::-1], vs[::-1]) == b


def test_survival_table_has_a_row_per_sign_and_mode():
    sw = {"smallest_survived_delay": None, "smallest_survived_delay_lqr": 1.5,
          "optimal_bracket": {"certified_lost_up_to": 0.5, "optimum_from": 1.0}}  # fmt: skip
    summary = {"delay_sweep": {"physical": sw}, "delay_sweep_modes": {"physical": {"brake": sw, "coast": sw}}}
    rows = survival_md(summary).splitlines()
    assert len(rows) == 4
    assert (
        rows[2]
        == "| physical | brake | none in the sweep | 1.50 | certified lost up to 0.50 s; optimum found from 1.00 s |"
    )
    assert rows[3].startswith("| physical | coast |")
