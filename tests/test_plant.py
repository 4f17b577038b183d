"""Plant model: closed forms (free fall, rotor spin-down, thrust lever arms), invariants, gyro sign."""

import casadi as ca
import numpy as np
import pytest

from relaxhover import InputError, Plant, hover_trim, load_vehicle
from relaxhover.plant import StateLayout, body_wrench, steady_duty

VEH = load_vehicle("minnie")
LAY = StateLayout(4)


def level_state(w=0.0):
    x = np.zeros(LAY.nx)
    x[LAY.quaternion_bg] = [1, 0, 0, 0]
    x[LAY.rotor_speed] = w
    return x


def rollout(plant, x0, u, h, n):
    step = plant.heun(h)
    traj = step.mapaccum(n)(x0, ca.repmat(ca.DM(u), 1, n))
    return np.array(traj)


def test_hover_trim_is_equilibrium():
    plant = Plant(VEH)
    trim = hover_trim(VEH)
    xdot = np.array(plant.f(trim.state, trim.duty)).ravel()
    # rad/s^2, m/s^2 and rad/s^2 of rotors: roundoff of O(1e3) rotor speeds gives ~1e-11
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    np.testing.assert_allclose(trim.thrust.sum(), VEH.mass * VEH.gravity, rtol=1e-14)
    # closed form for the symmetric minnie: w_h = sqrt(m g / (4 k))
    np.testing.assert_allclose(trim.rotor_speed, np.sqrt(VEH.mass * VEH.gravity / (4 * 1.06e-6)), rtol=1e-13)


def test_free_fall_is_exact_for_heun():
    plant = Plant(VEH)
    h, n = 1 / 1200, 1200
    traj = rollout(plant, level_state(), np.zeros(4), h, n)
    # constant acceleration: Heun (2nd order) integrates z = g t^2 / 2 exactly (up to roundoff)
    np.testing.assert_allclose(traj[LAY.position_ned, -1], [0, 0, 0.5 * VEH.gravity * (n * h) ** 2], atol=1e-10)
    np.testing.assert_allclose(traj[LAY.velocity_body, -1], [0, 0, VEH.gravity * n * h], atol=1e-10)


def test_rotor_spin_down_matches_bernoulli_solution():
    """u = 0: w' = -a w - b w^2 with a = K_T^2/(R J), b = d/J, solved in closed form."""
    plant = Plant(VEH)
    w0, t = 1000.0, 0.1
    m = VEH.motor
    a = m.torque_constant**2 / (m.resistance * 2.6e-6)
    b = 9.9e-9 / 2.6e-6
    exact = a * w0 * np.exp(-a * t) / (a + b * w0 * (1 - np.exp(-a * t)))
    errors = []
    for n in (1000, 2000):
        traj = rollout(plant, level_state(w0), np.zeros(4), t / n, n)
        errors.append(np.max(np.abs(traj[LAY.rotor_speed, -1] / exact - 1)))
    # Heun is second order: halving the step divides the error by 4 (3.9..4.1 allows higher-order terms).
    assert 3.9 < errors[0] / errors[1] < 4.1
    # leading-order global error of Heun on w' = -a w: (a h)^2 (a t) / 6 (b w adds < 10 % here)
    h = t / 2000
    assert errors[1] < 1.1 * (a * h) ** 2 * (a * t) / 6
    assert exact < 0.03 * w0  # physically: ~4 time constants of back-EMF braking


def test_single_rotor_moments_signs():
    """Rotor 1 (front-left, spin +1 = clockwise from above): roll right, nose up, yaw left (negative)."""
    w = ca.DM([1000.0, 0, 0, 0])
    force, moment = body_wrench(VEH.with_damping(0.0), ca.DM.zeros(3), w, ca.DM.zeros(4))
    t1 = 1.06e-6 * 1e6
    np.testing.assert_allclose(np.array(force).ravel(), [0, 0, -t1], rtol=1e-15)
    np.testing.assert_allclose(np.array(moment).ravel(), [0.099 * t1, 0.0795 * t1, -9.9e-9 * 1e6], rtol=1e-14)


def test_gyro_sign_switch():
    om = ca.DM([2.0, -1.0, 0.5])
    w = ca.DM([1000.0, 800.0, 0.0, 300.0])
    _, m_phys = body_wrench(VEH, om, w, ca.DM.zeros(4), "physical")
    _, m_pap = body_wrench(VEH, om, w, ca.DM.zeros(4), "paper")
    h = np.array([0, 0, 2.6e-6 * (1000 - 800 + 0 - 300)])
    np.testing.assert_allclose(np.array(m_pap - m_phys).ravel(), 2 * np.cross(np.array(om).ravel(), h), rtol=1e-12)
    with pytest.raises(InputError):
        Plant(VEH, gyro_sign="wrong")


def test_torque_free_rotation_conserves_energy_and_momentum():
    """No damping, rotors stopped: |I Omega| and Omega.I Omega are invariants (cvodes oracle)."""
    veh = VEH.with_damping(0.0)
    plant = Plant(veh)
    x = ca.SX.sym("x", plant.nx)
    dae = {"x": x, "ode": plant.f(x, ca.DM.zeros(4))}
    integ = ca.integrator("F", "cvodes", dae, 0.0, 1.0, {"abstol": 1e-12, "reltol": 1e-12})
    x0 = level_state()
    x0[LAY.omega_body] = [3.0, -2.0, 5.0]
    xf = np.array(integ(x0=x0)["xf"]).ravel()
    inertia = veh.inertia
    om0, om1 = x0[LAY.omega_body], xf[LAY.omega_body]
    np.testing.assert_allclose(om1 @ inertia @ om1, om0 @ inertia @ om0, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(inertia @ om1), np.linalg.norm(inertia @ om0), rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(xf[LAY.quaternion_bg]), 1.0, atol=1e-9)


def test_steady_duty_holds_rotor_speed():
    w = np.array([500.0, 1000.0, 1500.0, 2000.0])
    u = steady_duty(VEH, w)
    x = level_state()
    x[LAY.rotor_speed] = w
    wdot = np.array(Plant(VEH).f(x, u)).ravel()[LAY.rotor_speed]
    np.testing.assert_allclose(wdot, 0.0, atol=1e-8)
    # the same formula on a CasADi expression (the closed-loop law of analysis.spinup.basin_law uses it)
    ws = ca.SX.sym("w", 4)
    fs = ca.Function("steady", [ws], [steady_duty(VEH, ws)])
    np.testing.assert_allclose(np.array(fs(w)).ravel(), u, rtol=1e-15)
