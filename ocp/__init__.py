"""Optimal benchmark trajectory for a simultaneous multiple rotor failure (IPOPT, multiple shooting).

The headline use: the optimal control of the one remaining rotor of a quadrotor that loses three
rotors at once in hover, taking it into the relaxed hover with the least loss of altitude
(Beyer et al., EuroGNC 2022, section 5: "the transition could be calculated for three rotor failures
with nonlinear optimal control as a benchmark").

Public API: :func:`solve_triple_failure` (:mod:`ocp.solve`) -> :class:`OcpResult`; a call that does not
converge raises :class:`OcpSolverError`, never a result. The package builds on ``relaxhover`` only; the
``relaxhover ocp`` subcommand and ``analysis`` use it (``docs/architecture.md``).

Modules: :mod:`ocp.problem` (the OCP), :mod:`ocp.interval` (one control interval and its exact
derivatives), :mod:`ocp.transcription` and :mod:`ocp.nlp` (the NLP),
:mod:`ocp.strategies` (the initialization strategies and the ``auto`` rule :data:`AUTO_RULE`),
:mod:`ocp.initialization`, :mod:`ocp.warmstart`, :mod:`ocp.pulse` and :mod:`ocp.store` (first guesses),
:mod:`ocp.validate` (fine re-simulation), :mod:`ocp.accuracy` (the bias of the secondary objective terms and
the stated uncertainty of the loss, ``meta["accuracy"]``), :mod:`ocp.parallel` (the starts as tasks on an
executor), :mod:`ocp.result` (and :func:`format_loss`, the loss rounded to its accuracy), :mod:`ocp.plot`.
Every IPOPT stage is capped by iterations; the wall-time limit is only a safety net that raises. Convergence
and timings of the benchmark cases: ``docs/ocp.md``; the from-hover case with the physical gyro sign:
``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

from .errors import OcpSolverError
from .problem import OBJECTIVES, TerminalTolerances, TripleFailureProblem, make_problem
from .result import OcpResult, format_loss
from .solve import DEFAULTS, QUICK, solve_triple_failure
from .strategies import AUTO_RULE, FALLBACKS_REST, FALLBACKS_SPINNING, STRATEGIES, Strategy

__all__ = [
    "OcpSolverError",
    "OBJECTIVES",
    "STRATEGIES",
    "AUTO_RULE",
    "FALLBACKS_SPINNING",
    "FALLBACKS_REST",
    "QUICK",
    "DEFAULTS",
    "OcpResult",
    "format_loss",
    "Strategy",
    "TerminalTolerances",
    "TripleFailureProblem",
    "make_problem",
    "solve_triple_failure",
]
