"""Render functions of tools/docgen/pages/lqr.py on closed-form inputs."""

import math

from tools.docgen.pages.lqr import delays_table, design_table, jump, smallest_recovered, smallest_table


def _eq(omega, axis, tilt, duty, w):
    return {"omega_body": omega, "spin_rate": math.hypot(*omega), "thrust_axis_body": axis, "tilt_deg": tilt,
            "duty": duty, "rotor_speed": w}  # fmt: skip


def test_smallest_recovered_is_the_start_of_the_last_run_of_recoveries():
    d = [0.0, 0.5, 1.0, 1.5, 2.0]
    assert smallest_recovered(d, [True, False, True, False, False]) == 1.5
    assert smallest_recovered(d, [False] * 5) == 0.0
    assert smallest_recovered(d, [False, False, False, False, True]) is None


def test_design_table_names_the_working_rotor():
    a = _eq([0.0, 0.0, -3.0], [0.0, 0.0, -1.0], 0.0, [0.5, 0.0, 0.0, 0.0], [1000.0, 0, 0, 0])
    b = _eq([0.0, 4.0, -3.0], [0.0, 0.6, -0.8], 36.87, [0.0, 0.0, 0.25, 0.0], [0, 0, 500.0, 0])
    lines = design_table(a, b).splitlines()
    assert (
        lines[2]
        == "| relaxed hover `Omega_0` [rad/s] | (0.00, 0.00, -3.00), abs 3.00 | (0.00, 4.00, -3.00), abs 5.00 |"
    )
    assert lines[3].endswith("| 0.5000, 0.0 deg | 0.2500, 36.9 deg |")
    assert lines[4].endswith("| 1000 rad/s (rotor 1) | 500 rad/s (rotor 3) |")


def test_jump_is_the_angle_between_the_primary_axes_and_the_yaw_rate_change():
    a = _eq([0.0, 0.0, -20.0], [0.0, 0.0, -1.0], 0.0, [1.0], [1.0])
    b = _eq([0.0, 0.0, -50.0], [0.5, 0.0, -math.sqrt(0.75)], 30.0, [1.0], [1.0])
    assert jump(a, b) == "tilt ~30 deg, yaw rate ~30 rad/s off"


def _summary():
    sw = {"delay": [0.0, 1.0, 2.0], "lqr_loss_after_third": [50.0, 1.234, 0.5], "lqr_lost": [True, False, False],
          "passive_lost": [True, True, False]}  # fmt: skip
    return {"delay_sweep_modes": {"paper": {"brake": sw}}}


def test_delays_and_smallest_tables():
    assert delays_table(_summary()).splitlines() == [
        "| d [s] | 0 | 1 | 2 |",
        "|---|---|---|---|",
        "| paper, brake | lost | 1.23 m | 0.50 m |",
    ]
    cells = [
        {"params": {"delay": d, "gyro_sign": "paper"}, "runs": 1, "survived": int(ok),
         "altitude_loss_quantiles": {"q50": 1.0}}
        for d, ok in ((0.0, True), (1.0, False), (2.0, True))
    ]  # fmt: skip
    sweep = {"cells": cells, "base": {"failure_mode": "brake"}}
    assert smallest_table(_summary(), sweep).splitlines()[2] == "| paper, brake | 2 s | 1 s | 2 s |"
