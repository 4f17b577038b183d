"""Tests of analysis.spinup.family: the rates subsystem, the one-rotor steady-spin family, its fold, eigenvalues."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from analysis.spinup.family import (
    FAMILY_TOL,
    SpinFamily,
    rate_subsystem,
    steady_spin_family,
)
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.vehicle import load_vehicle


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


def test_hold_step_is_the_rk4_step(sub):
    x, u = np.array([1.0, -2.0, -10.0, 500.0]), 0.3
    # ceil(hold / dt) steps of hold / n; an integer ratio does not add a step (exact: the same expression)
    for hold, dt, n in ((0.1, 0.025, 4), (0.1, 0.03, 4), (0.04, 0.05, 1)):
        a = np.asarray(sub.hold_step(hold, dt)(x, u), float)
        b = np.asarray(sub.step(hold, n)(x, u), float)
        assert_allclose(a, b, rtol=0, atol=0)
