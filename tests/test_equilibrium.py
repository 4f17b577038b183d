"""Relaxed-hover equilibria: closed forms, scipy oracle, brute-force min-power scan, invariants."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import fsolve

from relaxhover import InputError, Plant, load_vehicle
from relaxhover.equilibrium import failure_sets, solve_all, solve_equilibrium
from relaxhover.plant import StateLayout
from relaxhover.vehicle import parse_vehicle

VEH = load_vehicle("minnie")
SYM = parse_vehicle(
    """
name = "sym"
mass = 0.5
gravity = 9.81
inertia = [[1.2e-3, 0, 0], [0, 1.0e-3, 0], [0, 0, 2.0e-3]]
rotational_damping = [0.0, 0.0, 1.5e-3]
[rotors]
position = [[0.08, -0.1, 0.01], [0.08, 0.1, 0.01], [-0.08, 0.1, 0.01], [-0.08, -0.1, 0.01]]
spin = [1, -1, 1, -1]
thrust_coefficient = 1.1e-6
drag_coefficient = 1.2e-8
inertia = 3e-6
[motor]
torque_constant = 5.6e-3
resistance = 0.3
battery_voltage = 22.0
duty_min = 0.0
duty_max = 1.0
"""
)


def mirror(veh):
    """Reflect y -> -y: positions mirrored, spins flipped, inertia products with y flipped."""
    s = np.diag([1.0, -1.0, 1.0])
    rot = dataclasses.replace(veh.rotors, position=veh.rotors.position @ s, spin=-veh.rotors.spin)
    return dataclasses.replace(veh, inertia=s @ veh.inertia @ s, rotors=rot, name=veh.name + "-mirror")


@pytest.mark.parametrize("gyro", ["physical", "paper"])
def test_two_opposing_failures_closed_form(gyro):
    """Symmetric vehicle, yaw-only damping: n_b = -e_z, T = m g / 2 each, r = -(d/k) m g / Gamma_z."""
    e = solve_equilibrium(SYM, failed=(2, 4), gyro_sign=gyro)
    assert e.exists and e.feasible
    mg = SYM.mass * SYM.gravity
    # residual-level agreement (Newton/IPOPT tolerance 1e-12 on O(1) scaled unknowns)
    np.testing.assert_allclose(e.thrust_axis_body, [0, 0, -1], atol=1e-8)
    np.testing.assert_allclose(e.thrust[[0, 2]], mg / 2, rtol=1e-8)
    np.testing.assert_allclose(e.thrust[[1, 3]], 0.0, atol=0)
    np.testing.assert_allclose(e.omega_body, [0, 0, -(1.2e-8 / 1.1e-6) * mg / 1.5e-3], rtol=1e-8, atol=1e-7)
    np.testing.assert_allclose(e.tilt_deg, 0.0, atol=1e-6)


def test_healthy_vehicle_gives_static_hover():
    """Healthy vehicle: the static hover (no spin, level thrust axis, k w^2 = m g / n)."""
    e = solve_equilibrium(VEH, failed=())
    assert e.exists and e.feasible
    np.testing.assert_allclose(e.omega_body, 0.0, atol=1e-7)
    np.testing.assert_allclose(e.thrust, VEH.mass * VEH.gravity / 4, rtol=1e-8)
    np.testing.assert_allclose(e.velocity_body, 0.0, atol=1e-6)


def oracle_residual(y, veh, work, gamma, gyro_sign):
    """Independent relaxed-hover equations (written from docs/model.md, not from relaxhover.plant)."""
    nb, lam, w_work, v = y[0:3], y[3], y[4 : 4 + len(work)], y[4 + len(work) :]
    w = np.zeros(veh.n_rotors)
    w[work] = w_work * 1000.0
    k, d, jr = veh.rotors.thrust_coefficient, veh.rotors.drag_coefficient, veh.rotors.inertia
    pos, spin = veh.rotors.position, veh.rotors.spin
    om = lam * nb
    thrust = k * w**2
    moment = np.zeros(3)
    for i in range(veh.n_rotors):
        moment += np.cross(pos[i], [0.0, 0.0, -thrust[i]])
        moment += [0.0, 0.0, -spin[i] * d[i] * w[i] ** 2]
    h = np.array([0.0, 0.0, np.sum(jr * spin * w)])
    moment += (-1.0 if gyro_sign == "physical" else 1.0) * np.cross(om, h) - gamma * om
    big_i = veh.inertia
    rot = np.linalg.solve(big_i, moment - np.cross(om, big_i @ om))
    trans = np.array([0.0, 0.0, -thrust.sum()]) / veh.mass - veh.gravity * nb - lam * np.cross(nb, v)
    return np.concatenate([rot, trans, [nb @ v, nb @ nb - 1.0]])


@pytest.mark.parametrize("gyro", ["physical", "paper"])
@pytest.mark.parametrize("failed", [(2, 3, 4), (1, 2, 4)])
def test_triple_failure_matches_scipy_oracle(gyro, failed):
    """One rotor left: the equilibrium equals an independent scipy fsolve of the relaxed-hover equations."""
    e = solve_equilibrium(VEH, failed=failed, gyro_sign=gyro)
    assert e.exists and e.feasible and e.residual < 1e-9
    work = [i for i in range(4) if i + 1 not in failed]
    # oracle started 5 % away from the solution in every unknown
    y0 = np.concatenate([e.thrust_axis_body, [e.spin_parameter], e.rotor_speed[work] / 1000.0, e.velocity_body])
    y, info, ier, msg = fsolve(
        oracle_residual, y0 * 1.05, args=(VEH, work, VEH.rotational_damping, gyro), full_output=True, xtol=1e-13
    )
    assert ier == 1, msg
    np.testing.assert_allclose(np.abs(oracle_residual(y, VEH, work, VEH.rotational_damping, gyro)), 0, atol=1e-9)
    # both solve the same equations to ~1e-12: solutions agree to ~1e-9 relative (conditioning ~1e3)
    np.testing.assert_allclose(y[0:3], e.thrust_axis_body, atol=1e-8)
    np.testing.assert_allclose(y[3], e.spin_parameter, rtol=1e-8)
    np.testing.assert_allclose(y[4] * 1000.0, e.rotor_speed[work[0]], rtol=1e-8)


def test_min_power_against_brute_force_thrust_ratio_scan():
    """Double failure (2, 4): the family is 1-D, parametrised by R = T1/T3; scan R and compare power."""
    e = solve_equilibrium(VEH, failed=(2, 4), objective="min-power")
    ratios = np.linspace(0.9, 1.2, 61)
    power = []
    for r in ratios:
        p = solve_equilibrium(VEH, failed=(2, 4), thrust_ratios=[(1, 3, r)])
        assert p.exists and p.residual < 1e-9
        np.testing.assert_allclose(p.thrust[0] / p.thrust[2], r, rtol=1e-9)
        power.append(p.power)
    power = np.array(power)
    i = int(np.argmin(power))
    assert 0 < i < len(ratios) - 1, "minimum must be inside the scanned range"
    # parabola through the three best grid points: continuous minimiser of the scan
    c = np.polyfit(ratios[i - 1 : i + 2], power[i - 1 : i + 2], 2)
    r_star = -c[1] / (2 * c[0])
    r_opt = e.thrust[0] / e.thrust[2]
    np.testing.assert_allclose(r_opt, r_star, atol=2e-4)  # grid step 5e-3, parabola error << step
    assert e.power <= power.min() + 1e-9
    np.testing.assert_allclose(e.power, np.polyval(c, r_star), rtol=1e-7)


@pytest.mark.parametrize("gyro", ["physical", "paper"])
def test_mirror_vehicle_gives_mirrored_solution(gyro):
    """Under y -> -y: n_b (polar) -> S n_b, Omega (axial) -> -S Omega, rotor speeds unchanged."""
    s = np.diag([1.0, -1.0, 1.0])
    for failed in [(2, 3, 4), (2, 4), (1,)]:
        e = solve_equilibrium(VEH, failed=failed, gyro_sign=gyro)
        m = solve_equilibrium(mirror(VEH), failed=failed, gyro_sign=gyro)
        assert e.exists and m.exists
        np.testing.assert_allclose(m.thrust_axis_body, s @ e.thrust_axis_body, atol=1e-7)
        np.testing.assert_allclose(m.omega_body, -s @ e.omega_body, atol=1e-6)
        np.testing.assert_allclose(m.rotor_speed, e.rotor_speed, rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("failed", [(2, 3, 4), (2, 4), (1,), (1, 2)])
def test_equilibrium_is_steady_in_the_plant(failed):
    """The plant model at plant_state() with the steady duty: body-frame derivatives vanish."""
    for gyro in ("physical", "paper"):
        e = solve_equilibrium(VEH, failed=failed, gyro_sign=gyro)
        plant = Plant(VEH, gyro_sign=gyro)
        lay = StateLayout(4)
        x = e.plant_state(yaw=0.7)
        xdot = np.array(plant.f(x, e.duty)).ravel()
        np.testing.assert_allclose(xdot[lay.velocity_body], 0, atol=1e-8)  # m/s^2
        np.testing.assert_allclose(xdot[lay.omega_body], 0, atol=1e-7)  # rad/s^2 (residual 1e-10 x I^-1)
        np.testing.assert_allclose(xdot[lay.rotor_speed], 0, atol=1e-6)  # rad/s^2, w ~ 2e3
        assert abs(xdot[lay.position_ned][2]) < 1e-9  # no vertical NED velocity
        # spin axis vertical: M_bg^T n_b = -e_z
        from relaxhover.frames import dcm_from_quat_np

        np.testing.assert_allclose(
            dcm_from_quat_np(x[lay.quaternion_bg]).T @ e.thrust_axis_body, [0, 0, -1], atol=1e-12
        )


def test_infeasible_duty_is_reported_not_hidden():
    """A working rotor whose steady duty leaves [duty_min, duty_max] is reported as infeasible."""
    low = dataclasses.replace(VEH, motor=dataclasses.replace(VEH.motor, battery_voltage=12.0))
    e = solve_equilibrium(low, failed=(2, 3, 4))
    assert e.exists and not e.feasible
    assert e.duty[0] > 1.0 and "outside" in e.reason


def test_bad_inputs():
    """Bad failure sets, objectives and thrust ratios raise InputError."""
    with pytest.raises(InputError, match="all rotors"):
        solve_equilibrium(VEH, failed=(1, 2, 3, 4))
    with pytest.raises(InputError, match="unknown motor"):
        solve_equilibrium(VEH, failed=(5,))
    with pytest.raises(InputError, match="duplicate"):
        solve_equilibrium(VEH, failed=(2, 2))
    with pytest.raises(InputError, match="has failed"):
        solve_equilibrium(VEH, failed=(2, 4), thrust_ratios=[(2, 1, 1.0)])
    with pytest.raises(InputError, match="over-determine"):
        solve_equilibrium(VEH, failed=(2, 4), thrust_ratios=[(1, 3, 1.0), (3, 1, 1.0)])
    with pytest.raises(InputError, match="objective"):
        solve_equilibrium(VEH, failed=(2, 4), objective="fast")


def test_solve_all_covers_every_failure_set():
    """solve_all returns one result per failure set, both gyro signs."""
    sets = failure_sets(4)
    assert len(sets) == 15 and sets[0] == ()
    res = solve_all(VEH)
    assert [r.failed for r in res] == sets
    assert all(r.exists and r.residual < 1e-7 for r in res)


def test_npz_round_trip(tmp_path):
    """Equilibrium.to_npz / from_npz round trip."""
    e = solve_equilibrium(VEH, failed=(2, 3, 4))
    e.to_npz(tmp_path / "eq.npz")
    back = type(e).from_npz(tmp_path / "eq.npz")
    np.testing.assert_array_equal(back.omega_body, e.omega_body)
    assert back.failed == e.failed and back.to_json() == e.to_json()
