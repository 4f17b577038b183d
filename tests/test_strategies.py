"""Tests of ocp.strategies: the ranking of the pulse candidates (invariants, with a stand-in guess)."""

from types import SimpleNamespace

import numpy as np
import pytest

import ocp.strategies
import ocp.warmstart
from ocp.pulse import PulseCandidate
from ocp.strategies import PULSE_TRIES, PulseSearch


def _search(n, reaching, monkeypatch, n_starts=1):
    """A PulseSearch over ``n`` stand-in candidates of which those in ``reaching`` have a pulse-then-LQR guess."""
    cands = [PulseCandidate(np.full((1, 4), i, float), 0.1, 0.01 * i, "pulse", {}) for i in range(n)]
    calls = []

    def fake(nlp, u):
        i = int(u[0, 0])
        calls.append(i)
        return (u, u, {"reached": True}) if i in reaching else (None, None, {"reached": False})

    monkeypatch.setattr(ocp.warmstart, "pulse_then_lqr", fake)
    # the search itself is tested in tests/test_pulse.py
    monkeypatch.setattr(ocp.strategies, "pulse_candidates", lambda *a, **k: cands)
    search = PulseSearch(None, n_starts=n_starts)
    nlp = SimpleNamespace(problem=SimpleNamespace(working=(0,), intervals=4), nu=1)
    return search, nlp, calls


def test_candidates_whose_lqr_guess_reaches_go_first_in_search_order(monkeypatch):
    """Reaching candidates first, each group in the search's order; the guesses are computed once, lazily."""
    search, nlp, calls = _search(10, {2, 5, 6, 9}, monkeypatch)
    tried = search.for_start(0, nlp)
    assert [int(c.duty[0, 0]) for c, _ in tried] == [2, 5, 6][:PULSE_TRIES]
    assert all(g is not None and g[0] is not None for _, g in tried)
    assert calls == list(range(7))  # stops once PULSE_TRIES reaching candidates are found
    search.for_start(0, nlp)
    assert calls == list(range(7))


def test_starts_take_interleaved_ranked_candidates(monkeypatch):
    """With K starts, start i takes ranked candidates i, i + K, ...: the starts never share a profile."""
    search, nlp, _ = _search(12, {3, 4, 7, 8, 11}, monkeypatch, n_starts=2)
    first = [int(c.duty[0, 0]) for c, _ in search.for_start(0, nlp)]
    second = [int(c.duty[0, 0]) for c, _ in search.for_start(1, nlp)]
    assert first == [3, 7, 11] and second == [4, 8, 0]
    assert not set(first) & set(second)


@pytest.mark.parametrize("reaching", [set(), {0, 1, 2}])
def test_without_an_nlp_the_search_order_is_kept(monkeypatch, reaching):
    """Without an NLP there is no ranking and no guess."""
    search, _, calls = _search(5, reaching, monkeypatch)
    assert [(int(c.duty[0, 0]), g) for c, g in search.for_start(0)] == [(0, None), (1, None), (2, None)]
    assert calls == []


def test_without_an_lqr_design_every_candidate_is_tried_open_loop_in_search_order(monkeypatch):
    """A failure set with no LQR design: the search order, each candidate marked as having no guess."""
    from relaxhover.errors import SolverError

    search, nlp, _ = _search(6, set(), monkeypatch)

    def no_design(nlp, u):
        raise SolverError("lqr strategy: no LQR design")

    monkeypatch.setattr(ocp.warmstart, "pulse_then_lqr", no_design)
    tried = search.for_start(0, nlp)
    assert [int(c.duty[0, 0]) for c, _ in tried] == [0, 1, 2]
    assert all(g[0] is None and not g[2]["reached"] for _, g in tried)
