"""Tests of the ``ocp`` package: transcription against a closed-form optimum, the triple-failure
benchmark (quick), convergence in N, bad input."""

from __future__ import annotations

import json
import shutil

import casadi as ca
import numpy as np
import pytest

from ocp.initialization import FINAL_IPOPT
from ocp.result import format_loss
from ocp.transcription import Transcription
from relaxhover.cli import main
from relaxhover.errors import InputError
from relaxhover.vehicle import load_vehicle


def _double_integrator(T, N, jit=False):
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    ode = ca.Function("di", [x, u], [ca.vertcat(x[1], u)])
    tr = Transcription(ode, T, N, 1, [1.0, 1.0], lambda X, U, E, P, h: sum(h * uk**2 for uk in U), jit=jit)
    xl = np.full((2, N + 1), -np.inf)
    xu = -xl
    xl[:, 0] = xu[:, 0] = [0.0, 0.0]
    xl[:, -1] = xu[:, -1] = [1.0, 0.0]
    lb, ub = tr.bounds(xl, xu, [-np.inf], [np.inf])
    return tr, tr.solve(np.zeros(tr.nw), lb, ub, [], [])


@pytest.mark.parametrize("T,N", [(1.0, 10), (2.0, 40)])
def test_double_integrator_min_effort_closed_form(T, N):
    """Rest-to-rest x: 0 -> 1 minimising int u^2: u*(t) = 6/T^2 (1 - 2t/T), cost 12/T^3.

    With piecewise-constant u (RK4 is exact for this linear ODE) the discrete optimum is known in closed
    form: u_k = 6/T^2 (1 - 2 t_mid,k/T) / (1 - 1/N^2), cost 12/T^3 / (1 - 1/N^2) (midpoint-rule
    identities). Tolerance 1e-9: IPOPT solves this QP in one Newton step, so only round-off remains.
    """
    _, sol = _double_integrator(T, N)
    assert sol.success, sol.status
    tm = (np.arange(N) + 0.5) * T / N
    c = 1.0 / (1.0 - 1.0 / N**2)
    np.testing.assert_allclose(sol.u[0], 6 / T**2 * (1 - 2 * tm / T) * c, rtol=0, atol=1e-9 * 6 / T**2)
    np.testing.assert_allclose(sol.objective, 12 / T**3 * c, rtol=1e-9)
    # and the continuous optimum is approached at O(1/N^2)
    assert abs(sol.objective - 12 / T**3) <= 1.01 * (12 / T**3) / (N**2 - 1)
    # the velocity on the grid is the exact integral of u* (parabola), within the 1/N^2 scaling factor
    t = np.linspace(0, T, N + 1)
    np.testing.assert_allclose(sol.x[1], 6 / T**2 * (t - t**2 / T) * c, atol=1e-9)


_NEEDS_GCC = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler: the jit path cannot be compared")


@_NEEDS_GCC
def test_transcription_jit_matches_vm():
    """The gcc-compiled interval functions give the same optimum as the CasADi VM (round-off only)."""
    _, a = _double_integrator(1.5, 12, jit=False)
    tr_jit, b = _double_integrator(1.5, 12, jit=True)
    # the comparison means something only if the interval functions were really compiled
    assert tr_jit.jit_info["jit"], tr_jit.jit_info
    assert a.success and b.success
    np.testing.assert_allclose(a.u, b.u, atol=1e-10)


@pytest.mark.parametrize("substeps", [2, 3])
@pytest.mark.parametrize("jit", [False, pytest.param(True, marks=_NEEDS_GCC)])
def test_assembled_derivatives_match_casadi_ad_of_the_expanded_nlp(jit, substeps):
    """The block-assembled g, jac_g and Hessian of the Lagrangian equal CasADi's AD of the same NLP.

    Two RK4 sub-steps build the interval derivatives as one flat expression, three by the chain rule
    through the sub-steps (:mod:`ocp.interval`); both must equal the oracle.

    Oracle: the NLP written out as one SX expression (every RK4 sub-step inline) and differentiated by
    CasADi as a whole. A nonlinear ODE with a cross term, a terminal constraint and random multipliers, so
    that every block of both matrices is nonzero. Tolerance 1e-12 relative: the two differ by the order
    of floating-point operations only.
    """
    from relaxhover.jit import rk4_interval

    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    ode = ca.Function("nl", [x, u], [ca.vertcat(x[1] * x[2], ca.sin(x[0]) + u[0] * x[1], u[1] * x[0] ** 2)])
    N, M, sc = 6, substeps, np.array([2.0, 0.5, 3.0])

    def cost(X, U, E, P, h):
        return sum(h * ca.sumsqr(uk) for uk in U) + P[0] * ca.sumsqr(X[-1]) + E[0] ** 2

    def cons(X, U, E, P, h):
        return ca.vertcat(X[-1][0] * X[-1][1] - E[0])

    tr = Transcription(ode, 1.2, N, M, sc, cost, cons, n_extra=1, n_params=1, jit=jit)
    # oracle: the same NLP as one SX expression of w
    w = ca.SX.sym("w", tr.nw)
    nb = 5
    X = [w[k * nb : k * nb + 3] * sc for k in range(N)] + [w[N * nb : N * nb + 3] * sc]
    U = [w[k * nb + 3 : (k + 1) * nb] for k in range(N)]
    E = w[N * nb + 3 :]
    p = ca.SX.sym("p", 1)
    defects = [rk4_interval(lambda a, b: ode(a, b), X[k], U[k], tr.h, M) / sc - X[k + 1] / sc for k in range(N)]
    g = ca.vertcat(*defects, cons(X, U, E, p, tr.h))
    f = cost(X, U, E, p, tr.h)
    lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg", g.shape[0])
    ref = ca.Function("ref", [w, p, lf, lg], [g, ca.jacobian(g, w), ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    rng = np.random.default_rng(3)
    wv, pv, lgv = rng.normal(size=tr.nw), [0.7], rng.normal(size=g.shape[0])
    g_ref, j_ref, h_ref = (np.array(ca.densify(v)) for v in ref(wv, pv, 1.3, lgv))
    g_tr, j_tr = (np.array(ca.densify(v)) for v in tr.jac_g_function(wv, pv))
    h_tr = np.array(ca.densify(tr.hess_lag_function(wv, pv, 1.3, lgv)))
    for a, b in ((g_tr, g_ref), (j_tr, j_ref), (h_tr, h_ref)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))
    # and the NLP's own constraint values (the solver's g) are the same
    g_nlp = np.array(tr.constraint_function(wv, pv))
    np.testing.assert_allclose(g_nlp, g_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(g_ref)))


def test_pack_unpack_roundtrip():
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    ode = ca.Function("f", [x, u], [ca.vertcat(x[1], u[0], u[1] * x[0])])
    tr = Transcription(ode, 1.0, 5, 2, [2.0, 3.0, 4.0], lambda X, U, E, P, h: E[0], n_extra=1, jit=False)
    rng = np.random.default_rng(1)
    xs, us = rng.normal(size=(3, 6)), rng.normal(size=(2, 5))
    x2, u2, e2 = tr.unpack(tr.pack(xs, us, [0.5]))
    np.testing.assert_allclose(x2, xs, rtol=1e-15)  # scaling by 1/s then s: round-off only
    np.testing.assert_array_equal(u2, us)
    assert e2[0] == 0.5


def test_ipopt_time_limits_are_refused():
    """Results must not depend on the machine load: IPOPT's own time limits are rejected (cap by iterations)."""
    tr, _ = _double_integrator(1.0, 10)
    for opt in ("max_wall_time", "max_cpu_time"):
        with pytest.raises(InputError, match="max_iter"):
            tr.solver({opt: 10.0})


def test_wall_time_safety_net_raises_and_never_changes_a_result():
    """The deadline either leaves the solve bit-for-bit unchanged or raises WallTimeExceeded."""
    import time

    from ocp.transcription import WallTimeExceeded

    tr, ref = _double_integrator(1.0, 20)
    assert ref.success
    N = 20
    xl = np.full((2, N + 1), -np.inf)
    xu = -xl
    xl[:, 0] = xu[:, 0] = [0.0, 0.0]
    xl[:, -1] = xu[:, -1] = [1.0, 0.0]
    lb, ub = tr.bounds(xl, xu, [-np.inf], [np.inf])
    tr.deadline = time.perf_counter() + 3600.0  # far away: the same numbers
    again = tr.solve(np.zeros(tr.nw), lb, ub, [], [])
    np.testing.assert_array_equal(again.w, ref.w)
    assert again.iterations == ref.iterations
    tr.deadline = time.perf_counter() - 1.0  # passed: an error, not a number
    with pytest.raises(WallTimeExceeded, match="safety net"):
        tr.solve(np.zeros(tr.nw), lb, ub, [], [])


# ------------------------------------------------------------------------------------- bad input
def test_make_problem_bad_input():
    from ocp.problem import make_problem

    veh = load_vehicle("minnie")
    with pytest.raises(InputError, match="no remaining rotor"):
        make_problem(veh, failed=(1, 2, 3, 4))
    with pytest.raises(InputError, match="horizon"):
        make_problem(veh, failed=(2, 3, 4), horizon=0.0)
    with pytest.raises(InputError, match="cannot resolve the spin"):
        make_problem(veh, failed=(2, 3, 4), horizon=4.0, intervals=100)
    with pytest.raises(InputError, match="objective"):
        make_problem(veh, failed=(2, 3, 4), objective="nope")


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--failed", "1,2,3,4"], "no remaining rotor"),
        (["--horizon", "0"], "--horizon"),
        (["--horizon", "-1"], "--horizon"),
        (["--intervals", "50"], "cannot resolve the spin"),
        (["--failed", "5"], "unknown motor"),
    ],
)
def test_cli_bad_input_exit_2(argv, needle, capsys, tmp_path):
    out = tmp_path / "r.npz"
    code = main(["ocp", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


# ------------------------------------------------------------------------------ strategies and errors
def test_cli_offers_exactly_the_registered_strategies(capsys):
    """--strategy choices and help come from the registry; a removed name is a usage error (exit 2)."""
    from ocp.strategies import AUTO, FALLBACKS_REST, FALLBACKS_SPINNING, STRATEGIES

    assert set(FALLBACKS_SPINNING) | set(FALLBACKS_REST) <= set(STRATEGIES)
    for name, s in STRATEGIES.items():
        assert s.name == name and s.description and callable(s.start)
    with pytest.raises(SystemExit) as exc:
        main(["ocp", "--help"])
    assert exc.value.code == 0
    flat = "".join(capsys.readouterr().out.split())  # argparse wraps the help; compare without whitespace
    assert "--strategy{" + ",".join((AUTO, *STRATEGIES)) + "}" in flat
    for name, s in STRATEGIES.items():
        assert "".join(f"{name}: {s.description}".split()) in flat
    for gone in ("homotopy", "delay"):
        with pytest.raises(SystemExit) as exc:
            main(["ocp", "--strategy", gone])
        assert exc.value.code == 2
    capsys.readouterr()


def test_unknown_strategy_is_input_error_before_any_work():
    from ocp import solve_triple_failure

    with pytest.raises(InputError, match="strategy must be one of auto, stored, lqr"):
        solve_triple_failure("minnie", strategy="homotopy")


def test_failed_continuation_error_carries_the_last_iterate_and_the_stages():
    """OcpSolverError has the last iterate and the stage records as fields (the real continuation driver)."""
    from ocp.errors import OcpSolverError
    from ocp.initialization import Stage, bisecting_continuation

    class _Sol:  # the fields bisecting_continuation reads from an NlpSolution
        def __init__(self, value, ok):
            self.value, self.success, self.status = value, ok, "Solve_Succeeded" if ok else "Infeasible"

    stages = []

    def solve_stage(value, cur):
        s = _Sol(value, value >= 0.5)
        stages.append(Stage("state", value, True, s.status, s.success, 7, 0.0, 0.0, 0.0))
        return s

    with pytest.raises(OcpSolverError, match="continuation stopped at") as exc:
        bisecting_continuation((1.0, 0.5, 0.0), solve_stage, name="test", min_step=0.1, stages=stages)
    err = exc.value
    assert err.last is not None and not err.last.success and err.last.value < 0.5
    assert err.stages is not stages and err.stages == stages and err.result is None
    # bisection: 1, 0.5 converge; 0 fails, then 0.25 and 0.375 (the step 0.0625 < min_step stops it)
    assert [st.value for st in err.stages] == [1.0, 0.5, 0.0, 0.25, 0.375]


def test_stage_record_is_json_with_optional_fields_only_when_set():
    from ocp.initialization import Stage

    st = Stage("lqr", 10.0, False, "Solve_Succeeded", True, 62, 1.5, 3.0, 2.34)
    d = st.to_json()
    assert list(d) == ["kind", "value", "hard", "status", "success", "iterations", "wall_s", "objective",
                       "max_altitude_loss"]  # fmt: skip
    st.rollout = {"reached": True}
    assert json.loads(json.dumps(st.to_json()))["rollout"] == {"reached": True}


# ------------------------------------------------------------------------------ triple failure, quick
# From the hover trim a from-scratch solve takes minutes (pulse strategy, paper sign only; the physical
# sign has no known optimum from hover, docs/ocp-from-hover.md); these end-to-end tests therefore start
# the triple failure at a delayed third failure, for both signs: motors 2 and 4 have failed earlier and
# the vehicle is in their relaxed hover when motor 3 fails. The from-hover tests are at the end.
_QUICK = {}


def _double_failure_state(gyro):
    from relaxhover.equilibrium import solve_equilibrium

    return solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign=gyro).plant_state()


def _quick_cli(tmp_path_factory, gyro="physical"):
    """One ``relaxhover ocp --quick --x0 ...`` run per gyro sign, shared by the tests below."""
    if gyro not in _QUICK:
        d = tmp_path_factory.mktemp(f"ocp_{gyro}")
        out, png, x0 = d / "quick.npz", d / "quick.png", d / "x0.npy"
        np.save(x0, _double_failure_state(gyro))
        import contextlib
        import io

        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = main(
                [
                    "ocp",
                    "--quick",
                    "--gyro-sign",
                    gyro,
                    "--horizon",
                    "4",
                    "--x0",
                    str(x0),
                    "--json",
                    "--out",
                    str(out),
                    "--plot",
                    str(png),
                ]
            )
        _QUICK[gyro] = (code, json.loads(buf.getvalue()) if code == 0 else None, out, png)
    return _QUICK[gyro]


@pytest.mark.slow
@pytest.mark.parametrize("gyro", ["physical", "paper"])
def test_quick_triple_failure_converges_and_validates(gyro, tmp_path_factory):
    """--quick converges, meets its terminal conditions, and its open-loop fine re-simulation agrees."""
    from ocp import OcpResult
    from ocp.validate import RESIM_FACTOR

    code, meta, out, png = _quick_cli(tmp_path_factory, gyro)
    assert code == 0
    assert meta["success"] and meta["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert meta["gyro_sign"] == gyro and meta["failed"] == [2, 3, 4]
    assert meta["intervals"] * 2 * np.pi / (meta["horizon"] * meta["relaxed_hover"]["spin_rate"]) >= 8 - 1e-9
    # terminal relaxed hover on the optimiser's own trajectory: within the stated tolerances, up to the final
    # stage's constraint violation tolerance on the tolerance-scaled residual
    viol = FINAL_IPOPT["constr_viol_tol"]
    assert meta["terminal_ratio"] <= 1.0 + viol
    # shooting defects closed (scaled units) to the same tolerance
    assert meta["max_shooting_defect"] <= viol
    # re-simulation at 16x finer RK4 steps: terminal conditions within RESIM_FACTOR x tolerance and the
    # same altitude loss (3 cm + 2 %), see ocp.validate
    assert meta["passed"], (meta["resim_terminal_ratio"], meta["resim_max_altitude_loss"])
    assert meta["resim_terminal_ratio"] <= RESIM_FACTOR
    # the NLP's loss (from its decision vector) is its definition on the saved trajectory: max over t of
    # z(t) - z(0) (NED z down), >= 0; the same arithmetic on the same floats (rtol 1e-12)
    z = OcpResult.from_npz(out).arrays()["position_ned"][:, 2]
    np.testing.assert_allclose(meta["max_altitude_loss"], max(0.0, float(np.max(z - z[0]))), rtol=1e-12, atol=1e-12)
    # the accuracy of the loss (ocp.accuracy): re-simulated within its tolerance, the pure-loss stage measured the
    # secondary terms' bias (within its bounds: non-negative up to the tolerances), one stated uncertainty
    acc = meta["accuracy"]
    assert acc["loss_m"] == meta["max_altitude_loss"]
    assert acc["resim_difference_m"] <= acc["resim_tolerance_m"]
    assert acc["pure_stage"]["converged"] and acc["pure_stage"]["within_bounds"], acc["pure_stage"]
    assert acc["secondary_bias_m"] >= -1e-4
    assert acc["starts_spread_m"] is None  # one start
    assert acc["loss_text"] == format_loss(acc["loss_m"], acc["uncertainty_m"])
    res = OcpResult.from_npz(out)
    for key in ("t", "position_ned", "velocity_ned", "omega_body", "quaternion_bg", "motor_speed", "duty"):
        assert key in res.arrays()
    n = res.duty.shape[0]
    assert res.t.shape == (n + 1,) and res.state.shape[0] == n + 1
    np.testing.assert_array_equal(res.duty[:, 1:], 0.0)  # failed motors 2, 3, 4 get duty 0 from t = 0
    veh = load_vehicle("minnie")
    assert res.duty[:, 0].min() >= veh.motor.duty_min - 1e-9 and res.duty[:, 0].max() <= veh.motor.duty_max + 1e-9
    assert res.max_altitude_loss == pytest.approx(meta["max_altitude_loss"], abs=1e-12)
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_triple_failure_converged_in_intervals():
    """Doubling the intervals changes the optimal max altitude loss by < 2 cm + 2 % (non-zero-loss case).

    Initial state: 35 % of the way from the hover to the relaxed hover (rates, rotor speeds, attitude),
    optimum ~0.4 m (continuation in the initial state). The quick grid has 8 intervals per terminal
    revolution; the RK4 state error of the transcription (meta resim_error) is ~1 cm in position, and
    the control resolution adds the rest, hence 2 cm + 2 % as the stated accuracy of the benchmark value.
    """
    from ocp import solve_triple_failure
    from ocp.initialization import blend_state, refine
    from ocp.nlp import OcpNlp
    from ocp.problem import make_problem

    veh = load_vehicle("minnie")
    pb = make_problem(veh, failed=(2, 3, 4), horizon=4.0)
    x0 = blend_state(pb.equilibrium.plant_state(), pb.x0, 0.35, pb.plant.layout)
    res = solve_triple_failure(veh, x0=x0, horizon=4.0, quick=True, strategy="state")
    assert res.meta["success"] and res.meta["passed"]
    coarse = res.max_altitude_loss
    assert coarse > 0.05  # a case where the loss is not trivially zero
    fine_pb = make_problem(veh, failed=(2, 3, 4), horizon=4.0, x0=x0, intervals=2 * res.meta["intervals"])
    nlp = OcpNlp(fine_pb)
    sol = refine(nlp, res.t, res.state.T, res.duty.T)
    assert sol.success, sol.status
    fine = nlp.max_altitude_loss(sol.x)
    assert abs(fine - coarse) < 0.02 + 0.02 * fine


@pytest.mark.slow
def test_optimum_not_worse_than_passive_controller_after_delayed_third_failure():
    """Paper Fig. 7 scenario (motors 2, 4 fail at 1 s, motor 3 at 2 s, Gamma = 0.0019, paper gyro sign):
    from the state in which the passive INDI/WLS controller finds itself at the third failure, the
    optimum loses no more altitude than the passive controller does from there (its maximum altitude
    loss after t = 2 s; 3 cm allowance, the stated accuracy of a benchmark value)."""
    from ocp import solve_triple_failure
    from relaxhover.simulate import simulate

    sim = simulate("minnie", scenario="fig7", gyro_sign="paper", jit=True)
    k = int(np.searchsorted(sim.t, 2.0))
    assert sim.t[k] == pytest.approx(2.0)
    z = sim.position_ned[:, 2]
    passive_loss = float(np.max(z[k:] - z[k]))
    assert passive_loss > 0.5  # the passive controller does lose altitude here (Fig. 7)
    x0 = np.concatenate(
        [sim.velocity_body[k], sim.omega_body[k], sim.quaternion_bg[k], np.zeros(3), sim.motor_speed[k]]
    )
    x0[6:10] /= np.linalg.norm(x0[6:10])
    res = solve_triple_failure(
        "minnie", failed=(2, 3, 4), gyro_sign="paper", damping=0.0019, x0=x0, horizon=4.0, quick=True, strategy="direct"
    )
    assert res.meta["success"] and res.meta["passed"]
    assert res.max_altitude_loss <= passive_loss + 0.03  # 3 cm: the stated accuracy (ocp.validate)


# ------------------------------------------------------------------------------ from hover (simultaneous)
@pytest.mark.slow
def test_stored_from_hover_optimum_reconverges_paper_sign(tmp_path):
    """Motors 2, 3, 4 fail in hover (paper gyro sign, Gamma = 0.0019): the bundled optimum (found from scratch
    by the pulse strategy of an earlier version, recorded) is still a converged optimum of today's model on its
    own grid: the hard stage re-converges from it, validates (16x finer RK4 re-simulation within 3 cm + 2 % and
    RESIM_FACTOR x the terminal tolerances) and loses what it recorded, within the stated uncertainty. This is
    not a from-scratch solve (``test_from_hover_from_scratch_one_start`` is; the multi-start headline of
    docs/ocp.md is more than CI affords); the pulse search itself is tested in tests/test_pulse.py."""
    from ocp import solve_triple_failure
    from ocp.problem import make_problem
    from ocp.store import find_guess

    stored = find_guess(make_problem(load_vehicle("minnie"), gyro_sign="paper", damping=0.0019, substeps=8))
    assert stored is not None
    res = solve_triple_failure("minnie", gyro_sign="paper", damping=0.0019, quick=True, time_budget=300)
    m = res.meta
    assert m["success"] and m["passed"], (m["status"], m["resim_terminal_ratio"])
    viol = FINAL_IPOPT["constr_viol_tol"]  # the final stage's constraint violation tolerance
    assert m["terminal_ratio"] <= 1.0 + viol and m["max_shooting_defect"] <= viol
    assert m["initialization"]["strategy"] == "stored"
    assert m["initialization"]["stages"][-1]["found_by"] == "pulse"
    assert m["rk4_substeps"] == 8  # from a non-spinning state (the spin-up tumble reaches ~150 rad/s)
    acc = m["accuracy"]
    assert abs(m["max_altitude_loss"] - stored[3]["max_altitude_loss"]) <= acc["uncertainty_m"]
    assert acc["pure_stage"]["converged"] and acc["pure_stage"]["within_bounds"] and acc["secondary_bias_m"] >= -1e-4
    # it ends in the relaxed hover: the re-simulated final spin rate within 1 % of the equilibrium's
    om = res.resim_state[-1, res.layout.omega_body]
    np.testing.assert_allclose(np.linalg.norm(om), m["relaxed_hover"]["spin_rate"], rtol=0.01)


@pytest.mark.slow
def test_from_hover_from_scratch_one_start(tmp_path):
    """The from-scratch from-hover solve (paper sign, Gamma = 0.0019, the first ranked pulse profile) through the
    CLI with a worker process: no stored start, it validates, and the line states the loss with its accuracy
    (the multi-start headline of docs/ocp.md runs ``--starts 4``)."""
    import contextlib
    import io

    out = tmp_path / "h.npz"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["ocp", "--gyro-sign", "paper", "--damping", "0.0019", "--quick", "--from-scratch", "--workers",
                     "2", "--out", str(out)])  # fmt: skip
    assert code == 0
    from ocp import OcpResult

    m = OcpResult.from_npz(out).meta
    assert m["from_scratch"] and m["initialization"]["strategy"] == "pulse" and m["passed"]
    assert m["start_executor"]["workers"] == 2
    line = buf.getvalue().strip().splitlines()[-1]
    assert f"max altitude loss {m['accuracy']['loss_text']} (re-simulation " in line
    assert "starts spread -" in line


@pytest.mark.slow
def test_from_hover_physical_sign_cli_answers_in_one_line(tmp_path):
    """Physical gyro sign from hover (no optimum is known, docs/ocp-from-hover.md): the CLI either returns a
    validated result or exits 1 with one plain line and no file. It never asserts the failure, so finding an
    optimum cannot break the suite."""
    import subprocess
    import sys

    out = tmp_path / "phys.npz"
    p = subprocess.run(
        [sys.executable, "-m", "relaxhover", "ocp", "--quick", "--json", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode in (0, 1), p.stderr
    if p.returncode == 1:
        lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in p.stderr
        assert not out.exists()
    else:
        assert json.loads(p.stdout)["passed"]


# ------------------------------------------------------------------------------ determinism, spinning states
def _delayed_state(gyro, delay, damping=0.0019, vehicle="minnie"):
    """State of the passive controller ``delay`` s after motors 2 and 4 failed at 1 s in hover."""
    from relaxhover.simulate import simulate

    sim = simulate(vehicle, scenario="hover", failures=[(2, 1.0), (4, 1.0)], duration=1.0 + delay, damping=damping,
                   gyro_sign=gyro)  # fmt: skip
    i = int(np.argmin(np.abs(sim.t - (1.0 + delay))))
    x = np.concatenate([sim.velocity_body[i], sim.omega_body[i], sim.quaternion_bg[i], sim.position_ned[i],
                        sim.motor_speed[i]])  # fmt: skip
    x[6:10] /= np.linalg.norm(x[6:10])
    return x


def test_same_ocp_twice_gives_identical_numbers():
    """Two solves of one OCP (continuation in the initial state, several IPOPT stages) are bit-for-bit equal,
    with and without the wall-time safety net: every stage is capped by iterations, never by time."""
    from ocp import solve_triple_failure

    x0 = _double_failure_state("physical")
    kw = {"failed": (2, 3, 4), "damping": 0.0019, "x0": x0, "horizon": 1.0, "quick": True, "strategy": "state"}
    a = solve_triple_failure("minnie", **kw)
    b = solve_triple_failure("minnie", time_budget=3600.0, **kw)
    assert a.meta["success"] and a.meta["iterations_total"] > 20  # a real multi-stage solve
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.duty, b.duty)
    assert a.meta["iterations_total"] == b.meta["iterations_total"]


def test_subdivided_guess_has_no_defect_inside_an_old_interval():
    """A solution subdivided onto three times the intervals keeps its controls and nodes, has no shooting
    defect inside an old interval (the new nodes are integrated, rounding only) and, at the old nodes, only
    the difference of one RK4 step of h against three of h/3: far below what a linear interpolation of the
    states leaves (the guess ``refine`` uses for a grid that is not a multiple)."""
    from ocp.initialization import blend_state, regrid, subdivide
    from ocp.nlp import OcpNlp
    from ocp.problem import make_problem

    veh = load_vehicle("minnie")
    pb = make_problem(veh, failed=(2, 3, 4), horizon=2.0, intervals=150)
    x0 = blend_state(pb.equilibrium.plant_state(), pb.x0, 0.5, pb.plant.layout)  # half-way to the spin
    coarse = OcpNlp(make_problem(veh, failed=(2, 3, 4), horizon=2.0, intervals=150, x0=x0))
    fine = OcpNlp(make_problem(veh, failed=(2, 3, 4), horizon=2.0, intervals=450, x0=x0))
    u = np.tile(pb.equilibrium.duty[:, None], (1, 150))
    x = coarse.rollout(u)  # dynamically consistent on the coarse grid
    xs, us = subdivide(fine, x, u)
    np.testing.assert_array_equal(xs[:, ::3], x)
    for j in range(3):
        np.testing.assert_array_equal(us[:, j::3], u)

    def defects(gx, gu):
        g = np.array(fine.tr.constraint_function(fine.tr.pack(gx, gu, [0.0]), np.zeros(fine.tr.n_params)))
        return np.abs(g[: fine.nx * 450].reshape(150, 3, fine.nx))  # [old interval, third, scaled state]

    d = defects(xs, us)
    assert np.max(d[:, :2]) < 1e-12  # inside an old interval: the same integrator, rounding only
    d_interp = defects(*regrid(coarse.t, x, u, fine.t))
    # half-way into the spin the three-step integration error is ~3e-3 of the interpolation's defect
    assert np.max(d[:, 2]) < 1e-2 * np.max(d_interp)
    with pytest.raises(ValueError, match="multiple"):
        subdivide(OcpNlp(make_problem(veh, failed=(2, 3, 4), horizon=2.0, intervals=449, x0=x0)), x, u)


def test_lqr_rollout_is_dynamically_consistent_and_reaches_the_relaxed_hover():
    """The LQR first guess uses the transcription's own integrator: zero shooting defects (to rounding), and
    from the double-failure relaxed hover it ends in the triple-failure relaxed hover (both signs)."""
    from ocp.nlp import OcpNlp
    from ocp.problem import make_problem
    from ocp.warmstart import lqr_guess

    for gyro in ("physical", "paper"):
        pb = make_problem(load_vehicle("minnie"), failed=(2, 3, 4), horizon=6.0, damping=0.0019, gyro_sign=gyro,
                          x0=_double_failure_state(gyro), intervals_per_rev=8.0)  # fmt: skip
        nlp = OcpNlp(pb)
        x, u, info = lqr_guess(nlp)
        assert info["reached"], gyro
        # the open-loop rollout of the same duties reproduces the states (rounding only, rtol 1e-9)
        np.testing.assert_allclose(nlp.rollout(u), x, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(u[1:], 0.0)


# spinning states of the report where the LQR rollout is a guess that ends in the relaxed hover: one per kind
# and sign (about 20-30 s each on 2 cores); `python benchmarks/bench_ocp.py table` solves all of them
# (every third-failure delay of the report, the (2, 4) relaxed hover at three dampings, both signs) and
# docs/ocp.md lists the results
SPINNING = [("physical", "delay", 2.0), ("paper", "delay", 0.5)]
SPINNING += [("physical", "double", 0.0019), ("paper", "double", 1e-3)]
# a zero-loss optimum whose first LQR attempt reaches its soft-stage cap: the second attempt carries it
SPINNING += [("physical", "double", 1e-3)]
# the slow physical-sign spins (third failure 0.5 s and 1 s after the double failure, the (2, 4) relaxed hover
# at Gamma = 0.003): the LQR rollout misses the relaxed hover there and the searches decide (beam, pulse);
# from d = 1 s the beam guess converges (about 2 min on 2 cores: slow), from the others neither search finds one
SLOW_SPINS = [("physical", "delay", 0.5), pytest.param("physical", "delay", 1.0, marks=pytest.mark.slow)]
SLOW_SPINS += [("physical", "double", 0.003)]


def _spinning_x0(gyro, kind, value):
    from relaxhover.equilibrium import solve_equilibrium

    if kind == "double":
        x0 = solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign=gyro, damping=value).plant_state()
        return value, x0
    return 0.0019, _delayed_state(gyro, value)


@pytest.mark.slow
@pytest.mark.parametrize("gyro,kind,value", SPINNING)
def test_spinning_state_converges_from_scratch_and_validates(gyro, kind, value):
    """From the spinning states of the report (third failure 0.5-2 s after the double failure under the
    passive controller; the double-failure relaxed hover at three dampings) the quick OCP converges with no
    stored guess and passes the fine re-simulation check."""
    from ocp import solve_triple_failure

    damping, x0 = _spinning_x0(gyro, kind, value)
    res = solve_triple_failure("minnie", failed=(2, 3, 4), gyro_sign=gyro, damping=damping, x0=x0, quick=True)
    assert res.meta["success"] and res.meta["passed"]
    assert res.meta["initialization"]["strategy"] != "stored"
    # the NLP's loss (from its decision vector) is the definition on the returned trajectory (max z(t) - z(0),
    # NED z down; the same floats)
    z = res.arrays()["position_ned"][:, 2]
    np.testing.assert_allclose(res.meta["max_altitude_loss"], max(0.0, float(np.max(z - z[0]))), rtol=1e-12, atol=1e-12)
    # and the fine re-simulation of its duty loses the same within the validation tolerance (ocp.validate)
    acc = res.meta["accuracy"]
    assert acc["resim_difference_m"] <= acc["resim_tolerance_m"]


@pytest.mark.parametrize("gyro,kind,value", SLOW_SPINS)
def test_slow_spin_answers_quickly_and_honestly(gyro, kind, value):
    """From a slow physical-sign spin the auto rule gives a validated optimum or one plain "none found" line.

    It never asserts which (finding an optimum must not break the suite), only the rule: the LQR rollout
    misses the relaxed hover from these states, so the beam and pulse searches decide and no continuation
    from the relaxed hover runs; a returned result passed the re-simulation check."""
    from ocp import OcpSolverError, solve_triple_failure

    damping, x0 = _spinning_x0(gyro, kind, value)
    log = []
    try:
        res = solve_triple_failure("minnie", gyro_sign=gyro, damping=damping, x0=x0, quick=True, progress=log.append)
    except OcpSolverError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith("no start converged")
        assert "none found" in msg or "did not converge" in msg
    else:
        assert res.meta["success"] and res.meta["passed"]
    assert any("[lqr] rollout does not reach" in m for m in log), "the LQR rollout reaches the relaxed hover"
    assert any(m.startswith("[beam]") or "beam strategy" in m for m in log)
    assert not any(m.startswith("[state") or m.startswith("[direct") for m in log)


@pytest.mark.slow
@pytest.mark.parametrize("gyro", ["physical"])
def test_second_vehicle_converges_from_its_double_failure_hover(gyro):
    """minnie-heavy (mass and inertia +20 %, nothing tuned on it): the quick OCP from its (2, 4) relaxed hover.

    The paper sign (a zero-loss optimum reached by the state continuation, ~3 min) is in
    ``benchmarks/bench_ocp.py table``."""
    from ocp import solve_triple_failure
    from relaxhover.equilibrium import solve_equilibrium

    veh = load_vehicle("minnie-heavy")
    x0 = solve_equilibrium(veh, failed=(2, 4), gyro_sign=gyro, damping=0.0019).plant_state()
    res = solve_triple_failure(veh, failed=(2, 3, 4), gyro_sign=gyro, damping=0.0019, x0=x0, quick=True)
    assert res.meta["success"] and res.meta["passed"]
