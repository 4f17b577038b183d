"""Tests of analysis.loops: the discrete single-channel INDI loop at Ts = 2.5 ms."""

import math

import control
import numpy as np
import pytest

from analysis.loops import (
    LoopConfig,
    closed_loop,
    controller_model,
    feedback_poles,
    loop_report,
    loop_transfer,
    margins_bisect,
    margins_control,
    margins_vs_sensor_filter,
    plant_model,
)
from relaxhover.control.params import ControllerParams

TS = 0.0025


def _block_poly(sys, names):
    labels = list(sys.state_labels)
    idx = [labels.index(n) for n in names]
    return np.poly(sys.A[np.ix_(idx, idx)])


def test_forward_euler_filters_have_the_closed_form_poles():
    """The discrete filters have the closed-form forward-Euler poles."""
    p = ControllerParams()
    co = controller_model(LoopConfig("lean"))
    # sensor PT2 (zeta = 1), forward Euler: (z - (1 - omega Ts))^2, -0.2566 for 80*2*pi rad/s (docs/model.md §M15);
    # the characteristic polynomial is compared (eigenvalues of a double pole are ill-conditioned)
    z_sf = 1 - p.omega_sens * TS
    np.testing.assert_allclose(z_sf, -0.25664, atol=5e-6)
    for names in (("fy", "fyd"), ("gy", "gyd")):
        np.testing.assert_allclose(_block_poly(co, names), np.poly([z_sf, z_sf]), atol=1e-12)
    # reference-model PT2(15, 1): (z - (1 - 15 Ts))^2; delay PT2(2/T_att, 1): (z - (1 - 2 Ts/T_att))^2
    np.testing.assert_allclose(_block_poly(co, ("ref_y", "ref_yd")), np.poly([1 - 15 * TS] * 2), atol=1e-12)
    zd = 1 - 2 * TS / p.t_att
    np.testing.assert_allclose(_block_poly(co, ("d1", "d1d")), np.poly([zd, zd]), atol=1e-12)
    # yaw-rate PT1 (0.1 s): 1 - Ts/T, psi_ref integrator: 1
    coy = controller_model(LoopConfig("yaw"))
    np.testing.assert_allclose(_block_poly(coy, ("r_ref", "psi_ref")), np.poly([1 - TS / 0.1, 1.0]), atol=1e-14)


def test_controller_internal_u0_loop_is_an_integrator():
    """The controller's x_ref -> u0 path has DC gain 1: a pole at z = 1 (the integrator of INDI)."""
    # u = du + u_bar, u_bar = PT2(delay(PT1(u))): with du = 0 the loop x_ref -> u0 has DC gain 1,
    # so the controller has a pole at z = 1 (it integrates the increments, the "I" of INDI)
    co = controller_model(LoopConfig("lean"))
    np.testing.assert_allclose(
        np.min(np.abs(np.linalg.eigvals(co.A) - 1.0)), 0.0, atol=1e-6
    )  # root of multiplicity 1 in a polynomial with other roots near 1: 1e-6 is ample


def test_plant_discretisation_zoh_vs_heun(minnie):
    """Heun sub-steps (n per Ts) converge to the exact zero-order-hold plant at second order."""
    cfg = LoopConfig.from_vehicle(minnie, "yaw")
    exact = plant_model(cfg)
    errs = []
    for n in (3, 6, 12):
        h = plant_model(cfg.replace(plant_substeps=n))
        errs.append(np.max(np.abs(np.hstack([h.A - exact.A, h.B - exact.B]))))
    # Heun is second order: over one Ts, halving the sub-step divides the error by ~4 (global O(h^2))
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5
    # the motor pole of the plant: exp(-Ts/tau)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(exact.A).real)[0], math.exp(-TS / cfg.tau), rtol=1e-12)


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
