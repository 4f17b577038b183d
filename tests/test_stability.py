"""Tests of analysis.stability.relaxed_hover: Floquet stability of the passive closed loop at the relaxed hover."""

import dataclasses
import math

import numpy as np
import pytest

from analysis.stability.closed_loop_model import ClosedLoopModel
from analysis.stability.floquet import FloquetResult
from analysis.stability.relaxed_hover import analyse
from relaxhover.cli import main
from relaxhover.control import ControllerParams


@pytest.fixture(scope="module")
def paper_triple(minnie):
    """Closed-loop model and steady relaxed hover of the Fig. 7 sequence (paper gyro sign, Gamma 0.0019)."""
    model = ClosedLoopModel(minnie, (2, 3, 4), "paper", 0.0019)
    return model, model.from_hover(settle=10.0)


def test_group_action_and_symmetries_of_the_closed_loop(paper_triple):
    """The rotation about the vertical acts as a representation and commutes with the closed-loop step."""
    model, z = paper_triple
    f = model.f(z)
    # the group action is a representation: orthogonal, G(a) G(b) = G(a + b)
    ga, gb = model.group(0.3), model.group(-1.1)
    np.testing.assert_allclose(ga @ gb, model.group(0.3 - 1.1), atol=1e-14)
    np.testing.assert_allclose(ga @ ga.T, np.eye(model.nz), atol=1e-14)
    # translation of the whole loop (positions and position references) is an exact symmetry
    for c in range(3):
        tau = 0.7 * model.translations[c]
        np.testing.assert_allclose(model.f(z + tau), f + tau, rtol=0, atol=1e-9)
    # rotation about the vertical: equivariant up to the yaw-error term (weight 0.01 in the allocation)
    g = model.group(0.4)
    rel = np.abs(model.f(g @ z) - g @ f) / np.maximum(np.abs(f), 1e-3)
    assert np.max(rel) < 1e-4
    # the measured yaw advance per step is the spin about the vertical times Ts
    theta = model.yaw_advance(z, f)
    spin = np.linalg.norm(z[model.nxc + 3 : model.nxc + 6])
    np.testing.assert_allclose(abs(theta), spin * model.ts, rtol=1e-3)


def test_ad_jacobian_matches_finite_differences_of_the_step(paper_triple):
    """The AD Jacobian of the closed-loop step equals finite differences (oracle)."""
    model, z = paper_triple
    j, _ = model.jacobian(z)
    rng = np.random.default_rng(1)
    cols = rng.choice(model.nz, size=12, replace=False)
    for c in cols:
        h = 1e-6 * max(1.0, abs(z[c]))
        e = np.zeros(model.nz)
        e[c] = h
        fd = (model.f(z + e) - model.f(z - e)) / (2 * h)
        # central differences of a smooth piece: truncation ~h^2, round-off ~1e-16 |F| / h with |F| ~ 2e3
        np.testing.assert_allclose(fd, j[:, c], rtol=1e-5, atol=1e-6 * max(1.0, np.max(np.abs(j[:, c]))))


def test_stable_setting_agrees_with_simulation(minnie, tmp_path):
    """A stable setting: the predicted dominant multiplier is confirmed by simulation."""
    # physical gyro sign, motors 2, 3, 4 failed: the relaxed hover itself is stable (the Fig. 7 transition
    # tumbles with this sign, so the orbit is reached by continuing the paper-sign steady motion)
    res, _ = analyse(minnie, (2, 3, 4), "physical", settle=10.0)
    assert res.stable and res.spectral_radius < 0.95
    c = res.confirmation
    assert c["agrees"] and c["measured_modulus"] < 1
    # the dominant mode's growth per revolution in the nonlinear simulation matches the multiplier
    # (linearisation error of a 1e-5 perturbation and of the not exactly periodic orbit: ~1 %)
    np.testing.assert_allclose(c["measured_modulus"], c["predicted_modulus"], rtol=0.02)
    assert len(res.neutral) == 5
    np.testing.assert_allclose(np.abs(res.neutral), 1.0, atol=5e-3)
    np.testing.assert_allclose(res.steps_per_revolution, 2 * math.pi / (res.spin_rate * 0.0025), rtol=1e-3)
    res.to_npz(tmp_path / "floquet.npz")
    back = FloquetResult.from_npz(tmp_path / "floquet.npz")
    np.testing.assert_array_equal(back.multipliers, res.multipliers)
    assert back.stable and back.failed == (2, 3, 4) and back.confirmation["agrees"]


def test_unstable_setting_agrees_with_simulation(minnie, paper_triple):
    """An unstable setting: the predicted growth is confirmed by simulation."""
    # halving the lean gain k_n destabilises the paper-sign triple-failure relaxed hover
    _, z = paper_triple
    p = dataclasses.replace(ControllerParams(), k_n=100.0)
    res, _ = analyse(minnie, (2, 3, 4), "paper", params=p, z_start=z, settle=2.0)
    assert not res.stable and res.spectral_radius > 1.02
    c = res.confirmation
    assert c["agrees"] and c["measured_modulus"] > 1
    amp = np.asarray(c["modal_amplitude"])
    assert amp[-1] > amp[0]
    # the orbit is being left while it is analysed: agreement within 10 %
    np.testing.assert_allclose(c["measured_modulus"], c["predicted_modulus"], rtol=0.1)


@pytest.mark.parametrize(
    "sweep", ["foo=1:2:3", "k_n_scale=1:2:0", "k_n_scale=1:1:3", "k_n_scale=a:2:3", "k_n_scale=1:2", "k_n_scale"]
)
def test_cli_bad_sweep_exits_2_with_one_line(capsys, tmp_path, sweep):
    """Malformed --sweep values: exit 2 with one line."""
    out = tmp_path / "s.png"
    assert main(["stability", "--sweep", sweep, "--plot", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--sweep" in err
    assert not out.exists()


def test_cli_bad_failed_and_plot_name(capsys):
    """Bad --failed and a non-PNG --plot: exit 2 with one line."""
    assert main(["stability", "--failed", "1,2,3,4"]) == 2
    assert main(["stability", "--failed", "7"]) == 2
    assert main(["stability", "--plot", "x.txt"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 3
