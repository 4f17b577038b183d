"""The initialization strategies of the failure OCP: one interface, one registry, the ``auto`` rule.

Every strategy is a :class:`Strategy`: a name, a one-line description and ``start(nlp, context)``, which
solves the NLP :class:`~ocp.nlp.OcpNlp` from its own first guess and returns ``(NlpSolution, [Stage])``,
or raises :class:`~ocp.errors.OcpSolverError` (with the last iterate and the stage records) when it does
not converge. :data:`STRATEGIES` lists them (the CLI's ``--strategy`` choices and help are generated from
it); ``auto`` is not a strategy but the rule :data:`AUTO_RULE` that picks and orders them:

1. ``stored`` if a stored optimum of the same problem exists (:mod:`ocp.store`);
2. a spinning initial state (``|Omega_0| >= SPIN_FRACTION |Omega_eq|``): ``lqr``, the closed-loop rollout
   of the relaxed-hover LQR. If it ends in the relaxed hover and a stage fails in IPOPT, the next of
   :data:`FALLBACKS_SPINNING` takes its place (``state`` never leaves the rates the grid resolves; an
   open-loop rollout under a constant duty from a spinning state can end in the fast flat tumble of the
   one-rotor dynamics, hundreds of rad/s, where the grid has two intervals per revolution and IPOPT
   stalls). If the rollout does not end in the relaxed hover, the searches decide: ``beam`` (held duties
   with small roll and pitch rates until the LQR recovers), then ``pulse`` (a searched spin-up profile);
   "none found" (:data:`NO_START_SPINNING`) when neither finds a guess. (From such slow spins the
   continuations from the relaxed hover stall; docs/ocp.md.)
3. otherwise (from rest): ``pulse``, then :data:`FALLBACKS_REST` (used by ``--starts K``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from relaxhover.errors import SolverError

from .errors import NoGuessError, OcpSolverError
from .initialization import (
    continue_state,
    refine,
    solve_beam,
    solve_direct,
    solve_lqr,
    solve_pulse,
    subdivision_factor,
)
from .nlp import OcpNlp
from .policy import AUTO, AUTO_RULE, FALLBACKS_REST, FALLBACKS_SPINNING, AutoPolicy
from .problem import TripleFailureProblem
from .pulse import PulseCandidate, pulse_candidates
from .transcription import WallTimeExceeded

__all__ = [
    "AUTO",
    "AUTO_RULE",
    "FALLBACKS_REST",
    "FALLBACKS_SPINNING",
    "NO_PULSE_MSG",
    "NO_PULSE_PHYSICAL",
    "NO_START_SPINNING",
    "NO_START_SPINNING_PHYSICAL",
    "PULSE_SAMPLES",
    "PULSE_SEED",
    "PULSE_POOL",
    "PULSE_TRIES",
    "SPIN_FRACTION",
    "STRATEGIES",
    "PulseSearch",
    "StartContext",
    "Strategy",
    "is_spinning",
    "no_pulse_message",
    "strategy_help",
]

#: Pulse search (:mod:`ocp.pulse`): profiles drawn, seed, and candidates tried per pulse start.
PULSE_SAMPLES = 8000
PULSE_SEED = 0
PULSE_TRIES = 3
#: Candidates kept by the search (at least :data:`PULSE_TRIES` per start), among which the ranking of
#: :class:`PulseSearch` looks for pulse-then-LQR guesses that reach the relaxed hover.
PULSE_POOL = 16
NO_PULSE_MSG = "none found: no spin-up duty profile among {n} from this state reaches the relaxed-hover rates"
#: Appended to :data:`NO_PULSE_MSG` for the physical gyro sign (the reason, docs/ocp-from-hover.md).
NO_PULSE_PHYSICAL = (
    "; every spin-up from rest must cross the rotor resonance, where no path into the basin of the "
    "relaxed-hover spin is known (relaxhover spinup-evidence, docs/ocp-from-hover.md)"
)
#: The reason when, from a spinning state, neither the LQR rollout nor a spin-up profile reaches the relaxed hover.
NO_START_SPINNING = (
    "none found: neither the relaxed-hover LQR, the beam search nor any of {n} spin-up duty profiles from this "
    "state reaches the relaxed hover"
)
#: Appended to :data:`NO_START_SPINNING` for the physical gyro sign (the evidence, docs/ocp.md).
NO_START_SPINNING_PHYSICAL = (
    "; once the failed rotor has stopped, the spin left is too slow: as from rest, no searched path from it "
    "reaches the basin of the relaxed-hover spin without a tumble the LQR cannot recover from (docs/ocp.md)"
)
#: An initial state spins if ``|Omega_0| >= SPIN_FRACTION * |Omega_eq|`` (the relaxed hover's spin rate).
SPIN_FRACTION = 0.2


def no_pulse_message(problem: TripleFailureProblem) -> str:
    """Return the one-line reason why no pulse start exists for ``problem`` (with the physics for the physical sign)."""
    if is_spinning(problem):
        msg = NO_START_SPINNING.format(n=PULSE_SAMPLES)
        return msg + (NO_START_SPINNING_PHYSICAL if problem.plant.gyro_sign == "physical" else "")
    msg = NO_PULSE_MSG.format(n=PULSE_SAMPLES)
    return msg + (NO_PULSE_PHYSICAL if problem.plant.gyro_sign == "physical" else "")


def is_spinning(problem: TripleFailureProblem) -> bool:
    """Whether the initial state of ``problem`` spins (:data:`SPIN_FRACTION` of the relaxed-hover rate)."""
    rate = float(np.linalg.norm(problem.x0[problem.plant.layout.omega_body]))
    return rate >= SPIN_FRACTION * problem.equilibrium.spin_rate


class PulseSearch:
    """The pulse candidates of one problem, searched once (:func:`ocp.pulse.pulse_candidates`) and shared.

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP whose initial state the search starts from.
    n_starts : int
        Pulse starts of the plan: start ``i`` tries ranked candidates ``i, i + n_starts, ...``
        (:data:`PULSE_TRIES` of them), so that the starts use different profiles.
    progress : callable, optional
        Receives the search's one-line summary.
    candidates : list of PulseCandidate, optional
        The result of an earlier search of the same problem (the workers of the parallel starts get the
        caller's, :mod:`ocp.parallel`); the search does not run again.

    Notes
    -----
    The ranking (:meth:`for_start` with an NLP): candidates whose pulse-then-LQR guess
    (:func:`ocp.warmstart.pulse_then_lqr`) ends in the relaxed hover come first, each group in the search's
    order (final rate error). Such a guess needs one soft stage; an open-loop spin-up ends with a tilted
    spin axis and needs two, which from rest can take many more iterations (docs/ocp.md). The
    pulse-then-LQR guesses are computed lazily, in the search's order, until every start has its
    :data:`PULSE_TRIES` candidates that reach, or the :data:`PULSE_POOL` kept candidates are used up.
    """

    def __init__(self, problem: TripleFailureProblem, n_starts: int = 1, progress=None, candidates=None):
        self.problem, self.n_starts, self.progress = problem, int(n_starts), progress
        self._found: list | None = None if candidates is None else list(candidates)
        self._after: dict = {}  # candidate index -> pulse-then-LQR guess (x, u, info), x None if it misses

    def candidates(self) -> list[PulseCandidate]:
        """All kept candidates, best first (the search runs on the first call)."""
        if self._found is None:
            self._found = pulse_candidates(
                self.problem,
                samples=PULSE_SAMPLES,
                seed=PULSE_SEED,
                max_keep=max(PULSE_POOL, PULSE_TRIES * self.n_starts),
                progress=self.progress,
            )
        return self._found

    def _ranked(self, nlp: OcpNlp) -> list[int]:
        from .pulse import sample_on_grid
        from .warmstart import pulse_then_lqr

        cands = self.candidates()
        need = PULSE_TRIES * self.n_starts
        for i, c in enumerate(cands):
            if sum(self._after[j][0] is not None for j in self._after) >= need:
                break
            if i not in self._after:
                try:
                    self._after[i] = pulse_then_lqr(nlp, sample_on_grid(c, nlp.problem, nlp.nu))
                except SolverError:  # no LQR design for this failure set: every candidate open loop
                    self._after.update({j: (None, None, {"reached": False}) for j in range(len(cands))})
        reach = [i for i in range(len(cands)) if i in self._after and self._after[i][0] is not None]
        return reach + [i for i in range(len(cands)) if i not in reach]

    def for_start(self, index: int, nlp: OcpNlp | None = None) -> list[tuple[PulseCandidate, tuple | None]]:
        """Return ``(candidate, pulse-then-LQR guess or None)`` pulse start ``index`` (0-based) tries, in order.

        With ``nlp`` the candidates are ranked (class notes) and the guess is the one the ranking computed
        (None where it was not computed); without, the search's order and no guesses.

        Parameters
        ----------
        index : int
            The pulse start, 0-based: it tries ranked candidates ``index, index + n_starts, ...``.
        nlp : OcpNlp, optional
            The NLP of the problem, for the ranking by the pulse-then-LQR guesses.

        Returns
        -------
        list of (PulseCandidate, tuple or None)
            Up to :data:`PULSE_TRIES` pairs of a candidate and its pulse-then-LQR guess ``(x, u, info)``
            (:func:`ocp.warmstart.pulse_then_lqr`; ``x`` None where it does not reach the relaxed hover).
        """
        order = self._ranked(nlp) if nlp is not None else list(range(len(self.candidates())))
        picked = order[index :: self.n_starts][:PULSE_TRIES]
        return [(self.candidates()[i], self._after.get(i)) for i in picked]


@dataclass
class StartContext:
    """What a strategy's ``start`` gets besides the NLP.

    Attributes
    ----------
    progress : callable or None
        Receives one-line progress messages.
    pulse_index : int
        Number of ``pulse`` starts that ran before this one (selects the spin-up profiles).
    pulse : PulseSearch or None
        The shared pulse search of the problem (``pulse`` only).
    """

    progress: Callable[[str], None] | None = None
    pulse_index: int = 0
    pulse: PulseSearch | None = field(default=None)


@dataclass(frozen=True)
class Strategy:
    """One initialization strategy: ``start(nlp, context) -> (NlpSolution, list of Stage)``.

    Attributes
    ----------
    name : str
        The ``--strategy`` value.
    description : str
        One line for ``--help`` and the docs.
    start : callable
        ``start(nlp: OcpNlp, context: StartContext)``; raises :class:`~ocp.errors.OcpSolverError` when it
        does not converge, :class:`~ocp.transcription.WallTimeExceeded` when the safety net is reached.
    """

    name: str
    description: str
    start: Callable[[OcpNlp, StartContext], tuple]


def _start_stored(nlp: OcpNlp, ctx: StartContext):
    from .store import find_guess

    g = find_guess(nlp.problem)
    if g is None:
        raise OcpSolverError("no stored guess for this problem")
    stages: list = []
    aligned = subdivision_factor(g[0], nlp.t) > 0  # the stored nodes are nodes of this grid
    sol = refine(nlp, g[0], g[1], g[2], progress=ctx.progress, stages=stages, soft_first=None if aligned else 100.0)
    stages[-1].found_by = g[3].get("found_by")
    if not sol.success:
        raise OcpSolverError(
            f"final stage from the stored guess did not converge ({sol.status})", last=sol, stages=stages
        )
    return sol, stages


def _start_lqr(nlp: OcpNlp, ctx: StartContext):
    return solve_lqr(nlp, progress=ctx.progress)


def _start_beam(nlp: OcpNlp, ctx: StartContext):
    return solve_beam(nlp, progress=ctx.progress)


def _start_state(nlp: OcpNlp, ctx: StartContext):
    return continue_state(nlp, progress=ctx.progress)


def _start_direct(nlp: OcpNlp, ctx: StartContext):
    return solve_direct(nlp, progress=ctx.progress)


def _start_pulse(nlp: OcpNlp, ctx: StartContext):
    """Pulse start ``ctx.pulse_index``: its candidates in turn (:meth:`PulseSearch.for_start`)."""
    search = ctx.pulse if ctx.pulse is not None else PulseSearch(nlp.problem, progress=ctx.progress)
    cands = search.for_start(ctx.pulse_index, nlp)
    if not cands:
        raise NoGuessError(no_pulse_message(nlp.problem))
    errors, stages, last = [], [], None
    for k, (cand, after) in enumerate(cands):
        try:
            label = f"[pulse {ctx.pulse_index + 1}.{k + 1}]"
            sol, st = solve_pulse(nlp, cand, progress=ctx.progress, label=label, after_lqr=after)
            return sol, stages + st
        except WallTimeExceeded:
            raise
        except OcpSolverError as exc:
            errors.append(str(exc))
            stages += exc.stages
            last = exc.last
        except SolverError as exc:  # IPOPT aborted (no iterate)
            errors.append(str(exc))
            last = None
    raise OcpSolverError("; ".join(errors), last=last, stages=stages)


#: The registry: every initialization strategy, by ``--strategy`` name (plus ``auto``, the rule).
STRATEGIES: dict[str, Strategy] = {
    s.name: s
    for s in (
        Strategy(
            "stored",
            "warm start from a stored optimum of the same problem (ocp/data), on a grid that contains its nodes "
            "(soft then hard stage if --intervals gives another grid)",
            _start_stored,
        ),
        Strategy(
            "lqr",
            "closed-loop rollout of the failure-aware relaxed-hover LQR (rejected unless it ends in the relaxed "
            "hover), soft then hard stage",
            _start_lqr,
        ),
        Strategy(
            "beam",
            "beam search of held duties with small roll/pitch rates until the relaxed-hover LQR recovers, then "
            "the LQR; soft stages and a warm-started hard stage (rejected if no searched state is recovered)",
            _start_beam,
        ),
        Strategy(
            "state",
            "continuation in the initial state from the relaxed hover (slower, every stage from a feasible neighbour)",
            _start_state,
        ),
        Strategy("direct", "open-loop rollout under the relaxed-hover duty, soft then hard stage", _start_direct),
        Strategy(
            "pulse",
            "searched spin-up duty profile (then the LQR where that reaches the relaxed hover), soft then "
            "hard stages; the from-rest choice",
            _start_pulse,
        ),
    )
}
if not AutoPolicy().strategies() <= set(STRATEGIES):  # pragma: no cover - a wiring error
    raise RuntimeError("ocp.strategies: the auto policy plans a strategy that is not registered")


def strategy_help() -> str:
    """One paragraph for ``--strategy``: every registered strategy with its description, then ``auto``."""
    items = "; ".join(f"{s.name}: {s.description}" for s in STRATEGIES.values())
    return f"initialization. {items}; {AUTO} (default): {AUTO_RULE}"
