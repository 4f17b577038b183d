"""Closed-loop simulator: integration accuracy against cvodes, failure timing, results I/O, jit, CLI,
and (with the real passive controller) hover and relaxed-hover agreement with the equilibrium solver."""

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from relaxhover.cli import main
from relaxhover.errors import InputError
from relaxhover.failures import MotorFailure
from relaxhover.plant import Plant
from relaxhover.simulate import (
    NPZ_KEYS,
    SimulationResult,
    build_step_function,
    run_closed_loop,
    simulate,
    substeps_for,
)
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle

DIAG = ["delta_w_z", "wls_iterations", "wls_converged"]


class OpenLoop:
    """Test stand-in with the controller interface: a constant duty vector (no feedback)."""

    Ts = 0.0025
    nxc = 1
    diag_names = DIAG

    def __init__(self, u, nx=17, converged=None):
        xc = ca.SX.sym("xc", 1)
        x = ca.SX.sym("x", nx)
        s = ca.SX.sym("s", 4)
        # diag: delta_w_z = stick 1, 7 "iterations", converged flag (optionally 0 from controller step 3 on)
        conv = 1 if converged is None else ca.if_else(xc >= converged, 0, 1)
        self.step = ca.Function("ctrl_step", [xc, x, s], [ca.DM(u), xc + 1, ca.vertcat(s[0], 7, conv)])

    def initial_state(self, x, u):
        return np.zeros(1)


@pytest.fixture(scope="module")
def openloop_case(minnie):
    plant = Plant(minnie, damping=0.0019)
    trim = hover_trim(minnie)
    # an asymmetric duty: the vehicle accelerates, rolls, pitches and yaws (all states move)
    u = trim.duty * np.array([1.02, 0.99, 1.01, 0.98])
    return plant, trim, u


def _states(r):
    return np.hstack([r.velocity_body, r.omega_body, r.quaternion_bg, r.position_ned, r.motor_speed])


def _cvodes(plant, x0, u, tgrid):
    """Reference: cvodes (BDF, variable step) at abstol = reltol = 1e-12 on the same plant f."""
    x = ca.SX.sym("x", plant.nx)
    p = ca.SX.sym("p", plant.n_rotors)
    integ = ca.integrator(
        "ref", "cvodes", {"x": x, "p": p, "ode": plant.f(x, p)}, tgrid[0], tgrid[1:], {"abstol": 1e-12, "reltol": 1e-12}
    )
    xf = np.asarray(integ(x0=x0, p=u)["xf"])
    return np.hstack([np.asarray(x0).reshape(-1, 1), xf]).T


def test_heun_converges_to_cvodes_second_order(openloop_case):
    plant, trim, u = openloop_case
    ctrl = OpenLoop(u)
    errs = []
    for rate in (1200.0, 2400.0, 4800.0):
        r = run_closed_loop(plant, ctrl, duration=0.5, plant_rate=rate)
        ref = _cvodes(plant, trim.state, u, r.t)
        scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-3)  # per-state scale: rotor speeds ~1e3, quaternion ~1
        errs.append(np.max(np.abs(_states(r) - ref) / scale))
    errs = np.array(errs)
    # at the default 1200 Hz the scaled error over 0.5 s (vehicle rolled 15 deg, spinning ~1 rad/s) is ~3e-5
    assert errs[0] < 1e-4
    # Heun is second order: halving the step divides the error by ~4 (cvodes error ~1e-11 is negligible)
    ratios = errs[:-1] / errs[1:]
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)


def test_failure_acts_on_the_plant_grid(openloop_case):
    """An abrupt failure at T cuts the duty from the first plant sample >= T: converges to cvodes run piecewise.

    If the cut were one plant step late or early, the error would be O(h) (first order: ratio 2 per step
    halving); the exact switching time keeps Heun's second order (ratio 4).
    """
    plant, trim, u = openloop_case
    ctrl = OpenLoop(u)
    errs = []
    for rate in (1200.0, 2400.0, 4800.0):
        r = run_closed_loop(plant, ctrl, duration=0.6, plant_rate=rate, failures=[MotorFailure(2, 0.3)])
        k = np.searchsorted(r.t, 0.3 - 1e-12)
        ref1 = _cvodes(plant, trim.state, u, r.t[: k + 1])
        u2 = u.copy()
        u2[1] = 0.0
        ref2 = _cvodes(plant, ref1[-1], u2, r.t[k:])
        ref = np.vstack([ref1, ref2[1:]])
        scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-3)
        errs.append(np.max(np.abs(_states(r) - ref) / scale))
        np.testing.assert_array_equal(r.duty_applied[r.t >= 0.3, 1], 0.0)
        np.testing.assert_array_equal(r.duty_applied[r.t < 0.3], r.duty_command[r.t < 0.3])
        np.testing.assert_array_equal(r.failure_factor[:, [0, 2, 3]], 1.0)
    errs = np.array(errs)
    assert errs[0] < 3e-4  # 1200 Hz, 0.3 s after the failure the vehicle rolls at ~20 rad/s
    np.testing.assert_allclose(errs[:-1] / errs[1:], 4.0, rtol=0.05)


def test_slew_failure_scales_duty_by_factor_squared(openloop_case):
    plant, trim, u = openloop_case
    r = run_closed_loop(plant, OpenLoop(u), duration=0.2, failures=["3@0.05:2.0"])
    expect = np.clip(1 - 2.0 * (r.t - 0.05), 0, 1)
    np.testing.assert_allclose(r.failure_factor[:, 2], expect, atol=1e-8)  # 1 ns time guard -> 2e-9
    np.testing.assert_allclose(r.duty_applied[:, 2], u[2] * expect**2, atol=1e-8)


def test_records_and_npz_roundtrip(openloop_case, tmp_path):
    plant, trim, u = openloop_case
    r = run_closed_loop(plant, OpenLoop(u), duration=0.1, failures=["4@0.05"])
    assert r.t.shape == (41,) and r.t[-1] == pytest.approx(0.1)
    np.testing.assert_allclose(r.position_ned[0], 0.0)
    np.testing.assert_allclose(r.wls_iterations, 7.0)
    # velocity_ned = M_bg^T V_b, thrust axis a unit vector
    np.testing.assert_allclose(np.linalg.norm(r.thrust_axis_ned, axis=1), 1.0, atol=1e-9)
    path = r.to_npz(tmp_path / "run.npz")
    assert (tmp_path / "run.meta.json").is_file()
    back = SimulationResult.from_npz(path)
    for k in NPZ_KEYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(r, k))
    assert back.meta["failures"] == [{"motor": 4, "time": 0.05, "slew": None, "mode": "brake"}]
    with np.load(path) as z:
        assert set(NPZ_KEYS) <= set(z.files)


def test_jit_matches_vm_and_falls_back(openloop_case, tmp_path, monkeypatch):
    plant, trim, u = openloop_case
    ctrl = OpenLoop(u)
    vm = run_closed_loop(plant, ctrl, duration=0.25, failures=["2@0.1"])
    jit = run_closed_loop(plant, ctrl, duration=0.25, failures=["2@0.1"], jit=True, cache_dir=tmp_path)
    assert jit.meta["timing"]["jit"] and not jit.meta["timing"]["cached"]
    # same operations, compiled: agreement to rounding (the C compiler may reorder/fuse float ops)
    np.testing.assert_allclose(_states(jit), _states(vm), rtol=1e-11, atol=1e-11)
    again = run_closed_loop(plant, ctrl, duration=0.25, failures=["2@0.1"], jit=True, cache_dir=tmp_path)
    assert again.meta["timing"]["cached"]
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        fb = run_closed_loop(plant, ctrl, duration=0.25, jit=True, cache_dir=tmp_path / "other")
    assert not fb.meta["timing"]["jit"]


def test_mx_controller_gives_same_run(openloop_case):
    """A controller whose step is an MX Function (cannot be inlined into SX) is wrapped in MX: same numbers."""
    plant, trim, u = openloop_case
    sx = OpenLoop(u)
    mx = OpenLoop(u)
    args = [ca.MX.sym(nm, sx.step.size1_in(i)) for i, nm in enumerate(["xc", "x", "s"])]
    mx.step = ca.Function("ctrl_step", args, sx.step.call(args))
    assert mx.step.is_a("MXFunction")
    a = run_closed_loop(plant, sx, duration=0.1, failures=["1@0.05:5"])
    b = run_closed_loop(plant, mx, duration=0.1, failures=["1@0.05:5"])
    np.testing.assert_allclose(_states(b), _states(a), rtol=1e-13, atol=1e-13)  # same operations, rounding only


def test_jit_branchless_select_keeps_if_else_semantics(tmp_path):
    """The jit rewrites CasADi's ``(c ? x : 0)`` selects into bit-mask selects: same results bit for bit,
    including NaN/inf conditions and operands and signed zeros."""
    from relaxhover.jit import compile_function

    c, x, y = ca.SX.sym("c"), ca.SX.sym("x"), ca.SX.sym("y")
    outs = [ca.if_else(c, x, y), ca.if_else(c > 0, x, y), ca.if_else(c, x * y, -x), ca.if_else(c == 0, x, 0)]
    f = ca.Function("sel", [c, x, y], [ca.vertcat(*outs)])
    from relaxhover.jit import branchless_select

    cg = ca.CodeGenerator("sel.c", {"with_header": False})
    cg.add(f)
    assert branchless_select(cg.dump()).count("casadi_ifz(") >= 8  # the rewrite applies to these selects
    ext, info = compile_function(f, cache_dir=tmp_path)
    assert info["jit"]
    vals = [0.0, -0.0, 1.0, -2.5, np.nan, np.inf, -np.inf]
    grid = np.array(np.meshgrid(vals, vals, vals)).reshape(3, -1)
    ref = np.asarray(f.map(grid.shape[1])(*grid))
    got = np.asarray(ext.map(grid.shape[1])(*grid))
    np.testing.assert_array_equal(got, ref)  # NaN == NaN here
    np.testing.assert_array_equal(np.signbit(got), np.signbit(ref))


def test_plant_rate_and_duration_validation(openloop_case):
    plant, trim, u = openloop_case
    assert substeps_for(800.0, 0.0025) == 2 and substeps_for(1200, 0.0025) == 3
    for bad in (1000.0, 0.0, -400.0, 100.0):
        with pytest.raises(InputError, match="integer multiple"):
            substeps_for(bad, 0.0025)
    for dur in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="duration"):
            run_closed_loop(plant, OpenLoop(u), duration=dur)
    with pytest.raises(InputError, match="unknown motor 5"):
        run_closed_loop(plant, OpenLoop(u), duration=0.1, failures=["5@1"])


def test_step_function_is_one_mapaccum_call(openloop_case):
    plant, trim, u = openloop_case
    step = build_step_function(plant, OpenLoop(u), 3)
    assert step.name_in() == ["xc", "x", "t", "sticks", "fail_time", "fail_slew"]
    assert step.n_out() == 7


# ------------------------------------------------------------------------------------------------ CLI


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--fail", "5@1"], "unknown motor 5"),
        (["--fail", "3@-1"], ">= 0"),
        (["--fail", "3"], "M@T"),
        (["--fail", "3@1:0"], "slew"),
        (["--scenario", "loop"], "unknown scenario"),
        (["--duration", "0"], "--duration"),
        (["--duration", "-2"], "--duration"),
        (["--plant-rate", "1000"], "integer multiple"),
        (["--out", "x.txt"], ".npz"),
        (["--gyro-range", "-5"], "gyro range"),
        (["--gyro-range", "fast"], "gyro range"),
        (["--sensor-noise", "gyro"], "gyro=STD"),
        (["--sensor-noise", "gyro=-1"], "gyro noise"),
        (["--seed", "x"], "--seed"),
        (["--gyro-delay", "0.001"], "multiple of the plant step"),
        (["--gyro-bias", "1,2"], "gyro bias"),
        (["--record-every", "0"], "--record-every"),
    ],
)
def test_cli_bad_input_exit_2_one_line(argv, msg, capsys, tmp_path):
    code = main(["simulate", *argv])
    cap = capsys.readouterr()
    assert code == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0], cap.err
    assert cap.out == ""


def test_cli_bad_input_subprocess_no_traceback(tmp_path):
    out = tmp_path / "r.npz"
    p = subprocess.run(
        [sys.executable, "-m", "relaxhover", "simulate", "--fail", "5@1", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not out.exists()


# ---------------------------------------------------------------------- closed loop with the real controller


def _window_mean(r, t0):
    sel = r.t >= t0
    return sel, r.omega_body[sel].mean(axis=0), r.motor_speed[sel].mean(axis=0)


def _up_axis_body(r, sel):
    """Mean body-frame direction of NED 'up' = M_bg [0, 0, -1] (the axis that a relaxed hover keeps vertical)."""
    from relaxhover.frames import dcm_from_quat_np

    m = dcm_from_quat_np(r.quaternion_bg[sel])
    up = -m[:, :, 2].mean(axis=0)
    return up / np.linalg.norm(up)


def test_healthy_hover_stays_put(minnie):
    from relaxhover.simulate import simulate

    r = simulate(minnie, scenario="hover", duration=3.0)
    s = r.summary
    # exact trim start: the controller holds it to rounding-level drift (~1e-7 m in 3 s)
    assert s["max_altitude_loss"] < 1e-5 and s["max_horizontal_deviation"] < 1e-5
    assert max(s["max_abs_rates"]) < 1e-8 and not s["lost"]
    # rotor speeds stay at the trim speed up to the WLS regularisation bias: the secondary objective pulls
    # the duty toward idle (weight 1 against gamma * W_v^2 ~ 2.7e3 on the vertical channel), so the
    # controller's fixed point sits ~2e-7 (relative) below the exact trim
    w_trim = hover_trim(minnie).rotor_speed
    np.testing.assert_allclose(r.motor_speed, np.broadcast_to(w_trim, r.motor_speed.shape), rtol=1e-6)
    # a 0.5 rad/s roll-rate kick and 0.3 m/s sideways velocity at t = 0: back to hover, position held
    x0 = hover_trim(minnie).state.copy()
    x0[3], x0[1] = 0.5, 0.3
    r = simulate(minnie, scenario="hover", duration=6.0, x0=x0)
    # the position loop (slowest poles -1.38 +- 0.88j 1/s, docs/model.md §M25) has decayed by ~e^-7 after 5 s:
    # measured |Omega| 2e-5 rad/s, |position| 1.4e-4 m at 6 s, peak drift 0.107 m East, 1.4e-4 m altitude
    assert np.max(np.abs(r.omega_body[-40:])) < 1e-4
    assert r.summary["max_horizontal_deviation"] < 0.2 and r.summary["max_altitude_loss"] < 1e-3
    assert np.linalg.norm(r.position_ned[-1]) < 1e-3


@pytest.mark.parametrize("gyro_sign", ["paper", "physical"])
def test_double_failure_settles_on_relaxed_hover(minnie, gyro_sign):
    """Motors 2 and 4 fail at 1 s (Gamma = 0.0019): the spinning vehicle settles on a relaxed hover of the
    equilibrium solver. The two-rotor family has one free parameter; the controller picks its own member
    (thrust ratio T1/T3 ~ 1.015-1.018, not the min-power member's 1.024), so the comparison is with the
    family member of the same thrust ratio; spin rate, body rates and rotor speeds are then determined."""
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.simulate import simulate

    r = simulate(minnie, scenario="double", duration=14.0, gyro_sign=gyro_sign)
    assert not r.summary["lost"]
    sel, om, w = _window_mean(r, 12.0)
    k = minnie.rotors.thrust_coefficient
    ratio = np.mean(k[0] * r.motor_speed[sel, 0] ** 2) / np.mean(k[2] * r.motor_speed[sel, 2] ** 2)
    eq = solve_equilibrium(minnie, failed=(2, 4), gyro_sign=gyro_sign, damping=0.0019, thrust_ratios=((1, 3, ratio),))
    assert eq.exists and eq.feasible
    spin = np.mean(np.linalg.norm(r.omega_body[sel], axis=1))
    np.testing.assert_allclose(w[[1, 3]], 0.0, atol=1e-6)  # failed rotors stopped
    if gyro_sign == "paper":
        # a clean steady state: the yaw transient (time constant I_zz/Gamma = 0.92 s) has decayed to ~1e-5 rad/s
        # 11 s after the failure; measured agreement 3e-8 (speeds), 6e-5 rad/s (r)
        np.testing.assert_allclose(w[[0, 2]], eq.rotor_speed[[0, 2]], rtol=1e-6)
        np.testing.assert_allclose(om, eq.omega_body, atol=5e-4)
        np.testing.assert_allclose(spin, eq.spin_rate, rtol=2e-5)
        np.testing.assert_allclose(_up_axis_body(r, sel), eq.thrust_axis_body, atol=1e-4)
    else:
        # with the physical gyro sign a slowly decaying wobble of p, q (std ~0.2 rad/s at 12-14 s) remains; its
        # window mean and the wobble's second-order effect on |Omega| (~(0.2^2+0.16^2)/(2*20.6) = 1.6e-3 rad/s)
        # bound the agreement: measured 7.5e-5 (speeds), 0.03 rad/s (p), 2e-4 relative (spin)
        np.testing.assert_allclose(w[[0, 2]], eq.rotor_speed[[0, 2]], rtol=5e-4)
        np.testing.assert_allclose(om[2], eq.omega_body[2], atol=0.01)
        np.testing.assert_allclose(om[:2], eq.omega_body[:2], atol=0.1)
        np.testing.assert_allclose(spin, eq.spin_rate, rtol=1e-3)
        np.testing.assert_allclose(_up_axis_body(r, sel), eq.thrust_axis_body, atol=5e-3)


@pytest.mark.parametrize("third", ["3@2", "3@2:0.2"])
def test_successive_triple_failure_paper_sign_settles_on_unique_relaxed_hover(minnie, third):
    """fig7 (2, 4 @ 1 s, 3 @ 2 s abrupt, Gamma 0.0019) and its "slow" variant (motor 3 ramped out at 0.2/s)
    with the paper's gyro sign recover; with one rotor left the relaxed hover is unique (square system), so
    spin rate, body rates and rotor speed are all determined. (With the physical sign both end in a tumble.)"""
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.simulate import simulate

    r = simulate(minnie, scenario="fig7", failures=["2@1", "4@1", third], duration=16.0, gyro_sign="paper")
    assert not r.summary["lost"]
    eq = solve_equilibrium(minnie, failed=(2, 3, 4), gyro_sign="paper", damping=0.0019)
    assert eq.exists and eq.feasible
    sel, om, w = _window_mean(r, 14.0)
    spin = np.mean(np.linalg.norm(r.omega_body[sel], axis=1))
    # a decaying nutation (amplitude ~0.5 rad/s, period ~0.15 s) remains at 14-16 s; the 2 s window mean of it
    # is good to ~0.5*0.15/(2*pi) ~ 0.012 rad/s; measured |mean - eq| <= 0.006 rad/s, rotor 0.04 rad/s (2e-5)
    np.testing.assert_allclose(om, eq.omega_body, atol=0.03)
    np.testing.assert_allclose(spin, eq.spin_rate, atol=0.03)
    np.testing.assert_allclose(w[0], eq.rotor_speed[0], rtol=2e-4)
    np.testing.assert_allclose(_up_axis_body(r, sel), eq.thrust_axis_body, atol=5e-3)
    # the steady altitude error that the paper's Fig. 7 shows: the vehicle hovers ~1.4 m below the start
    assert 0.5 < -r.summary["final_altitude_offset"] < 3.0


def test_simulate_meta_and_cli_json(minnie, tmp_path, capsys):
    code = main(
        ["simulate", "--scenario", "double", "--fail", "3@0.5:0.2", "--duration", "1.0", "--json",
         "--out", str(tmp_path / "a.npz"), "--plot", str(tmp_path / "a.png"), "--damping", "0.002"]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out)
    assert doc["options"]["failures"] == ["3@0.5:0.2"] and doc["options"]["damping"] == [0.002]
    assert doc["options"]["scenario"] == "double" and doc["options"]["gyro_sign"] == "physical"
    for key in ("max_altitude_loss", "final_altitude_offset", "max_horizontal_deviation", "max_abs_rates",
                "first_gyro_saturation_time", "steady_spin_rate", "lost", "lost_reason"):  # fmt: skip
        assert key in doc["summary"]
    assert (tmp_path / "a.png").stat().st_size > 10_000
    back = SimulationResult.from_npz(tmp_path / "a.npz")
    meta = json.loads((tmp_path / "a.meta.json").read_text())
    assert meta["vehicle"]["name"] == "minnie" and meta["gyro_sign"] == "physical" and "casadi" in meta["versions"]
    assert meta["damping"] == [0.002] * 3 and back.meta["summary"] == meta["summary"]
    np.testing.assert_allclose(back.failure_factor[:, 2], np.clip(1 - 0.2 * (back.t - 0.5), 0, 1), atol=1e-8)
    assert main(["simulate", "--duration", "0.5"]) == 0
    human = capsys.readouterr().out
    assert "outcome: recovered" in human and "max altitude loss" in human


def test_hexarotor_opposite_pair_failure_settles_on_static_trim(hexarotor):
    """Any number of rotors: a hexarotor losing the opposite pair 1, 4 (opposite spins, so yaw stays balanced
    without rotating) settles on the static hover trim of the four remaining rotors (closed-form least-norm
    thrusts of relaxhover.trim), with the failed rotors stopped and no rotation."""

    from relaxhover.simulate import simulate

    hexa = hexarotor
    r = simulate(hexa, scenario="hover", failures=["1@0.5", "4@0.5"], duration=10.0)
    assert r.motor_speed.shape == (4001, 6) and not r.summary["lost"]
    trim = hover_trim(hexa, failed=(1, 4))
    # the altitude loop has recovered the 2 cm sag by 10 s; measured speed error 3e-8 (relative), WLS bias ~1e-7
    np.testing.assert_allclose(r.motor_speed[-1], trim.rotor_speed, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(r.omega_body[-1])) < 1e-9 and r.summary["max_altitude_loss"] < 0.05


def test_non_converged_allocation_is_logged(openloop_case, caplog):
    plant, trim, u = openloop_case
    with caplog.at_level("WARNING", logger="relaxhover.simulate"):
        r = run_closed_loop(plant, OpenLoop(u, converged=3), duration=0.05)
    np.testing.assert_array_equal(r.wls_converged, [1, 1, 1] + [0] * 18)
    assert "did not converge in 18 of 21 (recorded) controller steps (first at t = 0.0075" in caplog.text
    from relaxhover.metrics import summarize

    assert summarize(r)["wls_not_converged_steps"] == 18


def test_sticks_are_fed_per_controller_step(openloop_case):
    from relaxhover.scenarios import StickSchedule

    plant, trim, u = openloop_case
    sched = StickSchedule([0.0, 0.01, 0.03], [[0, 0, 0, 0], [0.5, 0, 0, 0], [-0.25, 0, 0, 0]])
    r = run_closed_loop(plant, OpenLoop(u), duration=0.05, sticks=sched)
    # the stand-in reports stick channel 1 as delta_w_z: the zero-order hold at t_k (ZOH breakpoints)
    np.testing.assert_array_equal(r.delta_w_z, sched.at(r.t)[:, 0])
    assert r.delta_w_z[4] == 0.5 and r.delta_w_z[3] == 0.0 and r.delta_w_z[12] == -0.25


def test_plot_functions_take_and_return_ax(openloop_case):
    import matplotlib.pyplot as plt

    from relaxhover import plotting

    plant, trim, u = openloop_case
    r = run_closed_loop(plant, OpenLoop(u), duration=0.1, failures=["2@0.05"])
    for fn in (plotting.plot_position, plotting.plot_rates, plotting.plot_motor_speeds, plotting.plot_duty,
               plotting.plot_ground_track):  # fmt: skip
        fig, ax = plt.subplots()
        assert fn(r, ax=ax) is ax
        plt.close(fig)
    axes = plotting.plot_fig7(r)
    fig = axes[0, 0].figure
    assert axes.shape == (2, 2) and len(fig.axes) == 4 and any("fail 2" in t.get_text() for t in fig.axes[0].texts)
    plt.close(fig)


def test_closed_loop_converges_in_the_plant_rate(minnie):
    """Double failure with the real controller at 800 (the authors' code), 1200 (default) and 2400 Hz: the
    controller samples at the same instants, so the runs differ only by the Heun error, O(h^2). Against the
    2400 Hz run the errors scale as (1/800^2 - 1/2400^2) : (1/1200^2 - 1/2400^2) = 2.67."""
    from relaxhover.simulate import simulate

    runs = {rate: simulate(minnie, scenario="double", duration=4.0, plant_rate=rate) for rate in (800, 1200, 2400)}
    assert [runs[r].meta["plant_substeps"] for r in (800, 1200, 2400)] == [2, 3, 6]
    err = {r: np.max(np.abs(runs[r].position_ned - runs[2400].position_ned)) for r in (800, 1200)}
    assert err[1200] < 1e-5  # m: 1200 Hz is converged far below any quantity reported
    np.testing.assert_allclose(err[800] / err[1200], 2.67, rtol=0.1)


def test_buffered_call_matches_plain_call():
    from relaxhover.loop import call_buffered as _call_buffered

    x = ca.SX.sym("x", 3)
    t = ca.SX.sym("t")
    f = ca.Function("f", [x, t], [x * t + 1, ca.vertcat(t, x[0] ** 2)])
    run = f.mapaccum("run", 5, 1)
    ts = np.arange(5.0)
    ref = [np.asarray(r).T for r in run(np.array([1.0, 2.0, 3.0]), ca.DM(ts).T)]
    got = _call_buffered(run, [np.array([1.0, 2.0, 3.0]), ts])
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(a, b)
    # a structurally sparse output falls back to the plain call and is densified
    g = ca.Function("g", [x, t], [x * t, ca.vertcat(t, ca.SX(1, 1))])  # structural zero
    got = _call_buffered(g.mapaccum("r", 5, 1), [np.ones(3), ts])
    np.testing.assert_array_equal(got[1], np.column_stack([ts, np.zeros(5)]))
    with pytest.raises(ValueError, match="expected"):
        _call_buffered(run, [np.ones(3), np.arange(4.0)])


def test_cli_sensors_in_the_loop(capsys):
    """The default (--gyro-range none) is the ideal loop; noise, seed and the record decimation reach the run."""
    assert main(["simulate", "--duration", "0.3", "--json"]) == 0
    ideal = json.loads(capsys.readouterr().out)
    assert ideal["options"]["sensors"] is None
    argv = ["simulate", "--duration", "0.3", "--gyro-range", "2000", "--sensor-noise", "gyro=0.01,accel=0.05"]
    argv += ["--seed", "3", "--json"]
    assert main([*argv, "--record-every", "4"]) == 0
    noisy = json.loads(capsys.readouterr().out)
    sens = noisy["options"]["sensors"]
    assert sens["gyro_noise"] == 0.01 and sens["accel_noise"] == 0.05 and sens["gyro_range_deg_s"] == 2000.0
    assert noisy["options"]["seed"] == 3 and noisy["options"]["record_every"] == 4
    assert noisy["summary"]["max_altitude_loss"] != ideal["summary"]["max_altitude_loss"]
    assert main(["simulate", "--duration", "0.3", "--sensor-noise", "gyro=0.01"]) == 0
    assert "gyro unclipped, gyro noise 0.01 rad/s" in capsys.readouterr().out


def test_chunked_run_is_bitwise_the_unchunked_run_and_decimation_keeps_the_summary(minnie):
    """The carried state is exact: any chunk size gives the same records; records every 7th sample are those
    samples, and the summary (computed while running from every sample) equals summarize() of the full run."""
    from relaxhover.control import PassiveController
    from relaxhover.metrics import summarize

    veh = minnie.with_damping(0.0019)
    plant = Plant(veh, gyro_sign="paper")
    ctrl = PassiveController(veh)
    kw = dict(duration=2.6, failures=["2@1", "4@1", "3@2"])
    ref = run_closed_loop(plant, ctrl, **kw)
    odd = run_closed_loop(plant, ctrl, chunk=37, **kw)
    one = run_closed_loop(plant, ctrl, chunk=2000, **kw)  # a single chunk
    for r in (odd, one):
        for key in NPZ_KEYS:
            np.testing.assert_array_equal(getattr(r, key), getattr(ref, key), err_msg=key)
    dec = run_closed_loop(plant, ctrl, record_every=7, **kw)
    np.testing.assert_array_equal(dec.t, ref.t[::7])
    np.testing.assert_array_equal(dec.omega_body, ref.omega_body[::7])
    assert dec.meta["summary"] == summarize(ref)


def test_simulate_accepts_a_controller_object(minnie):
    """Any object with the controller interface runs through simulate(); unknown names are input errors."""
    from relaxhover.simulate import simulate

    trim = hover_trim(minnie)
    r = simulate(minnie, "hover", duration=0.2, controller=OpenLoop(trim.duty))
    assert r.meta["options"]["controller"] == "OpenLoop" and r.meta["diag_names"] == DIAG
    # the trim duty holds the hover: no motion beyond rounding (0.2 s, open loop, 1e-9 m)
    assert np.max(np.abs(r.position_ned)) < 1e-9


def test_simulate_lqr_by_name_equals_the_scheduled_controller_object():
    """``controller="lqr"`` is the failure-scheduled LQR of the run's failures, bit for bit.

    The same controller object passed explicitly gives identical records (invariant: the name only
    selects the object); the Fig. 7 paper-sign run recovers under it (a behaviour of the design that
    this checks, stated in docs/lqr.md).
    """
    from relaxhover.control import ScheduledLqrController
    from relaxhover.failures import validate_failures
    from relaxhover.scenarios import get_scenario

    by_name = simulate(scenario="fig7", gyro_sign="paper", duration=4.0, controller="lqr")
    sc = get_scenario("fig7")
    veh = load_vehicle("minnie").with_damping(sc.damping)
    ctrl = ScheduledLqrController(veh, failures=validate_failures(sc.failures, 4), gyro_sign="paper")
    by_obj = simulate(scenario="fig7", gyro_sign="paper", duration=4.0, controller=ctrl)
    np.testing.assert_array_equal(by_name.position_ned, by_obj.position_ned)
    np.testing.assert_array_equal(by_name.duty_command, by_obj.duty_command)
    assert by_name.meta["options"]["controller"] == "lqr"
    assert not by_name.meta["summary"]["lost"]


def test_simulate_unknown_controller_name_and_lqr_params_are_input_errors():
    """A controller name outside CONTROLLERS, or passive-only parameters with ``lqr``: InputError."""
    from relaxhover.control import ControllerParams

    with pytest.raises(InputError, match="controller must be one of"):
        simulate(duration=0.1, controller="pid")
    with pytest.raises(InputError, match="passive controller only"):
        simulate(duration=0.1, controller="lqr", controller_params=ControllerParams())
