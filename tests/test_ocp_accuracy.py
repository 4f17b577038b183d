"""Tests of the accuracy of the optimal loss: the rounding rule, the accuracy block, the CLI line, the pure stage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ocp.accuracy import FALLBACK_BIAS_FACTOR, accuracy_block, secondary_terms
from ocp.result import format_at, format_loss, loss_decimals
from ocp.validate import LOSS_ABS, LOSS_REL


@pytest.mark.parametrize(
    "loss,unc,text",
    [
        (5.456, 0.14, "5.46 +- 0.14 m"),  # first digit 1: two significant digits
        (5.456, 0.139, "5.46 +- 0.14 m"),
        (0.0, 0.03, "0.00 +- 0.03 m"),  # first digit 3: one; the loss to the same decimal
        (174.98, 3.5, "175 +- 4 m"),  # half up: 3.5 -> 4
        (174.98, 35.0, "170 +- 40 m"),  # to tens
        (3.936, 0.096, "3.94 +- 0.10 m"),  # the rounding carries into a leading 1: two digits of it
        (3.936, 0.96, "3.9 +- 1.0 m"),
        (5.0, 9.6, "5 +- 10 m"),
        (2.0, 0.0195, "2.000 +- 0.020 m"),
        (1234.5, 149.0, "1230 +- 150 m"),
        (-0.001, 0.03, "0.00 +- 0.03 m"),  # never "-0.00"
        (0.125, 0.05, "0.13 +- 0.05 m"),  # half up on the decimal digits, not on the binary float
    ],
)
def test_format_loss_closed_forms(loss, unc, text):
    assert format_loss(loss, unc) == text


def test_loss_decimals_and_separator():
    assert [loss_decimals(u) for u in (0.14, 0.03, 3.5, 35.0, 0.0012, 0.009)] == [2, 2, 0, -1, 4, 3]
    assert format_loss(3.936, 0.11, unit="", pm="±") == "3.94 ± 0.11"
    assert format_at(0.0003, 2) == "0.00" and format_at(12.5, 0) == "13" and format_at(174.98, -1) == "170"


@pytest.mark.parametrize("bad", [0.0, -0.1, math.nan, math.inf, None])
def test_format_loss_refuses_an_unstated_uncertainty(bad):
    with pytest.raises(ValueError, match="uncertainty"):
        format_loss(1.0, bad)
    with pytest.raises(ValueError, match="loss"):
        format_loss(math.nan, 0.1)


def _pure(converged=True, bias=0.0005):
    if converged:
        return {"converged": True, "bias_m": bias, "loss_pure_m": 5.456 - bias, "reason": None}
    return {"converged": False, "bias_m": None, "loss_pure_m": None, "reason": "the pure-loss stage did not converge"}


def test_accuracy_block_sums_its_parts():
    """uncertainty = LOSS_ABS + LOSS_REL loss + |bias| + spread (the rule of ocp.accuracy), to round-off."""
    sec = {"altitude": 0.06, "regularization": 0.001, "total": 0.061}
    one = accuracy_block(5.456, 5.4571, [5.456], sec, _pure())
    tol = LOSS_ABS + LOSS_REL * 5.456
    assert one["resim_tolerance_m"] == pytest.approx(tol, rel=1e-15)
    assert one["resim_difference_m"] == pytest.approx(0.0011, rel=1e-9)
    assert one["starts_spread_m"] is None and one["secondary_bias_bound_m"] is None
    assert one["uncertainty_m"] == pytest.approx(tol + 0.0005, rel=1e-15)
    assert one["loss_text"] == "5.46 +- 0.14 m" and one["digits"] == 2
    three = accuracy_block(5.456, 5.4571, [5.456, 5.6, 5.5], sec, _pure(bias=-0.0002))
    assert three["starts_spread_m"] == pytest.approx(0.144, rel=1e-12)
    assert three["uncertainty_m"] == pytest.approx(tol + 0.0002 + 0.144, rel=1e-12)
    assert three["loss_text"] == "5.5 +- 0.3 m"
    # not measured: the stated fallback (FALLBACK_BIAS_FACTOR x the benchmark accuracy) takes its place
    nm = accuracy_block(5.456, 5.4571, [5.456], sec, _pure(converged=False))
    assert nm["secondary_bias_m"] is None and "did not converge" in nm["secondary_bias_reason"]
    assert nm["secondary_bias_bound_m"] == pytest.approx(FALLBACK_BIAS_FACTOR * tol, rel=1e-15)
    assert nm["uncertainty_m"] == pytest.approx((1 + FALLBACK_BIAS_FACTOR) * tol, rel=1e-15)
    assert nm["loss_text"] == "5.5 +- 0.3 m"


def test_secondary_terms_are_the_nlp_sums():
    """The altitude term mu (1/T) sum h (z_k - z_0)^2 and rho sum |u_{k+1} - u_k|^2 (working rotors) by hand."""
    from ocp.problem import make_problem
    from relaxhover.vehicle import load_vehicle

    pb = make_problem(load_vehicle("minnie"), failed=(2, 3, 4), horizon=2.0)
    n = pb.intervals
    x = np.zeros((pb.plant.nx, n + 1))
    x[pb.plant.layout.position_ned.start + 2] = np.linspace(0.0, 1.0, n + 1)  # z from 0 to 1 m
    u = np.zeros((pb.plant.n_rotors, n))
    u[0, n // 2 :] = 0.5  # one step of 0.5 on rotor 1; the failed rotors' duties do not count
    u[1] = np.arange(n) % 2
    t = secondary_terms(pb, x, u)
    z = np.linspace(0.0, 1.0, n + 1)[1:]
    assert t["altitude"] == pytest.approx(0.01 * np.sum(pb.h * z**2) / 2.0, rel=1e-14)
    assert t["regularization"] == pytest.approx(1e-4 * 0.25, rel=1e-14)
    assert t["total"] == t["altitude"] + t["regularization"]


def _meta(spread=None, bias=0.0005, starts=1):
    losses = [5.456] + ([5.456 + spread] if spread else [])
    acc = accuracy_block(5.456, 5.4482, losses, {"total": 0.06}, _pure(bias=bias))
    runs = [{"strategy": "beam", "converged": True, "max_altitude_loss": 5.456, "iterations_total": 741, "wall_s": 52.0,
             "error": None}]  # fmt: skip
    if starts > 1:
        runs.append({"strategy": "pulse", "converged": False, "max_altitude_loss": None, "iterations_total": 12,
                     "wall_s": 3.0, "error": "no spin-up"})  # fmt: skip
    return {
        "vehicle": "minnie", "failed": [2, 3, 4], "failure_mode": "brake", "gyro_sign": "physical", "horizon": 6.0,
        "intervals": 816, "status": "Solve_Succeeded", "iterations": 100, "iterations_total": 741, "wall_time_s": 52.0,
        "initialization": {"strategy": "beam", "starts": runs}, "passed": True, "resim_terminal_ratio": 2.5,
        "starts": starts, "starts_converged": 1, "starts_agreeing": 1, "best_start": 1, "accuracy": acc,
    }  # fmt: skip


def test_cli_line_states_the_loss_with_its_accuracy_and_no_more_digits():
    from relaxhover.cli.ocp import summary_text

    line = summary_text(_meta())
    assert "(brake, physical gyro): max altitude loss 5.46 +- 0.14 m (re-simulation 0.01 m, starts spread -, " in line
    assert "secondary terms 0.00 m) over 6 s" in line
    assert "5.456" not in line and "5.448" not in line
    two = summary_text(_meta(starts=2)).splitlines()
    assert two[0] == "start 1 beam: 5.46 m (best), 741 it, 52 s"
    assert two[1] == "start 2 pulse: not converged (no spin-up), 12 it, 3 s"
    assert "converged starts agree" in two[2]
    unmeasured = _meta()
    unmeasured["accuracy"] = accuracy_block(5.456, 5.4482, [5.456], {"total": 0.06}, _pure(converged=False))
    assert "max altitude loss 5.5 +- 0.3 m (re-simulation 0.0 m, starts spread -, secondary terms not measured, <= " \
           "0.1 m assumed) over" in summary_text(unmeasured)  # fmt: skip


def test_pure_stage_of_a_small_solve_measures_a_tiny_nonnegative_bias():
    """End to end on a short horizon (the state continuation from the (2, 4) relaxed hover, physical sign): the
    accuracy block is there, the pure-loss stage converged, its bias is within its bounds (ocp.accuracy) and
    below the fallback the uncertainty would use without it, and loss_text is format_loss's."""
    from ocp import solve_triple_failure
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.vehicle import load_vehicle

    x0 = solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign="physical").plant_state()
    res = solve_triple_failure("minnie", damping=0.0019, x0=x0, horizon=1.0, quick=True, strategy="state")
    m, a = res.meta, res.meta["accuracy"]
    assert a["loss_m"] == m["max_altitude_loss"] and a["resim_loss_m"] == m["resim_max_altitude_loss"]
    assert a["resim_difference_m"] <= a["resim_tolerance_m"]  # the check passed
    ps = a["pure_stage"]
    assert ps["converged"], ps
    assert ps["altitude_weight"] == 0.0 and ps["regularization"] == 0.0 and ps["intervals"] == m["intervals"]
    assert ps["within_bounds"], (ps["bias_m"], ps["bias_bounds_m"])
    assert a["secondary_bias_m"] == ps["bias_m"] == pytest.approx(a["loss_m"] - a["loss_pure_m"], abs=1e-15)
    assert a["secondary_bias_m"] >= -1e-4 and abs(a["secondary_bias_m"]) <= a["resim_tolerance_m"]
    assert a["uncertainty_m"] == pytest.approx(a["resim_tolerance_m"] + abs(a["secondary_bias_m"]), rel=1e-12)
    assert a["loss_text"] == format_loss(a["loss_m"], a["uncertainty_m"])
