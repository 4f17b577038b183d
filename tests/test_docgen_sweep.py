"""Render functions of tools/docgen/pages/sweep.py on closed-form inputs."""

from tools.docgen.pages.sweep import quantile, results_block, survival_map


def _surv():
    one = {"delays": [0.0, 1.0], "dampings": [0.001, 0.002], "survived": [[0, 1], [0, 0]]}
    none = {"delays": [0.0, 1.0], "dampings": [0.001, 0.002], "survived": [[0, 0], [0, 0]]}
    cells = {"paper/ideal": one, "paper/clipping": none, "physical/ideal": none, "physical/clipping": none}
    mc = {"runs": 20, "survived": 0, "survival_probability": 0.0, "wilson95": [0.0, 0.16112515805281938],
          "altitude_loss_quantiles": {"q05": 4.79, "q50": 64.1, "q95": None}}  # fmt: skip
    return {
        "map": {"grid": [["gyro_range", ["none", 2000.0]]], "survived_by_cell": cells},
        "fig7_point": {
            "paper/ideal": {"survived": True, "loss_m": 2.4213},
            "paper/clipping": {"survived": False, "loss_m": 150.6},
            "physical/ideal": {"survived": False, "loss_m": 313.4},
            "physical/clipping": {"survived": False, "loss_m": 316.1},
        },
        "montecarlo": {"paper": mc, "physical": mc},
        "config": {"samples": 20, "uncertainty": {"mass": 0.05, "inertia": 0.1}, "seed": 0},
    }


def test_quantile_keeps_two_significant_digits_below_100_m():
    assert [quantile(x) for x in (4.79, 64.1, 301.49, None)] == ["4.8", "64", "301", "inf"]


def test_survival_map_rows_are_dampings_and_cells_delays():
    lines = survival_map(_surv())
    assert lines[0].startswith("| Gamma \\ delay [s] | paper, ideal gyro: 0 / 1 | paper, clipping gyro |")
    assert lines[2] == "| 0.001 | x S | x x | x x | x x |"


def test_results_block_names_the_most_sensitive_parameter():
    def one(p, sd, k):
        return {"uncertainty": {p: sd}, "samples": 10, "seed": 0, "base": {"gyro_range": 2000.0},
                "overall": {"survived": k, "runs": 10, "survival_probability": k / 10}}  # fmt: skip

    text = results_block({"survivability": _surv()}, one("mass", 0.01, 10), one("d", 0.1, 3))
    assert "the paper sign recovers with an ideal gyro (max altitude loss 2.42 m) and is lost with" in text
    assert "the physical sign is lost with an ideal gyro (max altitude loss 313 m)" in text
    assert "Wilson 95 % [0.000, 0.161], altitude-loss quantiles q05 / q50 / q95 = 4.8 / 64 / inf m" in text
    assert "mass 1 %: 10/10, d 10 %: 3/10; the recovery of Fig. 7 is most sensitive to the drag coefficient." in text
