"""The assembled passive INDI + WLS controller step (docs/model.md §M14-§M24)."""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from relaxhover import InputError, Plant, hover_trim
from relaxhover.control import ControllerParams, PassiveController
from relaxhover.control.allocation import stack_problem
from relaxhover.control.effectiveness import g1_g2
from relaxhover.control.reference import quat_from_dcm, yaw_about_thrust_axis
from relaxhover.frames import dcm_from_quat_np, euler_321_dcm_np


@pytest.fixture(scope="module")
def ctrl(minnie):
    return PassiveController(minnie)


def _state_with_attitude(trim_state, m_bg, position=(0.0, 0.0, 0.0)):
    from relaxhover.frames import quat_from_dcm_np

    x = np.array(trim_state, dtype=float)
    x[6:10] = quat_from_dcm_np(m_bg)
    x[10:13] = position
    return x


def _open_loop(ctrl, xc0, x_plant, n_steps, sticks=(0.0, 0.0, 0.0, 0.0)):
    """Controller alone, plant state held constant, n_steps via mapaccum; returns u (n, N) and diag."""
    xc = ca.SX.sym("xc", ctrl.nxc)
    xp = ca.SX.sym("xp", x_plant.size)
    s = ca.SX.sym("s", 4)
    u, xn, d = ctrl.step(xc, xp, s)
    f = ca.Function("f", [xc, ca.vertcat(xp, s)], [xn, ca.vertcat(u, d)])
    inp = np.tile(np.concatenate([x_plant, sticks])[:, None], (1, n_steps))
    _, y = f.mapaccum("F", n_steps)(xc0, inp)
    y = np.array(y)
    return y[: ctrl.n], y[ctrl.n :]


def test_interface(ctrl, minnie):
    assert ctrl.Ts == 0.0025
    assert isinstance(ctrl.step, ca.Function) and ctrl.step.name() == "ctrl_step"
    assert ctrl.step.is_a("SXFunction")
    assert ctrl.step.size1_in(0) == ctrl.nxc and ctrl.step.size1_in(1) == 13 + minnie.n_rotors
    assert ctrl.step.size1_in(2) == 4
    assert ctrl.step.size1_out(0) == minnie.n_rotors and ctrl.step.size1_out(1) == ctrl.nxc
    assert ctrl.step.size1_out(2) == len(ctrl.diag_names)
    assert {"delta_w_z", "wls_iterations", "wls_converged"} <= set(ctrl.diag_names)
    assert len(ctrl.state_names) == ctrl.nxc == len(set(ctrl.state_names))
    assert ctrl.step.has_free() is False


def test_hover_is_fixed_point(ctrl, minnie):
    trim = hover_trim(minnie)
    xc = ctrl.initial_state(trim.state, trim.duty)
    u, xn, d = (np.array(v).ravel() for v in ctrl.step(xc, trim.state, [0, 0, 0, 0]))
    diag = dict(zip(ctrl.diag_names, d, strict=True))
    p = ctrl.params
    # docs/model.md §M23: Delta W_z = 150 (1 + tanh(-2.297/6 * 8)) = 0.655 in hover, closed form
    np.testing.assert_allclose(diag["delta_w_z"], 150 * (1 + math.tanh(-2.297 / 6 * 8)), rtol=1e-14)
    assert diag["wls_iterations"] == 1 and diag["wls_converged"] == 1
    np.testing.assert_array_equal([diag[f"dnu_tot_{i}"] for i in range(1, 5)], 0.0)
    # Residual: with Delta nu = 0 the WLS still pulls towards u_d = 0.1 (secondary objective), against
    # gamma W_v^2 G1. The interior optimum is the normal-equation solution (closed form):
    g1, _ = g1_g2(ctrl.effectiveness, ca.DM(trim.duty), p.ts, p.u_min)
    wv = np.array(p.w_v) + np.array([0, 0, 0, diag["delta_w_z"]])
    A, b = stack_problem(np.array(g1), np.zeros(4), wv, p.w_u, p.u_d - trim.duty, p.gamma)
    du = np.linalg.solve(A.T @ A, A.T @ b)
    # equal Delta u_d on all motors is (almost) a pure collective change, weighted by gamma*1.655^2*G1_4^2
    assert np.max(np.abs(du)) < 1e-7
    np.testing.assert_allclose(u, trim.duty + du, atol=1e-15)  # duties O(0.3), a few ulp
    dx = xn - xc
    lay = ctrl.layout
    np.testing.assert_allclose(dx[lay["x_ref"]], p.ts / p.t_mot * du, atol=1e-17)
    np.testing.assert_allclose(xn[lay["du_prev"]], du, atol=1e-17)
    others = np.ones(ctrl.nxc, bool)
    others[lay["x_ref"]] = others[lay["du_prev"]] = False
    np.testing.assert_array_equal(dx[others], 0.0)  # every other state is exactly stationary


def test_steady_tilted_yawed_trim_initialisation(ctrl, minnie):
    """initial_state of a tilted, yawed, displaced plant: references = measurements, errors 0."""
    trim = hover_trim(minnie)
    x = _state_with_attitude(trim.state, euler_321_dcm_np(0.1, -0.05, 2.5), position=(1.0, -2.0, -3.0))
    xc = ctrl.initial_state(x, trim.duty)
    _, xn, d = (np.array(v).ravel() for v in ctrl.step(xc, x, [0, 0, 0, 0]))
    diag = dict(zip(ctrl.diag_names, d, strict=True))
    assert abs(diag["e_psi"]) < 1e-12
    np.testing.assert_allclose(xc[ctrl.layout["s_ref"]], [1.0, -2.0, -3.0])
    np.testing.assert_allclose([diag[f"dnu_{i}"] for i in (1, 2, 3)], 0.0, atol=1e-10)  # lean ref = lean


def _sliding_tilted_states(trim_state, m_bg, gravity, n):
    """Plant states of a tilted vehicle whose thrust still equals the weight: it accelerates sideways.

    NED acceleration ``a = M^T [0, 0, -g] + [0, 0, g]`` (consistent with the tilt), velocity and position
    integrated from rest; with a held (non-accelerating) tilted state the outer INDI loop would simply
    accept the measured lean (n_des = n_meas + Delta n, paper Eq. 25), so the test feeds the consistent
    kinematics, as the plant would.
    """
    a_g = m_bg.T @ np.array([0.0, 0.0, -gravity]) + np.array([0.0, 0.0, gravity])
    t = np.arange(n) * 0.0025
    x = np.tile(_state_with_attitude(trim_state, m_bg)[:, None], (1, n))
    x[0:3] = m_bg @ (a_g[:, None] * t)
    x[10:13] = 0.5 * a_g[:, None] * t**2
    return x


def _open_loop_seq(ctrl, xc0, x_seq):
    xc = ca.SX.sym("xc", ctrl.nxc)
    xp = ca.SX.sym("xp", x_seq.shape[0])
    u, xn, d = ctrl.step(xc, xp, ca.DM.zeros(4))
    f = ca.Function("f", [xc, xp], [xn, ca.vertcat(u, d)])
    _, y = f.mapaccum("F", x_seq.shape[1])(xc0, x_seq)
    return np.array(y)[: ctrl.n]


def test_restoring_commands(ctrl, minnie):
    """Open loop from level trim: attitude/position offsets produce restoring commands."""
    trim = hover_trim(minnie)
    xc0 = ctrl.initial_state(trim.state, trim.duty)
    n = 20  # 50 ms: the sensor filter (~4 ms) has settled, the motor model has barely moved
    # roll right (phi > 0) -> negative roll moment -> more thrust on the right motors 2, 3 (y > 0)
    u = _open_loop_seq(ctrl, xc0, _sliding_tilted_states(trim.state, euler_321_dcm_np(0.1, 0, 0), 9.81, n))
    assert np.all((u[1] + u[2] - u[0] - u[3])[3:] > 0.02)  # measured >= 0.04 (0.1 rad)
    # nose up (theta > 0) -> nose-down moment -> rear motors 3, 4 (x < 0)
    u = _open_loop_seq(ctrl, xc0, _sliding_tilted_states(trim.state, euler_321_dcm_np(0, 0.1, 0), 9.81, n))
    assert np.all((u[2] + u[3] - u[0] - u[1])[3:] > 0.02)  # measured >= 0.04 (0.1 rad)
    # yawed right (psi > 0) with psi_ref = 0 -> negative yaw moment -> CW rotors 1, 3 (spin +1) speed up
    u, d = _open_loop(ctrl, xc0, _state_with_attitude(trim.state, euler_321_dcm_np(0, 0, 0.3)), n)
    np.testing.assert_allclose(d[ctrl.diag_names.index("e_psi"), -1], -0.3, atol=1e-12)
    assert u[0, -1] + u[2, -1] > u[1, -1] + u[3, -1]
    # 0.5 m below the reference (z > 0 in NED) -> more collective thrust
    u, _ = _open_loop(ctrl, xc0, _state_with_attitude(trim.state, np.eye(3), position=(0, 0, 0.5)), n)
    assert np.all(u[:, -1] > trim.duty + 1e-3)
    # a forward stick (ch2 = -1) asks for north acceleration -> nose down -> rear motors up first
    u, d = _open_loop(ctrl, xc0, trim.state, n, sticks=(0.0, -1.0, 0.0, 0.0))
    assert d[ctrl.diag_names.index("nu_s_n"), -1] > 1.0
    assert u[2, -1] + u[3, -1] > u[0, -1] + u[1, -1]


def test_yaw_about_thrust_axis_decomposition():
    """M_bg = M(q_yaw) M(q_red) with q_yaw a pure body-z rotation; level attitude -> psi mod 2 pi."""
    m = ca.SX.sym("m", 3, 3)
    f = ca.Function("f", [m], [yaw_about_thrust_axis(m, 1e-16), quat_from_dcm(m, 1e-16)])
    rng = np.random.default_rng(3)
    for _ in range(50):
        phi, theta, psi = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-4, 4)
        mbg = euler_321_dcm_np(phi, theta, psi)
        yaw_dm, q_dm = f(mbg)
        yaw, q = float(yaw_dm), np.array(q_dm).ravel()
        np.testing.assert_allclose(dcm_from_quat_np(q), mbg, atol=1e-14)  # Shepperd conversion
        # tilt-first decomposition: remove the yaw about body z; what is left must map e_z_g to the thrust
        # axis like a rotation about a horizontal axis (no yaw): its (0,1) and (1,0) entries are equal
        rz = np.array([[np.cos(yaw), np.sin(yaw), 0], [-np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        m_red = rz.T @ mbg
        np.testing.assert_allclose(m_red[0, 1], m_red[1, 0], atol=1e-12)
        np.testing.assert_allclose(m_red[2], mbg[2], atol=1e-14)
        assert 0 <= yaw < 2 * np.pi
        yaw_level = float(f(euler_321_dcm_np(0, 0, psi))[0])
        np.testing.assert_allclose(yaw_level, psi % (2 * np.pi), atol=1e-7)  # acos near +-1: ~sqrt(eps)


def test_params_validation_and_toml(tmp_path):
    p = ControllerParams()
    np.testing.assert_allclose(p.eposmax, 12.2174, atol=1e-4)  # docs/model.md §M16
    assert p.acccntrlmax == 9.0
    q = dataclasses.replace(p, k_n=150.0, w_v=[10, 10, 0.02, 1])
    assert q.k_n == 150.0 and q.w_v == (10.0, 10.0, 0.02, 1.0)
    with pytest.raises(InputError):
        dataclasses.replace(p, ts=-1.0)
    with pytest.raises(InputError):
        dataclasses.replace(p, u_min=0.5, u_max=0.4)
    with pytest.raises(InputError):
        dataclasses.replace(p, wls_max_iter=0)
    f = tmp_path / "c.toml"
    f.write_text("[controller]\nk_n = 120.0\nw_v = [10, 10, 0.01, 2]\nwls_max_iter = 20\n")
    r = ControllerParams.from_toml(f, gamma=500.0)
    assert (r.k_n, r.w_v[3], r.wls_max_iter, r.gamma) == (120.0, 2.0, 20, 500.0)
    f.write_text("k_nn = 1.0\n")
    with pytest.raises(InputError, match="unknown key"):
        ControllerParams.from_toml(f)
    with pytest.raises(InputError, match="no such file"):
        ControllerParams.from_toml(tmp_path / "missing.toml")


def test_hexarotor_controller_hover(hexarotor):
    """Any number of rotors: a hexarotor's controller holds its trim (tiny WLS residual only)."""
    hexa = hexarotor
    c = PassiveController(hexa)
    trim = hover_trim(hexa)
    xc = c.initial_state(trim.state, trim.duty)
    u, xn, d = (np.array(v).ravel() for v in c.step(xc, trim.state, [0, 0, 0, 0]))
    assert c.step.size1_out(0) == 6
    np.testing.assert_allclose(u, trim.duty, atol=1e-6)  # WLS pull towards idle, see the quad test


def _closed_loop(vehicle, gyro_sign, failed, t_fail, duration, damping=None):
    """Controller + Heun plant at 1200 Hz (3 substeps per 2.5 ms), one mapaccum call."""
    veh = vehicle if damping is None else vehicle.with_damping(damping)
    c = PassiveController(veh)
    plant = Plant(veh, gyro_sign=gyro_sign)
    heun = plant.heun(c.Ts, 3)
    xc = ca.SX.sym("xc", c.nxc)
    xp = ca.SX.sym("xp", plant.nx)
    mask = ca.SX.sym("mask", veh.n_rotors)
    u, xcn, d = c.step(xc, xp, ca.DM.zeros(4))
    f = ca.Function("cl", [ca.vertcat(xc, xp), mask], [ca.vertcat(xcn, heun(xp, u * mask)), ca.vertcat(u, d)])
    n = int(round(duration / c.Ts))
    t = np.arange(n) * c.Ts
    masks = np.ones((veh.n_rotors, n))
    for m in failed:
        masks[m - 1, t >= t_fail] = 0.0  # abrupt failure: duty x 0 from the step at t_fail on
    trim = hover_trim(veh)
    z0 = np.concatenate([c.initial_state(trim.state, trim.duty), trim.state])
    z, y = f.mapaccum("F", n)(z0, masks)
    z, y = np.array(z), np.array(y)
    return c, t + c.Ts, z[c.nxc :], y[veh.n_rotors :]


def test_closed_loop_tilt_recovery(minnie):
    """Released at 0.1 rad roll with level references: rolls back (p < 0 first) and settles."""
    trim = hover_trim(minnie)
    c = PassiveController(minnie)
    plant = Plant(minnie)
    heun = plant.heun(c.Ts, 3)
    xc = ca.SX.sym("xc", c.nxc)
    xp = ca.SX.sym("xp", plant.nx)
    u, xcn, _ = c.step(xc, xp, ca.DM.zeros(4))
    f = ca.Function("cl", [ca.vertcat(xc, xp)], [ca.vertcat(xcn, heun(xp, u))])
    x0 = _state_with_attitude(trim.state, euler_321_dcm_np(0.1, 0, 0))
    z = np.array(f.mapaccum("F", 800)(np.concatenate([c.initial_state(trim.state, trim.duty), x0])))
    x = z[c.nxc :]
    m = dcm_from_quat_np(x[6:10].T)
    phi = np.arctan2(m[:, 1, 2], m[:, 2, 2])
    assert np.min(x[3, :40]) < -0.3  # restoring roll rate within 0.1 s
    assert np.max(np.abs(phi[400:])) < 0.02 and abs(phi[-1]) < 0.005
    assert np.max(np.abs(x[10:13])) < 0.1


def test_closed_loop_hover_holds(minnie):
    c, t, x, d = _closed_loop(minnie, "physical", (), 0.0, 2.0)
    # The WLS residual (~1e-7 duty) is corrected by the loops; the vehicle stays within micrometres
    assert np.max(np.abs(x[10:13])) < 1e-5
    assert np.max(np.abs(x[3:6])) < 1e-4
    assert np.all(d[c.diag_names.index("wls_converged")] == 1)


@pytest.mark.parametrize("gyro_sign", ["physical", "paper"])
def test_closed_loop_double_failure_spins_up(minnie, gyro_sign):
    """Motors 2 and 4 off at 0.5 s: the vehicle spins up (yaw rate towards r_ss) and keeps its altitude."""
    c, t, x, d = _closed_loop(minnie, gyro_sign, (2, 4), 0.5, 5.0)
    last = t > t[-1] - 0.5
    r = x[5, last]
    # yaw balance with only the CW rotors 1, 3 and the thrust axis vertical (docs/model.md §M26):
    # r_ss = -(d/k) m g / Gamma_z = -39.4 rad/s, approached with Izz/Gamma_z = 1.75 s
    r_ss = -(9.9e-9 / 1.06e-6) * minnie.mass * minnie.gravity / minnie.rotational_damping[2]
    assert np.all(r < 0) and np.all(np.abs(r) > 0.75 * abs(r_ss)) and np.all(np.abs(r) < 1.05 * abs(r_ss))
    assert np.max(x[12]) < 0.6  # altitude loss below 0.6 m (measured ~0.4 m)
    assert np.max(np.hypot(x[10], x[11])) < 0.1
    assert np.max(np.abs(x[12, last])) < 0.1
    assert np.all(d[c.diag_names.index("wls_converged")] == 1)
    assert np.all(d[c.diag_names.index("delta_w_z"), last] > 299)  # spinning: vertical priority on


def test_stick_shaping_and_tilt_limit():
    from relaxhover.control.lean import tilt_limit
    from relaxhover.control.position import velocity_command

    p = ControllerParams()
    s = ca.SX.sym("s", 4)
    f = ca.Function("v", [s], [velocity_command(p, s)])
    # docs/model.md §M13: stick 0.365 -> 0.365 * 15 * 0.365 = 1.998 m/s (quadratic shaping); ch2 < 0 is North
    np.testing.assert_allclose(np.array(f([0, -0.365, 0, 0])).ravel(), [0.365**2 * 15, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(np.array(f([0.365, 0, 0, 0])).ravel(), [0, 0.365**2 * 15, 0], rtol=1e-15)
    np.testing.assert_allclose(np.array(f([0, 0, 0, 1])).ravel(), [0, 0, -10], rtol=1e-15)  # climb
    np.testing.assert_allclose(np.array(f([0, 0, 0, -0.5])).ravel(), [0, 0, 2], rtol=1e-15)  # descend
    n = ca.SX.sym("n", 3)
    g = ca.Function("t", [n], [tilt_limit(p, n)])
    tilt = np.deg2rad(80)
    out = np.array(g([np.sin(tilt) * np.cos(0.4), np.sin(tilt) * np.sin(0.4), -np.cos(tilt)])).ravel()
    np.testing.assert_allclose(
        out, [np.sin(p.leanmax) * np.cos(0.4), np.sin(p.leanmax) * np.sin(0.4), -np.cos(p.leanmax)], rtol=1e-14
    )
    with pytest.raises(InputError, match="4 rotors"):
        PassiveController("minnie", ControllerParams(w_u=(1.0, 1.0)))


def test_delta_w_z_closed_form_and_upset_logic():
    from relaxhover.control.reference import upset_modification
    from relaxhover.control.weighting import delta_w_z

    p = ControllerParams()
    om = ca.SX.sym("om", 3)
    m = ca.SX.sym("m", 3, 3)
    f = ca.Function("w", [om, m], [delta_w_z(p, om, m)])
    for r in (0.0, 2.0, 8.0, 14.0, -30.0):
        # spinning about the (vertical) thrust axis: f = 1, Eq. (28) in closed form
        expected = 150 * (1 + math.tanh(2.297 / 6 * (abs(r) - 8)))
        np.testing.assert_allclose(float(f([0, 0, r], np.eye(3))), expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(float(f([0, 0, 8.0], np.eye(3))), 150.0, rtol=1e-15)  # r = r_mid
    np.testing.assert_allclose(float(f([0, 0, 14.0], np.eye(3))), 0.99 * 300, rtol=2e-4)  # 2.297 ~ atanh .98
    # rate perpendicular to the thrust axis: f = 0 -> 1 % level only; upside down (n_g,z > 0): 0
    assert float(f([20.0, 0, 0], np.eye(3))) < 0.7
    assert float(f([0, 0, 30.0], np.diag([1.0, -1.0, -1.0]))) == 0.0
    # paper Eq. (11): desired direction more than 90 deg away -> xy mirrored about the unit circle
    n = ca.SX.sym("n", 9)
    g = ca.Function("u", [n], list(upset_modification(n[0:3], n[3:6], n[6:9], 1e-16)))
    a, b, c, up = (np.array(v).ravel() for v in g([0.3, -0.4, 0.2, 1, 2, 3, 4, 5, 6]))
    np.testing.assert_allclose(a, [2 * 0.6 - 0.3, -2 * 0.8 + 0.4, 0.2], rtol=1e-15)
    np.testing.assert_allclose(b, [-1, -2, 3])
    np.testing.assert_allclose(c, [-4, -5, 6])
    assert up == 1.0
    a, _, _, up = (np.array(v).ravel() for v in g([0.3, -0.4, -0.2, 1, 2, 3, 4, 5, 6]))
    np.testing.assert_allclose(a, [0.3, -0.4, -0.2])
    assert up == 0.0


def test_low_throttle_gamma_cut(ctrl, minnie):
    """docs/model.md §M22: gamma + interp(thr01; [0, .1, .2, 1] -> [-c g, -c g, 0, 0]) with thr01 = (thr + 1)/2."""
    trim = hover_trim(minnie)
    xc = ctrl.initial_state(trim.state, trim.duty)
    i = ctrl.diag_names.index("gamma")
    for thr, expected in (
        (-1.0, 1000 * (1 - 0.99999999)),  # 1e-5 (cancellation: computed alike)
        (-0.7, 1000 * (1 - 0.99999999 * 0.5)),
        (-0.6, 1000.0),
        (0.5, 1000.0),
    ):
        d = np.array(ctrl.step(xc, trim.state, [0, 0, 0, thr])[2]).ravel()
        np.testing.assert_allclose(d[i], expected, rtol=1e-9)
