"""Tests of analysis.spinup.basins: basins of the stable one-rotor steady spins under their constant duty."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from analysis.spinup.basins import SpinBasins, spin_basins


def _f(sub, x, u):
    return np.asarray(sub.f(x, u), float).ravel()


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
