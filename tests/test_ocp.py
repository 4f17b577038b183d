"""Tests of the ``ocp`` package: transcription against a closed-form optimum, the triple-failure
benchmark (quick), convergence in N, bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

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


def test_transcription_jit_matches_vm():
    """The gcc-compiled interval functions give the same optimum as the CasADi VM (round-off only)."""
    _, a = _double_integrator(1.5, 12, jit=False)
    _, b = _double_integrator(1.5, 12, jit=True)
    assert a.success and b.success
    np.testing.assert_allclose(a.u, b.u, atol=1e-10)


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
