"""Tests of analysis.design.loops: the discrete single-channel INDI loop at Ts = 2.5 ms."""

import control
import numpy as np
import pytest

from analysis.design.loop_model import (
    LoopConfig,
    closed_loop,
    controller_model,
    loop_transfer,
)
from analysis.design.loops import (
    feedback_poles,
    loop_report,
    margins_bisect,
    margins_control,
    margins_vs_sensor_filter,
)

TS = 0.0025


@pytest.mark.parametrize("channel", ["lean", "yaw"])
def test_margins_two_ways_and_confirmed_by_closed_loop_eigenvalues(minnie, channel):
    """Margins by bisection and by python-control agree and match the closed-loop eigenvalues."""
    cfg = LoopConfig.from_vehicle(minnie, channel)
    loop = loop_transfer(cfg)
    a, b = margins_control(loop), margins_bisect(loop)
    for key in ("gain_margin", "gain_margin_lower", "phase_margin_deg", "crossover_rad_s"):
        # python-control (spline-refined FRD data) vs Brent on the exact response: both converge to
        # the same crossover; 1e-7 leaves room for the spline interpolation of the FRD method
        np.testing.assert_allclose(a[key], b[key], rtol=1e-7)
    # The closed loop with the plant input scaled by kappa is stable exactly for
    # gain_margin_lower < kappa < gain_margin: check on both sides of both limits (0.2 %).
    for kappa, stable in (
        (b["gain_margin"] * 0.998, True),
        (b["gain_margin"] * 1.002, False),
        (b["gain_margin_lower"] * 1.002, True),
        (b["gain_margin_lower"] * 0.998, False),
    ):
        rad = np.max(np.abs(feedback_poles(cfg, closed_loop(cfg, loop_gain=kappa))[0]))
        assert (rad < 1.0) == stable, (kappa, rad)
    assert b["phase_margin_deg"] > 45.0


def test_loop_report_numbers_and_step(minnie):
    """LoopReport summary numbers and the step response of the lean loop."""
    rep = loop_report(LoopConfig.from_vehicle(minnie, "lean"))
    assert rep.spectral_radius < 1
    # the step is shaped by the 15 rad/s reference model: no overshoot, 2 % settling ~ 5.83/15 s
    assert rep.overshoot_pct < 1.0
    assert 0.3 < rep.settling_time_s < 0.6
    assert 5.0 < rep.bandwidth_rad_s < 15.0
    for ch in ("lean", "yaw"):
        cl = closed_loop(LoopConfig.from_vehicle(minnie, ch))
        t = np.arange(0.0, 6.0, TS)
        out = 0 if ch == "lean" else 1
        y = control.step_response(cl[out, 0], timepts=t).outputs
        # type-2 tracking with feed-forward: unit steady state (lean angle, yaw rate)
        np.testing.assert_allclose(np.squeeze(y)[-1], 1.0, atol=1e-6)
        # a constant acceleration disturbance is rejected completely (INDI integrates the increment)
        yd = control.step_response(cl[0, 1], timepts=t).outputs
        assert abs(np.squeeze(yd)[-1]) < 1e-4


def test_sensor_filter_frequency_limits(minnie):
    """Forward-Euler limits: stable at 500 and 600 rad/s, unstable at 700 and 850 rad/s (spectral radius)."""
    # Forward Euler: the filter itself is unstable for |1 - omega Ts| > 1, i.e. omega > 2/Ts = 800 rad/s.
    # Before that, at ~650 rad/s, the controller's own loop u -> x_ref -> delay -> PT2 -> u_bar -> u
    # becomes unstable (alternating mode, pole < -1): the loop transfer then has an unstable pole and
    # the closed loop diverges although the classical margins still look fine.
    cfg = LoopConfig.from_vehicle(minnie, "lean")
    sw = margins_vs_sensor_filter(cfg, [500.0, 600.0, 700.0, 850.0])
    np.testing.assert_array_equal(sw["spectral_radius"] < 1, [True, True, False, False])
    np.testing.assert_array_equal(sw["open_loop_unstable"] > 0, [False, False, True, True])
    ev = np.linalg.eigvals(controller_model(cfg.replace(omega_sens=700.0)).A)
    assert np.min(ev.real) < -1.0
    assert sw["spectral_radius"][3] >= abs(1 - 850.0 * TS) - 1e-9
