"""Tests of analysis.design.gains: LQR of docs/model.md §M25 reproduces Table 2, pole placement, reference models."""

import json

import control
import numpy as np
import pytest

from analysis.design.gains import (
    LEAN_TABLE2,
    POSITION_TABLE2,
    YAW_TABLE2,
    ChainDesign,
    ReferenceModelDesign,
    chain_margins,
    chain_plant,
    characteristic_polynomial,
    closed_loop_poles,
    derived_lag,
    design_gains,
    lqr_gains,
    place_gains,
)
from relaxhover.cli import main
from relaxhover.control.params import ControllerParams
from relaxhover.errors import InputError

# Paper Table 2 as printed (the yaw k_ddot = 0.4357 is not printed in the paper; docs/model.md §M19 has it).
PAPER_LEAN = (200.0, 39.96, 0.9513)
PAPER_YAW = (50.0, 15.61)
TABLE2_LEAN = (200.0, 39.9604, 0.9513)
TABLE2_YAW = (50.0, 15.6068, 0.4357)


def _rounded(values, decimals):
    return [round(float(v), d) for v, d in zip(values, decimals, strict=False)]


def test_lqr_reproduces_table2_to_printed_digits():
    """LQR with the Table 2 design inputs reproduces Table 2 to the printed digits."""
    lean, yaw = lqr_gains(LEAN_TABLE2), lqr_gains(YAW_TABLE2)
    # rounded to the printed digits, the designed gains are the printed numbers
    assert _rounded(lean, (4, 4, 4)) == list(TABLE2_LEAN)
    assert _rounded(yaw, (4, 4, 4)) == list(TABLE2_YAW)
    assert _rounded(lean, (0, 2, 4)) == list(PAPER_LEAN)
    assert _rounded(yaw, (0, 2)) == list(PAPER_YAW)


@pytest.mark.parametrize("design", [LEAN_TABLE2, YAW_TABLE2, ChainDesign(0.05, (0.1, 0.3, 3.0), 2.0)])
def test_control_and_scipy_riccati_agree(design):
    """python-control lqr and scipy's Riccati solver give the same gains (oracle)."""
    k_ctrl = lqr_gains(design, solver="control")
    k_scipy = lqr_gains(design, solver="scipy")
    # same CARE, two solvers (python-control without slycot also ends in scipy, but through its own
    # Hamiltonian set-up); the problem is well conditioned, so agreement to ~1e-9 is expected
    np.testing.assert_allclose(k_ctrl, k_scipy, rtol=1e-9)
    # and the Riccati residual of the gain's P vanishes
    sys = chain_plant(design.lag)
    q = np.diag(1 / np.square(design.e_max))
    r = 1 / design.nu_max**2
    _, p, _ = control.lqr(sys.A, sys.B, q, r)
    res = sys.A.T @ p + p @ sys.A - p @ sys.B @ sys.B.T @ p / r + q
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(q))


def test_lqr_first_gain_is_input_over_error_limit_and_only_ratios_matter():
    """k_1 = nu_max / e_1,max exactly, and only the ratios of the limits matter (invariant)."""
    # return-difference argument (docs/model.md §M25): k1 = nu_max / e1_max exactly
    d = ChainDesign(0.04, (0.03, 0.2, 5.0), 3.0)
    np.testing.assert_allclose(lqr_gains(d)[0], 3.0 / 0.03, rtol=1e-10)
    scaled = ChainDesign(0.032, (0.05, 0.35, 20.0), 10.0)
    np.testing.assert_allclose(lqr_gains(scaled), lqr_gains(LEAN_TABLE2), rtol=1e-10)


def test_lqr_phase_margin_guarantee_of_the_ideal_loop():
    """Kalman's return-difference inequality: PM >= 60 deg, infinite upper gain margin."""
    # single-input LQR: PM >= 60 deg and infinite upper gain margin (Kalman's return-difference inequality)
    for d in (LEAN_TABLE2, YAW_TABLE2, LEAN_TABLE2.with_lag(0.08)):
        m = chain_margins(d.lag, lqr_gains(d))
        assert m["phase_margin_deg"] >= 60.0
        assert m["gain_margin_db"] == np.inf


@pytest.mark.parametrize("poles", [(-15.0, -15.0, -15.0), (-30.0, -8.0 + 3.0j, -8.0 - 3.0j), (-5.0, -20.0, -60.0)])
def test_pole_placement_gives_the_requested_polynomial(poles):
    """Pole placement gives the closed-loop polynomial with the requested roots."""
    lag = 0.032
    k = place_gains(lag, poles)
    want = np.poly(poles).real
    np.testing.assert_allclose(characteristic_polynomial(lag, k), want, rtol=1e-13)
    sys = chain_plant(lag)
    # the closed-loop matrix itself has that polynomial (eigen-decomposition-free check)
    np.testing.assert_allclose(np.poly(sys.A - sys.B @ k.reshape(1, 3)), want, rtol=1e-10)
    if len(set(poles)) == 3:  # control.place (YT algorithm) needs distinct poles
        np.testing.assert_allclose(np.ravel(control.place(sys.A, sys.B, poles)), k, rtol=1e-8)


def test_place_at_the_lqr_poles_returns_the_lqr_gains():
    """Placing the poles at the LQR closed-loop poles returns the LQR gains."""
    k = lqr_gains(LEAN_TABLE2)
    np.testing.assert_allclose(place_gains(0.032, closed_loop_poles(0.032, k)), k, rtol=1e-9)


def test_place_rejects_bad_poles():
    """Unstable, non-conjugate or wrongly sized pole sets raise InputError."""
    with pytest.raises(InputError):
        place_gains(0.032, (1.0, -2.0, -3.0))
    with pytest.raises(InputError):
        place_gains(0.032, (-1.0 + 1j, -2.0, -3.0))
    with pytest.raises(InputError):
        place_gains(0.032, (-1.0, -2.0))


def test_reference_model_and_delays_match_the_model_and_the_controller():
    """Reference-model and delay constants equal docs/model.md and the controller's own values."""
    rm = ReferenceModelDesign()
    p = ControllerParams()
    # docs/model.md §M18, §M16 values and the controller's own derived properties
    np.testing.assert_allclose(rm.t_att, 0.0319789, atol=5e-8)
    np.testing.assert_allclose(rm.delay_omega, 62.5413, atol=5e-5)
    np.testing.assert_allclose(rm.t_inner, 0.165312, atol=5e-7)
    np.testing.assert_allclose(2 / rm.t_inner, 12.0983, atol=5e-5)
    np.testing.assert_allclose([rm.t_att, rm.t_inner], [p.t_att, p.t_inner], rtol=1e-15)
    assert derived_lag() == pytest.approx(rm.t_att, rel=1e-15)


def test_design_gains_result_and_derived_lag():
    """design_gains returns the full result; the derived lag T_mot + 2/omega_sf shifts the gains a little."""
    res = design_gains("lqr")
    np.testing.assert_array_equal(res.position, POSITION_TABLE2)
    assert "tabulated" in res.position_source and "not designed" in res.position_source
    d = res.to_dict()
    assert set(d) >= {"lean", "yaw", "position", "reference_model", "margins"}
    # T_h from the controller (0.031979 s) moves the gains only slightly from Table 2
    der = design_gains("lqr", lag="derived")
    assert der.lags["lean"] == pytest.approx(derived_lag())
    np.testing.assert_allclose(der.lean, TABLE2_LEAN, rtol=2e-3)
    with pytest.raises(InputError):
        design_gains("foo")


def test_cli_gains_json_and_errors(capsys):
    """``relaxhover gains --json`` output and its one-line errors."""
    assert main(["gains", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["lean"], TABLE2_LEAN, atol=5e-5)
    np.testing.assert_allclose(out["yaw"], TABLE2_YAW, atol=5e-5)
    assert out["position"] == list(POSITION_TABLE2)
    assert {"lean", "vertical", "attitude_delay"} <= set(out["reference_model"])
    m = out["margins"]["lean"]["discrete"]
    assert m["phase_margin_deg"] > 30 and m["spectral_radius"] < 1
    assert main(["gains", "--lag", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--lag" in err
