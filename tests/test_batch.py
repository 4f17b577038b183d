"""Batch runs: equal to single simulations, independent of batch size, threads and chunking (bit for bit),
the parametric true plant, results I/O and input validation."""

import json
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from relaxhover.batch import BATCH_KEYS, BatchResult, RunSpec, run_batch
from relaxhover.errors import InputError
from relaxhover.parameters import scaled_vehicle
from relaxhover.plant import ParametricPlant, Plant
from relaxhover.sensors import SensorConfig
from relaxhover.simulate import simulate
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle

FIG7 = ("2@1", "4@1", "3@2")


def _arrays(res, idx=None):
    idx = slice(None) if idx is None else idx
    return {k: getattr(res, k)[idx] for k in BATCH_KEYS}


def _assert_same(a, b):
    for k in BATCH_KEYS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def mixed_specs():
    """Both signs, several dampings and failure times, a clipping gyro, noise, delay and plant factors."""
    specs = []
    for i, sign in enumerate(("paper", "physical")):
        for j, gamma in enumerate((0.0015, 0.0019)):
            specs.append(RunSpec(failures=("2@0.2", "4@0.2", f"3@{0.5 + 0.1 * j}"), damping=gamma, gyro_sign=sign))
        specs.append(
            RunSpec(
                failures=FIG7[:2],
                gyro_sign=sign,
                sensors=SensorConfig(gyro_range_deg_s=2000.0),
                param_scale={"mass": 1.05},
            )
        )
        specs.append(
            RunSpec(
                failures=("2@0.2", "4@0.2:5"),
                damping=0.0019,
                gyro_sign=sign,
                sensors=SensorConfig(gyro_noise=0.02, gyro_delay_s=0.0025, accel_noise=0.1),
                seed=10 + i,
                param_scale={"inertia": 0.9, "k": 1.02},
            )
        )
    return specs


def test_batch_equals_simulate(minnie_fig7_runs):
    """Ideal sensors: the batch metrics equal those of simulate() (summarize on the full records). Maxima,
    times, counts and reasons exactly; the last-second mean is a running sum in the batch against NumPy's
    pairwise sum, equal to rounding (rtol 1e-13 for a mean of 401 terms)."""
    specs = [RunSpec(failures=FIG7, damping=0.0019, gyro_sign=s) for s in ("paper", "physical")]
    res = run_batch("minnie", specs, duration=3.0, threads=2)
    for i, ref in enumerate(minnie_fig7_runs):
        got = res.summary(i)
        for k in got:
            if k == "steady_spin_rate":
                np.testing.assert_allclose(got[k], ref.summary[k], rtol=1e-13)
            else:
                assert got[k] == ref.summary[k], k
    assert res.lost.tolist() == [ref.summary["lost"] for ref in minnie_fig7_runs]


@pytest.fixture(scope="module")
def minnie_fig7_runs():
    return [simulate("minnie", "fig7", duration=3.0, gyro_sign=s) for s in ("paper", "physical")]


def test_batch_independent_of_size_threads_and_chunk(mixed_specs):
    """Run i in a batch equals run i alone, with 1 or 2 threads and any chunk size, bit for bit."""
    full = run_batch("minnie", mixed_specs, duration=1.0, threads=2)
    assert full.meta["timing"]["groups"] == 3  # ideal, clipping gyro, noisy/delayed sensors
    serial = run_batch("minnie", mixed_specs, duration=1.0, threads=1, chunk=97)
    _assert_same(_arrays(full), _arrays(serial))
    for i in (0, 3, len(mixed_specs) - 1):
        alone = run_batch("minnie", [mixed_specs[i]], duration=1.0)
        _assert_same(_arrays(full, slice(i, i + 1)), _arrays(alone))
    rev = run_batch("minnie", mixed_specs[::-1], duration=1.0, threads=2)
    _assert_same(_arrays(full), {k: v[::-1] for k, v in _arrays(rev).items()})


def test_noise_is_deterministic_across_processes(mixed_specs):
    """The same spec in a fresh interpreter gives the same numbers (seeded NumPy streams, no global state)."""
    spec = mixed_specs[-1]
    here = run_batch("minnie", [spec], duration=0.5).summary(0)
    code = (
        "import json; from relaxhover.batch import RunSpec, run_batch; from relaxhover.sensors import SensorConfig;"
        "s = RunSpec(failures=('2@0.2', '4@0.2:5'), damping=0.0019, gyro_sign='physical',"
        "sensors=SensorConfig(gyro_noise=0.02, gyro_delay_s=0.0025, accel_noise=0.1), seed=11,"
        "param_scale={'inertia': 0.9, 'k': 1.02});"
        "print(json.dumps(run_batch('minnie', [s], duration=0.5).summary(0)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=600)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == json.loads(json.dumps(here))


def test_parametric_plant_nominal_bitwise_and_scaled_oracle():
    """Factors 1 give Plant.xdot bit for bit (both signs); other factors give the xdot of the Plant of the
    numerically scaled vehicle (an independent build of the same physics) to rounding."""
    veh = load_vehicle("minnie").with_damping(0.0019)
    pp = ParametricPlant(veh)
    x, u, th = ca.SX.sym("x", 17), ca.SX.sym("u", 4), ca.SX.sym("th", pp.n_theta)
    f_par = ca.Function("f", [x, u, th], [pp.xdot(x, u, th)])
    rng = np.random.default_rng(3)
    trim = hover_trim(veh)
    xs = [
        trim.state + rng.normal(size=17) * np.r_[[1.0] * 3, [20.0] * 3, [0.2] * 4, [1.0] * 3, [80.0] * 4]
        for _ in range(20)
    ]
    us = [trim.duty * (1 + 0.2 * rng.normal(size=4)) for _ in range(20)]
    factors = {
        "mass": 1.1,
        "inertia_x": 0.9,
        "inertia_z": 1.2,
        "thrust_coefficient": 0.95,
        "drag_coefficient": 1.05,
        "rotor_inertia": 1.3,
        "torque_constant": 0.97,
        "resistance": 1.1,
        "battery_voltage": 0.9,
    }
    for sign in ("physical", "paper"):
        nominal = Plant(veh, gyro_sign=sign)
        scaled = Plant(scaled_vehicle(veh, factors), gyro_sign=sign)
        for xv, uv in zip(xs, us, strict=True):
            np.testing.assert_array_equal(f_par(xv, uv, pp.theta(sign)), nominal.f(xv, uv))
            # relative rounding of a few dozen operations
            np.testing.assert_allclose(
                f_par(xv, uv, pp.theta(sign, None, factors)), scaled.f(xv, uv), rtol=1e-12, atol=1e-12
            )


def test_param_scale_changes_the_true_plant_only():
    """A heavier true vehicle starts in its own trim and (controller nominal) still recovers in hover."""
    specs = [RunSpec(), RunSpec(param_scale={"mass": 1.0}), RunSpec(param_scale={"mass": 1.1, "d": 0.9})]
    res = run_batch("minnie", specs, duration=1.0)
    _assert_same(_arrays(res, slice(0, 1)), _arrays(res, slice(1, 2)))  # factor 1 = nominal, bit for bit
    assert not res.lost.any()
    assert res.max_altitude_loss[2] != res.max_altitude_loss[0]


def test_batch_result_roundtrip(tmp_path, mixed_specs):
    res = run_batch("minnie", mixed_specs[:3], duration=0.3)
    path = res.to_npz(tmp_path / "b.npz")
    back = BatchResult.from_npz(path)
    _assert_same(_arrays(res), _arrays(back))
    assert back.meta["specs"] == res.meta["specs"] and len(back) == 3


def test_batch_input_errors():
    with pytest.raises(InputError, match="unknown plant parameter"):
        RunSpec(param_scale={"wingspan": 1.1})
    with pytest.raises(InputError, match="factor"):
        RunSpec(param_scale={"mass": -0.1})
    with pytest.raises(InputError, match="seed"):
        RunSpec(seed=-1)
    with pytest.raises(InputError, match="gyro sign"):
        RunSpec(gyro_sign="up")
    with pytest.raises(InputError, match="damping"):
        RunSpec(damping=(1.0, 2.0))
    with pytest.raises(InputError):
        RunSpec(failures=("9@1",)).failures and run_batch("minnie", [RunSpec(failures=("9@1",))], duration=1.0)
    with pytest.raises(InputError, match="no runs"):
        run_batch("minnie", [], duration=1.0)
    with pytest.raises(InputError, match="duration"):
        run_batch("minnie", [RunSpec()], duration=0)
    with pytest.raises(InputError, match="threads"):
        run_batch("minnie", [RunSpec()], duration=1.0, threads=0)


@pytest.mark.slow
def test_jit_batch_threads_bitwise_and_close_to_vm(mixed_specs, tmp_path):
    """The gcc-compiled loop in 2 threads equals each run alone (bit for bit) and the VM to rounding (the
    compiler may contract or reorder float operations; the runs are 0.6 s long, far from any instability)."""
    specs = mixed_specs[:4]
    jit = run_batch("minnie", specs, duration=0.6, jit=True, threads=2, cache_dir=tmp_path)
    assert jit.meta["timing"]["jit"]
    for i in (0, 3):
        alone = run_batch("minnie", [specs[i]], duration=0.6, jit=True, threads=1, cache_dir=tmp_path)
        _assert_same(_arrays(jit, slice(i, i + 1)), _arrays(alone))
    vm = run_batch("minnie", specs, duration=0.6, threads=2)
    np.testing.assert_allclose(jit.max_altitude_loss, vm.max_altitude_loss, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(jit.max_abs_rates, vm.max_abs_rates, rtol=1e-9, atol=1e-12)
    assert jit.lost.tolist() == vm.lost.tolist()
