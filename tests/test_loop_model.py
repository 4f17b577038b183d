"""Tests of analysis.design.loop_model: the discrete single-channel INDI loop model at Ts = 2.5 ms."""

import math

import numpy as np

from analysis.design.loop_model import (
    LoopConfig,
    controller_model,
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
