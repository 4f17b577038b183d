"""Tests of the survivability sweep: planning, seeds, statistics, the run table and its files, the CLI."""

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from analysis.survival.executors import SerialExecutor
from analysis.survival.plan import (
    DIMENSIONS,
    UNCERTAIN_PARAMETERS,
    base_failure_times,
    make_plan,
    parse_uncertainty,
    parse_vary,
    sample_factors,
    sample_seed,
)
from analysis.survival.results import SweepResult, compute_summary, read_csv, run_sweep
from analysis.survival.stats import Z95, loss_quantiles, lost_kind, wilson_interval
from relaxhover.cli import main
from relaxhover.errors import InputError

# ----------------------------------------------------------------------------------------------- statistics


def test_z95_is_the_normal_quantile():
    # Phi(z) = (1 + erf(z / sqrt 2)) / 2 = 0.975; erf is accurate to ~1e-16
    assert_allclose(0.5 * (1 + math.erf(Z95 / math.sqrt(2))), 0.975, rtol=0, atol=1e-15)


def test_wilson_hand_computed_8_of_10():
    # by hand from the closed form with z = 1.96: p = 0.8, z^2/n = 0.38415, centre = 0.99207/1.38415 = 0.71674,
    # half = 1.41601 * sqrt(0.016 + 0.0096040) = 0.22658 -> [0.4902, 0.9433] (4 digits carried by hand)
    lo, hi = wilson_interval(8, 10)
    assert_allclose([lo, hi], [0.4902, 0.9433], atol=1e-4)


def test_wilson_ends_are_exact():
    # k = 0: centre == half exactly in real arithmetic, lower = 0; upper = z^2 / (n + z^2)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0
    assert_allclose(hi, Z95**2 / (20 + Z95**2), rtol=1e-14)  # closed form at k = 0, rounding only
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0
    assert_allclose(lo, 20 / (20 + Z95**2), rtol=1e-14)


@pytest.mark.parametrize("k,n", [(0, 5), (1, 7), (3, 10), (17, 50), (49, 50), (50, 50), (123, 400)])
def test_wilson_equals_brute_force_score_test_inversion(k, n):
    # oracle: the interval is {p : |k/n - p| <= z sqrt(p (1 - p) / n)}; find its ends by dense scan + bisection
    ph = k / n

    def accepted(p):
        return abs(ph - p) <= Z95 * math.sqrt(p * (1 - p) / n)

    grid = np.linspace(0.0, 1.0, 20001)
    acc = np.array([accepted(p) for p in grid])
    inside = grid[acc]

    def edge(a, b):  # a accepted, b rejected
        for _ in range(60):
            m = 0.5 * (a + b)
            a, b = (m, b) if accepted(m) else (a, m)
        return a

    i_lo, i_hi = np.flatnonzero(acc)[[0, -1]]
    lo = inside[0] if i_lo == 0 else edge(grid[i_lo], grid[i_lo - 1])
    hi = inside[-1] if i_hi == grid.size - 1 else edge(grid[i_hi], grid[i_hi + 1])
    # bisection to 60 halvings of a 5e-5 step: ~1e-20; float rounding of the test ~1e-15
    assert_allclose(wilson_interval(k, n), [lo, hi], atol=1e-12)


def test_wilson_rejects_bad_counts():
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_loss_quantiles_inverted_cdf_and_nonfinite_runs():
    x = np.array([3.0, 1.0, 2.0, np.nan, 5.0])
    q = loss_quantiles(x)
    # sorted with nan -> inf: [1, 2, 3, 5, inf]; inverted CDF: smallest x_(i) with i/n >= q
    assert q == {"q05": 1.0, "q50": 3.0, "q95": math.inf}
    rng = np.random.default_rng(1)
    y = rng.normal(size=37)
    s = np.sort(y)
    for qq in (0.05, 0.5, 0.95):
        assert loss_quantiles(y, (qq,))[f"q{round(qq * 100):02d}"] == s[math.ceil(qq * y.size) - 1]


def test_lost_kind_categories():
    assert lost_kind("") == ""
    assert lost_kind("altitude loss above 10 m (from t = 2.4 s)") == "altitude-loss"
    assert lost_kind("non-finite state from t = 1 s") == "non-finite"
    assert lost_kind("thrust axis below the horizon for 0.6 s (from t = 2 s)") == "inverted"
    assert lost_kind("still sinking at 2 m/s over the last second") == "sinking"


# ------------------------------------------------------------------------------------------------- parsing


def test_parse_vary_range_and_list():
    assert parse_vary("delay=0:2:9") == ("delay", tuple(np.linspace(0, 2, 9)))
    assert parse_vary("damping=0.001,0.002") == ("damping", (0.001, 0.002))
    assert parse_vary("gyro_sign=physical,paper") == ("gyro_sign", ("physical", "paper"))
    assert parse_vary("gyro_range=2000,none") == ("gyro_range", (2000.0, math.inf))


@pytest.mark.parametrize(
    "text",
    ["foo=1:2:3", "delay=1:2:0", "delay=", "delay=1:1:3", "delay=-1,2", "damping=1,1", "gyro_sign=up", "delay"],
)
def test_parse_vary_rejects(text):
    with pytest.raises(InputError):
        parse_vary(text)


def test_parse_uncertainty():
    assert parse_uncertainty("mass=5%,inertia=0.1") == {"mass": 0.05, "inertia": 0.1}
    for bad in ("mass=-5%", "foo=1%", "mass=40%", "mass", "mass=5%,mass=3%"):
        with pytest.raises(InputError):
            parse_uncertainty(bad)


def test_base_scenario_is_fig7():
    assert base_failure_times() == (1.0, 1.0, (2, 4), 3)


# ------------------------------------------------------------------------------------- Monte Carlo, seeds


def test_factors_reproducible_independent_and_truncated():
    unc = {"mass": 0.05, "k": 0.1}
    a = sample_factors(7, 3, unc, 4)
    b = sample_factors(7, 3, unc, 4)
    for key in UNCERTAIN_PARAMETERS:
        assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["k"], sample_factors(8, 3, unc, 4)["k"])
    assert not np.array_equal(a["k"], sample_factors(7, 4, unc, 4)["k"])
    # adding a parameter leaves the draws of the others unchanged
    c = sample_factors(7, 3, {"mass": 0.05}, 4)
    assert_array_equal(a["mass"], c["mass"])
    assert_array_equal(c["k"], np.ones(1))
    zs = np.concatenate([(sample_factors(0, j, {"k": 0.1}, 4)["k"] - 1) / 0.1 for j in range(4000)])
    assert np.max(np.abs(zs)) <= 3.0
    # truncated standard normal at 3 sigma: mean 0, std 0.98658 (= sqrt(1 - 6 phi(3) / (2 Phi(3) - 1)));
    # 4000 draws: standard error of the mean 0.016, of the std ~0.011 -> 4-sigma bounds
    assert abs(zs.mean()) < 0.064
    assert abs(zs.std() - 0.98658) < 0.045


def test_sample_seed_stable_and_distinct():
    seeds = [sample_seed(0, j) for j in range(100)]
    assert len(set(seeds)) == 100
    assert all(0 <= s < 2**63 for s in seeds)
    assert sample_seed(0, 5) == seeds[5]
    assert sample_seed(1, 5) != seeds[5]


def test_param_scale_names_match_the_batch_plant(hexarotor):
    from analysis.survival.runs import param_scale
    from relaxhover.parameters import PARAMETER_FACTORS

    unc = {k: 0.05 for k in UNCERTAIN_PARAMETERS}
    f = sample_factors(3, 0, unc, hexarotor.n_rotors)
    assert f["inertia"].shape == (3,) and f["k"].shape == (1,)
    ps = param_scale(f)
    assert sorted(ps) == sorted(PARAMETER_FACTORS)  # every uncertain parameter reaches the true plant
    assert ps["inertia_y"] == f["inertia"][1] and ps["thrust_coefficient"] == f["k"][0]
    assert param_scale(sample_factors(3, 0, {}, 4)) == {}  # nominal plant: no factors at all


# ---------------------------------------------------------------------------------------------------- plan


def test_plan_indexing_and_chunks():
    plan = make_plan(vary=["delay=0:1:3", "damping=0.001,0.002"], samples=2, uncertainty="mass=5%", chunk_size=4)
    assert plan.shape == (3, 2) and plan.n_runs == 12
    pts = plan.points()
    assert [p.index for p in pts] == list(range(12))
    # last dimension fastest, samples innermost
    assert pts[2].params["delay"] == 0.0 and pts[2].params["damping_x"] == 0.002 and pts[2].sample == 0
    assert pts[5].params["delay"] == 0.5 and pts[5].params["damping_z"] == 0.001 and pts[5].sample == 1
    # common random numbers: sample j is the same plant in every cell
    assert_array_equal(pts[1].factors["mass"], pts[7].factors["mass"])
    assert pts[1].seed == pts[7].seed
    assert sum(plan.chunks(), []) == list(range(12))
    assert max(len(c) for c in plan.chunks()) == 4


@pytest.mark.parametrize(
    "kw",
    [
        {"vary": ["delay=0:1:2", "delay=1,2"]},
        {"vary": ["damping=0.001,0.002", "damping_x=0.001,0.002"]},
        {"samples": 0},
        {"samples": 3},
        {"seed": -1},
        {"chunk_size": 0},
        {"duration": 2.5},
        {"plant_rate": 1000},
        {"vary": ["gyro_delay=0,0.0003"]},
        {"base": {"gyro_delay": 0.001}},
        {"base": {"nope": 1}},
        {"base": {"damping": -1}},
        {"vary": ["gyro_noise=0,-0.1"]},
        {"uncertainty": {"mass": -0.1}},
    ],
)
def test_plan_rejects(kw):
    with pytest.raises(InputError):
        make_plan(**kw)


def test_every_dimension_has_a_base_value():
    plan = make_plan()
    p = plan.run_params(0)
    for name in DIMENSIONS:
        if name != "damping":
            assert name in p


# ------------------------------------------------------------------------------------ runs and their files

_SMALL = {"vary": ["delay=0.2,0.6"], "duration": 2.7, "chunk_size": 1, "base": {"gyro_range": "none"}}


@pytest.fixture(scope="module")
def small_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("sw") / "out"
    plan = make_plan(**_SMALL)
    return plan, run_sweep(plan, executor=SerialExecutor(), out=out, progress="off"), out


def test_sweep_run_equals_simulate(small_result):
    # invariant: a nominal sweep run with an ideal gyro is exactly the relaxhover.simulate run with the same
    # failures and Gamma
    from relaxhover.simulate import simulate

    plan, res, _ = small_result
    s = simulate("minnie", "fig7", failures=["2@1", "4@1", "3@1.6"], duration=2.7, damping=0.0019)
    summ = s.summary
    i = 1
    assert res.columns["delay"][i] == 0.6
    assert res.columns["max_altitude_loss"][i] == summ["max_altitude_loss"]
    assert res.columns["max_abs_q"][i] == summ["max_abs_rates"][1]
    assert bool(res.columns["lost"][i]) == summ["lost"]
    assert res.columns["lost_reason"][i] == (summ["lost_reason"] or "")


def test_a_registered_controller_in_the_sweep_equals_simulate_with_it():
    """invariant: the sweep's ``lqr`` run is the relaxhover.simulate run with controller="lqr" (the one registry
    of relaxhover.control), bit for bit in the metrics."""
    from relaxhover.simulate import simulate

    plan = make_plan(**(_SMALL | {"vary": ["delay=0.6"], "base": {"gyro_range": "none", "controller": "lqr"}}))
    res = run_sweep(plan, executor=SerialExecutor(), progress="off")
    s = simulate("minnie", "fig7", failures=["2@1", "4@1", "3@1.6"], duration=2.7, damping=0.0019, controller="lqr")
    assert res.columns["controller"][0] == "lqr"
    assert res.columns["max_altitude_loss"][0] == s.summary["max_altitude_loss"]
    assert res.columns["max_abs_q"][0] == s.summary["max_abs_rates"][1]


def test_output_files_round_trip(small_result):
    plan, res, out = small_result
    names = sorted(p.name for p in out.iterdir())
    assert names == ["summary.json", "survival_physical_passive.png", "sweep.csv", "sweep.meta.json", "sweep.npz"]
    back = SweepResult.from_npz(out / "sweep.npz")
    csv_cols = read_csv(out / "sweep.csv")
    assert list(back.columns) == list(res.columns) == list(csv_cols)
    for k, v in res.columns.items():
        assert v.dtype == back.columns[k].dtype == csv_cols[k].dtype, k
        assert_array_equal(back.columns[k], v)
        assert_array_equal(csv_cols[k], v)  # repr floats read back exactly
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(json.dumps(compute_summary(back.meta["plan"], back.columns)))
    assert [c["runs"] for c in summary["cells"]] == [1, 1]
    assert summary["overall"]["survived"] == int(np.sum(~res.columns["lost"]))


def test_reproducible_and_chunking_independent():
    kw = dict(vary=["delay=0.5"], duration=2.6, samples=2, uncertainty="mass=5%,k=3%", seed=11)
    a = run_sweep(make_plan(**kw, chunk_size=1), executor=SerialExecutor(), progress="off")
    b = run_sweep(make_plan(**kw, chunk_size=2), executor=SerialExecutor(), progress="off")
    assert a.csv_text() == b.csv_text()
    assert a.columns["factor_mass"][0] != a.columns["factor_mass"][1]
    assert a.columns["max_altitude_loss"][0] != a.columns["max_altitude_loss"][1]  # a different plant


def test_cli_bad_input_exits_2_without_output(tmp_path, capsys):
    out = tmp_path / "o"
    for argv in (
        ["--vary", "foo=1:2:3"],
        ["--vary", "delay=0:1:0"],
        ["--uncertainty", "mass=-5%"],
        ["--samples", "x"],
        ["--gyro-sign", "both", "--vary", "gyro_sign=paper"],
        ["--set", "delay"],
    ):
        assert main(["sweep", *argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err
    assert main(["sweep", "--out", str(tmp_path / "missing" / "o")]) == 2
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    assert main(["sweep", "--out", str(tmp_path / "x")]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]
    assert [p.name for p in (tmp_path / "x").iterdir()] == ["keep.txt"]


def test_clipping_noisy_gyro_run_equals_simulate_with_the_same_sensors_and_seed():
    # invariant: the sweep passes sensors, seed and plant factors through unchanged
    from relaxhover.sensors import SensorConfig
    from relaxhover.simulate import simulate

    plan = make_plan(
        vary=["delay=0.4"], duration=2.5, samples=2, base={"gyro_noise": 0.01}, uncertainty="mass=5%", seed=3
    )
    res = run_sweep(plan, executor=SerialExecutor(), progress="off")
    pt = plan.points()[1]
    s = simulate(
        "minnie",
        "fig7",
        failures=["2@1", "4@1", "3@1.4"],
        duration=2.5,
        damping=0.0019,
        sensors=SensorConfig(gyro_range_deg_s=2000.0, gyro_noise=0.01),
        seed=pt.seed,
        param_scale={"mass": float(pt.factors["mass"][0])},
    ).summary
    assert res.columns["max_altitude_loss"][1] == s["max_altitude_loss"]
    assert res.columns["steady_spin_rate"][1] == s["steady_spin_rate"]
    assert res.columns["max_altitude_loss"][0] != res.columns["max_altitude_loss"][1]


def test_progress_log_lines_and_fallback_without_tqdm(monkeypatch):
    import io
    import sys

    from analysis.survival.results import Progress

    buf = io.StringIO()
    p = Progress(20, "auto", stream=buf)  # not a terminal: log lines
    assert p.mode == "log"
    for _ in range(20):
        p.update(1, 0)
    lines = buf.getvalue().splitlines()
    assert lines[-1].startswith("relaxhover sweep: 20/20 runs (100 %)")
    assert 5 <= len(lines) <= 11  # about every 10 %
    monkeypatch.setitem(sys.modules, "tqdm", None)  # tqdm not installed
    assert Progress(5, "bar", stream=io.StringIO()).mode == "log"
    got = []
    Progress(2, got.append).update(2, 1)
    assert got and "1 lost" in got[0]


def test_cli_help_lists_every_dimension_and_parameter(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for name in list(DIMENSIONS) + list(UNCERTAIN_PARAMETERS):
        assert name in text


def test_heat_map_groups_files_and_axes(tmp_path):
    import matplotlib.pyplot as plt

    from analysis.plots import map_axes, map_groups, plot_survival_map, save_heatmaps

    summary = {
        "grid": [["gyro_range", [2000.0, "none"]], ["damping_y", [0.001, 0.002]], ["delay", [0.0, 1.0, 2.0]]],
        "base": {"gyro_sign": "paper", "controller": "passive"},
        "cells": [],
    }
    k = 0
    for rng in (2000.0, "none"):
        for g in (0.001, 0.002):
            for d in (0.0, 1.0, 2.0):
                s = k % 3
                summary["cells"].append(
                    {
                        "params": {"gyro_range": rng, "damping_y": g, "delay": d},
                        "runs": 2,
                        "survived": min(s, 2),
                        "survival_probability": min(s, 2) / 2,
                        "wilson95": [0.0, 1.0],
                    }
                )
                k += 1
    assert map_axes(summary) == ("delay", "damping_y")
    groups = map_groups(summary)
    assert groups == [
        {"gyro_sign": "paper", "controller": "passive", "gyro_range": 2000.0},
        {"gyro_sign": "paper", "controller": "passive", "gyro_range": "none"},
    ]
    fig, ax = plt.subplots()
    assert plot_survival_map(summary, groups[1], ax=ax) is ax
    img = ax.images[0].get_array()
    assert img.shape == (2, 3)  # damping rows x delay columns
    assert_array_equal(img[0], [c["survival_probability"] for c in summary["cells"][6:9]])
    plt.close(fig)
    paths = save_heatmaps(summary, tmp_path)
    assert [p.name for p in paths] == [
        "survival_paper_passive_gyro_range=2000.png",
        "survival_paper_passive_gyro_range=none.png",
    ]
