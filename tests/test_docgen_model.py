"""Render functions of the docs/model.md fragments (tools/docgen/pages/model.py) on hand-made inputs."""

from __future__ import annotations

import math

import pytest

from tools.docgen.pages import model as m


def _summary(lost=False, reason=None, loss=2.0, final=-1.0, rates=(1.0, 2.0, 3.0), sat=None, sat_time=0.0, spin=40.0):
    return {
        "lost": lost,
        "lost_reason": reason,
        "max_altitude_loss": loss,
        "final_altitude_offset": final,
        "max_abs_rates": list(rates),
        "first_gyro_saturation_time": sat,
        "gyro_saturated_time": sat_time,
        "steady_spin_rate": spin,
        "gyro_range_deg_s": 2000.0,
        "criteria": {"max_altitude_loss_m": 10.0, "inverted_time_s": 0.5, "sink_rate_mps": 1.0},
    }


def _run(sensors=None, duration=10.0, **kw):
    return {"options": {"duration": duration, "sensors": sensors}, "summary": _summary(**kw)}


def _cell(params, survived, loss, reasons=None):
    return {
        "params": params,
        "runs": 1,
        "survived": survived,
        "altitude_loss_quantiles": {"q05": loss, "q50": loss, "q95": loss},
        "lost_reasons": reasons or ({} if survived else {"altitude-loss": 1}),
    }


def test_loss_cell_digits():
    assert [m.loss_cell(x) for x in (2.56, 9.88, 10.93, 122.07)] == ["2.6", "9.9", "11", "122"]
    assert m.loss_cell(None) == "-" and m.loss_cell(math.inf) == "-"


def test_outcome_and_lost_times():
    a = _run(lost=True, reason="altitude loss above 10 m (from t = 3.480 s)")
    b = _run(lost=True, reason="altitude loss above 10 m (from t = 3.505 s)")
    assert m.outcome(a["summary"]) == "lost from 3.48 s"
    assert m.outcome(_summary()) == "recovered"
    assert m.lost_times(a, b) == "altitude loss above 10 m from t = 3.480 to 3.505 s"
    assert m.lost_times(a, a) == "altitude loss above 10 m from t = 3.480 s"
    assert m.physical_pair(a, b).startswith("is lost with or without clipping")
    assert m.physical_all(a, b) == (
        "every one of these two runs is lost (altitude loss above 10 m from t = 3.480 to 3.505 s)"
    )


def test_sensor_and_estimator_rows():
    clip = {"gyro_range_deg_s": 2000.0, "gyro_noise": 0.01, "accel_noise": 0.05, "attitude": "ideal"}
    est = {"gyro_range_deg_s": None, "attitude": "complementary", "attitude_gain": 0.5}
    table = m.sensor_table(_run(sat=2.2275, sat_time=6.66), _run(sensors=clip))
    lines = table.splitlines()
    assert lines[0].startswith("| gyro | outcome (10 s) |") and "true rate beyond 2000 deg/s" in lines[0]
    assert lines[2] == (
        "| ideal (no clipping) | recovered | 2.00 m | -1.00 m | 1.0, 2.0, 3.0 rad/s | from 2.23 s, 6.7 s in total |"
    )
    assert lines[3].startswith("| 2000 deg/s, noise gyro 0.01 rad/s, accel 0.05 m/s^2 |")
    assert lines[3].endswith("| never |")
    row = m.estimator_table(_run(sensors=est, lost=True, reason="x (from t = 3.870 s)", loss=137.59)).splitlines()[2]
    assert row.startswith("| none | complementary, k_P = 0.5 | lost from 3.87 s | 137.6 m |")


def test_range_sweep_fragments():
    sweep = {
        "cells": [
            _cell({"gyro_range": 1000.0}, 0, 122.07),
            _cell({"gyro_range": 1800.0}, 0, 26.0),
            _cell({"gyro_range": 1900.0}, 1, 9.88),
            _cell({"gyro_range": 2000.0}, 1, 2.61),
        ]
    }
    text = m.range_table(sweep, _run())
    assert "| outcome | lost | lost | recovered | recovered |" in text
    assert "| max altitude loss, m | 122 | 26 | 9.9 | 2.6 |" in text
    assert text.endswith(
        "(lost = altitude loss above 10 m; the lowest range that recovers, 1900 deg/s, does so with a 9.9 m dip.)"
    )
    assert m.range_lost(sweep) == "is lost from 1800 deg/s down"
    assert m.range_margin(sweep) == "10 %"


def test_gain_sweep_fragments():
    cells = []
    for rng, results in (
        (2000.0, [(0.0, 0, 331.0), (0.5, 1, 7.16), (1.0, 0, 137.6)]),
        ("none", [(0.0, 1, 2.56), (0.5, 1, 2.96), (1.0, 0, 10.9)]),
    ):
        cells += [_cell({"gyro_range": rng, "attitude_gain": g}, ok, x) for g, ok, x in results]
    sweep = {"cells": cells}
    lines = m.gain_table(sweep).splitlines()
    assert lines[0] == "| k_P, rad/s | 0 | 0.5 | 1 |"
    assert lines[2] == "| 2000 deg/s | 331 | **7.2** | 138 |"
    assert lines[3] == "| no clipping | **2.6** | **3.0** | 11 |"
    assert m.gain_unclipped_upto(sweep) == "0.5 rad/s"
    assert m.gain_clipped(sweep) == "is lost at every gain but 0.5 rad/s, where it recovers with a 7.2 m dip"
    lost = {"summary": {"lost": True}}
    assert m.gain_clipped_count(sweep, lost) == "lost at the default gain and at 2 of the 3 gains above"


def test_bias_angle_closed_form():
    # spin axis 30 deg from body z at 40 rad/s: delta = sin(30 deg) k_P / |Omega| unclipped
    w = 40.0
    eq = {"omega_body": [w * math.sin(math.radians(30)), 0.0, -w * math.cos(math.radians(30))]}
    assert m.relaxed_axis(eq) == "`beta` = 30 deg, `|Omega|` = 40.0 rad/s"
    free = math.degrees(0.5 / w)
    # the body-z rate 34.64 rad/s is below the 2000 deg/s = 34.91 rad/s range: no clipping, dr = 0
    assert m.bias_angle(eq).startswith(f"~ {free:.1f} deg with an unclipped gyro and ~ {free:.1f} deg")
    assert m.bias_angle(eq).endswith("(`dr` = 0.0 rad/s)")
    # a range of 1800 deg/s (31.42 rad/s) clips dr = 3.22 rad/s away
    r = w * math.cos(math.radians(30))
    dr = r - math.radians(1800)
    y = math.hypot(w * 0.5, math.radians(1800))
    clip = math.degrees(0.5 * math.hypot(1.0, dr) / y)
    assert f"~ {clip:.1f} deg with the 1800 deg/s gyro (`dr` = {dr:.1f} rad/s)" in m.bias_angle(eq, range_deg_s=1800)


def test_gains_fragments():
    g = {
        "lean": [200.0000000001, 39.96042847, 0.95127328],
        "yaw": [50.0, 15.6068449, 0.4357361],
        "table2": {"lean": [200.0, 39.9604, 0.9513], "yaw": [50.0, 15.6068, 0.4357]},
        "design_inputs": {
            "lean": {"lag": 0.032, "e_max": [0.005, 0.035, 2.0], "nu_max": 1.0},
            "yaw": {"lag": 0.032, "e_max": [0.02, 0.1, 4.0], "nu_max": 1.0},
        },
        "poles": {
            "lean": [[-26.844, -11.697], [-26.844, 11.697], [-7.289, 0.0]],
            "yaw": [[-30.5950442, 0.0], [-7.136, -0.387], [-7.136, 0.387]],
        },
    }
    assert m.lqr_bullets(g).splitlines() == [
        "* lean: `T_h = 0.032 s`, `e_max / Delta nu_max = [0.005, 0.035, 2]` -> `K = [200.0000, 39.9604, 0.9513]`;",
        "* yaw: `T_h = 0.032 s`, `e_max / Delta nu_max = [0.02, 0.1, 4]` -> `K = [50.0000, 15.6068, 0.4357]`.",
    ]
    assert m.lqr_vs_table(g) == "Both reproduce Table 2 to its printed digits"
    assert m.poles_text(g) == "lean -26.84 +- 11.70j, -7.29; yaw -30.60, -7.14 +- 0.39j"
    g["lean"][1] = 40.0
    assert m.lqr_vs_table(g) == "They differ from Table 2"


def test_start_states():
    def ans(mode, r, w2, w4=None):
        w4 = w2 if w4 is None else w4
        return {"case": {"failed": [2, 3, 4], "failure_mode": mode, "start": [0.0, 0.0, r, 1600.0, w2, 1600.0, w4]}}

    text = m.start_states(ans("brake", -6.57, 0.07), ans("coast", -0.86, 511.6), ans("prop-loss", -0.9, 3843.2, 3839.9))
    assert text == (
        "`brake` r = -6.6 rad/s with rotors 2 and 4 at rest; `coast` r = -0.9 rad/s with rotors 2 and 4 at 512 rad/s; "
        "`prop-loss` r = -0.9 rad/s with the bells of 2 and 4 at 3843 and 3840 rad/s"
    )
    with pytest.raises(ValueError):
        m.start_states({"case": {"failed": [1, 2, 3]}}, ans("coast", 0, 0), ans("prop-loss", 0, 0))
