"""WLS control allocation (QCAT wls_alloc semantics): SX solver vs NumPy reference vs scipy lsq_linear."""

import functools
import shutil

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from relaxhover import load_vehicle
from relaxhover.control import ControllerParams, control_effectiveness, wls_alloc_numpy, wls_function
from relaxhover.control.allocation import stack_problem

K, M = 4, 4
CAP = 30  # generous cap for the tests; every problem below must report convergence
P = ControllerParams()


def _g1_like(rng):
    """Random effectiveness matrices shaped like minnie's G1 (rows ~600, ~600, ~40, ~16 per duty)."""
    eff = control_effectiveness(load_vehicle("minnie"))
    base = eff.ny_du_red + eff.ny_du_dt / P.ts
    return base * rng.uniform(0.3, 3.0, size=(1, M)) * rng.uniform(0.8, 1.2, size=(K, M))


def _random_problem(rng, pinned=None):
    x_ref = rng.uniform(0.1, 1.0, M)
    umin, umax = P.u_min - x_ref, P.u_max - x_ref
    if pinned is not None:  # equal bounds pin a variable (a rotor that cannot move)
        umin[pinned] = umax[pinned] = rng.uniform(umin[pinned], umax[pinned])
    v = rng.normal(size=K) * np.array([300.0, 300.0, 60.0, 15.0]) * rng.choice([0.1, 1.0, 5.0])
    wv = np.array(P.w_v)
    wv[3] += rng.uniform(0, 300)
    return dict(B=_g1_like(rng), v=v, umin=umin, umax=umax, Wv=wv, Wu=np.ones(M), ud=P.u_d - x_ref,
                gamma=P.gamma * rng.choice([1.0, 1e-5, 1e3]))


def _lsq_oracle(pr):
    """scipy lsq_linear (BVLS) on the stacked problem; pinned variables are substituted (lb < ub needed)."""
    A, b = stack_problem(pr["B"], pr["v"], pr["Wv"], pr["Wu"], pr["ud"], pr["gamma"])
    pin = pr["umin"] == pr["umax"]
    u = np.where(pin, pr["umin"], 0.0)
    b_red = b - A[:, pin] @ u[pin]
    res = lsq_linear(A[:, ~pin], b_red, bounds=(pr["umin"][~pin], pr["umax"][~pin]), method="bvls",
                     tol=1e-14, lsmr_tol=None)
    assert res.status > 0
    u[~pin] = res.x
    return u, A, b


_JIT = {"jit": True, "compiler": "shell", "jit_cleanup": True, "jit_options": {"flags": ["-O1"], "verbose": False}}


@functools.cache
def _wls(cap, jit):
    return wls_function(K, M, cap, opts=_JIT if jit else None)


def _sx_batch(problems, cap=CAP, jit=False):
    f = _wls(cap, jit)
    n = len(problems)
    fm = f.map(n)
    args = [np.hstack([pr["B"] for pr in problems])] + [
        np.column_stack([np.atleast_1d(pr[key]) for pr in problems])
        for key in ("v", "umin", "umax", "Wv", "Wu", "ud", "gamma")
    ]
    u, it, conv = fm(*args)
    return np.array(u).T, np.array(it).ravel(), np.array(conv).ravel()


def _cost(A, b, u):
    return float(np.sum((A @ u - b) ** 2))


@pytest.fixture(scope="module")
def problems():
    rng = np.random.default_rng(20220614)
    free = [_random_problem(rng) for _ in range(300)]
    pinned = [_random_problem(rng, pinned=int(rng.integers(M))) for _ in range(100)]
    return free + pinned


def test_numpy_reference_matches_lsq_linear(problems):
    sat = 0
    for pr in problems:
        u_ref, A, b = _lsq_oracle(pr)
        u, W, it, conv = wls_alloc_numpy(**pr)
        assert conv and it <= CAP
        sat += int(np.any(W != 0))
        # unique minimiser (A has full column rank through the W_u rows). cond(A) <= 1.7e3 on this set,
        # so two backward-stable solvers agree to ~cond * eps * |u| ~ 4e-13 (|u| <= 1); 1e-11 leaves
        # room for the BVLS termination tolerance (measured worst case 6e-14).
        assert np.linalg.cond(A) < 1e4
        np.testing.assert_allclose(u, u_ref, atol=1e-11)
        # and the cost is never worse than the oracle's beyond rounding of the O(1e10) cost terms
        assert _cost(A, b, u) <= _cost(A, b, u_ref) * (1 + 1e-12) + 1e-12
        assert np.all(u >= pr["umin"]) and np.all(u <= pr["umax"])
    assert sat > 150  # the set really exercises the active-set logic (most problems saturate)


def test_sx_solver_matches_numpy_reference_and_oracle(problems):
    u_sx, it_sx, conv_sx = _sx_batch(problems)
    for k, pr in enumerate(problems):
        u_np, _, it_np, conv_np = wls_alloc_numpy(**pr)
        assert conv_sx[k] == 1.0 and conv_np
        # same iterates (same working-set sequence), different but exact LS solvers: Householder on
        # the masked matrix vs SVD (lstsq) on the free columns -> agreement to rounding
        assert it_sx[k] == it_np
        np.testing.assert_allclose(u_sx[k], u_np, atol=1e-11)
        u_ref, _, _ = _lsq_oracle(pr)
        np.testing.assert_allclose(u_sx[k], u_ref, atol=1e-11)  # see test above for the tolerance
    pinned = [k for k, pr in enumerate(problems) if np.any(pr["umin"] == pr["umax"])]
    for k in pinned:
        pin = problems[k]["umin"] == problems[k]["umax"]
        assert np.array_equal(u_sx[k][pin], problems[k]["umin"][pin])  # pinned rotor exactly at its bound


def test_failed_rotor_saturated_at_upper_bound():
    """A failed rotor's model state runs to 1 (x_ref = 1 -> Delta u_max = 0) while it still gets demand."""
    eff = control_effectiveness(load_vehicle("minnie"))
    x_ref = np.array([0.45, 1.0, 0.42, 1.0])
    B = eff.ny_du_red * (x_ref / eff.u_trim) + eff.ny_du_dt / P.ts
    pr = dict(B=B, v=np.array([150.0, -80.0, -30.0, -5.0]), umin=P.u_min - x_ref, umax=P.u_max - x_ref,
              Wv=np.array([10, 10, 0.01, 301.0]), Wu=np.ones(4), ud=P.u_d - x_ref, gamma=1000.0)
    u_ref, _, _ = _lsq_oracle(pr)
    u_np, W, it, conv = wls_alloc_numpy(**pr)
    u_sx, it_sx, conv_sx = _sx_batch([pr])
    assert conv and conv_sx[0] == 1.0 and it_sx[0] == it
    np.testing.assert_allclose(u_np, u_ref, atol=1e-11)  # tolerance: see test_numpy_reference_...
    np.testing.assert_allclose(u_sx[0], u_np, atol=1e-11)
    assert np.any(W != 0)


def test_unconstrained_solution_one_iteration():
    """Interior optimum: one iteration, equal to the normal-equation solution (AtA)^-1 At b."""
    rng = np.random.default_rng(1)
    pr = _random_problem(rng)
    pr["v"] = np.zeros(K)
    pr["umin"], pr["umax"] = -np.ones(M) * 5, np.ones(M) * 5
    A, b = stack_problem(pr["B"], pr["v"], pr["Wv"], pr["Wu"], pr["ud"], pr["gamma"])
    u_ls = np.linalg.solve(A.T @ A, A.T @ b)
    u_sx, it_sx, conv_sx = _sx_batch([pr])
    assert it_sx[0] == 1 and conv_sx[0] == 1
    np.testing.assert_allclose(u_sx[0], u_ls, atol=1e-11)  # normal equations, cond(A)^2 ~ 1e6 * eps


def test_cap_reached_reports_not_converged(problems):
    """With a cap below the needed count the SX solver returns QCAT's iterate after i_max iterations."""
    hard = [pr for pr in problems if wls_alloc_numpy(**pr)[2] >= 4][:20]
    assert hard
    u_sx, it_sx, conv_sx = _sx_batch(hard, cap=2)
    for k, pr in enumerate(hard):
        u_np, _, it_np, conv_np = wls_alloc_numpy(**pr, imax=2)
        assert not conv_np and conv_sx[k] == 0.0 and it_sx[k] == 2 == it_np
        np.testing.assert_allclose(u_sx[k], u_np, atol=1e-11)
        assert np.all(u_sx[k] >= pr["umin"] - 1e-15) and np.all(u_sx[k] <= pr["umax"] + 1e-15)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler for CasADi jit")
def test_jit_equals_vm(problems):
    sub = problems[::8]
    u_vm, it_vm, c_vm = _sx_batch(sub, cap=P.wls_iterations_for(M))
    u_jit, it_jit, c_jit = _sx_batch(sub, cap=P.wls_iterations_for(M), jit=True)
    # same arithmetic compiled at -O1 (no fast-math): identical up to a few ulp of the O(1) duties
    np.testing.assert_allclose(u_jit, u_vm, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(it_jit, it_vm)
    np.testing.assert_array_equal(c_jit, c_vm)


def _scenario_allocations(gyro_sign, failures, duration, damping=0.0019):
    """Closed loop (controller + Heun plant at 1200 Hz, one mapaccum call); per-step WLS data."""
    import casadi as ca

    from relaxhover import Plant, hover_trim
    from relaxhover.control import PassiveController
    from relaxhover.control.effectiveness import g1_g2

    veh = load_vehicle("minnie").with_damping(damping)
    c = PassiveController(veh)
    plant = Plant(veh, gyro_sign=gyro_sign)
    heun = plant.heun(c.Ts, 3)
    xc = ca.SX.sym("xc", c.nxc)
    xp = ca.SX.sym("xp", plant.nx)
    mask = ca.SX.sym("mask", 4)
    u, xcn, d = c.step(xc, xp, ca.DM.zeros(4))
    f = ca.Function("cl", [ca.vertcat(xc, xp), mask], [ca.vertcat(xcn, heun(xp, u * mask)), ca.vertcat(d, xc)])
    n = int(round(duration / c.Ts))
    t = np.arange(n) * c.Ts
    masks = np.ones((4, n))
    for motor, t_fail in failures:
        masks[motor - 1, t >= t_fail] = 0.0
    trim = hover_trim(veh)
    _, y = f.mapaccum("F", n)(np.concatenate([c.initial_state(trim.state, trim.duty), trim.state]), masks)
    y = np.array(y)
    nd = len(c.diag_names)
    diag, xcs = y[:nd], y[nd:]
    p, names = c.params, c.diag_names
    g1 = ca.Function("g1", [xc], [g1_g2(c.effectiveness, xc[c.layout["x_ref"]], p.ts, p.u_min)[0]])
    out = []
    for k in range(n):
        x_ref = xcs[c.layout["x_ref"], k]
        wv = np.array(p.w_v)
        wv[3] += diag[names.index("delta_w_z"), k]
        v = np.array([diag[names.index(f"dnu_tot_{i}"), k] for i in (1, 2, 3, 4)])
        out.append(dict(
            problem=dict(B=np.array(g1(xcs[:, k])), v=v, umin=p.u_min - x_ref, umax=p.u_max - x_ref, Wv=wv,
                         Wu=np.ones(4), ud=p.u_d - x_ref, gamma=diag[names.index("gamma"), k]),
            du=np.array([diag[names.index(f"du_{i}"), k] for i in (1, 2, 3, 4)]),
            iterations=diag[names.index("wls_iterations"), k],
            converged=diag[names.index("wls_converged"), k],
        ))
    return out, c.wls_max_iter


@pytest.mark.parametrize(
    ("gyro_sign", "failures"),
    [("paper", ((2, 0.5), (4, 0.5), (3, 1.5))), ("physical", ((2, 0.5), (3, 0.5), (4, 0.5)))],
    ids=["fig7-paper", "triple-simultaneous-physical"],
)
def test_allocations_along_reference_scenarios(gyro_sign, failures):
    """Every allocation met along a closed-loop run: the capped SX solve equals QCAT with i_max = 100."""
    steps, cap = _scenario_allocations(gyro_sign, failures, 3.0)
    worst = 0
    for s in steps:
        u_np, _, it_np, conv_np = wls_alloc_numpy(**s["problem"], imax=100)
        assert conv_np and s["converged"] == 1.0 and s["iterations"] == it_np <= cap
        np.testing.assert_allclose(s["du"], u_np, atol=1e-11)  # same iterates, exact LS: rounding only
        worst = max(worst, it_np)
    assert worst >= 5  # the runs do exercise the active set (saturated failed rotors, spinning)
