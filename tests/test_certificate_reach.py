"""Tests of analysis.certificate.reach: the reduced model against the plant, and the HJ backward-reachable set.

The HJ tests need jax and hj_reachability (the ``reach`` extra); without them they fail with the InputError that
names the extra: they are not skipped.
"""

import dataclasses
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from analysis.certificate.reach import ReachResult, backward_reachable_set, plot_reach, reduced_model
from analysis.certificate.system import StartState, rate_system, start_state
from relaxhover.errors import InputError

TINY = dict(grid=20, accuracy="low")


@pytest.fixture(scope="module")
def phys():
    return rate_system("minnie", (2, 3, 4), "physical", 0.0019, "brake")


def _random_states(system, n, rng):
    x = np.zeros((n, system.n))
    x[:, :3] = rng.uniform(-300, 300, (n, 3))
    x[:, 3:] = rng.uniform(0, 3000, (n, system.n - 3))
    return x


def _momentum_rate(system, model, x, u):
    """d/dt (I Omega + sum s_i J_i w_i e_z) from the full polynomial system (RateSystem.rhs)."""
    xd = system.rhs(x, u)
    ld = xd[:, :3] @ model.inertia.T
    ld[:, 2] += xd[:, 3:] @ (model.spin * model.inertia_rotor)
    return ld


@pytest.mark.parametrize("mode", ["brake", "coast", "prop-loss"])
@pytest.mark.parametrize("sign", ["physical", "paper"])
def test_reduced_field_is_the_momentum_rate_of_the_full_system(mode, sign):
    system = rate_system("minnie", (2, 3, 4), sign, 0.0019, mode)
    model = reduced_model(system, start_state(system))
    rng = np.random.default_rng(3)
    x = _random_states(system, 40, rng)
    ld = _momentum_rate(system, model, x, rng.uniform(0, 1, 40))  # no duty dependence: any u
    ld2 = _momentum_rate(system, model, x, rng.uniform(0, 1, 40))
    assert np.allclose(ld, ld2, rtol=1e-12, atol=1e-12 * np.abs(ld).max())
    # the reduced field takes the failed rotors' speeds from time; put the random ones in via w0 at t = 0
    j = model.working
    w0 = np.where(np.arange(len(model.w0)) == j, 0.0, 1.0)
    for xi, ldi in zip(x, ld, strict=True):
        m = dataclasses.replace(model, w0=w0 * xi[3:])
        z = m.coords(xi)
        got = m.field(z, xi[3 + j], t=0.0) * m.diag
        assert np.allclose(got, ldi, rtol=1e-10, atol=1e-10 * np.abs(ldi).max())


def test_yaw_momentum_rate_closed_form(phys):
    """dH/dt = -sum s_i d_i w_i^2 - Gamma_z r + (I_xx - I_yy) p q + I_xz q r - I_yz p r - I_xy (p^2 - q^2)."""
    model = reduced_model(phys, start_state(phys))
    rng = np.random.default_rng(5)
    x = _random_states(phys, 50, rng)
    p, q, r = x[:, 0], x[:, 1], x[:, 2]
    ii, w = model.inertia, x[:, 3:]
    closed = (
        -(w**2) @ (model.spin * model.drag)
        - model.gamma[2] * r
        + (ii[0, 0] - ii[1, 1]) * p * q
        + ii[0, 2] * q * r
        - ii[1, 2] * p * r
        - ii[0, 1] * (p**2 - q**2)
    )
    full = _momentum_rate(phys, model, x, rng.uniform(0, 1, 50))[:, 2]
    assert np.allclose(full, closed, rtol=1e-10, atol=1e-12)


def test_field_is_quadratic_in_w_and_speed_is_its_max(phys):
    model = reduced_model(phys, start_state(phys))
    rng = np.random.default_rng(7)
    z = rng.uniform(-200, 200, (30, 3))
    ws = np.linspace(0, model.w_max, 201)
    c0, c1, c2 = model.coefficients(z, 0.02)
    for w in (0.0, 0.3 * model.w_max, model.w_max):
        v = w / model.w_max
        assert np.allclose(model.field(z, w, 0.02), np.stack([c0[k] + c1[k] * v + c2[k] * v * v for k in range(3)], -1))
    f = np.stack([model.field(z, w, 0.02) for w in ws])  # (201, 30, 3)
    sp = np.stack(model.speed(z, 0.02), -1)
    assert np.all(sp >= np.abs(f).max(0) - 1e-9 * sp)
    assert np.allclose(sp, np.abs(f).max(0), rtol=1e-3)


def test_target_distance_is_the_projection_of_the_ball(phys):
    model = reduced_model(phys, start_state(phys))
    assert model.target_distance(model.coords(phys.target_center), 10.0) == pytest.approx(-model.radius, abs=1e-9)
    rng = np.random.default_rng(11)
    z = model.coords(phys.target_center) + rng.uniform(-15, 15, (40, 3))
    inv = np.linalg.inv(model.inertia)
    brute = np.full(40, np.inf)
    for w in np.linspace(0, model.w_max, 20001):
        lv = z * model.diag
        lv[:, 2] -= model.spin[0] * model.inertia_rotor[0] * w
        e = np.c_[(lv @ inv.T - model.omega_star) / model.scale_rates, np.full(40, (w - model.w_star) / model.scale_w)]
        brute = np.minimum(brute, np.linalg.norm(e, axis=1))
    assert np.allclose(model.target_distance(z, 10.0) + model.radius, brute, atol=1e-6)


@pytest.mark.parametrize("mode", ["brake", "coast", "prop-loss"])
def test_failed_rotor_spin_down_closed_form(mode):
    system = rate_system("minnie", (2, 3, 4), "physical", 0.0019, mode)
    start = start_state(system)
    model = reduced_model(system, start)
    sol = solve_ivp(lambda t, x: system.rhs(x, 0.0)[0], (0, 0.3), start.x, rtol=1e-10, atol=1e-8, t_eval=[0.05, 0.3])
    for k, t in enumerate(sol.t):
        got = np.array(model.failed_speeds(t))
        assert np.allclose(got[1:], sol.y[4:, k], rtol=1e-6, atol=1e-6)


def test_missing_jax_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "hj_reachability", None)
    with pytest.raises(InputError, match=r"relaxhover\[reach\]"):
        backward_reachable_set(horizon=0.1, **TINY)


@pytest.fixture(scope="module")
def tiny_hover(phys):
    return backward_reachable_set(system=phys, horizon=0.05, **TINY)


def _near_target(phys, offset, horizon):
    """A run on a box of +-40 rad/s around the target (spacing 4 rad/s: the 10 rad/s target is resolved)."""
    x = phys.target_center.copy()
    x[:3] += offset
    start = StartState(x, "near the target")
    zc = reduced_model(phys, start).coords(phys.target_center)
    box = [(c - 40.0, c + 40.0) for c in zc]
    return backward_reachable_set(system=phys, start=start, horizon=horizon, box=box, **TINY)


def test_target_itself_is_inside(phys):
    res = _near_target(phys, (0.0, 0.0, 0.0), 0.02)
    assert not res.outside and res.value_at_start < 0
    assert "no evidence" in res.verdict and "coarser" not in res.verdict


def test_brs_grows_with_the_horizon(phys):
    short, longer = (_near_target(phys, (0.0, 0.0, 25.0), t) for t in (0.02, 0.08))
    short_in = short.values <= -1e-3
    assert short_in.any()
    assert np.all(longer.values[short_in] <= 0.0)
    assert (longer.values <= 0).sum() > (short.values <= 0).sum()
    assert longer.value_at_start <= short.value_at_start + 1e-6


def test_result_round_trip_and_plot(tmp_path, tiny_hover):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert tiny_hover.outside and tiny_hover.verdict.startswith("numerical evidence")
    assert "coarser than the target" in tiny_hover.verdict
    assert np.allclose(tiny_hover.start, 0.0, atol=1e-9)
    path = tmp_path / "brs.npz"
    tiny_hover.to_npz(path)
    back = ReachResult.from_npz(path)
    assert back.verdict == tiny_hover.verdict and back.meta == tiny_hover.meta
    assert back.shape == tiny_hover.shape and np.allclose(back.values, tiny_hover.values, atol=1e-6)
    fig, ax = plt.subplots()
    for plane in ("pq", "qr", "pr"):
        plot_reach(back, ax=ax, plane=plane, through="target")
    plt.close(fig)
    with pytest.raises(InputError):
        plot_reach(back, ax=ax, plane="pp")


@pytest.mark.slow
@pytest.mark.parametrize(
    "sign,start",
    [("paper", None), ("physical", {"from_failed": (2, 4)})],
    ids=["paper-from-hover", "physical-from-2-4-hover"],
)
def test_known_recoveries_are_not_claimed_outside(sign, start):
    # the over-approximation (the evidence) on a coarse grid; the under-approximation ("avoid") needs the target
    # resolved (grid 60 and finer: research/reach/results.jsonl) and takes minutes
    res = backward_reachable_set(gyro_sign=sign, damping=0.0019, start=start, horizon=2.0, grid=40)
    assert not res.outside, res.verdict
    assert res.verdict.startswith("no evidence")
