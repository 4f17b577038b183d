"""Rates-first spin-up (ocp.spinup): the rate subsystem is exactly the plant's, the gyro factor interpolates."""

import numpy as np
import pytest

from ocp.problem import make_problem
from ocp.spinup import RateSpinup, rate_ode
from relaxhover.plant import Plant
from relaxhover.vehicle import load_vehicle

VEH = load_vehicle("minnie")


@pytest.mark.parametrize("sign, sigma", [("physical", -1.0), ("paper", 1.0)])
def test_rate_ode_is_the_plant_restricted_to_the_rates(sign, sigma):
    # invariant: the body-rate and rotor-speed derivatives of the full plant do not depend on attitude,
    # velocity or position; rate_ode at sigma = -1 / +1 must reproduce them to rounding
    pb = make_problem(VEH, horizon=2.0, gyro_sign=sign)
    lay = Plant(VEH, sign).layout
    f_full = Plant(VEH, sign).f
    f_rate = rate_ode(pb)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=lay.nx)
        x[lay.quaternion_bg] /= np.linalg.norm(x[lay.quaternion_bg])
        x[lay.omega_body] *= 60.0
        x[lay.rotor_speed] = rng.uniform(0, 3000, VEH.n_rotors)
        uw = rng.uniform(0, 1, len(pb.working))
        u = np.zeros(VEH.n_rotors)
        u[list(pb.working)] = uw
        full = np.array(f_full(x, u)).ravel()
        xr = np.concatenate([x[lay.omega_body], x[lay.rotor_speed], [sigma]])
        rate = np.array(f_rate(xr, uw)).ravel()
        want = np.concatenate([full[lay.omega_body], full[lay.rotor_speed], [0.0]])
        np.testing.assert_allclose(rate, want, rtol=1e-12, atol=1e-9)


def test_gyro_factor_is_linear_between_the_signs():
    # the gyro moment is linear in sigma: f(sigma) = (1 - a) f(+1) + a f(-1), a = (1 - sigma) / 2
    pb = make_problem(VEH, horizon=2.0)
    f = rate_ode(pb)
    xr = np.array([20.0, -35.0, -12.0, 2100.0, 300.0, 250.0, 280.0, 0.0])
    u = np.array([0.7])
    fp = np.array(f(np.r_[xr[:-1], 1.0], u)).ravel()
    fm = np.array(f(np.r_[xr[:-1], -1.0], u)).ravel()
    for s in (-0.5, 0.0, 0.3):
        a = (1 - s) / 2
        np.testing.assert_allclose(
            np.array(f(np.r_[xr[:-1], s], u)).ravel(), (1 - a) * fp + a * fm, rtol=1e-12, atol=1e-9
        )


@pytest.mark.slow
def test_rate_rollout_matches_the_full_plant_rollout_on_the_ocp_grid():
    # the rates-only subsystem on the OCP grid is the rate part of the full rollout (same RK4, same h):
    # agreement to rounding, through a tumble of ~100 rad/s from the hover
    pb = make_problem(VEH, horizon=1.0, substeps=4, gyro_sign="physical")
    rs = RateSpinup(pb, jit=False)
    N = pb.intervals
    u = np.where(np.arange(N) < N // 3, 1.0, 0.3)[None, :]
    xr = rs.rollout(u, -1.0)
    lay = pb.plant.layout
    step = pb.plant.rk4(pb.h, pb.substeps)
    uf = np.zeros((VEH.n_rotors, N))
    uf[list(pb.working)] = u
    xs = np.array(step.mapaccum(N)(pb.x0, uf))
    assert np.abs(xs[lay.omega_body]).max() > 50.0  # it does tumble
    np.testing.assert_allclose(xr[0:3, 1:], xs[lay.omega_body], rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(xr[3:-1, 1:], xs[lay.rotor_speed], rtol=1e-9, atol=1e-6)


@pytest.mark.slow
def test_homotopy_duty_spins_the_full_plant_up_to_the_relaxed_hover_rates():
    # paper sign: the homotopy path is sigma = +1 only; the duty it returns, replayed open loop in the FULL
    # plant on the OCP grid, must hold the relaxed-hover body rates over the tail (within rate_tol)
    from ocp.spinup import gyro_homotopy

    pb = make_problem(VEH, horizon=6.0, substeps=2, gyro_sign="paper", intervals_per_rev=8)
    stages = []
    cand = gyro_homotopy(pb, tail_fraction=0.7, stages=stages)
    assert cand["family"] == "gyro-homotopy" and cand["params"]["sigma_path"] == [1.0]
    assert stages and all(s["success"] for s in stages)
    lay = pb.plant.layout
    u = np.zeros((VEH.n_rotors, pb.intervals))
    u[list(pb.working)] = cand["duty"]
    xs = np.array(pb.plant.rk4(pb.h, pb.substeps).mapaccum(pb.intervals)(pb.x0, u))
    k0 = int(round(0.7 * pb.intervals))
    err = xs[lay.omega_body, k0 - 1 :] - np.asarray(pb.equilibrium.omega_body)[:, None]
    assert float(np.sqrt(np.mean(err**2))) <= 1.0
    assert float(np.linalg.norm(err[:, -1])) == pytest.approx(cand["rate_error"], abs=1e-6)


@pytest.mark.slow
def test_homotopy_reports_where_it_stalls():
    # physical sign, a horizon too short for the spin-up: an error naming the gyro factor where the walk
    # stalled, never a candidate; the walk itself gets past the paper sign (sigma < 1)
    from ocp.spinup import gyro_homotopy
    from relaxhover.errors import SolverError

    pb = make_problem(VEH, horizon=6.0, substeps=2, gyro_sign="physical", intervals_per_rev=8)
    stages = []
    with pytest.raises(SolverError, match="spin-up stalls .*profile 1"):
        gyro_homotopy(pb, tail_fraction=0.7, stages=stages, min_step=1.0 / 8)
    ok = [s["value"] for s in stages if s["success"]]
    assert ok[0] == 1.0 and min(ok) < 1.0
