"""WLS control allocation (QCAT wls_alloc semantics): SX solver (unrolled / early exit, cold / warm start)
vs NumPy reference vs scipy lsq_linear vs brute-force enumeration of the active sets."""

import functools
import itertools
import shutil

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from relaxhover import InputError, load_vehicle
from relaxhover.control import ControllerParams, control_effectiveness, wls_alloc_numpy, wls_function
from relaxhover.control.allocation import stack_problem, warm_start_point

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
    return dict(
        B=_g1_like(rng),
        v=v,
        umin=umin,
        umax=umax,
        Wv=wv,
        Wu=np.ones(M),
        ud=P.u_d - x_ref,
        gamma=P.gamma * rng.choice([1.0, 1e-5, 1e3]),
    )


def _lsq_oracle(pr):
    """scipy lsq_linear (BVLS) on the stacked problem; pinned variables are substituted (lb < ub needed)."""
    A, b = stack_problem(pr["B"], pr["v"], pr["Wv"], pr["Wu"], pr["ud"], pr["gamma"])
    pin = pr["umin"] == pr["umax"]
    u = np.where(pin, pr["umin"], 0.0)
    b_red = b - A[:, pin] @ u[pin]
    res = lsq_linear(
        A[:, ~pin], b_red, bounds=(pr["umin"][~pin], pr["umax"][~pin]), method="bvls", tol=1e-14, lsmr_tol=None
    )
    assert res.status > 0
    u[~pin] = res.x
    return u, A, b


_JIT = {"jit": True, "compiler": "shell", "jit_cleanup": True, "jit_options": {"flags": ["-O1"], "verbose": False}}


@functools.cache
def _wls(cap, jit, early_exit=False, warm_start=False):
    return wls_function(K, M, cap, opts=_JIT if jit else None, early_exit=early_exit, warm_start=warm_start)


KEYS = ("v", "umin", "umax", "Wv", "Wu", "ud", "gamma")


def _sx_batch(problems, cap=CAP, jit=False, early_exit=False, W0=None):
    """SX solves of many problems in one mapped call; with ``W0`` (n, M) warm-started (also returns W)."""
    f = _wls(cap, jit, early_exit, W0 is not None)
    n = len(problems)
    fm = f.map(n)
    args = [np.hstack([pr["B"] for pr in problems])] + [
        np.column_stack([np.atleast_1d(pr[key]) for pr in problems]) for key in KEYS
    ]
    if W0 is not None:
        args.append(np.asarray(W0, dtype=float).T)
    out = [np.array(o) for o in fm(*args)]
    u, it, conv = out[0].T, out[1].ravel(), out[2].ravel()
    return (u, it, conv) if W0 is None else (u, it, conv, out[3].T)


def _brute_force(pr):
    """Enumerate all 3^M working sets: fixed variables at their bounds, free ones by least squares.

    The convex optimum is the least-squares point of its own active set, and it is feasible; every other
    feasible candidate costs at least as much. So the optimum is the cheapest feasible candidate.
    """
    A, b = stack_problem(pr["B"], pr["v"], pr["Wv"], pr["Wu"], pr["ud"], pr["gamma"])
    lo, hi = pr["umin"], pr["umax"]
    best, best_cost = None, np.inf
    for ws in itertools.product((-1, 0, 1), repeat=M):
        ws = np.array(ws)
        free = ws == 0
        u = np.where(ws < 0, lo, hi)
        if np.any(free):
            u[free] = np.linalg.lstsq(A[:, free], b - A[:, ~free] @ u[~free], rcond=None)[0]
        scale = np.maximum(1.0, hi - lo)
        if np.any(u < lo - 1e-12 * scale) or np.any(u > hi + 1e-12 * scale):
            continue
        cost = _cost(A, b, u)
        if cost < best_cost:
            best, best_cost = u, cost
    return best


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


@pytest.mark.parametrize("early_exit", [False, True], ids=["unrolled", "early-exit"])
def test_sx_solver_matches_numpy_reference_and_oracle(problems, early_exit):
    u_sx, it_sx, conv_sx = _sx_batch(problems, early_exit=early_exit)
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
    pr = dict(
        B=B,
        v=np.array([150.0, -80.0, -30.0, -5.0]),
        umin=P.u_min - x_ref,
        umax=P.u_max - x_ref,
        Wv=np.array([10, 10, 0.01, 301.0]),
        Wu=np.ones(4),
        ud=P.u_d - x_ref,
        gamma=1000.0,
    )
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


@pytest.mark.parametrize("early_exit", [False, True], ids=["unrolled", "early-exit"])
def test_cap_reached_reports_not_converged(problems, early_exit):
    """With a cap below the needed count the SX solver returns QCAT's iterate after i_max iterations."""
    hard = [pr for pr in problems if wls_alloc_numpy(**pr)[2] >= 4][:20]
    assert hard
    u_sx, it_sx, conv_sx = _sx_batch(hard, cap=2, early_exit=early_exit)
    for k, pr in enumerate(hard):
        u_np, _, it_np, conv_np = wls_alloc_numpy(**pr, imax=2)
        assert not conv_np and conv_sx[k] == 0.0 and it_sx[k] == 2 == it_np
        np.testing.assert_allclose(u_sx[k], u_np, atol=1e-11)
        assert np.all(u_sx[k] >= pr["umin"] - 1e-15) and np.all(u_sx[k] <= pr["umax"] + 1e-15)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler for CasADi jit")
@pytest.mark.parametrize("early_exit", [False, True], ids=["unrolled", "early-exit"])
def test_jit_equals_vm(problems, early_exit):
    sub = problems[::8]
    u_vm, it_vm, c_vm = _sx_batch(sub, cap=P.wls_iterations_for(M), early_exit=early_exit)
    u_jit, it_jit, c_jit = _sx_batch(sub, cap=P.wls_iterations_for(M), jit=True, early_exit=early_exit)
    # same arithmetic compiled at -O1 (no fast-math): identical up to a few ulp of the O(1) duties
    np.testing.assert_allclose(u_jit, u_vm, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(it_jit, it_vm)
    np.testing.assert_array_equal(c_jit, c_vm)


@pytest.mark.parametrize("cap", [1, 2, 5, 16])
def test_early_exit_equals_unrolled_bit_for_bit(problems, cap):
    """Early exit skips the iterations after convergence instead of carrying the result through them: the
    same operations in the same order, so every output is identical (also when the cap is reached)."""
    unrolled = _sx_batch(problems, cap=cap)
    early = _sx_batch(problems, cap=cap, early_exit=True)
    for a, b in zip(unrolled, early, strict=True):
        np.testing.assert_array_equal(b, a)
    assert _wls(16, False, True).n_instructions() < _wls(16, False, False).n_instructions() / 10


@pytest.mark.parametrize("early_exit", [False, True], ids=["unrolled", "early-exit"])
def test_warm_start_matches_reference_and_oracles(problems, early_exit):
    """Started from any working set, the solver follows the NumPy reference started there and converges to
    the unique optimum (scipy BVLS and brute-force enumeration of the 3^4 active sets)."""
    rng = np.random.default_rng(7)
    W0 = rng.integers(-1, 2, size=(len(problems), M)).astype(float)
    u_sx, it_sx, conv_sx, W_sx = _sx_batch(problems, early_exit=early_exit, W0=W0)
    for k, pr in enumerate(problems):
        u0, w0 = warm_start_point(pr["umin"], pr["umax"], W0[k])
        u_np, W_np, it_np, conv_np = wls_alloc_numpy(**pr, u=u0, W=w0)
        assert conv_np and conv_sx[k] == 1.0 and it_sx[k] == it_np
        np.testing.assert_array_equal(W_sx[k] != 0, W_np != 0)  # same final working set
        np.testing.assert_allclose(u_sx[k], u_np, atol=1e-11)  # same iterates, exact LS: rounding only
        u_ref, _, _ = _lsq_oracle(pr)
        np.testing.assert_allclose(u_sx[k], u_ref, atol=1e-11)  # tolerance: see test_numpy_reference_...
    # the brute-force oracle (independent of both active-set codes) on a subset; its feasibility slack
    # 1e-12 and lstsq rounding keep it within 1e-11 of the optimum
    for k in range(0, len(problems), 10):
        np.testing.assert_allclose(u_sx[k], _brute_force(problems[k]), atol=1e-11)
    # a warm start from the optimal working set confirms it in one iteration
    u1, it1, conv1, _ = _sx_batch(problems, early_exit=early_exit, W0=W_sx)
    assert np.all(it1 == 1) and np.all(conv1 == 1)
    np.testing.assert_allclose(u1, u_sx, atol=1e-11)


def test_brute_force_oracle_agrees_with_cold_start(problems):
    u_sx, _, _ = _sx_batch(problems[::5], early_exit=True)
    for k, pr in enumerate(problems[::5]):
        np.testing.assert_allclose(u_sx[k], _brute_force(pr), atol=1e-11)  # see the warm-start test


def test_solver_flags_are_validated():
    for name in ("wls_warm_start", "wls_early_exit"):
        with pytest.raises(InputError, match=name):
            ControllerParams(**{name: 1})


def _scenario_allocations(gyro_sign, failures, duration, damping=0.0019, params=None):
    """Closed loop (controller + Heun plant at 1200 Hz, one mapaccum call); per-step WLS data."""
    import casadi as ca

    from relaxhover import Plant, hover_trim
    from relaxhover.control import PassiveController
    from relaxhover.control.effectiveness import g1_g2

    veh = load_vehicle("minnie").with_damping(damping)
    c = PassiveController(veh, params)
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
        out.append(
            dict(
                problem=dict(
                    B=np.array(g1(xcs[:, k])),
                    v=v,
                    umin=p.u_min - x_ref,
                    umax=p.u_max - x_ref,
                    Wv=wv,
                    Wu=np.ones(4),
                    ud=p.u_d - x_ref,
                    gamma=diag[names.index("gamma"), k],
                ),
                du=np.array([diag[names.index(f"du_{i}"), k] for i in (1, 2, 3, 4)]),
                iterations=diag[names.index("wls_iterations"), k],
                converged=diag[names.index("wls_converged"), k],
                W0=xcs[c.layout["wls_w"], k] if "wls_w" in c.layout else None,
            )
        )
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


SCENARIOS = pytest.mark.parametrize(
    ("gyro_sign", "failures"),
    [("paper", ((2, 0.5), (4, 0.5), (3, 1.5))), ("physical", ((2, 0.5), (3, 0.5), (4, 0.5)))],
    ids=["fig7-paper", "triple-simultaneous-physical"],
)


@SCENARIOS
def test_early_exit_closed_loop_equals_unrolled(gyro_sign, failures):
    """The default (early exit) and the fully unrolled allocation give the same closed loop, bit for bit."""
    early, _ = _scenario_allocations(gyro_sign, failures, 2.0)
    unrolled, _ = _scenario_allocations(gyro_sign, failures, 2.0, params=ControllerParams(wls_early_exit=False))
    for a, b in zip(early, unrolled, strict=True):
        np.testing.assert_array_equal(a["du"], b["du"])
        assert a["iterations"] == b["iterations"] and a["converged"] == b["converged"]
        np.testing.assert_array_equal(a["problem"]["B"], b["problem"]["B"])


@SCENARIOS
def test_warm_start_along_reference_scenarios(gyro_sign, failures):
    """Warm-started from the working set carried in the controller state: every allocation follows the
    NumPy reference started there and equals the cold-started QCAT optimum (i_max = 100)."""
    steps, cap = _scenario_allocations(gyro_sign, failures, 3.0, params=ControllerParams(wls_warm_start=True))
    iters_warm, iters_cold = [], []
    for s in steps:
        u0, w0 = warm_start_point(s["problem"]["umin"], s["problem"]["umax"], s["W0"])
        u_np, _, it_np, conv_np = wls_alloc_numpy(**s["problem"], u=u0, W=w0)
        assert conv_np and s["converged"] == 1.0 and s["iterations"] == it_np <= cap
        np.testing.assert_allclose(s["du"], u_np, atol=1e-11)  # same iterates, exact LS: rounding only
        u_cold, _, it_cold, conv_cold = wls_alloc_numpy(**s["problem"], imax=100)
        assert conv_cold
        np.testing.assert_allclose(s["du"], u_cold, atol=1e-11)  # unique optimum, see the oracle tests
        iters_warm.append(it_np)
        iters_cold.append(it_cold)
    assert np.mean(iters_warm) < np.mean(iters_cold)  # the carried working set saves iterations
