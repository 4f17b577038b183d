"""Tests of analysis.spinup.reach: the beam search for the yaw rate reachable from rest."""

import numpy as np
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from analysis.spinup.reach import ReachableYaw, reachable_yaw


def _f(sub, x, u):
    return np.asarray(sub.f(x, u), float).ravel()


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
