"""The failure-OCP benchmark end to end: :func:`solve_triple_failure`.

One call runs five steps, each a function of this module:

1. build the problem (:func:`_build_problem`): resolution, RK4 sub-steps (more from rest), initial state;
2. plan the starts (:func:`_plan_starts`): the pure ``auto`` policy of :mod:`ocp.policy` (fallbacks,
   ``--starts K``, what follows a failed start; ``from_scratch`` leaves the stored optimum out);
3. run them (:func:`_run_starts`), capped by iterations, with the wall-time safety net: on one NLP in this
   process, or as tasks on an ``executor`` (:mod:`ocp.parallel`, the same numbers); the best is the least loss;
4. refine the best (:func:`_refine_until_valid`): re-solve on a finer grid while the fine re-simulation
   (:mod:`ocp.validate`) disagrees;
5. measure the accuracy of the loss (:func:`_accuracy`, :mod:`ocp.accuracy`: the pure-loss stage and the
   stated uncertainty), write the metadata (:func:`_result_meta`) and return the :class:`~ocp.result.OcpResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from relaxhover.errors import InputError

from .errors import OcpSolverError
from .initialization import refine
from .nlp import OcpNlp
from .policy import AUTO, AutoPolicy, StartPlan
from .problem import TripleFailureProblem, make_problem
from .result import OcpResult
from .strategies import (
    STRATEGIES,
    PulseSearch,
    StartContext,
    is_spinning,
    no_pulse_message,
)
from .transcription import NlpSolution, WallTimeExceeded
from .validate import RESIM_FACTOR, validate

__all__ = ["AGREE_ABS", "AGREE_REL", "DEFAULTS", "FROM_REST_SUBSTEPS", "QUICK", "TIE_M", "solve_triple_failure"]

#: Default settings: 6 s horizon, 10 intervals per terminal revolution, 2 RK4 sub-steps.
DEFAULTS = {"horizon": 6.0, "intervals_per_rev": 10.0, "substeps": 2}
#: RK4 sub-steps per interval when the initial state does not spin: the spin-up tumble of a triple failure
#: from hover is several times faster than the terminal spin, where 2 sub-steps per interval turn the body by
#: about a radian per RK4 step, too coarse for the attitude (hence the altitude); 8 sub-steps resolve it.
FROM_REST_SUBSTEPS = 8
#: ``quick``: the same problem at the coarsest resolution the rule allows (8 intervals per revolution).
QUICK = {"horizon": 6.0, "intervals_per_rev": 8.0, "substeps": 2}
#: Two starts agree if their max altitude losses differ by less than this (m) ...
AGREE_ABS = 0.03
#: ... plus this fraction of the loss (the stated accuracy of a benchmark value, see ocp.validate).
AGREE_REL = 0.02
#: Converged starts whose losses differ by less than this (m) tie; the earliest start in the plan wins.
TIE_M = 1e-6


# ------------------------------------------------------------------ 1. the problem
def _build_problem(cfg: dict, substeps: int | None, build) -> tuple[TripleFailureProblem, bool]:
    """Return ``(problem, spinning)`` built by ``build(substeps)``.

    RK4 sub-steps: ``substeps`` if given, else ``cfg["substeps"]`` from a spinning initial state and
    :data:`FROM_REST_SUBSTEPS` from rest (the spin-up tumble needs the finer step).
    """
    pb = build(cfg["substeps"] if substeps is None else int(substeps))
    spinning = is_spinning(pb)
    if substeps is None and not spinning:
        pb = build(FROM_REST_SUBSTEPS)
    return pb, spinning


# ------------------------------------------------------------------ 2. the starts
_POLICY = AutoPolicy()


def _plan_starts(pb: TripleFailureProblem, strategy: str, starts: int, spinning: bool, use_stored=True) -> StartPlan:
    """Order the starts by the ``auto`` policy (:class:`ocp.policy.AutoPolicy`) for problem ``pb``.

    ``use_stored=False`` (``from_scratch``): the stored optimum of :mod:`ocp.store` is not a start.
    """
    from .store import find_guess

    guess = find_guess(pb) if use_stored else None
    n_stored = len(guess[0]) - 1 if guess is not None else None
    return _POLICY.plan(strategy, starts, spinning, guess is not None, n_stored)


def _aligned_with_stored(pb: TripleFailureProblem, n_stored: int, build) -> TripleFailureProblem:
    """Return ``pb`` on the coarsest grid of at least its intervals whose nodes include the stored optimum's.

    A stored optimum (``n_stored`` intervals) is bang-bang in places: regridded onto nodes that do not
    include its own, its switches fall inside intervals and IPOPT has to move them (many iterations,
    and another local optimum); on ``k`` times its intervals every switch stays a node and the hard stage
    starts next to a solution.
    """
    n = int(np.ceil(pb.intervals / n_stored)) * n_stored
    return pb if n == pb.intervals else build(pb.substeps, n)


# ------------------------------------------------------------------ 3. running them
@dataclass
class _Run:
    """One start: its strategy, the converged solution (or None and the error), stages and wall time."""

    strategy: str
    sol: NlpSolution | None
    stages: list
    wall_s: float
    error: str | None = None
    last: NlpSolution | None = None

    @property
    def converged(self) -> bool:
        """Whether the start returned a solution with an IPOPT success status."""
        return self.sol is not None and self.sol.success


@dataclass
class _Timer:
    """Wall-time bookkeeping of one call (the safety net and the meta times)."""

    t_all: float
    time_budget: float | None
    deadline: float | None = field(init=False)

    def __post_init__(self):
        self.deadline = None if self.time_budget is None else self.t_all + float(self.time_budget)

    def exceeded(self, where: str, exc: Exception) -> OcpSolverError:
        """Return the error of a wall-time stop at ``where`` (no result, no fallback)."""
        return OcpSolverError(
            f"wall-time safety net of {self.time_budget:g} s reached ({where}): {exc}; no result is returned, "
            "raise --time-budget"
        )


def _as_run(out) -> _Run:
    """Return the :class:`_Run` of a :class:`~ocp.parallel.StartOutcome`."""
    return _Run(out.strategy, out.sol, out.stages, out.wall_s, error=out.error, last=out.last)


def _run_starts(plan: StartPlan, outcome, progress, timer: _Timer) -> list[_Run]:
    """Run the planned starts in plan order; ``outcome(i, strategy, pulse_index)`` runs (or fetches) start ``i``.

    The rule that replaces a failed start reads the outcomes in plan order, so which starts run, and what they
    return, does not depend on where they ran or in which order they finished. A wall-time stop raises, never
    picks a result.
    """
    runs = []
    n_run = plan.n_run
    i = 0
    while i < n_run:
        strat = plan.order[i]
        out = outcome(i, strat, plan.order[:i].count("pulse"))
        if out.kind == "walltime":
            raise timer.exceeded(f"start {i + 1}, {strat}", out.error)
        runs.append(_as_run(out))
        if out.kind != "ok":
            if progress is not None:
                progress(f"start {i + 1} ({strat}) failed: {out.error}")
            n_run = _POLICY.after_failure(plan, i, strat, out.kind, n_run)
        i += 1
    return runs


def _serial_outcomes(nlp: OcpNlp, pulse: PulseSearch, progress):
    """Outcome provider of :func:`_run_starts`: every start in this process, on the one NLP ``nlp``."""
    from .parallel import attempt_start

    def outcome(i, strat, pulse_index):
        return attempt_start(nlp, strat, StartContext(progress=progress, pulse_index=pulse_index, pulse=pulse))

    return outcome


class _ParallelOutcomes:
    """Outcome provider of :func:`_run_starts` on an executor (``submit(fn, *args) -> future``).

    A start is the task :func:`ocp.parallel.run_start` of ``(spec, strategy, pulse_index)``; :meth:`prefetch`
    submits the starts the plan will certainly run, the others are submitted when the plan asks for them.
    """

    def __init__(self, executor, spec, timer: _Timer, echo: bool):
        self.executor, self.spec, self.echo = executor, spec, echo
        self.deadline_epoch = None if timer.deadline is None else time.time() + (timer.deadline - time.perf_counter())
        self.futures: dict = {}

    def _submit(self, i, strat, pulse_index):
        from .parallel import run_start

        key = (strat, pulse_index)
        if key not in self.futures:
            echo = f"[start {i + 1} {strat}]" if self.echo else None
            args = (self.spec, strat, pulse_index, self.deadline_epoch, echo)
            self.futures[key] = self.executor.submit(run_start, *args)
        return self.futures[key]

    def prefetch(self, plan: StartPlan):
        for i in range(plan.n_run):
            self._submit(i, plan.order[i], plan.order[:i].count("pulse"))

    def __call__(self, i, strat, pulse_index):
        return self._submit(i, strat, pulse_index).result()

    def cancel(self):
        for f in self.futures.values():
            f.cancel()


def _best_run(ok: list[_Run], nlp: OcpNlp) -> _Run:
    """Return the converged start with the least max altitude loss (ties within :data:`TIE_M`: the earliest)."""
    losses = [nlp.max_altitude_loss(r.sol.x) for r in ok]
    least = min(losses)
    return next(r for r, v in zip(ok, losses, strict=True) if v <= least + TIE_M)


def _no_start_converged(runs, nlp: OcpNlp, pb: TripleFailureProblem, veh, gyro_sign) -> OcpSolverError:
    """Return the error when no start converged; ``result`` holds the first start's last iterate, if any."""
    msg = "no start converged: " + "; ".join(r.error or r.strategy for r in runs)
    last = next((r.last for r in runs if r.last is not None), None)
    partial = None
    if last is not None:
        partial = OcpResult(
            t=nlp.t,
            state=last.x.T.copy(),
            duty=last.u.T.copy(),
            meta={
                "vehicle": veh.name,
                "failed": list(pb.failed),
                "failure_mode": pb.failure_mode,
                "gyro_sign": gyro_sign,
                "success": False,
                "status": last.status,
                "error": msg,
                "horizon": pb.horizon,
                "intervals": pb.intervals,
                "max_altitude_loss": nlp.max_altitude_loss(last.x),
                "initialization": {
                    "strategy": runs[0].strategy,
                    "stages": [s.to_json() for s in runs[0].stages],
                },
            },
        )
    return OcpSolverError(msg, partial, last=last, stages=runs[0].stages)


# ------------------------------------------------------------------ 4. refinement
def _refine_until_valid(pb, nlp, sol, best: _Run, build, jit, validate_fine, max_refine, progress, timer):
    """Re-solve on finer grids while the fine re-simulation disagrees; return ``(pb, nlp, sol, check, refinements)``.

    The interval rule uses the terminal spin rate, but the transient may spin faster: the new grid has
    >= 8 intervals per revolution at the fastest body rate of the trajectory (at least twice the
    intervals), warm-started by :func:`ocp.initialization.refine` (the solution subdivided where the new
    grid is a multiple of the old, else interpolated); its stages are appended to ``best.stages``.
    """
    check = validate(pb, sol.x, sol.u, fine=validate_fine)
    refinements = []
    while not check["passed"] and len(refinements) < max_refine:
        rate = float(np.max(np.linalg.norm(sol.x[pb.plant.layout.omega_body], axis=0)))
        n_new = max(2 * pb.intervals, int(np.ceil(8 * pb.horizon * rate / (2 * np.pi))))
        if progress is not None:
            progress(
                f"re-simulation check failed (terminal ratio {check['resim_terminal_ratio']:.1f}, loss "
                f"{check['resim_max_altitude_loss']:.3f} m vs {nlp.max_altitude_loss(sol.x):.3f} m): "
                f"refining to {n_new} intervals"
            )
        pb2 = build(pb.substeps, n_new)
        nlp2 = OcpNlp(pb2, jit=jit)
        nlp2.tr.deadline = timer.deadline
        try:
            sol2 = refine(nlp2, nlp.t, sol.x, sol.u, progress=progress, stages=best.stages)
        except WallTimeExceeded as exc:
            raise timer.exceeded(f"refinement to {n_new} intervals", exc) from None
        refinements.append(
            {
                "intervals": n_new,
                "status": sol2.status,
                "iterations": sol2.iterations,
                "resim_passed_before": bool(check["passed"]),
            }
        )
        if not sol2.success:
            break
        pb, nlp, sol = pb2, nlp2, sol2
        check = validate(pb, sol.x, sol.u, fine=validate_fine)
    return pb, nlp, sol, check, refinements


# ------------------------------------------------------------------ 5. metadata
def _residual_names(pb: TripleFailureProblem) -> list:
    return ["p", "q", "r"] + [f"w_rotor{j + 1}" for j in pb.working] + ["axis_n", "axis_e", "axis_d", "v_down"]


def _result_meta(
    pb, nlp, nlp_first, sol, check, refinements, best, runs, ok, agree, veh, settings, times, accuracy
) -> dict:
    """Return the ``meta.json`` of a converged call (``check`` without its states)."""
    r_end = pb.terminal_residual_np(sol.x[:, -1])
    lay = pb.plant.layout
    iz = lay.position_ned.start + 2
    reg = pb.regularization * float(np.sum(np.diff(sol.u[list(pb.working)], axis=1) ** 2))
    meta = {
        "problem": "simultaneous rotor failure, optimal transition to the relaxed hover",
        "vehicle": veh.name,
        "vehicle_source": veh.source,
        "failed": list(pb.failed),
        "failure_mode": pb.failure_mode,
        "gyro_sign": settings["gyro_sign"],
        "damping": pb.vehicle.rotational_damping.tolist(),
        "objective": settings["objective"],
        "horizon": pb.horizon,
        "intervals": pb.intervals,
        "rk4_substeps": pb.substeps,
        "intervals_per_revolution": pb.intervals * 2 * np.pi / (pb.horizon * pb.equilibrium.spin_rate),
        "quick": bool(settings["quick"]),
        "status": sol.status,
        "success": bool(sol.success),
        "iterations": int(best.stages[-1].iterations),
        "iterations_total": int(sum(s.iterations for s in best.stages)),
        "wall_time_s": time.perf_counter() - times["t_all"],
        "build_time_s": times["build_s"],
        "solve_time_s": best.wall_s,
        "jit": nlp.tr.jit_info,
        "objective_value": sol.objective,
        "regularization": pb.regularization,
        "regularization_value": reg,
        "altitude_weight": pb.altitude_weight,
        "altitude_term_value": pb.altitude_weight
        * float(np.sum(pb.h * (sol.x[iz, 1:] - sol.x[iz, 0]) ** 2) / pb.horizon),
        "max_altitude_loss": nlp.max_altitude_loss(sol.x),
        "refinements": refinements,
        "final_altitude_loss": float(sol.x[iz, -1] - sol.x[iz, 0]),
        "terminal_residual": r_end.tolist(),
        "terminal_residual_names": _residual_names(pb),
        "terminal_tolerance": pb.tolerance_vector().tolist(),
        "terminal_ratio": float(np.max(np.abs(r_end) / pb.tolerance_vector())),
        "max_shooting_defect": float(np.max(np.abs(nlp.tr.defects(sol.w)[: nlp.nx * nlp.N]))),
        **check,
        "relaxed_hover": pb.equilibrium.to_json(),
        "initial_state": pb.x0.tolist(),
        "initialization": {
            "strategy": best.strategy,
            "stages": [s.to_json() for s in best.stages],
            "starts": [
                {
                    "strategy": r.strategy,
                    "converged": r.converged,
                    "max_altitude_loss": None if r.sol is None else nlp.max_altitude_loss(r.sol.x),
                    "objective": None if r.sol is None else r.sol.objective,
                    "wall_s": r.wall_s,
                    "iterations_total": int(sum(st.iterations for st in r.stages)),
                    "error": r.error,
                }
                for r in runs
            ],
        },
        "starts": len(runs),
        "starts_converged": len(ok),
        "starts_agreeing": len(agree),
        # spread of the converged starts' max altitude losses (on the grid of the first solve), m
        "starts_spread": float(np.ptp([nlp_first.max_altitude_loss(r.sol.x) for r in ok])),
        "best_start": runs.index(best) + 1,
        "from_scratch": bool(settings["from_scratch"]),
        "start_executor": settings["executor"],
        "optimality": "local optimum (IPOPT first-order KKT point of a non-convex NLP)",
        "accuracy": accuracy,
    }
    from relaxhover.io import versions

    meta["versions"] = versions()
    return meta


# ------------------------------------------------------------------ the call
def solve_triple_failure(
    vehicle,
    failed=(2, 3, 4),
    horizon: float | None = None,
    intervals: int | None = None,
    objective: str = "max-altitude-loss",
    gyro_sign: str = "physical",
    damping=None,
    x0=None,
    quick: bool = False,
    strategy: str = "auto",
    starts: int = 1,
    progress: Callable[[str], None] | None = None,
    jit: bool = True,
    time_budget: float | None = None,
    validate_fine: int = 32,
    max_refine: int = 2,
    substeps: int | None = None,
    failure_mode: str = "brake",
    from_scratch: bool = False,
    executor=None,
    measure_bias: bool = True,
    echo_starts: bool = False,
) -> OcpResult:
    """Optimal response to rotors ``failed`` failing at t = 0 (see :mod:`ocp.problem` for the OCP).

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle or bundled vehicle name.
    failed : tuple of int
        1-based motor numbers that fail at t = 0 (duty 0; they spin down in their ``failure_mode``).
    horizon : float, optional
        Fixed horizon T, s (default 6 s).
    intervals : int, optional
        Control intervals (default: 10 per revolution at the terminal spin rate, 8 with ``quick``);
        fewer than 8 per revolution raise :class:`InputError`.
    objective : {"max-altitude-loss", "altitude-integral", "position-integral"}
        What the optimum minimizes.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (``docs/model.md``).
    damping : float or 3 floats, optional
        Rotational damping override, N m s/rad.
    x0 : (13+n,) array, optional
        Initial plant state (default: healthy hover trim), e.g. the state at a delayed failure
        (:class:`relaxhover.plant.StateLayout` order, SI; FRD body velocity and rates, NED position).
    quick : bool
        Coarsest admissible resolution (CI).
    strategy : str
        ``"auto"`` (the rule :data:`ocp.strategies.AUTO_RULE`) or a name of
        :data:`ocp.strategies.STRATEGIES` (``stored``, ``lqr``, ``state``, ``direct``, ``pulse``; each
        described there). ``auto`` = stored (falling back to the from-scratch choice if it does not
        converge), else ``lqr`` and its fallbacks from a spinning state, else ``pulse``.
    starts : int
        Number of independent starts (with ``pulse``: that many different spin-up profiles, then the
        other strategies; otherwise the given strategy, then the others);
        ``meta["starts_agreeing"]`` counts those whose max altitude loss agrees with the best
        to ``AGREE_ABS + AGREE_REL * loss``. The reported optimum is the converged start with the least max
        altitude loss (ties within :data:`TIE_M`: the earliest start; ``meta["best_start"]``, 1-based).
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    jit : bool
        Compile the interval functions with gcc (cached), VM fallback.
    time_budget : float, optional
        Wall-time safety net of the whole call, s: when it is reached the call raises
        :class:`OcpSolverError` (no result, no fallback to another start). Every IPOPT stage is capped by
        iterations only, so a call that returns gives the same numbers on an idle or a loaded machine.
    validate_fine : int
        RK4 sub-steps per interval of the validating re-simulation.
    max_refine : int
        If the re-simulation check fails, re-solve up to this many times on a finer grid (>= 8 intervals
        per revolution at the fastest body rate of the trajectory, at least twice the intervals).
    substeps : int, optional
        RK4 sub-steps per control interval (default 2, :data:`FROM_REST_SUBSTEPS` when the initial state
        does not spin).
    failure_mode : {"brake", "coast", "prop-loss"}
        What the failed rotors do (docs/model.md §M11): back-EMF braking (default), coasting on their drag
        with no motor torque, or a lost propeller (only the motor bell spins, braked at duty 0).
    from_scratch : bool
        Do not use a stored optimum (:mod:`ocp.store`) as a start: ``auto`` plans the from-scratch strategies.
    executor : object, optional
        Run the starts as tasks on it (:mod:`ocp.parallel`; anything with ``submit(fn, *args)`` returning a
        future, e.g. :func:`ocp.parallel.process_pool`). The numbers do not depend on it: each start is a
        function of the problem and its place in the plan, the outcomes are read in plan order, and the best
        is the least loss (ties within :data:`TIE_M`: the earliest start). Default: in this process.
    measure_bias : bool
        Measure the bias of the secondary objective terms with the pure-loss stage
        (:func:`ocp.accuracy.pure_loss_stage`); ``meta["accuracy"]`` has the result either way.
    echo_starts : bool
        With an ``executor``: the workers write their starts' progress lines to their stderr.

    Returns
    -------
    OcpResult
        The converged, validated optimum; ``meta`` records settings, strategy, stages and checks.

    Raises
    ------
    InputError
        Bad input (no remaining rotor, horizon <= 0, too few intervals, unknown strategy, ...).
    OcpSolverError
        No start converged (``result`` holds the last iterate if any), or the converged optimum fails
        the re-simulation check even after ``max_refine`` refinements (``result`` holds it).

    Notes
    -----
    One function because it is the composition of the five steps of the module docstring, each a function of
    this module: what stays here is the argument checking and the wiring between the steps (the problem builder
    ``build`` they share, the executor, the timer), read top to bottom in the order of the call.
    """
    from relaxhover.vehicle import load_vehicle

    timer = _Timer(time.perf_counter(), time_budget)
    veh = load_vehicle(vehicle)
    if strategy != AUTO and strategy not in STRATEGIES:
        raise InputError(f"strategy must be one of {', '.join((AUTO, *STRATEGIES))}, got {strategy!r}")
    if int(starts) < 1:
        raise InputError("starts must be >= 1")
    cfg = QUICK if quick else DEFAULTS
    horizon = cfg["horizon"] if horizon is None else horizon

    def build(n_substeps, n_intervals=intervals):
        return make_problem(
            veh,
            failed=failed,
            horizon=horizon,
            intervals=n_intervals,
            substeps=n_substeps,
            objective=objective,
            gyro_sign=gyro_sign,
            damping=damping,
            x0=x0,
            intervals_per_rev=cfg["intervals_per_rev"],
            failure_mode=failure_mode,
        )

    pb, spinning = _build_problem(cfg, substeps, build)
    if from_scratch and strategy == "stored":
        raise InputError("--from-scratch excludes --strategy stored")
    plan = _plan_starts(pb, strategy, starts, spinning, use_stored=not from_scratch)
    if plan.order[0] == "stored" and intervals is None:
        pb = _aligned_with_stored(pb, plan.stored_intervals, build)
    pulse = PulseSearch(pb, plan.n_pulse, progress)
    # only pulse starts: search first, so that nothing found costs no NLP build (a compile)
    if all(s == "pulse" for s in plan.order[: int(starts)]) and not pulse.candidates():
        raise OcpSolverError(f"no start converged: {no_pulse_message(pb)}")
    parallel = None
    if executor is not None:
        from .parallel import StartSpec

        spec = StartSpec(
            vehicle=veh,
            problem=dict(
                failed=pb.failed,
                horizon=pb.horizon,
                intervals=pb.intervals,
                substeps=pb.substeps,
                objective=objective,
                gyro_sign=gyro_sign,
                damping=damping,
                x0=pb.x0,
                intervals_per_rev=cfg["intervals_per_rev"],
                failure_mode=failure_mode,
            ),
            n_pulse=plan.n_pulse,
            pulse_candidates=pulse._found,
            jit=jit,
        )
        parallel = _ParallelOutcomes(executor, spec, timer, echo_starts)
        parallel.prefetch(plan)
    t0 = time.perf_counter()
    if progress is not None:
        progress(f"[build] NLP on {pb.intervals} intervals{' (gcc compile on first use)' if jit else ''}")
    nlp = OcpNlp(pb, jit=jit)
    build_s = time.perf_counter() - t0
    nlp.tr.deadline = timer.deadline
    try:
        outcome = _serial_outcomes(nlp, pulse, progress) if parallel is None else parallel
        runs = _run_starts(plan, outcome, progress, timer)
    finally:
        if parallel is not None:
            parallel.cancel()
    ok = [r for r in runs if r.converged]
    if not ok:
        raise _no_start_converged(runs, nlp, pb, veh, gyro_sign)
    best = _best_run(ok, nlp)
    loss0 = nlp.max_altitude_loss(best.sol.x)
    start_losses = [nlp.max_altitude_loss(r.sol.x) for r in ok]
    agree = [r for r, v in zip(ok, start_losses, strict=True) if abs(v - loss0) <= AGREE_ABS + AGREE_REL * abs(loss0)]
    nlp_first = nlp
    pb, nlp, sol, check, refinements = _refine_until_valid(
        pb, nlp, best.sol, best, build, jit, validate_fine, max_refine, progress, timer
    )
    resim = check.pop("states")
    accuracy = None
    if check["passed"]:
        accuracy = _accuracy(pb, nlp, sol, check, start_losses, jit, measure_bias, progress, timer)
    settings = {
        "gyro_sign": gyro_sign,
        "objective": objective,
        "quick": quick,
        "from_scratch": from_scratch,
        "executor": None if executor is None else _describe(executor),
    }
    times = {"t_all": timer.t_all, "build_s": build_s}
    meta = _result_meta(
        pb, nlp, nlp_first, sol, check, refinements, best, runs, ok, agree, veh, settings, times, accuracy
    )
    res = OcpResult(t=nlp.t, state=sol.x.T.copy(), duty=sol.u.T.copy(), meta=meta, resim_state=resim.T.copy())
    if not meta["passed"]:
        loss = meta["max_altitude_loss"]
        raise OcpSolverError(
            f"converged, but the fine re-simulation disagrees (terminal ratio {meta['resim_terminal_ratio']:.1f}"
            f" > {RESIM_FACTOR:g} or altitude loss {meta['resim_max_altitude_loss']:.3f} m vs {loss:.3f} m) after "
            f"{len(refinements)} refinement(s)",
            res,
            last=sol,
            stages=best.stages,
        )
    return res


def _describe(executor) -> dict:
    """Kind and size of a start executor, for meta.json (``describe()`` if it has one)."""
    if hasattr(executor, "describe"):
        return executor.describe()
    return {"kind": type(executor).__name__, "workers": getattr(executor, "_max_workers", None)}


def _accuracy(pb, nlp, sol, check, start_losses, jit, measure_bias, progress, timer) -> dict:
    """Return the ``accuracy`` block of a validated optimum (:mod:`ocp.accuracy`), with the pure-loss stage."""
    from .accuracy import accuracy_block, pure_loss_stage, secondary_terms

    if measure_bias:
        try:
            pure = pure_loss_stage(pb, sol, jit=jit, deadline=timer.deadline, progress=progress)
        except WallTimeExceeded as exc:
            raise timer.exceeded("pure-loss stage", exc) from None
    else:
        pure = {"converged": False, "reason": "not run (measure_bias=False)"}
    loss = nlp.max_altitude_loss(sol.x)
    return accuracy_block(loss, check["resim_max_altitude_loss"], start_losses, secondary_terms(pb, sol.x, sol.u), pure)
