"""Tests of analysis.design.lqr_basin: mapped closed-loop rollouts of the relaxed-hover LQR."""

import numpy as np
import pytest

from analysis.design.lqr_basin import LqrBasin, lqr_basin, rollout, scheduled_delay_sweep
from analysis.plots import plot_basin, plot_delays
from relaxhover.control import LqrController, ScheduledLqrController
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.plant import Plant
from relaxhover.simulate import run_closed_loop
from relaxhover.trim import hover_trim

GAMMA = 0.0019


@pytest.fixture(scope="module")
def small_basin():
    return lqr_basin(gyro_sign="physical", damping=GAMMA, r0=(-40.0, -20.0), p0=(0.0, 10.0), q0=(0.0,),
                     delays=(4.0,), duration=4.0)  # fmt: skip


def test_rollout_is_the_discrete_closed_loop_of_run_closed_loop():
    c = LqrController("minnie", (2, 3, 4), "physical", damping=GAMMA)
    x0 = solve_equilibrium(c.vehicle, failed=(2, 4)).plant_state()
    x1 = x0.copy()
    x1[3:6] = [5.0, -3.0, -30.0]
    t, xr, zmax, _ = rollout(c, np.vstack([x0, x1]), duration=2.0, record_dt=0.05)
    k = np.rint(t / c.Ts).astype(int)
    for i, x in enumerate((x0, x1)):
        ref = run_closed_loop(Plant(c.vehicle), c, duration=2.0, failures=["2@0", "3@0", "4@0"], x0=x)
        # same law, same Heun steps at 1200 Hz, same ZOH at 400 Hz: identical up to rounding (1e-9 rad/s, m)
        np.testing.assert_allclose(xr[i, :, 3:6], ref.omega_body[k], atol=1e-9)
        np.testing.assert_allclose(xr[i, :, 10:13], ref.position_ned[k], atol=1e-9)
        # zmax covers every Heun step, the records only the samples: at least their maximum
        assert zmax[i] >= ref.position_ned[:, 2].max() - 1e-12


def test_scheduled_sweep_is_the_scheduled_controller_in_run_closed_loop():
    ok, loss, rates = scheduled_delay_sweep(gyro_sign="paper", damping=GAMMA, delays=(0.5, 1.0), duration=4.0)
    for i, d in enumerate((0.5, 1.0)):
        fails = ["2@1", "4@1", f"3@{1 + d:g}"]
        c = ScheduledLqrController("minnie", fails, "paper", damping=GAMMA)
        res = run_closed_loop(Plant(c.vehicle, gyro_sign="paper"), c, duration=1 + 1.0 + 4.0, failures=fails,
                              x0=hover_trim(c.vehicle).state)  # fmt: skip
        k = int(round((1 + d) / c.Ts))
        z = res.position_ned[:, 2]
        # the sweep's running maximum covers every Heun step, the records only the samples (1e-9: rounding)
        assert loss[i] >= z[k:].max() - z[k] - 1e-9
        assert loss[i] <= z[k:].max() - z[k] + 0.01  # between samples z moves < 1 cm at these speeds
        np.testing.assert_allclose(rates[i], res.omega_body[k], atol=1e-9)
    assert ok.dtype == bool and ok.shape == (2,)


def test_basin_invariants(small_basin):
    b = small_basin
    assert b.recovered.shape == b.altitude_loss.shape == (2, 2, 1)
    om0 = np.linalg.norm(b.target_rates)
    # every recovered state ends within the rate tolerance
    assert np.all(b.final_rate_error[b.recovered] <= b.meta["criteria"]["rate_tol"] * om0)
    assert np.all(b.altitude_loss >= 0.0)
    # a spin beyond the relaxed hover's (r0 = -40 rad/s on the double-failure attitude) recovers
    assert b.recovered[0, 0, 0]
    # the delay states start where the passive double-failure run is: spinning about r < 0
    assert b.delay_rates.shape == (1, 3) and b.delay_rates[0, 2] < -15.0
    assert b.delay_recovered.shape == (1,)
    assert b.scheduled_recovered.shape == b.scheduled_altitude_loss.shape == (1,)
    assert b.scheduled_rates.shape == (1, 3) and b.scheduled_rates[0, 2] < -15.0


def test_npz_round_trip_and_plots(small_basin, tmp_path):
    small_basin.to_npz(tmp_path / "basin.npz")
    back = LqrBasin.from_npz(tmp_path / "basin.npz")
    np.testing.assert_array_equal(back.recovered, small_basin.recovered)
    np.testing.assert_array_equal(back.altitude_loss, small_basin.altitude_loss)
    assert back.recovered.dtype == bool and back.gyro_sign == "physical"
    assert plot_basin(back).get_xlabel().startswith("initial yaw rate")
    assert plot_delays(back).get_xlabel().startswith("third-failure delay")


def test_bad_input():
    with pytest.raises(InputError, match="delays"):
        lqr_basin(r0=(0.0,), p0=(0.0,), q0=(0.0,), delays=(-1.0,))
    with pytest.raises(InputError, match="settle window"):
        lqr_basin(r0=(0.0,), p0=(0.0,), q0=(0.0,), delays=(), duration=0.5)


def test_jit_rollout_equals_the_vm():
    c = LqrController("minnie", (2, 3, 4), "paper", damping=GAMMA)
    x0 = np.vstack([c.x_target, solve_equilibrium(c.vehicle, failed=(2, 4), gyro_sign="paper").plant_state()])
    _, x_vm, z_vm, _ = rollout(c, x0, duration=1.0)
    _, x_jit, z_jit, _ = rollout(c, x0, duration=1.0, jit=True)
    # the jit flags keep IEEE semantics (no fast-math, no FMA contraction): same numbers up to rounding
    np.testing.assert_allclose(x_jit, x_vm, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(z_jit, z_vm, rtol=1e-12, atol=1e-12)


def test_cli_bad_damping_is_one_line_and_exit_2(capsys):
    """``relaxhover lqr-basin --damping fast``: one error line, exit 2, nothing computed."""
    from relaxhover.cli import main

    assert main(["lqr-basin", "--damping", "fast"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "damping" in err[0]


@pytest.mark.slow
def test_cli_writes_the_results_and_prints_the_library_numbers(tmp_path, capsys):
    """``relaxhover lqr-basin --gyro-sign paper --out DIR --json``: the npz, its metadata and the figure are
    written, and the printed counts are those of the library result read back from the npz."""
    import json

    from analysis.design.lqr_basin import LqrBasin
    from relaxhover.cli import main

    out = tmp_path / "basin"
    assert main(["lqr-basin", "--gyro-sign", "paper", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == [
        "lqr_basin.png",
        "lqr_basin_paper.meta.json",
        "lqr_basin_paper.npz",
    ]
    res = LqrBasin.from_npz(out / "lqr_basin_paper.npz")
    assert summary["gyro_sign"] == "paper" and summary["fraction_recovered"] == res.fraction_recovered()
    counts = res.recovered.sum(axis=(1, 2))
    assert summary["recovered_per_r0"] == {f"{r:g}": int(n) for r, n in zip(res.r0, counts, strict=True)}
    assert [d["delay_s"] for d in summary["delays"]] == res.delays.tolist()
    assert summary["smallest_recovered_delay_s"] == res.smallest_recovered_delay()
