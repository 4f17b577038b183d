"""Control effectiveness G1/G2 from the vehicle parameters (docs/model.md §M21)."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from relaxhover import Plant, hover_trim, load_vehicle
from relaxhover.control import ControllerParams, control_effectiveness
from relaxhover.control.effectiveness import PSEUDO_CONTROL_SELECTOR, g1_g2

# docs/model.md §M21: the authors' constant matrices (4 decimals), columns = motors 1..4, rows = nu_1..nu_4
NY_DU_RED = np.array(
    [
        [-552.8582, -552.8600, 552.8598, 552.8585],
        [599.9943, -599.9945, -598.9377, 598.9379],
        [-42.9285, 42.9418, -31.9157, 31.9025],
        [-16.0513, -16.0513, -16.0513, -16.0513],
    ]
)
NY_DU_DT = np.array(
    [
        [0.0690, -0.0690, 0.0690, -0.0690],
        [-0.0001, 0.0001, -0.0001, 0.0001],
        [-4.8857, 4.8857, -4.8857, 4.8857],
        [0.0, 0.0, 0.0, 0.0],
    ]
)


def _with_kd(vehicle, k, d):
    n = vehicle.n_rotors
    rot = dataclasses.replace(vehicle.rotors, thrust_coefficient=np.full(n, k), drag_coefficient=np.full(n, d))
    return dataclasses.replace(vehicle, rotors=rot)


def _hexarotor():
    base = load_vehicle("minnie")
    ang = np.deg2rad(30 + 60 * np.arange(6))
    pos = np.column_stack([0.15 * np.cos(ang), 0.15 * np.sin(ang), np.full(6, 0.01)])
    rot = dataclasses.replace(
        base.rotors,
        position=pos,
        spin=np.array([1.0, -1, 1, -1, 1, -1]),
        thrust_coefficient=np.full(6, 1.06e-6),
        drag_coefficient=np.full(6, 9.9e-9),
        inertia=np.full(6, 2.6e-6),
    )
    return dataclasses.replace(base, name="hex", rotors=rot, mass=0.8)


def _plant_jacobian_oracle(vehicle):
    """Compute d nu/d u along the steady rotor-speed manifold and d nu/d u_dot, from the plant equations.

    ``w_ss(u)`` inverts the steady motor law (paper Eq. 7 with w_dot = 0), so the rotor-acceleration
    reaction vanishes identically along it; the total derivative of [P Omega_dot; V_dot_z] at the hover
    trim is then the static effectiveness. The u_dot matrix is dOmega_dot/dw_dot times D = dw_ss/du.
    """
    plant = Plant(vehicle)
    trim = hover_trim(vehicle)
    n = vehicle.n_rotors
    m, r = vehicle.motor, vehicle.rotors
    u = ca.SX.sym("u", n)
    a2 = m.resistance * ca.DM(r.drag_coefficient) / m.torque_constant
    w_ss = (-m.torque_constant + ca.sqrt(m.torque_constant**2 + 4 * a2 * m.battery_voltage * u)) / (2 * a2)
    x = ca.vertcat(ca.DM(trim.state[:13]), w_ss)
    xdot = plant.xdot(x, u)
    nu = ca.vertcat(ca.mtimes(ca.DM(PSEUDO_CONTROL_SELECTOR), xdot[3:6]), xdot[2])
    jac = ca.Function("j", [u], [ca.jacobian(nu, u), ca.jacobian(w_ss, u)])
    red, dwdu = (np.array(v) for v in jac(trim.duty))
    # direct (fixed-w) dependence of Omega_dot on u is only through w_dot: dOmega_dot/dw_dot = that / dw_dot/du
    xw = ca.SX.sym("x", plant.nx)
    om_dot_u = ca.Function("o", [xw, u], [ca.jacobian(plant.xdot(xw, u)[3:6], u)])
    wdot_u = m.torque_constant * m.battery_voltage / (m.resistance * r.inertia)
    dt = np.array(om_dot_u(trim.state, trim.duty)) / wdot_u * np.diag(dwdu)
    return red, np.vstack([dt, np.zeros(n)]), trim


def test_authors_matrices_reproduced_with_code_kd():
    """With k = 1.0446e-6, d = 9.91e-9 (the values the code's linearisation implies, docs/model.md §M5)."""
    veh = _with_kd(load_vehicle("minnie"), 1.0446e-6, 9.91e-9)
    eff = control_effectiveness(veh)
    # Tolerance: the table has 4 decimals (atol 5e-5) and docs/model.md quotes k to 5 and d to 4 significant
    # digits; entries scale with dT/du = sqrt(k m g) D (|dk/k| <= 4.8e-5 -> 2.4e-5) and the yaw parts with
    # d (<= 5e-5), hence rtol 5e-5. Measured worst case: 1.6e-5 relative (0.0095 on 600).
    np.testing.assert_allclose(eff.ny_du_red, NY_DU_RED, rtol=5e-5, atol=5e-5)
    np.testing.assert_allclose(eff.ny_du_dt, NY_DU_DT, rtol=5e-5, atol=5e-5)
    # intermediate values quoted in docs/model.md §M5 (quoted digits)
    np.testing.assert_allclose(eff.rotor_speed, 1004.8, atol=0.05)
    np.testing.assert_allclose(eff.u_trim, 0.2799, atol=5e-5)
    np.testing.assert_allclose(eff.dthrust_du, 16.0513 * veh.mass, rtol=5e-5)
    np.testing.assert_allclose(eff.dtorque_du, 0.065480, rtol=5e-5)
    np.testing.assert_allclose(eff.domega_du, 3288.0, atol=0.1)


def test_minnie_deviation_from_authors_matrices():
    """Minnie (paper Table 1: k = 1.06e-6, d = 9.9e-9) differs from the code's numbers by < 1 %."""
    eff = control_effectiveness(load_vehicle("minnie"))
    rel_red = np.abs(eff.ny_du_red / NY_DU_RED - 1)
    # thrust-driven entries scale ~ sqrt(k): sqrt(1.06/1.0446) - 1 = 0.73 %, plus the motor gain D
    # (slightly larger at the lower hover speed): measured 0.87-0.96 %; the yaw row moves by -0.5..-1 %
    assert 0.005 < rel_red.max() < 0.01
    np.testing.assert_allclose(eff.ny_du_red, NY_DU_RED, rtol=0.01)
    np.testing.assert_allclose(eff.ny_du_dt[2], NY_DU_DT[2], rtol=2e-3)  # J D only: D +0.14 %


@pytest.mark.parametrize("name", ["minnie", "hex"])
def test_effectiveness_equals_plant_jacobian(name):
    """Independent oracle: CasADi AD of the plant equations (any vehicle, any number of rotors)."""
    veh = load_vehicle("minnie") if name == "minnie" else _hexarotor()
    eff = control_effectiveness(veh)
    red, dt, trim = _plant_jacobian_oracle(veh)
    # both are exact derivatives of the same model, evaluated in double precision: rounding only
    np.testing.assert_allclose(eff.ny_du_red, red, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(eff.ny_du_dt, dt, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(eff.u_trim, trim.duty, rtol=1e-14)


def test_row_order_quirk_of_ny_du_dt():
    """Rows 1-2 of ny_du_dt are [p_dot, q_dot] (as coded), not P-mapped like ny_du_red."""
    veh = load_vehicle("minnie")
    eff = control_effectiveness(veh)
    inv_i = np.linalg.inv(veh.inertia)
    a = -veh.rotors.spin
    expected = np.outer(inv_i[:, 2], a * veh.rotors.inertia * eff.domega_du)
    np.testing.assert_allclose(eff.ny_du_dt[:3], expected, rtol=1e-13)
    assert abs(eff.ny_du_dt[0, 0]) > 100 * abs(eff.ny_du_dt[1, 0])  # I_xz coupling sits in row nu_1


def test_g1_scaling_with_motor_state():
    """G1 scales column-wise with max(x_ref, u_min) / u_trim (closed form)."""
    veh = load_vehicle("minnie")
    eff = control_effectiveness(veh)
    p = ControllerParams()
    g2_ref = eff.ny_du_dt / p.ts
    x_ref = np.array([eff.u_trim[0], 2 * eff.u_trim[1], 0.05, 1.0])
    g1, g2 = (np.array(m) for m in g1_g2(eff, ca.DM(x_ref), p.ts, p.u_min))
    scale = np.maximum(x_ref, p.u_min) / eff.u_trim
    np.testing.assert_allclose(g2, g2_ref, rtol=1e-15)
    np.testing.assert_allclose(g1, eff.ny_du_red * scale + g2_ref, rtol=1e-14)
    np.testing.assert_allclose(g1[:, 0], eff.ny_du_red[:, 0] + g2_ref[:, 0], rtol=1e-14)  # at trim: exact
    np.testing.assert_allclose(g1[:, 2], eff.ny_du_red[:, 2] * p.u_min / eff.u_trim[2] + g2_ref[:, 2], rtol=1e-14)


def test_u_trim_override():
    """An explicit u_trim (the authors' 0.2830) replaces the vehicle's steady hover duty."""
    eff = control_effectiveness(load_vehicle("minnie"), u_trim=0.2830)  # the authors' file value
    np.testing.assert_array_equal(eff.u_trim, np.full(4, 0.2830))
