"""The ``auto`` policy of relaxhover ocp, unit-tested without building an NLP or running IPOPT."""

import pytest

from ocp.policy import AUTO, AUTO_RULE, FALLBACKS_REST, FALLBACKS_SPINNING, SEARCHES, AutoPolicy

POLICY = AutoPolicy()


def _run(plan, failures):
    """Play a plan: start i fails with ``failures[i]`` (a kind, or None for success); the strategies run."""
    ran, n_run, i = [], plan.n_run, 0
    while i < n_run:
        ran.append(plan.order[i])
        kind = failures.get(i)
        if kind is not None:
            n_run = POLICY.after_failure(plan, i, plan.order[i], kind, n_run)
        i += 1
    return ran


def test_from_rest_without_a_stored_optimum_the_pulse_search_leads():
    plan = POLICY.plan(AUTO, starts=1, spinning=False, has_guess=False)
    assert plan.order == ["pulse", *FALLBACKS_REST] and plan.n_run == 1 and plan.n_pulse == 1
    assert not plan.replace_failed and not plan.stored_fallback
    assert _run(plan, {0: "error"}) == ["pulse"]  # from rest a failed start is not replaced


def test_a_stored_optimum_leads_and_falls_back_to_the_from_scratch_choice_once():
    plan = POLICY.plan(AUTO, starts=1, spinning=False, has_guess=True, stored_intervals=313)
    assert plan.order[:2] == ["stored", "pulse"] and plan.stored_intervals == 313
    assert _run(plan, {}) == ["stored"]
    assert _run(POLICY.plan(AUTO, 1, False, True), {0: "error", 1: "error"}) == ["stored", "pulse"]


def test_starts_k_of_the_pulse_strategy_are_k_profiles_then_the_rest():
    plan = POLICY.plan("pulse", starts=3, spinning=False, has_guess=False)
    assert plan.order == ["pulse"] * 3 + list(FALLBACKS_REST) and plan.n_pulse == 3 and plan.n_run == 3


def test_spinning_lqr_first_and_a_failed_start_is_replaced_by_the_next_fallback():
    plan = POLICY.plan(AUTO, starts=1, spinning=True, has_guess=False)
    assert plan.order == ["lqr", *FALLBACKS_SPINNING] and plan.replace_failed
    assert _run(plan, {0: "error"}) == ["lqr", FALLBACKS_SPINNING[0]]
    every = {i: "error" for i in range(10)}
    assert _run(POLICY.plan(AUTO, 1, True, False), every) == ["lqr", *FALLBACKS_SPINNING]


def test_when_the_lqr_rollout_misses_the_searches_decide_and_no_continuation_runs():
    """The LQR's first guess rejected before IPOPT (no_guess): beam then pulse, and nothing after them."""
    plan = POLICY.plan(AUTO, starts=1, spinning=True, has_guess=False)
    ran = _run(plan, {i: ("no_guess" if i == 0 else "error") for i in range(10)})
    assert ran == ["lqr", *SEARCHES]
    assert "state" not in ran and "direct" not in ran
    assert _run(POLICY.plan(AUTO, 1, True, False), {0: "no_guess"}) == ["lqr", SEARCHES[0]]  # beam converged


def test_an_explicit_strategy_is_not_replaced():
    plan = POLICY.plan("state", starts=1, spinning=True, has_guess=True)
    assert plan.order[0] == "state" and not plan.replace_failed and not plan.stored_fallback
    assert _run(plan, {0: "error"}) == ["state"]


@pytest.mark.parametrize("spinning", [False, True])
def test_from_scratch_never_plans_the_stored_optimum(spinning):
    assert "stored" not in POLICY.plan(AUTO, 4, spinning, has_guess=False).order


def test_the_rule_text_and_the_registry_come_from_the_policy():
    from ocp.strategies import STRATEGIES, strategy_help

    assert AUTO_RULE == POLICY.describe() and strategy_help().endswith(f"{AUTO} (default): {AUTO_RULE}")
    assert POLICY.strategies() <= set(STRATEGIES)
    for name in POLICY.strategies():
        assert name in AUTO_RULE
