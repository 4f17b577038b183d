"""Sensors in the loop: ideal sensors reproduce the sensor-free loop bit for bit, gyro clipping, noise, bias
and delay against their closed forms, the accelerometer path, the attitude estimator (closed forms, its bias
in a spin, its drift with a clipping gyro, its wiring in the loop), and input validation."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from relaxhover.errors import InputError
from relaxhover.failures import failure_arrays, validate_failures
from relaxhover.frames import dcm_from_quat, dcm_from_quat_np, quat_from_dcm_np
from relaxhover.loop import call_buffered
from relaxhover.plant import Plant, StateLayout
from relaxhover.sensors import STANDARD_GRAVITY, SensorConfig, SensorModel, parse_gyro_range, parse_sensor_noise
from relaxhover.simulate import build_run_function, build_step_function, run_closed_loop
from relaxhover.trim import hover_trim

TS = 0.0025


class Echo:
    """Open-loop test controller (constant duty) whose diagnostics echo what it measures: the body rates
    and the NED velocity ``M_bg^T V_Kb`` of the state it is given."""

    Ts = TS
    nxc = 1
    diag_names = ["p_m", "q_m", "r_m", "vn_m", "ve_m", "vd_m", "wls_converged"]

    def __init__(self, u, nx=17):
        xc = ca.SX.sym("xc", 1)
        x = ca.SX.sym("x", nx)
        s = ca.SX.sym("s", 4)
        v_g = ca.mtimes(dcm_from_quat(x[6:10]).T, x[0:3])
        self.step = ca.Function("ctrl_step", [xc, x, s], [ca.DM(u), xc + 1, ca.vertcat(x[3:6], v_g, 1)])

    def initial_state(self, x, u):
        return np.zeros(1)


@pytest.fixture(scope="module")
def spin_case(minnie):
    """An asymmetric constant duty: the vehicle rolls, pitches and yaws up to several rad/s in 0.5 s."""
    plant = Plant(minnie, damping=0.0019)
    trim = hover_trim(minnie)
    ctrl = Echo(trim.duty * np.array([1.08, 0.95, 1.06, 0.93]))
    ideal = run_closed_loop(plant, ctrl, duration=0.5)
    return plant, ctrl, ideal


def test_ideal_sensors_equal_the_sensor_free_loop_bitwise(minnie):
    """Ideal sensors (and no sensors) give the records of today's whole-run step Function bit for bit,
    with the passive controller through failures (paper sign, Fig. 7 failures, 3 s)."""
    from relaxhover.control import PassiveController

    veh = minnie.with_damping(0.0019)
    plant = Plant(veh, gyro_sign="paper")
    ctrl = PassiveController(veh)
    fails = validate_failures(["2@1", "4@1", "3@2"], 4)
    runs = [run_closed_loop(plant, ctrl, duration=3.0, failures=fails, sensors=s) for s in (None, SensorConfig.ideal())]
    step = build_step_function(plant, ctrl, 3)
    n = int(round(3.0 / TS)) + 1
    run, n_pad = build_run_function(step, n)
    trim = hover_trim(veh)
    ft, fs = failure_arrays(fails, 4)
    args = [ctrl.initial_state(trim.state, trim.duty), trim.state, np.arange(n_pad) * TS, np.zeros((n_pad, 4))]
    out = call_buffered(run, [*args, np.tile(ft, (n_pad, 1)), np.tile(fs, (n_pad, 1))])
    for r in runs:
        np.testing.assert_array_equal(r.omega_body, out[2][:n, 3:6])
        np.testing.assert_array_equal(r.position_ned, out[2][:n, 10:13])
        np.testing.assert_array_equal(r.motor_speed, out[2][:n, 13:])
        np.testing.assert_array_equal(r.duty_command, out[3][:n])
        np.testing.assert_array_equal(r.controller_diag, out[6].reshape(n_pad, -1)[:n])
        np.testing.assert_array_equal(r.omega_measured, r.omega_body)
    assert runs[0].summary["max_abs_rates"][0] > np.deg2rad(2000)  # the run exceeds a 2000 deg/s range


def test_gyro_clip_closed_form(spin_case):
    """Measured rate = clip(true rate, -R, R) per axis, exactly; what the controller sees is that reading."""
    plant, ctrl, ideal = spin_case
    rng_deg = 30.0
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=SensorConfig(gyro_range_deg_s=rng_deg))
    lim = np.deg2rad(rng_deg)
    assert np.max(np.abs(ideal.omega_body)) > 2 * lim  # the clip acts
    np.testing.assert_array_equal(r.omega_body, ideal.omega_body)  # open loop: the plant is unaffected
    np.testing.assert_array_equal(r.omega_measured, np.clip(ideal.omega_body, -lim, lim))
    np.testing.assert_array_equal(r.controller_diag[:, 0:3], r.omega_measured)


def test_gyro_noise_and_bias_closed_form_and_statistics(spin_case):
    """y = omega + b + sigma n with n the seed's standard normals in time order; sample mean and standard
    deviation within 5 standard errors (N = 3 x 201 samples; se(mean) = sigma/sqrt(N), se(std) ~
    sigma/sqrt(2N)); same seed same numbers, another seed other numbers."""
    plant, ctrl, ideal = spin_case
    sigma, bias = 0.02, (0.01, -0.02, 0.03)
    cfg = SensorConfig(gyro_range_deg_s=None, gyro_noise=sigma, gyro_bias=bias)
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=cfg, seed=7)
    n = np.random.default_rng(7).standard_normal((len(r.t), 3))
    np.testing.assert_array_equal(r.omega_measured, (ideal.omega_body + np.array(bias)) + sigma * n)
    e = r.omega_measured - ideal.omega_body - np.array(bias)
    big_n = e.size
    assert abs(e.mean()) < 5 * sigma / np.sqrt(big_n)
    assert abs(e.std() - sigma) < 5 * sigma / np.sqrt(2 * big_n)
    again = run_closed_loop(plant, ctrl, duration=0.5, sensors=cfg, seed=7)
    np.testing.assert_array_equal(again.omega_measured, r.omega_measured)
    other = run_closed_loop(plant, ctrl, duration=0.5, sensors=cfg, seed=8)
    assert not np.array_equal(other.omega_measured, r.omega_measured)


@pytest.mark.parametrize("q", [1, 3])
def test_gyro_delay_shifts_by_whole_samples(spin_case, q):
    """A delay of q controller samples: y_k = omega_{k-q}, and the initial rate before that."""
    plant, ctrl, ideal = spin_case
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=SensorConfig(gyro_range_deg_s=None, gyro_delay_s=q * TS))
    np.testing.assert_array_equal(r.omega_measured[q:], ideal.omega_body[:-q])
    np.testing.assert_array_equal(r.omega_measured[:q], np.repeat(ideal.omega_body[:1], q, axis=0))


def test_gyro_delay_of_one_plant_step(spin_case):
    """A delay of one plant step h = Ts/3: y_k = omega(t_k - h), the state after two Heun steps from
    x_{k-1} under the held duty (an independent integration with Plant.heun)."""
    plant, ctrl, ideal = spin_case
    h = TS / 3
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=SensorConfig(gyro_range_deg_s=None, gyro_delay_s=h))
    heun = plant.heun(h, 1)
    k = np.arange(1, len(r.t), 17)
    ref = []
    for i in k:
        xs = np.concatenate(
            [ideal.velocity_body[i - 1], ideal.omega_body[i - 1], ideal.quaternion_bg[i - 1]]
            + [ideal.position_ned[i - 1], ideal.motor_speed[i - 1]]
        )
        for _ in range(2):
            xs = np.asarray(heun(xs, ideal.duty_applied[i - 1])).ravel()
        ref.append(xs[3:6])
    # same operations in another Function: equal to rounding of a few Heun steps
    np.testing.assert_allclose(r.omega_measured[k], np.array(ref), rtol=1e-13, atol=1e-13)


def test_accelerometer_clip_enters_the_measured_velocity(spin_case, minnie):
    """Clipping the specific force at 0.5 g in hover (|f_z| ~ 1 g): d_k = a d_{k-1} + Ts M_bg^T (clip(f) - f)
    and the measured NED velocity is the true one plus d_k (recomputed here from the recorded states)."""
    plant, ctrl, ideal = spin_case
    cfg = SensorConfig(gyro_range_deg_s=None, accel_range_g=0.5, accel_blend_s=0.2)
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=cfg)
    lim = 0.5 * STANDARD_GRAVITY
    k = minnie.rotors.thrust_coefficient
    f_z = -np.sum(k * r.motor_speed**2, axis=1) / minnie.mass
    f = np.column_stack([np.zeros_like(f_z), np.zeros_like(f_z), f_z])
    m_bg = dcm_from_quat_np(r.quaternion_bg)
    e_g = np.einsum("nji,nj->ni", m_bg, np.clip(f, -lim, lim) - f)
    a = np.exp(-TS / 0.2)
    d = np.zeros(3)
    ds = []
    for i in range(len(r.t)):
        d = a * d + TS * e_g[i]
        ds.append(d)
    v_meas = r.controller_diag[:, 3:6]
    assert np.max(np.abs(np.array(ds))) > 0.05  # m/s: the clip acts
    # the true velocity comes from the same records; rounding of the rotation and the recursion only
    np.testing.assert_allclose(v_meas, r.velocity_ned + np.array(ds), rtol=0, atol=1e-12)


def test_sensor_input_errors():
    with pytest.raises(InputError, match="gyro range"):
        SensorConfig(gyro_range_deg_s=-1)
    with pytest.raises(InputError, match="gyro noise"):
        SensorConfig(gyro_noise=float("nan"))
    with pytest.raises(InputError, match="gyro bias"):
        SensorConfig(gyro_bias=(1.0, 2.0))
    with pytest.raises(InputError, match="multiple of the plant step"):
        SensorConfig(gyro_delay_s=0.001).delay_substeps(1200.0)
    assert parse_gyro_range("none") is None and parse_gyro_range("2000") == 2000.0
    with pytest.raises(InputError):
        parse_gyro_range("fast")
    assert parse_sensor_noise("gyro=0.01,accel=0.05") == {"gyro_noise": 0.01, "accel_noise": 0.05}
    for bad in ("gyro", "mag=1", "gyro=1,gyro=2", "accel=-1"):
        with pytest.raises(InputError):
            parse_sensor_noise(bad)


def test_stopped_rotor_speed_floor_keeps_the_other_states_bitwise(minnie):
    """Long after a failure the rotor speed of the sensor-free step Function underflows into subnormal
    numbers; the loop sets speeds below 1e-100 rad/s to 0. Every other state and the controller output stay
    bit-identical (the removed thrust, < 1e-200 N, vanishes against the working rotors)."""
    from relaxhover.control import PassiveController

    veh = minnie.with_damping(0.0019)
    plant = Plant(veh, gyro_sign="paper")
    ctrl = PassiveController(veh)
    kw = dict(duration=25.0, failures=["2@1", "4@1", "3@2"])
    new = run_closed_loop(plant, ctrl, **kw)
    old = run_closed_loop(plant, ctrl, step_function=build_step_function(plant, ctrl, 3), **kw)
    for key in ("velocity_body", "omega_body", "quaternion_bg", "position_ned", "duty_command", "controller_diag"):
        np.testing.assert_array_equal(getattr(new, key), getattr(old, key), err_msg=key)
    differ = new.motor_speed != old.motor_speed
    assert differ.any() and np.max(np.abs(old.motor_speed[differ])) < 1e-100
    assert np.all(new.motor_speed[-1, 1:] == 0.0)
    assert 0 < np.max(old.motor_speed[-1, 1:]) < np.finfo(float).tiny  # subnormal in the old loop


# ------------------------------------------------------------------------------ attitude estimator


def _estimator(cfg, n_steps):
    """``n_steps`` complementary-filter steps of :class:`SensorModel` at a held true state: ``(xs0, y, f)
    -> xs`` after every step (columns), with the gyro reading ``y`` (rad/s) and specific force ``f``
    (m/s^2, FRD) held; plus the model and its parameters."""
    sm = SensorModel(cfg.structure(1200.0), StateLayout(4), TS, 3)
    par = sm.parameters(cfg)
    q = ca.SX.sym("q", 4)
    y = ca.SX.sym("y", 3)
    f = ca.SX.sym("f", 3)
    q_next, _, _ = sm.attitude_step(q, None, y, f, par)
    step = ca.Function("att_step", [q, y, f], [q_next])

    def run(q0, y_val, f_val):
        out = step.mapaccum(n_steps)(q0, np.tile(y_val, (n_steps, 1)).T, np.tile(f_val, (n_steps, 1)).T)
        return np.asarray(out).T

    return run, sm, par


def _quat_mul(a, b):
    """Hamilton product ``a (x) b`` (scalar first), NumPy."""
    a0, av, b0, bv = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.concatenate([[a0 * b0 - av @ bv], a0 * bv + b0 * av + np.cross(av, bv)])


def _quat_exp(w, t):
    """``exp(w t / 2)``: the unit quaternion of a rotation by ``|w| t`` about ``w`` (body rates, rad/s)."""
    n = np.linalg.norm(w)
    if n == 0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(n * t / 2)], np.sin(n * t / 2) * np.asarray(w) / n])


def _angle(qa, qb):
    """Rotation angle between unit quaternions (rad), rows."""
    return 2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=-1)), 0, 1))


def _down_tilt(q):
    """Angle between the estimated "down" ``M_bg(q) [0, 0, 1]`` and body z (rad): the tilt of body z."""
    return np.arccos(np.clip(dcm_from_quat_np(q)[..., 2, 2], -1, 1))


def _q_with_down(v):
    """A quaternion ``q_bg`` whose NED down direction in body axes ``M_bg [0, 0, 1]`` is the unit vector ``v``."""
    v = np.asarray(v, float) / np.linalg.norm(v)
    ax = np.cross([0.0, 0.0, 1.0], v)
    ang = np.arctan2(np.linalg.norm(ax), v[2])
    k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]]) / np.linalg.norm(ax)
    return quat_from_dcm_np(np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k)


G_DOWN = np.array([0.0, 0.0, -9.81])  # m/s^2: the specific force of a level, unaccelerated vehicle (body -z)


def test_attitude_ideal_is_todays_structure_and_numbers(spin_case):
    """attitude="ideal" (any gains) keeps the sensor structure, the parameter vector and every recorded number
    of the same sensors without the estimator; the complementary filter adds its state and two parameters."""
    plant, ctrl, _ = spin_case
    base = SensorConfig(gyro_range_deg_s=30.0, accel_noise=0.05)
    same = SensorConfig(gyro_range_deg_s=30.0, accel_noise=0.05, attitude="ideal", attitude_gain=3.0)
    assert same.structure(1200.0) == base.structure(1200.0)
    assert SensorConfig(gyro_range_deg_s=None, attitude_gain=3.0).is_ideal
    assert not SensorConfig(gyro_range_deg_s=None, attitude="complementary").is_ideal
    sm = SensorModel(base.structure(1200.0), StateLayout(4), TS, 3)
    assert sm.n_par == 8 and sm.nxs == 3 and not sm.attitude
    sm_c = SensorModel(replace(base, attitude="complementary").structure(1200.0), StateLayout(4), TS, 3)
    assert sm_c.n_par == 10 and sm_c.nxs == 3 + 4
    a = run_closed_loop(plant, ctrl, duration=0.5, sensors=base, seed=3)
    b = run_closed_loop(plant, ctrl, duration=0.5, sensors=same, seed=3)
    for key in ("omega_body", "quaternion_bg", "omega_measured", "controller_diag"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_attitude_estimator_without_rotation_keeps_the_attitude():
    """Ideal gyro, no rotation, specific force along body -z of a level vehicle: the correction is exactly 0
    and a level (or yawed) estimate stays the true attitude bit for bit; a tilted vehicle at rest with its
    static specific force -g M_bg e_z stays within rounding of the renormalisation (1e-15)."""
    run, _, _ = _estimator(SensorConfig(gyro_range_deg_s=None, attitude="complementary"), 400)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(run(level, np.zeros(3), G_DOWN), np.tile(level, (400, 1)))
    yawed = _quat_exp([0, 0, 1.0], 2.0)
    out = run(yawed, np.zeros(3), G_DOWN)
    np.testing.assert_allclose(out, np.tile(yawed, (400, 1)), rtol=0, atol=1e-15)
    tilted = _quat_mul(_quat_exp([0.3, -0.8, 0.2], 0.6), yawed)
    f_static = -9.81 * dcm_from_quat_np(tilted)[:, 2]
    np.testing.assert_allclose(run(tilted, np.zeros(3), f_static), np.tile(tilted, (400, 1)), rtol=0, atol=1e-15)


def test_attitude_estimator_integrates_a_constant_rate_in_closed_form():
    """Gain 0 (gyro integration only), constant rate w: q_hat(t_k) = q_0 (x) exp(w t_k / 2) (each step is the
    exact integral of the held rate); the same with gain 1 for a level vehicle spinning about body z (the
    correction is 0). Tolerance 1e-12: the rounding of 2000 renormalised products (~2000 eps)."""
    n = 2000
    t = np.arange(1, n + 1) * TS
    q0 = _quat_exp([0.2, 1.0, -0.4], 0.7)
    w = np.array([3.0, -7.0, 11.0])
    run, _, _ = _estimator(SensorConfig(gyro_range_deg_s=None, attitude="complementary", attitude_gain=0.0), n)
    ref = np.array([_quat_mul(q0, _quat_exp(w, tk)) for tk in t])
    np.testing.assert_allclose(run(q0, w, G_DOWN), ref, rtol=0, atol=1e-12)
    run1, _, _ = _estimator(SensorConfig(gyro_range_deg_s=None, attitude="complementary", attitude_gain=1.0), n)
    spin = np.array([0.0, 0.0, 40.0])
    ref = np.array([_quat_exp(spin, tk) for tk in t])
    np.testing.assert_allclose(run1(np.array([1.0, 0, 0, 0]), spin, G_DOWN), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("gain", [1.0, 2.0])
def test_accelerometer_correction_levels_body_z_with_the_gain_time_constant(gain):
    """No rotation, specific force along body -z (no body aerodynamics: always so in this model), estimate
    tilted by theta_0 = 40 deg: its tilt obeys theta_{k+1} = theta_k - k_P Ts sin(theta_k) exactly (a rotation
    by k_P Ts sin(theta) about v_m x v_hat) and converges to body z vertical like the continuous filter,
    tan(theta/2) = tan(theta_0/2) exp(-k_P t), time constant 1/k_P. Forward Euler in the correction: the
    difference is at most about theta_0 k_P Ts / (2e) (linear case), so atol = theta_0 k_P Ts / 2."""
    n = int(round(5.0 / gain / TS))  # five time constants
    t = np.arange(1, n + 1) * TS
    th0 = np.deg2rad(40.0)
    q0 = _quat_mul(_quat_exp(np.array([1.0, 1.0, 0.0]) / np.sqrt(2), th0), _quat_exp([0, 0, 1.0], 0.9))
    assert _down_tilt(q0) == pytest.approx(th0, abs=1e-14)
    run, _, _ = _estimator(SensorConfig(gyro_range_deg_s=None, attitude="complementary", attitude_gain=gain), n)
    tilt = _down_tilt(run(q0, np.zeros(3), G_DOWN))
    rec = [th0]
    for _ in range(n):
        rec.append(rec[-1] - gain * TS * np.sin(rec[-1]))
    np.testing.assert_allclose(tilt, rec[1:], rtol=0, atol=1e-12)
    cont = 2 * np.arctan(np.tan(th0 / 2) * np.exp(-gain * t))
    np.testing.assert_allclose(tilt, cont, rtol=0, atol=th0 * gain * TS / 2)
    i_tau = int(round(1.0 / gain / TS)) - 1  # t = 1/k_P
    assert tilt[i_tau] == pytest.approx(2 * np.arctan(np.tan(th0 / 2) / np.e), abs=th0 * gain * TS / 2)
    assert tilt[-1] < th0 * np.exp(-5) * 1.2


@pytest.mark.parametrize("clip", [False, True])
def test_accelerometer_bias_of_a_spinning_vehicle(clip):
    """Relaxed hover: constant body rate Omega at beta = 29 deg from body z, the spin axis vertical (true down
    = Omega/|Omega|), the specific force along body -z. The correction pulls toward "body z vertical", but the
    spin averages it: the estimated down settles at the angle sin(beta) sqrt(k_P^2 + dr^2) / |y| from the true
    one (first order in k_P/|y|; dr = clipped-away body-z rate, y the gyro reading), not at beta. Neglected
    terms are of relative order (k_P/|y|)^2 and (dr/|y|)^2 < 1e-3: rtol 2e-3."""
    beta, spin, gain = np.deg2rad(29.0), 41.0, 1.0
    omega = spin * np.array([np.sin(beta), 0.0, np.cos(beta)])
    rng = 2000.0 if clip else None
    lim = np.deg2rad(2000.0)
    y = np.clip(omega, -lim, lim) if clip else omega
    dr = omega[2] - y[2]
    assert (dr > 0.9) == clip  # 2000 deg/s clips the 35.9 rad/s body-z rate by 0.95 rad/s
    run, _, _ = _estimator(SensorConfig(gyro_range_deg_s=rng, attitude="complementary", attitude_gain=gain), 8000)
    down = omega / spin
    out = run(_q_with_down(down), y, G_DOWN)
    err = np.arccos(np.clip(dcm_from_quat_np(out[-400:])[:, :, 2] @ down, -1, 1))  # last second
    expected = np.sin(beta) * np.hypot(gain, dr) / np.linalg.norm(y)
    np.testing.assert_allclose(err, expected, rtol=2e-3)
    assert expected < 0.02 < beta  # rad: about 1 deg, against the 29 deg tilt of body z


def test_clipping_gyro_makes_the_estimate_drift():
    """A level vehicle spinning at 50 rad/s about body z through a 2000 deg/s gyro: the accelerometer sees
    no error (level) and cannot correct the heading, so the estimate's error is the clipped-away rate
    integrated, (50 - R_g) t mod 2 pi, growing in steps of (50 - R_g) Ts (rounding of 2000 steps: 1e-10)."""
    n = 400
    t = np.arange(1, n + 1) * TS
    spin = np.array([0.0, 0.0, 50.0])
    lim = np.deg2rad(2000.0)
    run, _, _ = _estimator(SensorConfig(gyro_range_deg_s=2000.0, attitude="complementary"), n)
    est = run(np.array([1.0, 0, 0, 0]), np.clip(spin, -lim, lim), G_DOWN)
    truth = np.array([_quat_exp(spin, tk) for tk in t])
    err = _angle(est, truth)
    drift = np.mod((50.0 - lim) * t + np.pi, 2 * np.pi) - np.pi
    np.testing.assert_allclose(err, np.abs(drift), rtol=0, atol=1e-10)
    first = t < np.pi / (50.0 - lim)
    assert np.all(np.diff(err[first]) > 0) and err[first][-1] > 3.0


class EchoAttitude(Echo):
    """:class:`Echo` that also echoes the attitude quaternion of the state it is given (``diag[7:11]``)."""

    diag_names = [*Echo.diag_names, "q0_m", "q1_m", "q2_m", "q3_m"]

    def __init__(self, u, nx=17):
        xc = ca.SX.sym("xc", 1)
        x = ca.SX.sym("x", nx)
        s = ca.SX.sym("s", 4)
        v_g = ca.mtimes(dcm_from_quat(x[6:10]).T, x[0:3])
        self.step = ca.Function("ctrl_step", [xc, x, s], [ca.DM(u), xc + 1, ca.vertcat(x[3:6], v_g, 1, x[6:10])])


@pytest.mark.parametrize("accel", [False, True])
def test_controller_reads_the_estimate_in_the_loop(spin_case, minnie, accel):
    """In the closed loop (open-loop spin case, rates up to several rad/s, gyro clipping at 30 deg/s): the
    controller's quaternion is the filter of the module docstring, recomputed here in NumPy from the recorded
    gyro readings and the specific force of the recorded rotor speeds (Hamilton product, started at the true
    attitude); its NED velocity stays that of the velocity model; the plant is unaffected (open loop).
    Tolerances: two implementations of the same operations, 200 steps (1e-12)."""
    plant, _, ideal = spin_case
    trim = hover_trim(minnie)
    ctrl = EchoAttitude(trim.duty * np.array([1.08, 0.95, 1.06, 0.93]))
    extra = dict(accel_range_g=0.5) if accel else {}
    cfg = SensorConfig(gyro_range_deg_s=30.0, attitude="complementary", attitude_gain=2.0, **extra)
    r = run_closed_loop(plant, ctrl, duration=0.5, sensors=cfg)
    np.testing.assert_array_equal(r.omega_body, ideal.omega_body)
    k = minnie.rotors.thrust_coefficient
    f = np.zeros((len(r.t), 3))
    f[:, 2] = -np.sum(k * r.motor_speed**2, axis=1) / minnie.mass
    if accel:
        f = np.clip(f, -0.5 * STANDARD_GRAVITY, 0.5 * STANDARD_GRAVITY)
    q = r.quaternion_bg[0] / np.linalg.norm(r.quaternion_bg[0])
    est = []
    for i in range(len(r.t)):
        est.append(q)
        v_hat = dcm_from_quat_np(q)[:, 2]
        w = r.omega_measured[i] + 2.0 * np.cross(-f[i] / np.linalg.norm(f[i]), v_hat)
        q = _quat_mul(q, _quat_exp(w, TS))
        q = q / np.linalg.norm(q)
    est = np.array(est)
    np.testing.assert_allclose(r.controller_diag[:, 7:11], est, rtol=0, atol=1e-12)
    assert np.max(_angle(est, r.quaternion_bg)) > 0.1  # rad: the clipped rates make the estimate wrong
    plain = run_closed_loop(plant, ctrl, duration=0.5, sensors=replace(cfg, attitude="ideal"))
    np.testing.assert_allclose(r.controller_diag[:, 3:6], plain.controller_diag[:, 3:6], rtol=0, atol=1e-12)


def test_attitude_input_errors():
    with pytest.raises(InputError, match="attitude"):
        SensorConfig(attitude="kalman")
    with pytest.raises(InputError, match="attitude gain"):
        SensorConfig(attitude="complementary", attitude_gain=-1.0)
    with pytest.raises(InputError, match="attitude integral gain"):
        SensorConfig(attitude_integral_gain=float("inf"))


def test_simulate_cli_attitude_options():
    """``relaxhover simulate --attitude complementary --attitude-gain K`` builds the filter's SensorConfig; the
    gain alone (attitude ideal) changes nothing, so an unclipped gyro stays the ideal sensor set (None)."""
    from relaxhover.cli import build_parser
    from relaxhover.cli.simulate import _sensors

    parser = build_parser()
    cfg = _sensors(parser.parse_args(["simulate", "--attitude", "complementary", "--attitude-gain", "2"]))
    assert cfg == SensorConfig(attitude="complementary", attitude_gain=2.0)
    assert _sensors(parser.parse_args(["simulate"])) is None  # the default: ideal sensors
    assert _sensors(parser.parse_args(["simulate", "--gyro-range", "2000"])) == SensorConfig(gyro_range_deg_s=2000.0)
    assert _sensors(parser.parse_args(["simulate", "--gyro-range", "none", "--attitude-gain", "2"])) is None
    for bad in ("fast", "-1"):
        with pytest.raises(InputError, match="attitude"):
            _sensors(parser.parse_args(["simulate", "--attitude", "complementary", "--attitude-gain", bad]))


def test_integral_gain_estimates_the_roll_pitch_gyro_bias():
    """A level vehicle at rest, gyro bias b, k_P = 1 rad/s, k_I = k_P^2/4 (critically damped tilt error
    theta'' + k_P theta' + k_I theta = 0, double pole -0.5/s): after 40 s the bias estimate equals b about
    body x and y and the tilt error is gone (bound 0.03 t exp(-t/2) ~ 3e-9 rad, atol 1e-6); the heading is
    not observable from the accelerometer, so b_hat_z stays exactly 0. Run through SensorModel.measure and
    next_state, i.e. with the sensor-state layout of the loop (q_hat, then b_hat)."""
    bias = np.array([0.02, -0.03, 0.01])
    cfg = SensorConfig(
        gyro_range_deg_s=None, gyro_bias=tuple(bias), attitude="complementary", attitude_integral_gain=0.25
    )
    sm = SensorModel(cfg.structure(1200.0), StateLayout(4), TS, 3)
    par = sm.parameters(cfg)
    assert sm.nxs == 7 and sm.n_par == 10
    x = ca.SX.sym("x", 17)
    xs = ca.SX.sym("xs", sm.nxs)
    _, carry, _ = sm.measure(x, xs, par, ca.DM.zeros(1), ca.DM(G_DOWN))
    step = ca.Function("sens_step", [xs, x], [sm.next_state(xs, x[3:6], par, ca.DM.zeros(1), carry)])
    x0 = np.zeros(17)
    x0[6] = 1.0
    xs0 = sm.initial_state(x0, par)
    np.testing.assert_array_equal(xs0, [1, 0, 0, 0, 0, 0, 0])
    n = int(round(40.0 / TS))
    out = np.asarray(step.mapaccum(n)(xs0, np.tile(x0, (n, 1)).T)).T
    np.testing.assert_allclose(out[-1, 4:6], bias[:2], rtol=0, atol=1e-6)
    assert np.all(out[:, 6] == 0.0)
    assert _down_tilt(out[-1, 0:4]) < 1e-6
    assert np.max(_down_tilt(out[:, 0:4])) > 0.01  # rad: the bias tilts the estimate before it is learnt
