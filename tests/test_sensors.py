"""Sensors in the loop: ideal sensors reproduce the sensor-free loop bit for bit, gyro clipping, noise, bias
and delay against their closed forms, the accelerometer path, and input validation."""

import casadi as ca
import numpy as np
import pytest

from relaxhover.errors import InputError
from relaxhover.failures import failure_arrays, validate_failures
from relaxhover.frames import dcm_from_quat, dcm_from_quat_np
from relaxhover.loop import call_buffered
from relaxhover.plant import Plant
from relaxhover.sensors import STANDARD_GRAVITY, SensorConfig, parse_gyro_range, parse_sensor_noise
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
