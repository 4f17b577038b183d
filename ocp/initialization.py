"""Initialization strategies for the non-convex failure OCP (continuation with warm starts).

``lqr`` (the ``auto`` choice from a spinning state): one soft-penalty stage from the closed-loop rollout
of the relaxed-hover LQR (:mod:`ocp.warmstart`), then the hard problem; rejected (OcpSolverError, the caller
falls back) when the rollout does not end in the relaxed hover.

``state``: continuation in the initial state:
``x0(alpha)`` blends the relaxed hover (alpha = 1, trivially optimal with zero loss) and the given
initial state (alpha = 0) (rates, rotor speeds, velocity linearly; attitude by quaternion slerp),
alpha lowered along :data:`STATE_SCHEDULE`, each stage warm-started (primal and dual) from the last.
A stage that fails is retried from the last converged one at half the step, down to ``min_step``.

``direct``: one soft-penalty stage from the open-loop rollout of ``x0`` under the relaxed-hover duty,
then the hard problem. That rollout can end in the fast flat tumble of the one-rotor dynamics (hundreds
of rad/s, far beyond what the grid resolves), so it is a fallback only.

``pulse`` (the ``auto`` choice from a non-spinning state): a spin-up duty profile found by the batched
search of :mod:`ocp.pulse` (a pulse, a coast, full duty, then the relaxed-hover duty; its rollout ends at
the relaxed-hover rates but falls with a tilted axis), followed by the LQR where that ends in the relaxed
hover, is the first guess; soft stages, then the hard problem (:func:`solve_pulse`). Convergence from
the hover for each gyro sign: ``docs/ocp.md`` and ``docs/ocp-from-hover.md``.

:func:`refine` re-solves a solution of one grid on another (the validation-driven refinement and the
``stored`` warm start of :mod:`ocp.strategies`).

The intermediate stages use :data:`STAGE_IPOPT` (tight feasibility, loose optimality); the final stage
:data:`FINAL_IPOPT`. The first stage uses a soft terminal penalty, then the hard terminal constraints of
:mod:`ocp.problem`. Every IPOPT return status is checked; a strategy that cannot reach its final
stage raises :class:`~ocp.errors.OcpSolverError` carrying the last iterate and the stage records.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from relaxhover.errors import SolverError

from .errors import NoGuessError, OcpSolverError
from .nlp import OcpNlp
from .problem import state_scale
from .pulse import PulseCandidate
from .transcription import NlpSolution

__all__ = [
    "CONTINUATION_MAX_ITER",
    "FINAL_IPOPT",
    "LQR_FIRST_MAX_ITER",
    "MONOTONE",
    "WARM",
    "STAGE_IPOPT",
    "STATE_SCHEDULE",
    "Stage",
    "bisecting_continuation",
    "blend_state",
    "continue_state",
    "solve_direct",
    "solve_lqr",
    "solve_pair",
    "solve_pulse",
    "subdivide",
    "subdivision_factor",
    "slerp",
    "regrid",
    "refine",
]

#: IPOPT settings of the final stage (the reported optimum): scaled KKT error and constraint violation
#: (shooting defects in scaled units, terminal residuals in tolerance units) at most 1e-4. A tighter
#: tolerance spends its iterations on the flat secondary terms of a zero-loss optimum, not on the loss
#: (docs/ocp.md, "Final tolerance").
FINAL_IPOPT = {
    "max_iter": 2000,
    "tol": 1e-4,
    "constr_viol_tol": 1e-4,
    "acceptable_constr_viol_tol": 1e-4,  # an "acceptable" exit (IPOPT's) keeps the same feasibility
}
#: Intermediate continuation stages only need a good warm start: looser optimality, tight feasibility.
STAGE_IPOPT = {
    "max_iter": 500,
    "tol": 1e-4,
    "acceptable_tol": 1e-3,
    "acceptable_constr_viol_tol": 1e-7,
    "acceptable_iter": 5,
}
#: Soft-stage barrier of the LQR strategy's second attempt. From an LQR rollout that already holds the
#: altitude (a zero-loss optimum) IPOPT's adaptive barrier can drop mu by orders of magnitude within a few
#: iterations and then crawl with short steps to the cap, in the soft stage or in the hard stage after it; from the
#: soft point of a monotone barrier started at 1e-3 both converge (docs/ocp.md, "Zero-loss optima").
MONOTONE = {"mu_strategy": "monotone", "mu_init": 1e-3}
#: Iteration caps (soft, hard) of the LQR strategy's first attempt (adaptive barrier); a stage that reaches
#: its cap starts the second attempt from the same rollout (:data:`MONOTONE`, caps 1000 and 2000).
LQR_FIRST_MAX_ITER = (400, 1000)
WARM = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}


@dataclass
class Stage:
    """Record of one IPOPT stage of an initialization strategy (``meta["initialization"]["stages"]``).

    Attributes
    ----------
    kind : str
        Strategy or step that ran the stage (``"lqr"``, ``"state"``, ``"direct"``, ``"pulse"``, ``"refine"``).
    value : float
        Its parameter: the continuation value (alpha), the soft terminal weight (0 for the hard stage) or,
        for ``refine``, the number of intervals.
    hard : bool
        Hard terminal constraints (else a soft terminal penalty).
    status : str
        IPOPT return status.
    success : bool
    iterations : int
    wall_s : float
        Wall time of the IPOPT call, s.
    objective : float
    max_altitude_loss : float
        m, of the stage's trajectory.
    rollout : dict, optional
        ``lqr``: the acceptance record of the LQR rollout (:func:`ocp.warmstart.lqr_guess`).
    pulse : dict, optional
        ``pulse``: the spin-up profile (family, rate error, parameters, LQR after the pulse).
    found_by : str, optional
        ``stored``: the strategy that found the stored optimum.
    """

    kind: str
    value: float
    hard: bool
    status: str
    success: bool
    iterations: int
    wall_s: float
    objective: float
    max_altitude_loss: float
    rollout: dict | None = None
    pulse: dict | None = None
    found_by: str | None = None

    def to_json(self) -> dict:
        """Return the record as a JSON-able dict (the optional fields only when set)."""
        d = dataclasses.asdict(self)
        return {k: v for k, v in d.items() if v is not None or k not in ("rollout", "pulse", "found_by")}


def slerp(q0, q1, a: float) -> np.ndarray:
    """Quaternion spherical interpolation from ``q0`` (a=0) to ``q1`` (a=1), shortest arc.

    Parameters
    ----------
    q0, q1 : (4,) array_like
        Unit attitude quaternions ``q_bg``, scalar first (docs/model.md §M1); ``q1`` is negated if that
        shortens the arc.
    a : float
        Interpolation parameter, 0 to 1 (dimensionless).

    Returns
    -------
    (4,) ndarray
        The interpolated quaternion (a copy of ``q0`` when the two are less than 1e-9 rad apart).
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    d = min(d, 1.0)
    th = np.arccos(d)
    if th < 1e-9:
        return q0.copy()
    return (np.sin((1 - a) * th) * q0 + np.sin(a * th) * q1) / np.sin(th)


def _log(progress, msg):
    if progress is not None:
        progress(msg)


def _record(stages, kind, value, sol: NlpSolution, nlp: OcpNlp, hard):
    stages.append(
        Stage(
            kind=kind,
            value=float(value),
            hard=bool(hard),
            status=sol.status,
            success=bool(sol.success),
            iterations=sol.iterations,
            wall_s=round(sol.wall_s, 3),
            objective=sol.objective,
            max_altitude_loss=nlp.max_altitude_loss(sol.x),
        )
    )


def _first_guess(nlp: OcpNlp, u_ub, x0=None):
    """Rollout from ``x0`` under the relaxed-hover duty of the working rotors (others at their bound)."""
    pb = nlp.problem
    u = np.zeros((nlp.nu, nlp.N))
    for j in range(nlp.nu):
        u[j] = pb.equilibrium.duty[j] if j in pb.working else 0.0
    u = np.minimum(u, u_ub)
    x0v = pb.x0 if x0 is None else x0
    return nlp.rollout(u, x0v), u


def solve_pair(nlp, gx, gu, u_ub, x0, ipopt, progress, label, penalty, stages, kind, value, soft_first, lam=None):
    """Soft stage (optional, ``soft_first``) then hard stage from its result; returns the hard solution.

    Both stages are recorded in ``stages`` as ``Stage(kind, value, ...)``; ``lam = (lam_g, lam_x)`` warm-starts
    the stages (primal and dual) with the :data:`WARM` IPOPT options. ``u_ub`` (nu, N) bounds the duty,
    ``x0`` overrides the initial state.

    Parameters
    ----------
    nlp : OcpNlp
        The NLP to solve.
    gx : (nx, N+1) ndarray
        Guess of the plant states on the grid (unscaled, :class:`relaxhover.plant.StateLayout` order, SI).
    gu : (nu, N) ndarray
        Guess of the duty cycles of all rotors (dimensionless).
    u_ub : (nu, N) ndarray
        Upper duty bounds per rotor and interval (dimensionless).
    x0 : (nx,) ndarray or None
        Initial plant state of both stages; None: the problem's.
    ipopt : dict
        IPOPT options of both stages (the :data:`WARM` options are added when ``lam`` is given).
    progress : callable or None
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    label : str
        Stage label of the progress lines (``label + " soft"`` for the soft stage).
    penalty : float
        Weight W of the soft terminal penalty of the soft stage (objective units, m for ``max-altitude-loss``).
    stages : list of Stage
        Records to which both stages are appended.
    kind : str
        ``Stage.kind`` of the records.
    value : float
        ``Stage.value`` of the records (e.g. the continuation value alpha).
    soft_first : bool
        Run the soft stage first; the hard stage starts from its result if it converged, else from the guess.
    lam : (ndarray, ndarray), optional
        Multipliers ``(lam_g, lam_x)`` of a previous solve of ``nlp`` for a primal-dual warm start.

    Returns
    -------
    NlpSolution
        The hard stage's solution; its ``success`` is not checked here.
    """
    if lam is not None:
        ipopt = dict(ipopt, **WARM)
    if soft_first:
        s = nlp.solve(
            gx, gu, penalty=penalty, hard=False, u_ub=u_ub, x0=x0, ipopt=ipopt, progress=progress, label=label + " soft"
        )
        _record(stages, kind, value, s, nlp, False)
        _log(progress, f"{label} soft: {s.status}, {s.iterations} it, loss {nlp.max_altitude_loss(s.x):.3f} m")
        if s.success:
            gx, gu = s.x, s.u
    s = nlp.solve(
        gx, gu, penalty=0.0, hard=True, u_ub=u_ub, x0=x0, ipopt=ipopt, progress=progress, label=label, lam=lam
    )
    _record(stages, kind, value, s, nlp, True)
    _log(progress, f"{label}: {s.status}, {s.iterations} it, {s.wall_s:.1f} s, loss {nlp.max_altitude_loss(s.x):.3f} m")
    return s


STATE_SCHEDULE = (1.0, 0.8, 0.6, 0.45, 0.35, 0.27, 0.22, 0.18, 0.15, 0.12, 0.09, 0.06, 0.04, 0.02, 0.0)


#: Deterministic cap of a whole continuation: total IPOPT iterations over all its stages.
CONTINUATION_MAX_ITER = 2500


def bisecting_continuation(
    schedule, solve_stage, *, name, min_step, on_stage=None, initial=None, stages=None, max_iter=CONTINUATION_MAX_ITER
):
    """Drive a continuation over the decreasing parameter values ``schedule`` (ending at the real problem).

    ``solve_stage(value, current) -> NlpSolution`` solves one stage warm-started from the last converged
    ``current`` (None for the first). A failed stage is retried halfway between the last converged value
    and the failed one, down to steps of ``min_step``. Every stage is capped by IPOPT iterations only, so
    the path (and the result) does not depend on the machine load. ``initial = (value, NlpSolution)``
    resumes from a converged stage. Returns the converged solution of the last value; raises
    :class:`~ocp.errors.OcpSolverError` (carrying the last iterate and the caller's stage records
    ``stages``) when the step gets too small or the stages together have used more than ``max_iter``
    IPOPT iterations.

    Parameters
    ----------
    schedule : sequence of float
        Decreasing continuation values (dimensionless); 0.0 is appended if it is not the last.
    solve_stage : callable
        ``solve_stage(value, current) -> NlpSolution``.
    name : str
        Name of the continuation in the error messages.
    min_step : float
        Smallest step of the bisection: a stage that fails when half the step from the last converged value is
        below this (or that fails before any stage converged) stops the continuation.
    on_stage : callable, optional
        ``on_stage(value, NlpSolution)``, called after every converged stage.
    initial : (float, NlpSolution), optional
        A converged stage to resume from; the schedule is cut to the values below it.
    stages : list of Stage, optional
        The caller's stage records (``solve_stage`` appends to them): their iterations count against
        ``max_iter`` and the error carries them. None: a new empty list, so the cap does not apply.
    max_iter : int
        Cap on the total IPOPT iterations of ``stages``.

    Returns
    -------
    NlpSolution
        The converged solution at the last value (0), or the solution of ``initial`` if no value of the
        schedule lies below it.

    Raises
    ------
    OcpSolverError
        The step got too small, or the stages used more than ``max_iter`` iterations.
    """
    stages = [] if stages is None else stages
    sched = [float(v) for v in schedule]
    if sched[-1] != 0.0:
        sched.append(0.0)
    prev, cur = (None, None) if initial is None else (float(initial[0]), initial[1])
    if prev is not None:
        sched = [v for v in sched if v < prev]
    i = 0
    s = None
    while i < len(sched):
        value = sched[i]
        s = solve_stage(value, cur)
        if s.success:
            cur, prev = s, value
            i += 1
            if on_stage is not None:
                on_stage(value, s)
        else:
            if prev is None or (prev - value) / 2 < min_step:
                raise OcpSolverError(
                    f"{name} continuation stopped at {value:.4g} ({s.status}); last converged {prev}",
                    last=s,
                    stages=stages,
                )
            sched.insert(i, 0.5 * (prev + value))
        used = sum(int(st.iterations) for st in stages)
        if used > max_iter and i < len(sched):
            raise OcpSolverError(
                f"{name} continuation stopped after {used} IPOPT iterations (cap {max_iter}) at "
                f"{value:.4g}; last converged {prev}",
                last=s,
                stages=stages,
            )
    return cur


def blend_state(x_eq, x_target, a, lay):
    """Return the initial state of the state continuation at ``a``: ``x_target`` (a = 0) to ``x_eq`` (a = 1).

    Rates, rotor speeds and velocity linearly, the attitude quaternion by :func:`slerp`; the position is
    the target's. ``lay`` is the plant's :class:`~relaxhover.plant.StateLayout`.

    Parameters
    ----------
    x_eq : (nx,) ndarray
        Plant state on the relaxed hover (:meth:`relaxhover.equilibrium.Equilibrium.plant_state`; SI, FRD
        body rates and velocity, NED position).
    x_target : (nx,) ndarray
        The problem's initial plant state (same layout).
    a : float
        Continuation value alpha, 0 to 1 (dimensionless).
    lay : relaxhover.plant.StateLayout
        The plant's state layout.

    Returns
    -------
    (nx,) ndarray
        The blended initial state.
    """
    x = (1 - a) * x_target + a * x_eq
    x[lay.quaternion_bg] = slerp(x_target[lay.quaternion_bg], x_eq[lay.quaternion_bg], a)
    x[lay.position_ned] = x_target[lay.position_ned]
    return x


def continue_state(
    nlp: OcpNlp,
    schedule=STATE_SCHEDULE,
    min_step=1e-3,
    ipopt=None,
    progress=None,
    penalty=10.0,
    on_stage=None,
    initial=None,
):
    """Continuation in the initial state from the relaxed hover (alpha = 1) to ``problem.x0`` (alpha = 0).

    ``initial = (alpha, NlpSolution)`` resumes from a converged stage (the schedule is cut below alpha).

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem; each stage re-solves it with another initial state (:func:`blend_state`).
    schedule : sequence of float
        Decreasing values of alpha (1: the relaxed hover, 0: ``problem.x0``; dimensionless).
    min_step : float
        Smallest alpha step of the bisection (:func:`bisecting_continuation`).
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the stages at alpha > 0) and :data:`FINAL_IPOPT`
        (alpha = 0).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    penalty : float
        Weight W of the soft terminal penalty of the first stage's soft stage (objective units); the later
        stages are hard only, warm-started primal-dual from the last converged one.
    on_stage : callable, optional
        ``on_stage(alpha, NlpSolution)``, called after every converged stage.
    initial : (float, NlpSolution), optional
        A converged stage ``(alpha, solution)`` to resume from.

    Returns
    -------
    sol : NlpSolution
        The converged solution at alpha = 0 (the real problem).
    stages : list of Stage
        The records of the stages run by this call (``kind = "state"``, ``value = alpha``).

    Raises
    ------
    OcpSolverError
        The continuation stopped (:func:`bisecting_continuation`).
    """
    pb = nlp.problem
    lay = nlp.lay
    x_eq = pb.equilibrium.plant_state()
    stages: list = []
    ub = nlp.failed_duty_bound()

    def stage(a, cur):
        x0 = blend_state(x_eq, pb.x0, a, lay)
        label = f"[state alpha={a:.3f}]"
        opts = dict(FINAL_IPOPT if a == 0.0 else STAGE_IPOPT, **(ipopt or {}))
        if cur is None:
            gx, gu = _first_guess(nlp, ub, x0)
            return solve_pair(nlp, gx, gu, ub, x0, opts, progress, label, penalty, stages, "state", a, True)
        gx = cur.x.copy()
        gx[:, 0] = x0
        return solve_pair(
            nlp,
            gx,
            cur.u,
            ub,
            x0,
            opts,
            progress,
            label,
            penalty,
            stages,
            "state",
            a,
            False,
            lam=(cur.lam_g, cur.lam_x),
        )

    sol = bisecting_continuation(
        schedule, stage, name="state (alpha)", min_step=min_step, on_stage=on_stage, initial=initial, stages=stages
    )
    return sol, stages


def _soft_then_hard(
    nlp: OcpNlp,
    gx,
    gu,
    penalties,
    max_iters,
    *,
    name,
    label,
    ipopt,
    progress,
    warm_hard=False,
    soft_ipopt=None,
    hard_max_iter=None,
):
    """Solve soft stages with terminal weights ``penalties``, then the hard problem.

    Each soft stage runs at most ``max_iters`` iterations (with the extra IPOPT options ``soft_ipopt``);
    each stage after the first is warm-started from the last. ``warm_hard``: the hard stage too,
    primal-dual (:data:`WARM`: the last soft stage's multipliers and a small initial barrier), for a last
    soft stage that already meets the terminal conditions; ``hard_max_iter`` caps it (default
    :data:`FINAL_IPOPT`'s). Raises :class:`~ocp.errors.OcpSolverError` (``last``, ``stages``) at the first
    failed stage.
    """
    stages: list = []
    lam = None
    for pen, n_it in zip(penalties, max_iters, strict=True):
        opts = dict(STAGE_IPOPT, **(soft_ipopt or {}), **(ipopt or {}))
        opts["max_iter"] = int(n_it)
        s = nlp.solve(
            gx, gu, penalty=pen, hard=False, ipopt=opts, progress=progress, label=f"{label} soft {pen:g}", lam=lam
        )
        _record(stages, name, pen, s, nlp, False)
        _log(
            progress,
            f"{label} soft {pen:g}: {s.status}, {s.iterations} it, {s.wall_s:.1f} s, loss "
            f"{nlp.max_altitude_loss(s.x):.3f} m",
        )
        if not s.success:
            raise OcpSolverError(
                f"{name} strategy: soft stage (weight {pen:g}) did not converge ({s.status})", last=s, stages=stages
            )
        gx, gu, lam = s.x, s.u, (s.lam_g, s.lam_x)
    opts = dict(FINAL_IPOPT, **(WARM if warm_hard and lam is not None else {}), **(ipopt or {}))
    if hard_max_iter is not None:
        opts["max_iter"] = int(hard_max_iter)
    s = nlp.solve(gx, gu, hard=True, ipopt=opts, progress=progress, label=label, lam=lam if warm_hard else None)
    _record(stages, name, 0.0, s, nlp, True)
    _log(progress, f"{label}: {s.status}, {s.iterations} it, {s.wall_s:.1f} s, loss {nlp.max_altitude_loss(s.x):.3f} m")
    if not s.success:
        raise OcpSolverError(f"{name} strategy: final stage did not converge ({s.status})", last=s, stages=stages)
    return s, stages


def solve_direct(nlp: OcpNlp, ipopt=None, progress=None, penalty=10.0):
    """Soft stage from the relaxed-hover-duty rollout of ``x0``, then the hard problem (module docstring).

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem.
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the soft stage, capped at 1000 iterations) and
        :data:`FINAL_IPOPT` (the hard stage).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    penalty : float
        Weight W of the soft terminal penalty (objective units).

    Returns
    -------
    sol : NlpSolution
        The converged hard stage.
    stages : list of Stage
        The records of both stages (``kind = "direct"``).

    Raises
    ------
    OcpSolverError
        A stage did not converge (``last``, ``stages``).
    """
    gx, gu = _first_guess(nlp, nlp.failed_duty_bound())
    return _soft_then_hard(
        nlp, gx, gu, (penalty,), (1000,), name="direct", label="[direct]", ipopt=ipopt, progress=progress
    )


def solve_lqr(nlp: OcpNlp, ipopt=None, progress=None, penalty=10.0, controller=None):
    """Soft stage from the closed-loop LQR rollout of ``x0`` (:mod:`ocp.warmstart`), then the hard problem.

    Two attempts from the same rollout: the first with IPOPT's adaptive barrier and the caps
    :data:`LQR_FIRST_MAX_ITER`; if one of its stages reaches its cap, the second with the soft stage's
    barrier :data:`MONOTONE` and the hard stage warm-started primal-dual from the soft one (:data:`WARM`).
    Both are recorded in the stages.

    Raises OcpSolverError (no result) when the rollout does not end in the relaxed hover (the acceptance rule
    of :func:`ocp.warmstart.lqr_guess`), so that the caller falls back to another strategy.

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem.
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the soft stage) and :data:`FINAL_IPOPT` (the hard
        stage).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    penalty : float
        Weight W of the soft terminal penalty (objective units).
    controller : relaxhover.control.LqrController, optional
        The relaxed-hover LQR (default: :func:`ocp.warmstart.lqr_controller` of ``nlp``).

    Returns
    -------
    sol : NlpSolution
        The converged hard stage.
    stages : list of Stage
        The records of every stage of both attempts (``kind = "lqr"``); the first carries the rollout's
        acceptance record (``rollout``).

    Raises
    ------
    NoGuessError
        The rollout does not end in the relaxed hover (an :class:`~ocp.errors.OcpSolverError`).
    OcpSolverError
        A stage did not converge (other than at its iteration cap in the first attempt).
    SolverError
        No LQR design exists for the failure set (:func:`ocp.warmstart.lqr_controller`).
    """
    from .warmstart import lqr_guess

    gx, gu, info = lqr_guess(nlp, controller)
    _log(
        progress,
        f"[lqr] rollout {'reaches' if info['reached'] else 'does not reach'} the relaxed hover"
        + (f" (loss {info['max_altitude_loss']:.3f} m)" if info["reached"] else ""),
    )
    if not info["reached"]:
        raise NoGuessError("lqr strategy: the LQR rollout does not end in the relaxed hover")
    common = dict(name="lqr", label="[lqr]", ipopt=ipopt, progress=progress)
    try:
        s, stages = _soft_then_hard(
            nlp, gx, gu, (penalty,), (LQR_FIRST_MAX_ITER[0],), hard_max_iter=LQR_FIRST_MAX_ITER[1], **common
        )
    except OcpSolverError as exc:
        if exc.last is None or exc.last.status != "Maximum_Iterations_Exceeded":
            raise
        _log(progress, "[lqr] again from the rollout, with a monotone barrier in the soft stage")
        s, stages = _soft_then_hard(nlp, gx, gu, (penalty,), (1000,), soft_ipopt=MONOTONE, warm_hard=True, **common)
        stages = exc.stages + stages
    stages[0].rollout = info
    return s, stages


#: Soft-stage terminal weights of the beam strategy (each warm-started from the last); the hard stage is
#: warm-started primal-dual from the last one (cold, it drifts away from a point that already meets the
#: terminal conditions and runs into its iteration cap; docs/ocp.md).
BEAM_PENALTIES = (10.0, 100.0)


def solve_beam(nlp: OcpNlp, ipopt=None, progress=None, controller=None):
    """Solve the OCP from the beam-search guess of :mod:`ocp.beam` (held duties, then the LQR).

    Raises :class:`~ocp.errors.NoGuessError` when no searched state is one the LQR recovers from; otherwise
    soft stages with weights :data:`BEAM_PENALTIES` and the warm-started hard stage.

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem (the search compiles its steps with gcc if ``nlp``'s interval functions are).
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the soft stages, each capped at 1000 iterations) and
        :data:`FINAL_IPOPT` (the hard stage).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    controller : relaxhover.control.LqrController, optional
        The relaxed-hover LQR (default: :func:`ocp.warmstart.lqr_controller` of ``nlp``).

    Returns
    -------
    sol : NlpSolution
        The converged hard stage.
    stages : list of Stage
        The records of the stages (``kind = "beam"``); the first carries the search's record (``rollout``:
        switch time in s, max altitude loss in m, states tested and passed).

    Raises
    ------
    NoGuessError
        No LQR design, or no searched state the LQR recovers from.
    OcpSolverError
        A stage did not converge.
    """
    from .beam import beam_guess, beam_search
    from .warmstart import lqr_controller

    try:
        ctrl = lqr_controller(nlp) if controller is None else controller
    except SolverError as exc:
        raise NoGuessError(f"beam strategy: {exc}") from None
    cand = beam_search(nlp, ctrl, jit=nlp.tr.jit_info["jit"])
    if cand is None:
        raise NoGuessError(
            "beam strategy: none of the held-duty sequences searched from this state reaches a state the "
            "relaxed-hover LQR recovers from"
        )
    _log(
        progress,
        f"[beam] {cand.passed} of {cand.tested} searched states recovered by the LQR; guess: holds to "
        f"t = {cand.k0 * nlp.problem.h:.2f} s, then the LQR (loss {cand.max_altitude_loss:.2f} m)",
    )
    gx, gu = beam_guess(nlp, cand, ctrl)
    s, stages = _soft_then_hard(
        nlp,
        gx,
        gu,
        BEAM_PENALTIES,
        (1000,) * len(BEAM_PENALTIES),
        name="beam",
        label="[beam]",
        ipopt=ipopt,
        progress=progress,
        warm_hard=True,
    )
    stages[0].rollout = {
        "switch_time_s": cand.k0 * nlp.problem.h,
        "max_altitude_loss": cand.max_altitude_loss,
        "tested": cand.tested,
        "passed": cand.passed,
    }
    return s, stages


PULSE_PENALTIES = (10.0, 100.0)


def solve_pulse(nlp: OcpNlp, candidate: PulseCandidate, ipopt=None, progress=None, label="[pulse]", after_lqr=None):
    """Solve the OCP from a spin-up profile of :func:`ocp.pulse.pulse_candidates`.

    The first guess is the profile up to a
    switch instant and the closed-loop LQR after it (:func:`ocp.warmstart.pulse_then_lqr`), then one soft
    stage and the hard problem. If no switch instant ends in the relaxed hover: the profile's open-loop
    rollout, soft stages with terminal weights :data:`PULSE_PENALTIES` (each warm-started from the last; they
    walk the long fall of the open-loop rollout down with the terminal conditions met), then the hard problem.
    ``after_lqr``: the result of :func:`ocp.warmstart.pulse_then_lqr` for this candidate, if already computed.

    Parameters
    ----------
    nlp : OcpNlp
        The NLP of the problem the candidate was searched on.
    candidate : PulseCandidate
        The spin-up profile (:func:`ocp.pulse.pulse_candidates`).
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the soft stages) and :data:`FINAL_IPOPT` (the hard
        stage).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    label : str
        Stage label of the progress lines.
    after_lqr : tuple, optional
        ``(x, u, info)`` of :func:`ocp.warmstart.pulse_then_lqr` for ``candidate`` (``x`` None: no switch
        instant ends in the relaxed hover); None: computed here.

    Returns
    -------
    sol : NlpSolution
        The converged hard stage.
    stages : list of Stage
        The records of the stages (``kind = "pulse"``); the last carries the profile (``pulse``: family, rate
        error, parameters, the pulse-then-LQR record).

    Raises
    ------
    OcpSolverError
        A stage did not converge.
    """
    from .pulse import sample_on_grid
    from .warmstart import pulse_then_lqr

    gu = sample_on_grid(candidate, nlp.problem, nlp.nu)
    gx, info = nlp.rollout(gu), {"reached": False}
    if after_lqr is not None:
        lx, lu, info = after_lqr
    else:
        try:  # the LQR after the pulse phase: a guess that ends in the relaxed hover, so one soft stage suffices
            lx, lu, info = pulse_then_lqr(nlp, gu)
        except SolverError:  # no LQR design for this failure set
            lx = None
    if lx is not None:
        _log(
            progress,
            f"{label} pulse then LQR from t = {info['switch_time_s']:.2f} s reaches the relaxed hover "
            f"(loss {info['max_altitude_loss']:.2f} m)",
        )
        gx, gu = lx, lu
        pens, its = PULSE_PENALTIES[:1], (3000,)
    else:
        pens, its = PULSE_PENALTIES, (3000, 1000)
    s, stages = _soft_then_hard(nlp, gx, gu, pens, its, name="pulse", label=label, ipopt=ipopt, progress=progress)
    stages[-1].pulse = {
        "family": candidate.family,
        "rate_error": candidate.rate_error,
        "params": candidate.params,
        "lqr_after_pulse": info,
    }
    return s, stages


def regrid(t_old, x_old, u_old, t_new):
    """Build a guess on the grid ``t_new`` (s) from a solution on the grid ``t_old`` (s).

    States are linearly interpolated (quaternion renormalised), controls sampled zero-order hold at the new
    interval midpoints.

    Parameters
    ----------
    t_old : (N_old+1,) ndarray
        Nodes of the solution's grid, s.
    x_old : (nx, N_old+1) ndarray
        Plant states at ``t_old`` (:class:`relaxhover.plant.StateLayout` order, SI; quaternion in rows 6:10).
    u_old : (nu, N_old) ndarray
        Duty cycles per old interval (dimensionless).
    t_new : (N_new+1,) ndarray
        Nodes of the new grid, s.

    Returns
    -------
    x : (nx, N_new+1) ndarray
        States at ``t_new``.
    u : (nu, N_new) ndarray
        Duty cycles per new interval.
    """
    x = np.vstack([np.interp(t_new, t_old, row) for row in x_old])
    lay_q = slice(6, 10)
    x[lay_q] /= np.linalg.norm(x[lay_q], axis=0, keepdims=True)
    mid = 0.5 * (t_new[1:] + t_new[:-1])
    idx = np.clip(np.searchsorted(t_old, mid, side="right") - 1, 0, u_old.shape[1] - 1)
    return x, u_old[:, idx]


def subdivision_factor(t_old, t_new) -> int:
    """Return ``k`` if the grid ``t_new`` (s) splits every interval of ``t_old`` (s) into ``k``, else 0.

    That is: ``t_new`` has ``k`` times the intervals and its every ``k``-th node is a node of ``t_old``.

    Parameters
    ----------
    t_old : (N_old+1,) array_like
        Nodes of the old grid, s.
    t_new : (N_new+1,) array_like
        Nodes of the new grid, s.

    Returns
    -------
    int
        The subdivision factor ``k >= 1``, or 0.
    """
    n_old, n_new = len(t_old) - 1, len(t_new) - 1
    k = n_new // n_old if n_old > 0 and n_new % n_old == 0 else 0
    return k if k > 0 and np.allclose(np.asarray(t_new)[::k], t_old) else 0


def subdivide(nlp_fine: OcpNlp, x_old, u_old):
    """Guess on a grid of ``k`` times the intervals of a solution ``(x_old (nx, N+1), u_old (nu, N))``.

    Each old interval is split into ``k`` with its control held, and its old start state is integrated
    across them on the fine grid's own integrator, so that the guess has no shooting defect inside an old
    interval and, at the old nodes, only the difference of the two integrators' steps. (A linear
    interpolation of the states instead leaves a defect at every new node, and IPOPT spends many
    iterations removing it.)

    Parameters
    ----------
    nlp_fine : OcpNlp
        The NLP of the fine grid (``k N_old`` intervals).
    x_old : (nx, N_old+1) ndarray
        Plant states of the solution on the old grid (unscaled, SI).
    u_old : (nu, N_old) ndarray
        Duty cycles of the solution per old interval (dimensionless).

    Returns
    -------
    x : (nx, k N_old + 1) ndarray
        States on the fine grid.
    u : (nu, k N_old) ndarray
        Duty cycles on the fine grid (each old one repeated ``k`` times).

    Raises
    ------
    ValueError
        The fine grid's intervals are not a multiple of ``N_old``.
    """
    n_old = u_old.shape[1]
    k = nlp_fine.N // n_old
    if k * n_old != nlp_fine.N:
        raise ValueError(f"{nlp_fine.N} intervals are not a multiple of {n_old}")
    scale = state_scale(nlp_fine.nu)[:, None]
    step = nlp_fine.tr.interval_function.map(n_old)
    x = np.empty((nlp_fine.nx, nlp_fine.N + 1))
    x[:, ::k] = x_old
    for j in range(1, k):
        x[:, j::k] = np.array(step(x[:, j - 1 : -1 : k] / scale, u_old, nlp_fine.tr.h)) * scale
    return x, np.repeat(u_old, k, axis=1)


def refine(nlp_fine: OcpNlp, t_old, x_old, u_old, ipopt=None, progress=None, stages=None, soft_first=None):
    """Solve the (final, hard) problem of ``nlp_fine`` from a solution on another grid.

    Where the new grid subdivides the old (:func:`subdivision_factor`) the guess is :func:`subdivide`'s, else
    :func:`regrid`'s. ``soft_first`` (a terminal weight): first a soft stage from the guess, then the hard
    stage from its result.

    Parameters
    ----------
    nlp_fine : OcpNlp
        The NLP of the new grid.
    t_old : (N_old+1,) ndarray
        Nodes of the solution's grid, s.
    x_old : (nx, N_old+1) ndarray
        Plant states of the solution (unscaled, SI).
    u_old : (nu, N_old) ndarray
        Duty cycles of the solution (dimensionless).
    ipopt : dict, optional
        IPOPT options that override :data:`STAGE_IPOPT` (the soft stage) and :data:`FINAL_IPOPT` (the hard
        stage).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    stages : list of Stage, optional
        Records to which the stages are appended (``kind = "refine"``, ``value`` the new intervals).
    soft_first : float, optional
        Weight W of the soft terminal penalty of a first soft stage (objective units); None: hard stage only.
        The hard stage starts from the soft stage's result if that converged, else from the guess.

    Returns
    -------
    NlpSolution
        The hard stage's solution; its ``success`` is not checked here.
    """
    if subdivision_factor(t_old, nlp_fine.t):
        gx, gu = subdivide(nlp_fine, np.asarray(x_old, float), np.asarray(u_old, float))
    else:
        gx, gu = regrid(t_old, x_old, u_old, nlp_fine.t)
    if soft_first is not None:
        so = dict(STAGE_IPOPT, **(ipopt or {}))
        s = nlp_fine.solve(
            gx,
            gu,
            penalty=float(soft_first),
            hard=False,
            ipopt=so,
            progress=progress,
            label=f"[refine N={nlp_fine.N} soft]",
        )
        if stages is not None:
            _record(stages, "refine", nlp_fine.N, s, nlp_fine, False)
        _log(progress, f"[refine N={nlp_fine.N} soft]: {s.status}, {s.iterations} it, {s.wall_s:.1f} s")
        if s.success:
            gx, gu = s.x, s.u
    opts = dict(FINAL_IPOPT, **(ipopt or {}))
    s = nlp_fine.solve(gx, gu, hard=True, ipopt=opts, progress=progress, label=f"[refine N={nlp_fine.N}]")
    if stages is not None:
        _record(stages, "refine", nlp_fine.N, s, nlp_fine, True)
    _log(
        progress,
        f"[refine N={nlp_fine.N}]: {s.status}, {s.iterations} it, {s.wall_s:.1f} s, loss "
        f"{nlp_fine.max_altitude_loss(s.x):.3f} m",
    )
    return s
