"""The error of a failure-OCP solve that did not converge, with what it reached."""

from __future__ import annotations

from relaxhover.errors import SolverError

__all__ = ["NoGuessError", "OcpSolverError"]


class OcpSolverError(SolverError):
    """A start, or the whole :func:`ocp.solve_triple_failure` call, that did not converge.

    A :class:`~relaxhover.errors.SolverError` (the CLI exits with code 1 and one line), carrying what the
    solver reached as fields.

    Parameters
    ----------
    msg : str
        One-line reason.
    result : OcpResult, optional
        The last iterate as a result (``meta["success"]`` false), for ``relaxhover ocp --keep-failed``;
        set by :func:`ocp.solve_triple_failure` only.
    last : NlpSolution, optional
        The last IPOPT iterate of the failed start (on its grid), if any.
    stages : list of Stage, optional
        The stage records of the failed start (:class:`ocp.initialization.Stage`).

    Attributes
    ----------
    result : OcpResult or None
    last : NlpSolution or None
    stages : list of Stage
    """

    def __init__(self, msg: str, result=None, *, last=None, stages=()):
        super().__init__(msg)
        self.result = result
        self.last = last
        self.stages = list(stages)


class NoGuessError(OcpSolverError):
    """A start whose first guess was rejected before any NLP solve.

    Raised when the guess cannot lead to the relaxed hover: the LQR rollout does not end in it, or no
    searched spin-up profile reaches its rates. The ``auto`` rule of :mod:`ocp.strategies` uses the
    difference: a start that fails this way says something about the initial state, one that fails in
    IPOPT only about the guess.
    """
