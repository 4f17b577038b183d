"""Starts of :func:`ocp.solve_triple_failure` as independent tasks: one start = one picklable function call.

A start is fully defined by the problem (:class:`StartSpec`: the arguments of :func:`ocp.problem.make_problem`,
the kept pulse candidates, the number of pulse starts of the plan) and its key ``(strategy, pulse_index)``;
:func:`run_start` rebuilds the problem and its NLP (gcc-compiled interval functions come from the on-disk
cache) and runs that start, so its outcome does not depend on the process it runs in, on the other starts or
on the order in which they finish. :func:`ocp.solve_triple_failure` uses it with an ``executor``: any object
with ``submit(fn, *args)`` returning a future with ``.result()`` (``concurrent.futures.ProcessPoolExecutor``,
``analysis.survival.executors.ProcessExecutor`` / ``DaskExecutor``, a ``distributed.Client``); :func:`process_pool`
makes a local one. Without an executor the starts run in the calling process on one shared NLP (the same
numbers: ``tests/test_ocp_parallel.py``).

A worker caches the last problem it built (its NLP and pulse search), so several starts of one problem on one
worker build it once.
"""

from __future__ import annotations

import hashlib
import pickle
import sys
import time
from dataclasses import dataclass, field

from relaxhover.errors import SolverError

from .errors import NoGuessError, OcpSolverError
from .transcription import NlpSolution, WallTimeExceeded

__all__ = ["StartOutcome", "StartSpec", "attempt_start", "process_pool", "run_start"]


@dataclass(frozen=True, eq=False)
class StartSpec:
    """Everything a worker needs to rebuild the NLP of a call and run any of its starts.

    Attributes
    ----------
    vehicle : relaxhover.vehicle.Vehicle
    problem : dict
        Keyword arguments of :func:`ocp.problem.make_problem` (``intervals`` and ``substeps`` explicit).
    n_pulse : int
        Pulse starts of the plan (:class:`ocp.strategies.PulseSearch` ``n_starts``).
    pulse_candidates : list of PulseCandidate, optional
        The candidates the caller's pulse search kept (None: the worker searches, if a pulse start needs it).
    jit : bool
    """

    vehicle: object
    problem: dict
    n_pulse: int
    pulse_candidates: list | None = None
    jit: bool = True

    def digest(self) -> str:
        """Content hash (the worker-side cache key)."""
        return hashlib.sha256(pickle.dumps(self)).hexdigest()


@dataclass
class StartOutcome:
    """What one start returned: a converged solution, or why not (never raised across processes).

    Attributes
    ----------
    strategy : str
    pulse_index : int
    sol : NlpSolution or None
        The final stage's solution (IPOPT success) or None.
    stages : list of Stage
    wall_s : float
    error : str or None
    kind : str
        ``"ok"``, ``"error"`` (an OcpSolverError / SolverError), ``"no_guess"`` (a NoGuessError: the first
        guess was rejected before IPOPT) or ``"walltime"`` (the safety net; the call raises).
    last : NlpSolution or None
        The last iterate of a failed start.
    log : list of str
        The start's progress lines (not the per-iteration ones).
    """

    strategy: str
    pulse_index: int
    sol: NlpSolution | None
    stages: list
    wall_s: float
    error: str | None = None
    kind: str = "ok"
    last: NlpSolution | None = None
    log: list = field(default_factory=list)


def attempt_start(nlp, strategy: str, ctx) -> StartOutcome:
    """Run start ``strategy`` (:data:`ocp.strategies.STRATEGIES`) on ``nlp``; every solver failure is an outcome.

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem.
    strategy : str
        A name of :data:`ocp.strategies.STRATEGIES`.
    ctx : StartContext
        Progress sink, pulse index and shared pulse search of the start (:class:`ocp.strategies.StartContext`).

    Returns
    -------
    StartOutcome
        ``kind`` ``"ok"`` with the solution, or ``"walltime"``, ``"no_guess"`` or ``"error"`` with the
        message (and, for an :class:`~ocp.errors.OcpSolverError`, its last iterate and stage records);
        ``wall_s`` is the start's wall time, s.
    """
    from .strategies import STRATEGIES

    t1 = time.perf_counter()
    try:
        sol, stages = STRATEGIES[strategy].start(nlp, ctx)
        return StartOutcome(strategy, ctx.pulse_index, sol, stages, time.perf_counter() - t1)
    except WallTimeExceeded as exc:
        return StartOutcome(strategy, ctx.pulse_index, None, [], time.perf_counter() - t1, str(exc), "walltime")
    except SolverError as exc:
        last, stages = (exc.last, exc.stages) if isinstance(exc, OcpSolverError) else (None, [])
        kind = "no_guess" if isinstance(exc, NoGuessError) else "error"
        return StartOutcome(strategy, ctx.pulse_index, None, stages, time.perf_counter() - t1, str(exc), kind, last)


_CACHE: dict = {}  # worker side: digest -> (nlp, pulse search) of the last problem built


def _built(spec: StartSpec):
    from .nlp import OcpNlp
    from .problem import make_problem
    from .strategies import PulseSearch

    key = spec.digest()
    if key not in _CACHE:
        _CACHE.clear()
        pb = make_problem(spec.vehicle, **spec.problem)
        _CACHE[key] = (OcpNlp(pb, jit=spec.jit), PulseSearch(pb, spec.n_pulse, candidates=spec.pulse_candidates))
    return _CACHE[key]


def run_start(spec: StartSpec, strategy: str, pulse_index: int, deadline_epoch=None, echo: str | None = None):
    """Run one start of ``spec`` in this process (the task function of the parallel starts).

    Parameters
    ----------
    spec : StartSpec
        The problem of the call (the worker rebuilds its NLP, or reuses the one it built last).
    strategy : str
        A name of :data:`ocp.strategies.STRATEGIES`.
    pulse_index : int
        Pulse starts before this one in the plan (which spin-up profiles a ``pulse`` start tries).
    deadline_epoch : float, optional
        The call's wall-time safety net as a ``time.time()`` value (comparable across processes and machines).
    echo : str, optional
        Prefix: also write the start's progress lines (not the per-iteration ones) to stderr as they come.

    Returns
    -------
    StartOutcome
        The outcome of :func:`attempt_start`, with the start's progress lines in ``log``.
    """
    from .strategies import StartContext

    nlp, pulse = _built(spec)
    nlp.tr.deadline = None if deadline_epoch is None else time.perf_counter() + (deadline_epoch - time.time())
    log: list = []

    def progress(msg):
        if " iter " in msg:
            return
        log.append(msg)
        if echo is not None:
            sys.stderr.write(f"{echo} {msg}\n")
            sys.stderr.flush()

    out = attempt_start(nlp, strategy, StartContext(progress=progress, pulse_index=int(pulse_index), pulse=pulse))
    out.log = log
    return out


def process_pool(workers: int):
    """Return a local ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes (``spawn``)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    return ProcessPoolExecutor(max_workers=int(workers), mp_context=get_context("spawn"))
