"""The OCP pages' generated text (tools/docgen/pages/ocp.py) from small hand-made results."""

import pytest

from tools.docgen.pages import ocp as page


def _acc(loss, unc, digits=2, bias=0.0, spread=None, pure_it=3, terms=0.001, resim=0.0002):
    from ocp.result import format_loss

    return {
        "loss_m": loss,
        "resim_difference_m": resim,
        "resim_tolerance_m": 0.03 + 0.02 * loss,
        "starts_spread_m": spread,
        "loss_pure_m": loss - bias,
        "secondary_bias_m": bias,
        "secondary_terms_m": {"total": terms},
        "uncertainty_m": unc,
        "digits": digits,
        "loss_text": format_loss(loss, unc),
        "pure_stage": {"iterations": pure_it, "converged": True, "within_bounds": True},
    }


def _summary():
    lost = {"converged": False, "error": "no start converged: none found: no profile reaches it; the physics"}
    ok = {
        "converged": True,
        "loss_text": "1.00 +- 0.05 m",
        "accuracy": _acc(1.0, 0.05, bias=0.0004),
        "iterations": 120,
        "intervals": 626,
        "initialization": "lqr",
        "starts_agreeing": 1,
        "starts_converged": 1,
    }
    stored = {**ok, "initialization": "stored", "intervals": 313, "iterations": 60}
    stored["accuracy"] = _acc(3.9, 0.11)
    stored["loss_text"] = stored["accuracy"]["loss_text"]
    return {
        "ocp": {"physical": {"0.00": lost, "1.00": ok}, "paper": {"0.00": stored, "1.00": ok}},
        "delay_sweep": {
            "physical": {"delay": [0.0, 1.0], "passive_loss_after_third": [170.2, 180.6], "passive_lost": [True, True]},
            "paper": {"delay": [0.0, 1.0], "passive_loss_after_third": [175.0, 2.044], "passive_lost": [True, False]},
        },
    }


def _bench(loss=0.4, bias=0.02):
    acc = _acc(loss, 0.03 + 0.02 * loss + bias, bias=bias, pure_it=135)
    pure = acc.pop("pure_stage")
    return {"case": "x", "gyro_sign": "physical", "converged": True, "accuracy": acc, "pure_stage": pure,
            "iterations": 548, "intervals": 768, "strategy": "lqr", "starts": 1, "starts_agreeing": 1,
            "starts_converged": 1, "losses": [loss], "spin0": 24.73}  # fmt: skip


def test_small_quantities_keep_their_significant_digits():
    assert page.fmt_small(0) == "0"
    assert page.fmt_small(0.00058123) == "0.00058"
    assert page.fmt_small(1.5332e-6) == "1.5e-06"
    assert page.fmt_small(0.000609, 1) == "0.0006"
    assert page.fmt_small(None) == "-"


def test_measurements_table_has_one_row_per_ocp_and_the_short_reason():
    table = page.measurements_table(_summary(), _bench(), _bench(), _bench())
    lines = table.splitlines()
    assert len(lines) == 2 + 4 + 3
    assert lines[2] == "| from hover (delay 0 s) | physical | no | - | - | - | none found: no profile reaches it |"
    assert "| delay 1 s | physical | yes, re-simulation passed | 1.00 +- 0.05 m | 120 | 1/1 | lqr (626) |" in lines
    stored = "| from hover (delay 0 s) | paper | yes, re-simulation passed | 3.90 +- 0.11 m | 60 | 1/1 | stored (313) |"
    assert stored in lines
    assert lines[-1].startswith("| minnie-heavy, (2,4) relaxed hover | physical | yes")
    assert " s |" not in table.replace("delay 0 s)", "").replace("delay 1 s", "")  # no wall times


def test_bias_summary_names_the_largest_bias_and_bounds_the_others():
    s = _summary()
    g001 = {"gyro_sign": "paper", "accuracy": _acc(5.2, 0.13, bias=0.0003)}
    text = page.bias_summary(s, g001, _bench(bias=0.001), _bench(bias=0.0), _bench(loss=0.4135, bias=0.0198))
    assert "at most 1 mm on every row but one" in text
    assert "on minnie-heavy, (2,4) relaxed hover (physical sign)" in text
    assert "from 0.4135 to 0.3937 m, a bias of 2.0 cm, 52 % of the re-simulation tolerance" in text
    assert text.endswith("largest part of the stated uncertainty on every row.")


def test_a_bias_outside_its_bounds_stops_the_accuracy_table():
    s = _summary()
    s["ocp"]["physical"]["1.00"]["accuracy"]["pure_stage"]["within_bounds"] = False
    g001 = {"gyro_sign": "paper", "accuracy": _acc(5.2, 0.13)}
    with pytest.raises(ValueError, match="outside its bounds"):
        page.accuracy_table(s, g001, _bench(), _bench(), _bench())


def test_passive_sweep_lists_lost_and_recovered_delays():
    assert page.passive_sweep(_summary()).endswith(
        "physical sign lost at every delay 0-1 s (falls 170-181 m); paper sign lost for d <= 0 s, recovered from "
        "1 s (2.04 m at 1 s)."
    )


def _meta():
    starts = [
        {"strategy": "pulse", "converged": True, "max_altitude_loss": 5.3996, "wall_s": 65.8, "iterations_total": 425,
         "error": None},
        {"strategy": "pulse", "converged": True, "max_altitude_loss": 4.1959, "wall_s": 72.6, "iterations_total": 530,
         "error": None},
    ]  # fmt: skip
    stages = [
        {"kind": "pulse", "value": 10.0, "hard": False, "iterations": 26},
        {"kind": "pulse", "value": 0.0, "hard": True, "iterations": 504,
         "pulse": {"lqr_after_pulse": {"reached": True, "switch_time_s": 1.3227, "max_altitude_loss": 22.388}}},
    ]  # fmt: skip
    acc = _acc(4.1959, 1.3176, digits=1, bias=1.1e-6, spread=1.2037, resim=0.0007)
    acc["uncertainty_m"] = 1.3176
    return {
        "vehicle": "minnie", "failed": [2, 3, 4], "failure_mode": "brake", "gyro_sign": "paper",
        "damping": [0.0019] * 3, "quick": True, "horizon": 6.0, "intervals": 313, "rk4_substeps": 8,
        "status": "Solve_Succeeded", "iterations": 504, "iterations_total": 530, "wall_time_s": 210.7,
        "passed": True, "resim_terminal_ratio": 0.735, "starts": 2, "starts_converged": 2, "starts_agreeing": 1,
        "best_start": 2, "start_executor": {"kind": "local", "workers": 2}, "from_scratch": True,
        "initialization": {"strategy": "pulse", "starts": starts, "stages": stages}, "accuracy": acc,
    }  # fmt: skip


def test_cli_output_is_the_printed_summary_without_wall_times():
    out = page.cli_output(_meta())
    assert out.splitlines()[0] == "start 1 pulse: 5.4 m, 425 it"
    assert "(best), 530 it\n" in out
    assert "(530 incl. continuation); strategy pulse" in out
    assert "210.7" not in out and "66 s" not in out


def test_scratch_fragments_state_the_command_range_and_best_start():
    m = _meta()
    assert page.scratch_command(m) == (
        "relaxhover ocp --gyro-sign paper --damping 0.0019 --quick --from-scratch --starts 2 --workers 2"
    )
    assert page.scratch_range(m) == "4.2 to 5.4 m"
    assert page.scratch_summary(m) == (
        "The best of the 2 starts is start 2, stated as **4.2 +- 1.3 m**: the 2 converged starts end in local "
        "optima between 4.2 and 5.4 m, and the uncertainty rule counts that spread (1.2 m); its re-simulation "
        "difference and the bias of the secondary terms round to zero at this accuracy."
    )
    table = page.scratch_starts(m)
    assert "| 2 | pulse | yes | 530 | 4.2 m (best) |" in table
    assert table.endswith(
        "Start 2 begins with its spin-up profile, then the LQR from 1.32 s (a 22.4 m rollout): a soft stage at "
        "weight 10 (26 iterations), then the hard stage (504 iterations)."
    )


def test_scratch_against_stored_compares_the_gap_with_both_accuracies():
    text = page.scratch_vs_stored(_meta(), _summary())
    # 4.1959 - 3.9 = 0.30 > 0.11 + (1.3176 - 1.2037 = 0.11)
    assert "re-converges in 60 iterations to **3.90 +- 0.11 m**" in text
    assert "0.30 m above it, more than the two optima's own accuracies together (0.11 m + 0.11 m)" in text
    s = _summary()
    s["ocp"]["paper"]["0.00"]["initialization"] = "pulse"
    with pytest.raises(ValueError, match="stored optimum"):
        page.scratch_vs_stored(_meta(), s)


def test_paper_contrast_writes_no_negative_zero():
    e = {
        "damping": [0.001] * 3,
        "fold": {"duty": 0.05693, "r": -0.6655},
        "rest_branch": {"r_range": [-0.0222, 12.0785]},
        "basins": [
            {"duty": 0.14, "r0_pq0": -2.0, "fraction": 0.8265},
            {"duty": 0.62, "r0_pq0": -6.0, "fraction": 0.77},
        ],
        "reachable": [{"t": 1.0, "r_any": -75.53}],
    }
    text = page.paper_contrast(e)
    assert "r from 0 to +12 rad/s" in text
    assert "r0 <= -2 to -6 rad/s (duty 0.14 to the relaxed hover, 77-83 % of the grid)" in text
    assert "reaches r = -76 rad/s within 1 s" in text
