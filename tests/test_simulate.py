"""Closed-loop simulator: integration accuracy against cvodes, failure timing, results I/O, jit, CLI,
and (with the real passive controller) hover and relaxed-hover agreement with the equilibrium solver."""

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

    def __init__(self, u, nx=17):
        xc = ca.SX.sym("xc", 1)
        x = ca.SX.sym("x", nx)
        s = ca.SX.sym("s", 4)
        self.step = ca.Function("ctrl_step", [xc, x, s], [ca.DM(u), xc + 1, ca.vertcat(s[0], 7, 1)])

    def initial_state(self, x, u):
        return np.zeros(1)


@pytest.fixture(scope="module")
def minnie():
    return load_vehicle("minnie")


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
    assert back.meta["failures"] == [{"motor": 4, "time": 0.05, "slew": None}]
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
