"""Tests of the parallel starts (ocp.parallel): the numbers do not depend on the executor or the completion order."""

from __future__ import annotations

from concurrent.futures import Future

import numpy as np
import pytest

from relaxhover.errors import InputError


class _ReversedExecutor:
    """Runs nothing at ``submit``; the first ``result()`` runs every pending task, the last submitted first."""

    def __init__(self):
        self.pending = []
        self.ran = []

    def submit(self, fn, *args):
        fut = Future()
        self.pending.append((fut, fn, args))
        orig = fut.result

        def result(timeout=None):
            while self.pending:
                f, g, a = self.pending.pop()  # the latest first: completion order reversed
                self.ran.append(a[1:3])
                f.set_result(g(*a))
            return orig(timeout)

        fut.result = result
        return fut


def _x0():
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.vehicle import load_vehicle

    return solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign="physical").plant_state()


def _key(res):
    m = res.meta
    return [(s["strategy"], s["converged"], s["max_altitude_loss"], s["iterations_total"]) for s in
            m["initialization"]["starts"]], m["best_start"], m["accuracy"]["loss_text"]  # fmt: skip


def test_starts_on_an_executor_in_reverse_order_give_the_serial_numbers():
    """Two starts (the LQR start is rejected on a 1 s horizon, the state continuation converges): on an executor
    that completes them in reverse order, the same starts run and return bit for bit the serial result."""
    from ocp import solve_triple_failure

    kw = {"damping": 0.0019, "x0": _x0(), "horizon": 1.0, "quick": True, "strategy": "lqr", "starts": 2}
    a = solve_triple_failure("minnie", **kw)
    ex = _ReversedExecutor()
    b = solve_triple_failure("minnie", executor=ex, **kw)
    assert ex.ran == [("state", 0), ("lqr", 0)]  # both prefetched, the later one ran first
    assert [s["strategy"] for s in a.meta["initialization"]["starts"]] == ["lqr", "state"]
    assert not a.meta["initialization"]["starts"][0]["converged"] and a.meta["best_start"] == 2
    assert _key(a) == _key(b)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.duty, b.duty)
    assert b.meta["start_executor"]["kind"] == "_ReversedExecutor"


@pytest.mark.slow
def test_starts_on_worker_processes_give_the_serial_numbers_and_ties_go_to_the_first():
    """Two converged starts (LQR rollout and state continuation, 2 s horizon, both zero loss) on a pool of two
    spawned processes: bit for bit the serial result, and the tie of their losses goes to the first start."""
    from ocp import solve_triple_failure
    from ocp.parallel import process_pool

    kw = {"damping": 0.0019, "x0": _x0(), "horizon": 2.0, "quick": True, "strategy": "lqr", "starts": 2}
    a = solve_triple_failure("minnie", **kw)
    with process_pool(2) as ex:
        b = solve_triple_failure("minnie", executor=ex, **kw)
    starts = a.meta["initialization"]["starts"]
    assert all(s["converged"] for s in starts) and a.meta["starts_converged"] == 2
    assert abs(starts[0]["max_altitude_loss"] - starts[1]["max_altitude_loss"]) <= 1e-6  # a tie (zero loss)
    assert a.meta["best_start"] == 1
    assert _key(a) == _key(b)
    np.testing.assert_array_equal(a.state, b.state)


def test_from_scratch_excludes_the_stored_strategy():
    from ocp import solve_triple_failure

    with pytest.raises(InputError, match="from-scratch"):
        solve_triple_failure("minnie", strategy="stored", from_scratch=True)


def test_from_scratch_plans_no_stored_start():
    """The bundled from-hover optimum is a start of auto; with from_scratch it is not (the pulse starts are)."""
    from ocp.problem import make_problem
    from ocp.solve import _plan_starts
    from ocp.store import find_guess
    from relaxhover.vehicle import load_vehicle

    pb = make_problem(load_vehicle("minnie"), gyro_sign="paper", damping=0.0019, intervals_per_rev=8.0, substeps=8)
    assert find_guess(pb) is not None  # the bundled guess of the README headline
    assert _plan_starts(pb, "auto", 3, False).order[0] == "stored"
    plan = _plan_starts(pb, "auto", 3, False, use_stored=False)
    assert plan.order[:3] == ["pulse"] * 3 and "stored" not in plan.order and plan.n_pulse == 3
