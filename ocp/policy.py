"""The ``auto`` rule of ``relaxhover ocp`` as a pure policy: which starts run, in which order, what follows a failure.

The policy only plans: it never builds an NLP or runs IPOPT (the strategies of :mod:`ocp.strategies` make
the first guesses and run the stages; :mod:`ocp.solve` runs the plan). Its decisions depend only on the
chosen strategy, the number of starts, whether the initial state spins and whether a stored optimum exists,
and on the kind of each failed start, so they are unit-tested without a solver and give the same starts
wherever the starts run.

The rule (:data:`AUTO_RULE`, the ``--strategy`` help):

1. ``stored`` if a stored optimum of the same problem exists (:mod:`ocp.store`); if it does not converge,
   the from-scratch choice below takes its place;
2. a spinning initial state: ``lqr`` (the closed-loop rollout under the relaxed-hover LQR), then
   :data:`FALLBACKS_SPINNING`, each taking the place of a failed start; when the LQR rollout does not end in
   the relaxed hover (its guess is rejected before IPOPT runs), the searches :data:`SEARCHES` decide next;
3. otherwise (from rest): ``pulse`` (``--starts K`` runs K different spin-up profiles), then
   :data:`FALLBACKS_REST`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "AUTO",
    "AUTO_RULE",
    "FALLBACKS_REST",
    "FALLBACKS_SPINNING",
    "SEARCHES",
    "AutoPolicy",
    "StartPlan",
]

#: Name of the rule that picks the strategies.
AUTO = "auto"
#: ``auto`` from a spinning state: after ``lqr``, these in order (a failed start is replaced by the next).
FALLBACKS_SPINNING = ("state", "direct", "pulse", "beam")
#: ``auto`` from rest: after ``pulse``, these in order (further starts of ``--starts K``).
FALLBACKS_REST = ("lqr", "state", "direct")
#: ``auto`` from a spinning state the LQR rollout does not recover from: these decide, in this order.
SEARCHES = ("beam", "pulse")


@dataclass
class StartPlan:
    """The starts of one solve.

    Attributes
    ----------
    order : list of str
        Strategy of every possible start, in plan order (``pulse`` repeated for several spin-up profiles).
    n_run : int
        Starts to run (more when a failed start is replaced, see :meth:`AutoPolicy.after_failure`).
    n_pulse : int
        Pulse profiles searched for (``--starts K`` of ``--strategy pulse``, else 1).
    replace_failed : bool
        ``auto`` from a spinning state: a failed start is replaced by the next of the order.
    stored_fallback : bool
        ``auto`` with a stored optimum: if it fails, the from-scratch choice runs.
    replace_limit : int
        No replacement beyond this index of the order (set when the searches take over).
    stored_intervals : int or None
        Control intervals of the stored optimum (for the grid it is re-converged on).
    """

    order: list
    n_run: int
    n_pulse: int
    replace_failed: bool
    stored_fallback: bool
    replace_limit: int = 1 << 30
    stored_intervals: int | None = None


@dataclass(frozen=True)
class AutoPolicy:
    """The ``auto`` rule (module docstring), with its fallback orders as data.

    Attributes
    ----------
    fallbacks_spinning, fallbacks_rest : tuple of str
        The orders after the first choice, from a spinning state and from rest.
    searches : tuple of str
        The strategies that decide when the LQR rollout misses the relaxed hover.
    """

    fallbacks_spinning: tuple = field(default=FALLBACKS_SPINNING)
    fallbacks_rest: tuple = field(default=FALLBACKS_REST)
    searches: tuple = field(default=SEARCHES)

    def strategies(self) -> set:
        """Every strategy name the policy can plan (checked against the registry by :mod:`ocp.strategies`)."""
        return {"stored", "lqr", "pulse", *self.fallbacks_spinning, *self.fallbacks_rest, *self.searches}

    def describe(self) -> str:
        """Return the rule in one line (the ``auto`` entry of the ``--strategy`` help)."""
        then = ", ".join(s for s in self.fallbacks_spinning if s not in self.searches[:1])
        return (
            f"stored, else lqr (spinning x0; then {then}; {' then '.join(self.searches)} if the LQR rollout "
            f"misses the relaxed hover), else pulse (then {', '.join(self.fallbacks_rest)})"
        )

    def plan(
        self, strategy: str, starts: int, spinning: bool, has_guess: bool, stored_intervals: int | None = None
    ) -> StartPlan:
        """Order the starts: the chosen strategy first (``auto``: the rule), then the others.

        Parameters
        ----------
        strategy : str
            ``"auto"`` or a strategy name.
        starts : int
            Starts asked for (``--starts K``).
        spinning : bool
            The initial state spins (:func:`ocp.strategies.is_spinning`).
        has_guess : bool
            A stored optimum of the problem exists and may be used (not ``--from-scratch``).
        stored_intervals : int, optional
            Its control intervals.

        Returns
        -------
        StartPlan
        """
        scratch = "lqr" if spinning else "pulse"
        stored_fallback = strategy == AUTO and has_guess
        replace_failed = strategy == AUTO and spinning
        if strategy == AUTO:
            strategy = "stored" if has_guess else scratch
        n_pulse = int(starts) if strategy == "pulse" else 1  # pulse starts use different spin-up profiles
        fallbacks = self.fallbacks_spinning if spinning else self.fallbacks_rest
        rest = ("stored", scratch) + tuple(s for s in fallbacks if s != scratch)
        order = [strategy] * n_pulse + [s for s in rest if s != strategy and (s != "stored" or has_guess)]
        n_run = min(int(starts), len(order))
        return StartPlan(order, n_run, n_pulse, replace_failed, stored_fallback, stored_intervals=stored_intervals)

    def after_failure(self, plan: StartPlan, i: int, strategy: str, kind: str, n_run: int) -> int:
        """Return the number of starts to run after start ``i`` failed (``plan.order`` may be rewritten).

        Parameters
        ----------
        plan : StartPlan
            The plan being run (its ``order`` and ``replace_limit`` are updated in place).
        i : int
            Index of the failed start in ``plan.order``.
        strategy : str
            Its strategy.
        kind : str
            How it failed: ``"no_guess"`` (its first guess was rejected before IPOPT ran, e.g. the LQR rollout
            missed the relaxed hover) or another outcome kind (IPOPT did not converge).
        n_run : int
            Starts to run so far.

        Returns
        -------
        int
            Starts to run from now on.
        """
        if plan.replace_failed and strategy == "lqr" and kind == "no_guess":
            # spinning x0 the LQR does not recover from: the searches decide; the continuations from the
            # relaxed hover do not reach such a state (docs/ocp.md)
            searches = list(self.searches)
            plan.order = plan.order[: i + 1] + searches + [s for s in plan.order[i + 1 :] if s not in searches]
            plan.replace_limit = i + 1 + len(searches)
            return max(n_run, i + 2)
        if plan.replace_failed and n_run < min(len(plan.order), plan.replace_limit):
            return n_run + 1  # spinning x0: the next fallback takes the failed start's place
        if i == 0 and plan.stored_fallback and n_run == 1 and len(plan.order) > 1:
            return 2  # a stored guess that does not converge here falls back to the from-scratch strategy
        return n_run


#: The rule of ``--strategy auto`` in one line (generated from :class:`AutoPolicy`).
AUTO_RULE = AutoPolicy().describe()
