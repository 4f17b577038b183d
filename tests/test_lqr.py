"""Tests of relaxhover.control.lqr: the failure-aware relaxed-hover LQR."""

import dataclasses

import casadi as ca
import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from relaxhover.control import ErrorLimits, LqrController, LqrDesign, LqrWeights, ScheduledLqrController
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.plant import Plant
from relaxhover.simulate import run_closed_loop
from relaxhover.trim import hover_trim

GAMMA = 0.0019  # N m s/rad, the paper's Fig. 7 damping
SIGNS = ("physical", "paper")


@pytest.fixture(scope="module")
def triple(minnie):
    return {gs: LqrController(minnie, (2, 3, 4), gs, damping=GAMMA) for gs in SIGNS}


@pytest.mark.parametrize("gyro_sign", SIGNS)
@pytest.mark.parametrize("failed", [(), (3,), (2, 4), (1, 2), (2, 3, 4), (1, 3, 4)])
def test_design_is_stable_continuous_and_sampled(minnie, failed, gyro_sign):
    c = LqrController(minnie, failed, gyro_sign, damping=GAMMA)
    d = c.design
    assert d.uncontrollable.size == 0
    assert np.all(d.closed_loop_eigenvalues.real < 0)
    assert np.all(np.abs(d.discrete_eigenvalues) < 1)
    assert d.stable
    # failed rotors are neither states nor inputs
    assert d.input_names == [f"u{i}" for i in range(1, 5) if i not in failed]
    assert d.K.shape == (4 - len(failed), 3 + 2 + 4 - len(failed) + 2)


@pytest.mark.parametrize("gyro_sign", SIGNS)
def test_gain_matches_python_control_lqr(triple, gyro_sign):
    d = triple[gyro_sign].design
    k, _, ev = control.lqr(d.A, d.B, d.Q, d.R)
    # the same Riccati equation solved by another code (SLICOT): agreement to solver precision
    np.testing.assert_allclose(d.K, k, rtol=1e-7, atol=1e-9 * np.max(np.abs(k)))
    np.testing.assert_allclose(np.sort_complex(d.closed_loop_eigenvalues), np.sort_complex(ev), rtol=1e-7)
    # the design model is the linearisation (tangent chart) extended by z_dot = v_down
    assert d.state_names[-2:] == ["v_down", "z"]
    assert d.A[-1, -2] == 1.0 and np.all(d.A[-1, :-2] == 0) and np.all(d.B[-1] == 0)


def test_bryson_weights(minnie):
    w = LqrWeights(roll_pitch_rate=2.0, yaw_rate=4.0, tilt=0.2, rotor_speed=100.0, vertical_speed=0.5,
                   altitude=0.25, duty=0.1)  # fmt: skip
    c = LqrController(minnie, (2, 4), "physical", damping=GAMMA, weights=w)
    expect = 1.0 / np.array([2.0, 2.0, 4.0, 0.2, 0.2, 100.0, 100.0, 0.5, 0.25]) ** 2
    np.testing.assert_array_equal(np.diag(c.design.Q), expect)
    np.testing.assert_array_equal(c.design.R, np.eye(2) / 0.1**2)
    # default duty limit: half the smallest margin of the trim duty to the limits
    c0 = LqrController(minnie, (2, 3, 4), "physical", damping=GAMMA)
    u0 = c0.design.u0[0]
    assert c0.design.R[0, 0] == pytest.approx(1.0 / (0.5 * min(u0, 1.0 - u0)) ** 2, rel=1e-12)


@pytest.mark.parametrize("gyro_sign", SIGNS)
def test_law_is_the_trim_on_the_relaxed_hover_and_saturates(triple, minnie, gyro_sign):
    c = triple[gyro_sign]
    x = c.x_target
    s_ref = c.initial_state(x)
    u = np.array(c.law_with_reference(x, s_ref)).ravel()
    # on the relaxed hover at its reference the deviation is zero: u = trim duty (rounding only)
    np.testing.assert_allclose(c.deviation(x, s_ref), 0.0, atol=1e-12)
    np.testing.assert_allclose(u, c.u_trim, atol=1e-12)
    assert np.all(u[1:] == 0.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        xx = x.copy()
        xx[3:6] += rng.normal(0, 30, 3)
        xx[10:13] += rng.normal(0, 5, 3)
        xx[13:] = np.abs(xx[13:] + rng.normal(0, 800, 4))
        u = np.array(c.law(xx)).ravel()
        assert np.all(u[1:] == 0.0)
        assert minnie.motor.duty_min <= u[0] <= minnie.motor.duty_max


def _rk4_rollout(plant, law, h, n):
    x = ca.SX.sym("x", plant.nx)

    def f(xx):
        return plant.xdot(xx, law(xx))

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    step = ca.Function("rk4", [x], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    return step.mapaccum("roll", n)


@pytest.mark.parametrize("gyro_sign", SIGNS)
def test_small_perturbation_converges_casadi_vs_solve_ivp(triple, gyro_sign):
    c = triple[gyro_sign]
    plant = Plant(c.vehicle, gyro_sign=gyro_sign)
    x0 = c.x_target.copy()
    x0[3:6] += [1.0, -1.0, 2.0]  # rad/s
    x0[0:3] += [0.2, 0.0, -0.2]  # m/s
    t_end, h = 6.0, 2.5e-4
    n = int(round(t_end / h))
    xs = np.array(_rk4_rollout(plant, c.law, h, n)(x0)).T
    sol = solve_ivp(lambda t, x: np.array(plant.f(x, c.law(x))).ravel(), (0, t_end), x0, method="DOP853",
                    rtol=1e-10, atol=1e-10, t_eval=(np.arange(1, n + 1) * h)[::400])  # fmt: skip
    assert sol.success
    # RK4 at 0.25 ms (|h lambda| <= 0.03 for the fastest closed-loop and motor modes, global error O(h^4)) against
    # an 8th-order adaptive integrator at rtol 1e-10: they agree to ~1e-8 rad/s and ~1e-9 m here (the duty stays
    # inside its limits, so the law is smooth); 1e-6 rad/s (2e-8 of |Omega_0|) and 1e-7 m bound that with margin
    np.testing.assert_allclose(xs[::400, 3:6], sol.y[3:6].T, atol=1e-6)
    np.testing.assert_allclose(xs[::400, 10:13], sol.y[10:13].T, atol=1e-7)
    # converged to the relaxed hover: rates within 1e-3 of |Omega_0|, altitude held within 1 cm
    om_err = np.linalg.norm(xs[-1, 3:6] - c.equilibrium.omega_body)
    assert om_err < 1e-3 * c.equilibrium.spin_rate
    assert abs(xs[-1, 12] - x0[12]) < 0.01


@pytest.mark.parametrize("gyro_sign", SIGNS)
def test_recovers_the_delayed_triple_failure(minnie, triple, gyro_sign):
    """From the double-failure (2, 4) relaxed hover, rotor 3 fails: the LQR reaches the triple relaxed hover."""
    c = triple[gyro_sign]
    x0 = solve_equilibrium(minnie.with_damping(GAMMA), failed=(2, 4), gyro_sign=gyro_sign).plant_state()
    res = run_closed_loop(Plant(c.vehicle, gyro_sign=gyro_sign), c, duration=6.0,
                          failures=["2@0", "3@0", "4@0"], x0=x0)  # fmt: skip
    om_err = np.linalg.norm(res.omega_body[-400:] - c.equilibrium.omega_body, axis=1)
    assert np.all(om_err < 0.1 * c.equilibrium.spin_rate)
    assert np.all(np.abs(res.velocity_ned[-400:, 2]) < 0.5)
    assert np.all(res.duty_command[:, 1:] == 0.0)
    assert np.all((res.duty_command[:, 0] >= 0.0) & (res.duty_command[:, 0] <= 1.0))


def test_any_vehicle_hexarotor_and_heavier_minnie(minnie, hexarotor):
    heavy = dataclasses.replace(minnie, name="heavy", mass=1.2 * minnie.mass, inertia=1.2 * minnie.inertia)
    for veh, failed in ((hexarotor, (2, 4, 6)), (hexarotor, (1,)), (heavy, (2, 3, 4))):
        c = LqrController(veh, failed, "physical", damping=GAMMA)
        assert c.design.stable
        x0 = c.x_target.copy()
        x0[3:6] += [0.5, -0.5, 1.0]
        res = run_closed_loop(Plant(c.vehicle), c, duration=4.0, failures=[f"{m}@0" for m in failed], x0=x0)
        assert np.linalg.norm(res.omega_body[-1] - c.equilibrium.omega_body) < 0.01 * c.equilibrium.spin_rate


def test_design_npz_round_trip(triple, tmp_path):
    d = triple["physical"].design
    d.to_npz(tmp_path / "lqr.npz")
    back = LqrDesign.from_npz(tmp_path / "lqr.npz")
    np.testing.assert_array_equal(back.K, d.K)
    np.testing.assert_array_equal(back.closed_loop_eigenvalues, d.closed_loop_eigenvalues)
    assert back.state_names == d.state_names and back.failed == d.failed and back.gyro_sign == d.gyro_sign


def test_interface_matches_the_passive_controller(triple):
    c = triple["physical"]
    assert c.nxc == 3 and c.Ts == 0.0025
    assert c.step.name_in() == ["xc", "x_plant", "sticks"]
    assert c.step.size1_out(2) == len(c.diag_names)
    xc0 = c.initial_state(c.x_target, u_trim=np.zeros(4))
    u, xc1, _ = c.step(xc0, c.x_target, np.zeros(4))
    np.testing.assert_array_equal(np.array(xc1).ravel(), xc0)
    np.testing.assert_allclose(np.array(u).ravel(), c.u_trim, atol=1e-12)


def test_bad_input(minnie, hexarotor):
    with pytest.raises(InputError, match="infeasible"):
        LqrController(hexarotor, (1, 2, 3, 4, 5), "physical")
    with pytest.raises(InputError, match="gyro sign"):
        LqrController(minnie, (2, 4), "wrong")
    with pytest.raises(InputError, match="weight"):
        LqrWeights(tilt=-1.0)
    with pytest.raises(InputError, match="limit"):
        ErrorLimits(tilt=0.0)
    with pytest.raises(InputError, match="x_plant"):
        LqrController(minnie, (2, 4)).initial_state(np.zeros(5))


def test_near_target(triple):
    c = triple["physical"]
    x = c.x_target
    assert c.near_target(x)
    far = np.array([x, x, x, x])
    far[1, 5] += 0.2 * c.equilibrium.spin_rate  # yaw rate 20 % off
    far[2, 0:3] = -c.equilibrium.thrust_axis_body * 1.0  # 1 m/s down along the (vertical) primary axis
    far[3, 3] = np.nan
    np.testing.assert_array_equal(c.near_target(far), [True, False, False, False])
    assert c.near_target(far.reshape(2, 2, -1)).shape == (2, 2)
    # a static-hover target (|Omega_0| = 0): the rate tolerance has a floor of 1 rad/s
    h = LqrController(c.vehicle, (), "physical")
    x = np.array([h.x_target, h.x_target])
    x[0, 5], x[1, 5] = 0.5, 2.0
    np.testing.assert_array_equal(h.near_target(x), [True, False])


def test_scheduled_controller_switches_at_the_failures(minnie):
    fails = ["2@1", "4@1", "3@2"]
    c = ScheduledLqrController(minnie, fails, "paper", damping=GAMMA)
    assert c.phases == [(0.0, ()), (1.0, (2, 4)), (2.0, (2, 3, 4))]
    x0 = hover_trim(c.vehicle).state
    res = run_closed_loop(Plant(c.vehicle, gyro_sign="paper"), c, duration=8.0, failures=fails, x0=x0)
    phase = res.controller_diag[:, c.diag_names.index("phase")]
    np.testing.assert_array_equal(phase, np.select([res.t >= 2 - 1e-9, res.t >= 1 - 1e-9], [2, 1], 0))
    after = res.t >= 1 - 1e-9
    assert np.all(res.duty_command[after][:, [1, 3]] == 0.0)
    assert np.all(res.duty_command[res.t >= 2 - 1e-9][:, 2] == 0.0)
    # healthy hover held exactly until the first failure; the triple-failure relaxed hover reached at the end
    assert np.max(np.abs(res.position_ned[res.t < 1])) < 1e-9
    x = np.hstack([res.velocity_body, res.omega_body, res.quaternion_bg, res.position_ned, res.motor_speed])
    assert np.all(c.controllers[-1].near_target(x[-400:]))
    # failures at t = 0 form the first phase
    assert ScheduledLqrController(minnie, ["2@0", "4@0"], damping=GAMMA).phases == [(0.0, (2, 4))]


def test_scheduled_with_all_failures_at_start_is_the_single_design(minnie, triple):
    s = ScheduledLqrController(minnie, ["2@0", "3@0", "4@0"], "physical", damping=GAMMA)
    c = triple["physical"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = c.x_target + np.concatenate([rng.normal(0, 1, 6), np.zeros(4), rng.normal(0, 1, 3), rng.normal(0, 50, 4)])
        xc = c.initial_state(x)
        u1, _, d1 = c.step(xc, x, np.zeros(4))
        u2, xc2, d2 = s.step(np.concatenate([xc, [0.7]]), x, np.zeros(4))
        # the same SX expressions: identical numbers
        np.testing.assert_array_equal(np.array(u2), np.array(u1))
        np.testing.assert_array_equal(np.array(d2)[1:], np.array(d1))
        assert float(xc2[3]) == pytest.approx(0.7 + s.Ts, abs=1e-15)
