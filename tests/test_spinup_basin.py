"""Tests of analysis.spinup.basin_law: closed forms against the plant, an invariant, the measured basin."""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import root

from analysis.spinup.basin_law import (
    SpinupBasin,
    polhode_ratio,
    precession_frequency,
    quasi_static_speed,
    spinup_basin,
)
from relaxhover.errors import InputError
from relaxhover.plant import rotational_dynamics
from relaxhover.vehicle import load_vehicle


@pytest.fixture(scope="module")
def symmetric():
    """Return minnie with a diagonal inertia, I_xx = I_yy, and no damping: the closed forms are then exact."""
    v = load_vehicle("minnie")
    return dataclasses.replace(v, inertia=np.diag([1.05e-3, 1.05e-3, 1.75e-3]), rotational_damping=np.zeros(3))


def _rates_jacobian(veh, omega, w, sigma):
    om = ca.SX.sym("om", 3)
    od, _, _ = rotational_dynamics(veh, om, ca.DM(w), ca.DM.zeros(len(w)), sigma=sigma)
    f = ca.Function("f", [om], [od, ca.jacobian(od, om)])
    val, jac = f(np.asarray(omega, float))
    return np.array(val).ravel(), np.array(jac)


@pytest.mark.parametrize("sigma", [-1.0, 1.0])
def test_precession_frequency_is_the_plant_jacobian(symmetric, sigma):
    """The precession frequencies equal the plant's rate Jacobian (diagonal inertia, no damping)."""
    # with diagonal inertia and no damping, dp_dot/dq = -nu_x and dq_dot/dp = nu_y exactly
    w = np.array([1500.0, 300.0, 0.0, 800.0])
    omega = [3.0, -2.0, -7.0]
    _, jac = _rates_jacobian(symmetric, omega, w, sigma)
    nu_x, nu_y = precession_frequency(symmetric, omega, w, sigma)
    np.testing.assert_allclose([jac[0, 1], jac[1, 0]], [-nu_x, nu_y], rtol=1e-12)


@pytest.mark.parametrize("sigma", [-1.0, 1.0])
@pytest.mark.parametrize("r_abs", [2.0, 10.0, 40.0])
@pytest.mark.parametrize("working", [0, 3])  # rotor 1 (spin +1, yaws the body to r < 0) and rotor 4 (spin -1)
def test_quasi_static_speed_gives_the_forced_amplitude(symmetric, sigma, r_abs, working):
    """The quasi-static rotor speed gives the forced (p, q) amplitude of the plant (oracle: linear solve)."""
    # oracle: the (p, q) at which the plant's p_dot = q_dot = 0 (linear in p, q for fixed r and w)
    amp = 25.0
    r_sign = -float(symmetric.rotors.spin[working])
    r = r_sign * r_abs
    w1 = float(quasi_static_speed(symmetric, working, r, amp, sigma, r_sign=r_sign))
    assert w1 > 0
    w = np.zeros(4)
    w[working] = w1
    val, jac = _rates_jacobian(symmetric, [0.0, 0.0, r], w, sigma)
    pq = np.linalg.solve(jac[:2, :2], -val[:2])
    np.testing.assert_allclose(np.hypot(*pq), amp, rtol=1e-9)
    # and the CasADi path gives the same number
    rs = ca.SX.sym("r")
    fq = ca.Function("fq", [rs], [quasi_static_speed(symmetric, working, rs, amp, sigma, r_sign=r_sign)])
    np.testing.assert_allclose(float(fq(r)), w1, rtol=1e-14)


def test_quasi_static_speed_is_zero_on_the_wrong_side(symmetric):
    """On the wrong side of the yaw rate the quasi-static speed is zero."""
    assert quasi_static_speed(symmetric, 0, 3.0, 25.0, -1.0) == 0.0


def test_polhode_ratio_closed_forms_and_invariance(symmetric):
    """Polhode ratio: closed forms on the principal axes and conservation along a torque-free tumble."""
    v = load_vehicle("minnie")
    iv = np.diag(v.inertia)  # minnie: I_yy < I_xx < I_zz (products ~1 % are neglected below)
    i_mid = np.sort(np.linalg.eigvalsh(v.inertia))[1]
    diag = dataclasses.replace(v, inertia=np.diag(iv), rotational_damping=np.zeros(3))
    np.testing.assert_allclose(polhode_ratio(diag, [0, 0, -5.0]), iv[0] / iv[2], rtol=1e-12)  # major axis
    np.testing.assert_allclose(polhode_ratio(diag, [0, 5.0, 0]), iv[0] / iv[1], rtol=1e-12)  # minor axis
    np.testing.assert_allclose(polhode_ratio(v, [0, 0, -5.0]) * v.inertia[2, 2] / i_mid, 1.0, rtol=1e-3)
    # torque-free (rotors stopped, no damping): E and |L| are conserved, so is the ratio, along a tumble
    om, w = ca.SX.sym("om", 3), ca.DM.zeros(4)
    od, _, _ = rotational_dynamics(diag, om, w, w, sigma=-1.0)
    f = ca.Function("f", [om], [od])
    dt, x = 1e-4, np.array([20.0, 15.0, -3.0])
    start, r0 = x.copy(), polhode_ratio(diag, x)
    ratios = []
    for _ in range(2000):
        k1 = np.array(f(x)).ravel()
        k2 = np.array(f(x + dt / 2 * k1)).ravel()
        k3 = np.array(f(x + dt / 2 * k2)).ravel()
        k4 = np.array(f(x + dt * k3)).ravel()
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ratios.append(polhode_ratio(diag, x))
    assert np.abs(x - start).max() > 1.0  # the body does tumble
    np.testing.assert_allclose(ratios, r0, rtol=1e-9)  # RK4 at 0.1 ms: energy error ~1e-12


def _steady_rates_oracle(veh, w, guess):
    """Body rates at which Omega_dot = 0 for fixed rotor speeds ``w``: scipy root on paper Eqs. 1, 9.

    Written from docs/model.md §M3, §M7 (physical gyro sign, w_dot = 0) in NumPy, independently of
    relaxhover.plant.
    """
    rot, n = veh.rotors, len(w)
    k, d = np.broadcast_to(rot.thrust_coefficient, n), np.broadcast_to(rot.drag_coefficient, n)
    h = np.array([0.0, 0.0, np.sum(np.broadcast_to(rot.inertia, n) * rot.spin * w)])
    ez = np.array([0.0, 0.0, 1.0])
    q_rotor = sum(np.cross(rot.position[i], -k[i] * w[i] ** 2 * ez) for i in range(n))
    q_rotor = q_rotor - np.sum(rot.spin * d * w**2) * ez

    def omega_dot(om):
        q_b = q_rotor - np.cross(om, h) - veh.rotational_damping * om
        return np.linalg.solve(veh.inertia, q_b - np.cross(om, veh.inertia @ om))

    sol = root(omega_dot, guess, tol=1e-14)
    assert sol.success, sol.message
    return sol.x


def test_basin_measured_on_minnie(tmp_path):
    """Basin on minnie: classification, end state against an independent root solve, npz round trip."""
    b = spinup_basin(r0=(-3.0, -16.0), pq=(0.0,), phases=1)
    # from p = q = 0 and the rotor stopped: r0 = -16 rad/s spins up (to the relaxed hover), -3 does not
    assert not b.spun_up[0, 0, 0] and b.spun_up[1, 0, 0]
    assert abs(b.final_omega[0, 0, 0, 2]) < 1.0  # fell back to r ~ 0 with the rotor off
    # where the spun-up run ends: the rotor is held at w_eq, so the rates go to the fixed point of the
    # rate equations at that speed, found here by an independent solver (scipy root)
    veh = load_vehicle("minnie")
    w = np.zeros(4)
    w[0] = b.meta["w_eq"]
    om_star = _steady_rates_oracle(veh, w, guess=[5.0, -5.0, -40.0])
    # that fixed point is a relaxed hover: Omega parallel to the thrust axis n (up), k w^2 (n . -z_b) = m g
    n_up = -np.sign(om_star[2]) * om_star / np.linalg.norm(om_star)
    # w_eq and r_eq come from the equilibrium solver, which accepts equation residuals up to 1e-7 (SI):
    # 1e-8 of g in the thrust balance, and ~2e-7 rad/s in r (residual / (Gamma_z / I_zz = 0.57 1/s))
    np.testing.assert_allclose(veh.rotors.thrust_coefficient * w[0] ** 2 * -n_up[2], veh.mass * veh.gravity, rtol=1e-7)
    np.testing.assert_allclose(b.meta["r_eq"], om_star[2], atol=1e-6)
    # the 8 s run is still in its decaying transient (measured 0.18 rad/s off); 30 s brings it to the
    # fixed point: the transient decays like exp(-0.66 t), measured 1.6e-7 rad/s at 30 s
    np.testing.assert_allclose(b.final_omega[1, 0, 0], om_star, atol=0.5)
    long = spinup_basin(r0=(-16.0,), pq=(0.0,), phases=1, duration=30.0)
    np.testing.assert_allclose(long.final_omega[0, 0, 0], om_star, atol=1e-5)
    b.to_npz(tmp_path / "basin.npz")
    c = SpinupBasin.from_npz(tmp_path / "basin.npz")
    np.testing.assert_array_equal(c.spun_up, b.spun_up)
    assert c.meta["gyro_sign"] == "physical" and "r0 [rad/s]" in c.table()
    # rotor 4 left (spin -1): the relaxed hover yaws the other way, and so does the basin
    m = spinup_basin(failed=(1, 2, 3), r0=(3.0, 16.0), pq=(0.0,), phases=1)
    assert m.meta["r_eq"] > 0 and not m.spun_up[0, 0, 0] and m.spun_up[1, 0, 0]


def test_basin_bad_input():
    """Two working rotors and non-positive durations raise InputError."""
    with pytest.raises(InputError, match="exactly one working rotor"):
        spinup_basin(failed=(2, 3))
    with pytest.raises(InputError, match="positive"):
        spinup_basin(duration=0.0)
