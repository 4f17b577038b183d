"""Tests of analysis.spinup_family: the one-rotor steady-spin family, its fold, eigenvalues, basins, beam search."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from analysis.spinup_family import (
    FAMILY_TOL,
    ReachableYaw,
    SpinBasins,
    SpinFamily,
    rate_subsystem,
    reachable_yaw,
    spin_basins,
    steady_spin_family,
)
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.vehicle import load_vehicle


@pytest.fixture(scope="module")
def fam():
    return steady_spin_family("minnie", (2, 3, 4), "physical", 1e-3)


@pytest.fixture(scope="module")
def sub():
    return rate_subsystem("minnie", (2, 3, 4), "physical", 1e-3)


def _f(sub, x, u):
    return np.asarray(sub.f(x, u), float).ravel()


def _fd_jacobian(sub, x, u, h=1e-4):
    """Central differences of the subsystem's right side (independent of CasADi's AD)."""
    jac = np.zeros((4, 4))
    for k in range(4):
        e = np.zeros(4)
        e[k] = h * max(1.0, abs(x[k]))
        jac[:, k] = (_f(sub, x + e, u) - _f(sub, x - e, u)) / (2 * e[k])
    return jac


def test_family_points_are_steady(fam, sub):
    # every stored point satisfies Omega_dot = 0 at its steady duty to the continuation's tolerance ...
    assert fam.residual.max() < FAMILY_TOL
    for x, d in zip(fam.x[::25], fam.duty[::25], strict=True):
        xd = _f(sub, x, d)
        assert np.abs(xd[:3]).max() < FAMILY_TOL
        # ... and w_dot = 0 at that duty (motor law, paper Eq. 7); w_dot ~ 1e5 rad/s^2 per unit duty
        assert abs(xd[3]) < 1e-8


def test_family_member_stays_put_scipy(fam, sub):
    # oracle: scipy's adaptive integrator from a stable member at its constant duty stays there for 2 s
    k = fam.target_index - 60
    x0, d = fam.x[k], fam.duty[k]
    sol = solve_ivp(lambda t, x: _f(sub, x, d), (0, 2.0), x0, rtol=1e-11, atol=1e-11, method="DOP853")
    # an exact steady state only drifts by integration error (rtol 1e-11 on |x| ~ 500)
    assert_allclose(sol.y[:, -1], x0, atol=1e-6)


def test_family_contains_relaxed_hover(fam):
    eq = solve_equilibrium(load_vehicle("minnie"), failed=(2, 3, 4), gyro_sign="physical", damping=1e-3)
    x = fam.x[fam.target_index]
    # both solve the same equations to ~1e-9 (rad/s^2; Jacobian entries ~1): rates agree to 1e-8 rad/s
    assert_allclose(x[:3], eq.omega_body, atol=1e-8)
    assert_allclose(x[3], eq.rotor_speed[0], rtol=1e-10)
    assert_allclose(fam.duty[fam.target_index], eq.duty[0], rtol=1e-10)
    assert fam.stable[fam.target_index]


def test_eigenvalues_match_finite_differences(fam, sub):
    for k in range(0, len(fam.x), 40):
        ev = np.linalg.eigvals(_fd_jacobian(sub, fam.x[k], fam.duty[k]))
        ev = ev[np.lexsort((-ev.imag, -ev.real))]
        # central differences with h ~ 1e-4 |x|: truncation ~ h^2 f''' and round-off ~ 1e-16 |f| / h; both
        # below 1e-5 1/s here, well under the eigenvalue scale (0.1 .. 40 1/s)
        assert np.all(np.abs(ev - fam.eig[k]) <= 1e-5 * (1 + np.abs(fam.eig[k]))), (k, ev, fam.eig[k])


def test_fold_matches_eigenvalue_scan(fam, sub):
    assert np.isfinite(fam.fold_duty)
    # the refined fold is on the family and dOmega_dot/dOmega is singular there
    assert np.abs(np.asarray(sub.residual(fam.fold), float)).max() < FAMILY_TOL
    # brute force: along the stored points, the determinant of the finite-difference 3x3 block (product of
    # its eigenvalues) changes sign exactly once between the two sides of the fold; interpolate in w
    on = fam.branch == 0
    dets = np.array(
        [np.linalg.det(_fd_jacobian(sub, x, d)[:3, :3]) for x, d in zip(fam.x[on], fam.duty[on], strict=True)]
    )
    idx = np.where(np.sign(dets[1:]) != np.sign(dets[:-1]))[0]
    assert idx.size == 1
    i = idx[0]
    s = dets[i] / (dets[i] - dets[i + 1])
    w_scan = fam.x[i, 3] + s * (fam.x[i + 1, 3] - fam.x[i, 3])
    # linear interpolation across a quadratic turning point: error below the local spacing in w
    spacing = abs(fam.x[i + 1, 3] - fam.x[i, 3]) + abs(fam.x[i, 3] - fam.x[i - 1, 3])
    assert abs(w_scan - fam.fold[3]) <= spacing
    # and no member of the sampled family has a lower rotor speed than the fold (a turning point in w)
    assert fam.x[on, 3].min() >= fam.fold[3] - 1e-9


def test_rest_branch_starts_at_rest(fam):
    # closed form: at w = 0 (no thrust, no drag) Omega = 0 is the steady state; the branch leaves from it
    rest = fam.x[fam.branch == 1]
    assert_allclose(rest[0], 0.0, atol=1e-12)
    assert np.all(np.diff(rest[:, 3]) > 0)


def test_stability_limit_and_branch(fam):
    lo, hi = fam.stable_branch()
    assert lo <= fam.target_index <= hi
    x, d = fam.stability_limit()
    # the stable branch ends at or above the fold's duty
    assert d >= fam.fold_duty - 1e-9
    with pytest.raises(InputError):
        fam.at_duty(0.5 * fam.fold_duty)


def test_other_rotor_and_round_trip(tmp_path):
    f = steady_spin_family("minnie", (1, 2, 3), "physical", 0.0019, max_points=120)
    assert f.residual.max() < FAMILY_TOL
    eq = solve_equilibrium(load_vehicle("minnie"), failed=(1, 2, 3), gyro_sign="physical", damping=0.0019)
    assert_allclose(f.x[f.target_index, :3], eq.omega_body, atol=1e-8)
    f.to_npz(tmp_path / "f.npz")
    g = SpinFamily.from_npz(tmp_path / "f.npz")
    assert_allclose(g.x, f.x, rtol=0, atol=0)
    assert_allclose(g.eig, f.eig, rtol=0, atol=0)
    assert g.target_index == f.target_index


def test_bad_input():
    with pytest.raises(InputError):
        rate_subsystem("minnie", (2, 3), "physical")
    with pytest.raises(InputError):
        rate_subsystem("minnie", (2, 3, 5), "physical")


def test_basins_member_converges_and_matches_scipy(fam, sub, tmp_path):
    b = spin_basins(fam, duties=(0.2,), r0=[-14.0], p0=[0.0], q0=[0.0], duration=6.0, jit=False)
    assert b.duty.tolist() == pytest.approx([0.2, fam.meta["target_duty"]])
    # invariant: the member's own rates (rotor at its speed) converge
    m = b.target[0]
    b2 = spin_basins(fam, duties=(0.2,), r0=[m[2]], p0=[m[0]], q0=[m[1]], duration=1.0, jit=False)
    assert b2.converged[0].all() and b2.distance[0].max() < 1e-6
    # oracle: the RK4 run (2 ms steps) against scipy's DOP853 from the same initial state
    x0 = np.array([0.0, 0.0, -14.0, m[3]])
    sol = solve_ivp(lambda t, x: _f(sub, x, 0.2), (0, 6.0), x0, rtol=1e-10, atol=1e-10, method="DOP853")
    d_scipy = np.linalg.norm(sol.y[:3, -1] - m[:3])
    # RK4 global error at 2 ms on rates ~10-30 rad/s is ~1e-6 rad/s
    assert_allclose(b.distance[0, 0, 0, 0], d_scipy, atol=1e-4)
    b.to_npz(tmp_path / "b.npz")
    c = SpinBasins.from_npz(tmp_path / "b.npz")
    assert (c.converged == b.converged).all()
    assert_allclose(c.distance, b.distance, rtol=0, atol=0)


def test_reachable_first_step_is_brute_force(sub, tmp_path):
    r = reachable_yaw(
        "minnie", (2, 3, 4), "physical", 1e-3, horizon=0.08, hold=0.04, levels=4, width=20, dt=5e-4, jit=False
    )
    w0 = r.meta["w0"]
    # first step: the beam holds every duty level; the most negative r is the best over the 4 levels
    best = np.inf
    for u in np.linspace(0, 1, 4):
        s = solve_ivp(lambda t, x, u=u: _f(sub, x, u), (0, 0.04), [0, 0, 0, w0], rtol=1e-11, atol=1e-11)
        best = min(best, s.y[2, -1])
    # RK4 at 0.5 ms against an adaptive reference: the duty step excites the motor pole (~ -40 1/s) and the
    # rotor's reaction torque (w_dot up to 1.5e5 rad/s^2); at 2 ms the error is 4e-7 rad/s, at 0.5 ms
    # (h^4) about 2e-9 rad/s
    assert_allclose(r.r_min[0], best, atol=1e-8)
    assert_allclose(r.best_state[:, 2], r.r_min, rtol=0, atol=0)
    assert (np.abs(r.best_state_bounded[:, :2]) <= r.meta["pq_bound"]).all()
    r.to_npz(tmp_path / "r.npz")
    q = ReachableYaw.from_npz(tmp_path / "r.npz")
    assert_allclose(q.r_min, r.r_min, rtol=0, atol=0)


@pytest.mark.parametrize(
    "argv",
    [
        ["spinup-evidence", "--failed", "2,3"],
        ["spinup-evidence", "--failed", "2,3,9"],
        ["spinup-evidence", "--damping", "-1"],
        ["spinup-evidence", "--gyro-sign", "other"],
    ],
)
def test_cli_bad_input_exit_2_one_line(capsys, argv, tmp_path):
    from relaxhover.cli import main

    with pytest.raises(SystemExit) as exc_info:
        raise SystemExit(main([*argv, "--out", str(tmp_path / "ev")]))
    assert exc_info.value.code == 2
    _, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "error" in err
    assert not (tmp_path / "ev").exists()  # nothing written before the input is checked


def test_cli_out_is_a_file(capsys, tmp_path):
    from relaxhover.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    assert main(["spinup-evidence", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_quick_writes_everything(capsys, tmp_path):
    from relaxhover.cli import main

    out = tmp_path / "ev"
    assert main(["spinup-evidence", "--quick", "--damping", "1e-3", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    for stem in ("spin_family", "spin_basins", "reachable_yaw"):
        assert {f"{stem}.npz", f"{stem}.meta.json", f"{stem}.png"} <= names
    assert {"summary.md", "summary.json"} <= names
    assert not [n for n in names if n.startswith(".spinup-")]  # the temporary folder is gone
    fam = SpinFamily.from_npz(out / "spin_family.npz")
    assert fam.residual.max() < FAMILY_TOL
