"""Optimal benchmark trajectory for a simultaneous multiple rotor failure (IPOPT, multiple shooting).

The headline use: the optimal control of the one remaining rotor of a quadrotor that loses three
rotors at once in hover, taking it into the relaxed hover with the least loss of altitude
(Beyer et al., EuroGNC 2022, section 5: "the transition could be calculated for three rotor failures
with nonlinear optimal control as a benchmark").

Public API: :func:`solve_triple_failure` -> :class:`OcpResult`. The relaxhover library never imports
this package; only the ``relaxhover ocp`` CLI subcommand does.

Initialization (:data:`AUTO_RULE`): from a state that already spins (a delayed third failure), the
closed-loop rollout of the failure-aware relaxed-hover LQR (:mod:`ocp.warmstart`), else the continuation in
the initial state; from rest, a searched spin-up pulse followed by the LQR (:mod:`ocp.pulse`). Every IPOPT
stage is capped by iterations; the wall-time limit is only a safety net that raises. A non-converged solve
raises :class:`OcpSolverError`, never a result. Measured convergence and timings: ``docs/ocp.md``; the
from-hover case with the physical gyro sign: ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import time

import numpy as np

from relaxhover.errors import InputError, SolverError

from .initialization import continue_delay, continue_state, refine, solve_direct, solve_lqr, solve_pulse
from .nlp import OcpNlp
from .problem import OBJECTIVES, TerminalTolerances, TripleFailureProblem, make_problem
from .result import OcpResult
from .transcription import WallTimeExceeded
from .validate import RESIM_FACTOR, validate

#: Initialization strategies (:mod:`ocp.initialization`).
STRATEGIES = ("auto", "stored", "lqr", "direct", "pulse", "homotopy", "state", "delay")
#: The ``auto`` rule. 1. ``stored`` if a stored optimum of the same problem exists (:mod:`ocp.store`).
#: 2. A spinning initial state (|Omega_0| >= SPIN_FRACTION |Omega_eq|): ``lqr``, the closed-loop rollout of
#: the relaxed-hover LQR (:mod:`ocp.warmstart`), if it ends in the relaxed hover; else ``state``, the
#: continuation in the initial state from the relaxed hover (every stage starts from a feasible neighbour,
#: slower but it never leaves the rates the grid resolves); then :data:`FALLBACKS_SPINNING` in that order.
#: (An open-loop rollout under a constant duty from a spinning state can end in the fast flat tumble of the
#: one-rotor dynamics, hundreds of rad/s, where the grid has two intervals per revolution and IPOPT stalls.)
#: 3. Otherwise (from rest): ``pulse``, then :data:`FALLBACKS_REST`.
AUTO_RULE = "stored, else lqr then state (spinning x0), else pulse"
FALLBACKS_SPINNING = ("state", "direct", "delay", "pulse", "homotopy")
FALLBACKS_REST = ("lqr", "homotopy", "state", "delay", "direct")
SPIN_FRACTION = 0.2
#: Pulse search (:mod:`ocp.pulse`): profiles drawn, seed, and candidates tried per pulse start.
PULSE_SAMPLES = 8000
PULSE_SEED = 0
PULSE_TRIES = 3
NO_PULSE_MSG = "none found: no spin-up duty profile among {n} from this state reaches the relaxed-hover rates"
#: Appended to :data:`NO_PULSE_MSG` for the physical gyro sign (the reason, docs/ocp-from-hover.md).
NO_PULSE_PHYSICAL = (
    "; every spin-up from rest must cross the rotor resonance, where no path into the basin of the "
    "relaxed-hover spin is known (relaxhover spinup-evidence, docs/ocp-from-hover.md)"
)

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
    "TerminalTolerances",
    "TripleFailureProblem",
    "make_problem",
    "solve_triple_failure",
]

#: Default settings: 6 s horizon, 10 intervals per terminal revolution, 2 RK4 sub-steps.
DEFAULTS = {"horizon": 6.0, "intervals_per_rev": 10.0, "substeps": 2}
#: RK4 sub-steps per interval when the initial state does not spin: the spin-up tumble of a triple failure
#: from hover reaches ~150 rad/s for ~0.5 s (minnie), where 2 sub-steps of a 16 ms interval turn the body by
#: 1.1 rad per step and the attitude (hence the altitude) is wrong by tens of metres; 8 sub-steps (0.28 rad)
#: agree with 64 to 0.3 % in the altitude loss.
FROM_REST_SUBSTEPS = 8
#: ``quick``: the same problem at the coarsest resolution the rule allows (8 intervals per revolution).
QUICK = {"horizon": 6.0, "intervals_per_rev": 8.0, "substeps": 2}
#: Two starts agree if their max altitude losses differ by less than this (m) ...
AGREE_ABS = 0.03
#: ... plus this fraction of the loss (the stated accuracy of a benchmark value, see ocp.validate).
AGREE_REL = 0.02


class OcpSolverError(SolverError):
    """A non-converged solve; ``result`` holds the last iterate (for ``--keep-failed``) or None."""

    def __init__(self, msg, result=None):
        super().__init__(msg)
        self.result = result


def _no_pulse_msg(problem) -> str:
    msg = NO_PULSE_MSG.format(n=PULSE_SAMPLES)
    return msg + (NO_PULSE_PHYSICAL if problem.plant.gyro_sign == "physical" else "")


def _pulse_search(problem, n_starts, progress, cache) -> list:
    """Return the pulse candidates of ``problem`` (searched once, kept in ``cache``)."""
    if "candidates" not in cache:
        from .pulse import pulse_candidates

        cache["candidates"] = pulse_candidates(
            problem, samples=PULSE_SAMPLES, seed=PULSE_SEED, max_keep=PULSE_TRIES * n_starts, progress=progress
        )
    return cache["candidates"]


def _pulse_start(nlp, index, n_starts, progress, cache):
    """Pulse start ``index``: tries candidates index, index + n_starts, ... (PULSE_TRIES of them)."""
    cands = _pulse_search(nlp.problem, n_starts, progress, cache)[index::n_starts][:PULSE_TRIES]
    if not cands:
        raise SolverError(_no_pulse_msg(nlp.problem))
    errors, stages, last = [], [], None
    for k, cand in enumerate(cands):
        try:
            sol, st = solve_pulse(nlp, cand, progress=progress, label=f"[pulse {index + 1}.{k + 1}]")
            return sol, stages + st
        except WallTimeExceeded:
            raise
        except SolverError as exc:
            errors.append(str(exc))
            stages += getattr(exc, "stages", [])
            last = getattr(exc, "last", None)
    exc = SolverError("; ".join(errors))
    exc.last, exc.stages = last, stages
    raise exc


def _homotopy_start(nlp, progress):
    """Solve from a spin-up duty found by the gyro-factor homotopy of the rates-only subsystem.

    The homotopy is :mod:`ocp.spinup`; from its duty run the soft and hard stages of :func:`solve_pulse` from it.
    """
    from .spinup import gyro_homotopy

    stages: list = []
    left = None if nlp.tr.deadline is None else max(nlp.tr.deadline - time.perf_counter(), 0.0)
    try:
        cand = gyro_homotopy(
            nlp.problem, samples=PULSE_SAMPLES, seed=PULSE_SEED, progress=progress, time_budget=left, stages=stages
        )
    except SolverError as exc:
        exc.stages = stages
        raise
    try:
        sol, st = solve_pulse(nlp, cand, progress=progress, label="[homotopy]")
    except SolverError as exc:
        exc.stages = stages + getattr(exc, "stages", [])
        raise
    return sol, stages + st


def _run_strategy(nlp, strategy, progress, index=0, n_starts=1, cache=None):
    if strategy == "homotopy":
        return _homotopy_start(nlp, progress)
    if strategy == "pulse":
        return _pulse_start(nlp, index, n_starts, progress, {} if cache is None else cache)
    if strategy == "delay":
        return continue_delay(nlp, progress=progress)
    if strategy == "state":
        return continue_state(nlp, progress=progress)
    if strategy == "direct":
        return solve_direct(nlp, progress=progress)
    if strategy == "lqr":
        return solve_lqr(nlp, progress=progress)
    from .store import find_guess

    g = find_guess(nlp.problem)
    if g is None:
        raise SolverError("no stored guess for this problem")
    stages: list = []
    same_grid = len(g[0]) == nlp.N + 1 and np.allclose(g[0], nlp.t)
    sol = refine(nlp, g[0], g[1], g[2], progress=progress, stages=stages, soft_first=None if same_grid else 100.0)
    stages[-1]["found_by"] = g[3].get("found_by")
    if not sol.success:
        exc = SolverError(f"final stage from the stored guess did not converge ({sol.status})")
        exc.last, exc.stages = sol, stages
        raise exc
    return sol, stages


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
    progress=None,
    jit: bool = True,
    time_budget: float | None = None,
    validate_fine: int = 32,
    max_refine: int = 2,
    substeps: int | None = None,
) -> OcpResult:
    """Optimal response to rotors ``failed`` failing at t = 0 (see :mod:`ocp.problem` for the OCP).

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle or bundled vehicle name.
    failed : tuple of int
        1-based motor numbers that fail at t = 0 (duty 0, they spin down through Eq. 7).
    horizon : float, optional
        Fixed horizon T, s (default 6 s).
    intervals : int, optional
        Control intervals (default: 10 per revolution at the terminal spin rate, 8 with ``quick``);
        fewer than 8 per revolution raise :class:`InputError`.
    objective : {"max-altitude-loss", "altitude-integral", "position-integral"}
    gyro_sign : {"physical", "paper"}
    damping : float or 3 floats, optional
        Rotational damping override, N m s/rad.
    x0 : array, optional
        Initial plant state (default: healthy hover trim), e.g. the state at a delayed failure.
    quick : bool
        Coarsest admissible resolution (CI).
    strategy : {"auto", "stored", "direct", "pulse", "homotopy", "state", "delay"}
        Initialization of the first start (:mod:`ocp.initialization`): ``direct`` (rollout guess, soft
        then hard), ``pulse`` (a searched spin-up duty profile, :mod:`ocp.pulse`, soft then hard),
        ``homotopy`` (the spin-up of the rates-only subsystem continued in the gyro factor from the paper
        sign, :mod:`ocp.spinup`, then soft and hard stages like ``pulse``),
        ``state`` / ``delay`` continuation, ``stored`` warm start from an earlier optimum of the same
        problem (:mod:`ocp.store`, soft then hard stage when its grid differs); ``auto`` = stored
        (falling back to the from-scratch choice if it does not converge), else the rule
        :data:`AUTO_RULE`.
    starts : int
        Number of independent starts (with ``pulse``: that many different spin-up profiles, then the
        other strategies; otherwise the given strategy, then the others);
        ``meta["starts_agreeing"]`` counts those whose max altitude loss agrees with the best
        to ``AGREE_ABS + AGREE_REL * loss``. The reported optimum is the best converged start.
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
    substeps : int, optional
        RK4 sub-steps per control interval (default 2, :data:`FROM_REST_SUBSTEPS` when the initial state
        does not spin).
    max_refine : int
        If the re-simulation check fails, re-solve up to this many times on a finer grid (>= 8 intervals
        per revolution at the fastest body rate of the trajectory, at least twice the intervals).

    Returns
    -------
    OcpResult

    Raises
    ------
    InputError
        Bad input (no remaining rotor, horizon <= 0, too few intervals, ...).
    OcpSolverError
        No start converged (``.result`` holds the last iterate if any), or the converged optimum fails
        the re-simulation check even after ``max_refine`` refinements (``.result`` holds it).
    """
    from relaxhover.vehicle import load_vehicle

    t_all = time.perf_counter()
    veh = load_vehicle(vehicle)
    if strategy not in STRATEGIES:
        raise InputError(f"strategy must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    if int(starts) < 1:
        raise InputError("starts must be >= 1")
    cfg = QUICK if quick else DEFAULTS
    horizon = cfg["horizon"] if horizon is None else horizon

    def build(substeps, n_intervals=intervals):
        return make_problem(
            veh,
            failed=failed,
            horizon=horizon,
            intervals=n_intervals,
            substeps=substeps,
            objective=objective,
            gyro_sign=gyro_sign,
            damping=damping,
            x0=x0,
            intervals_per_rev=cfg["intervals_per_rev"],
        )

    pb = build(cfg["substeps"] if substeps is None else int(substeps))
    spinning = float(np.linalg.norm(pb.x0[pb.plant.layout.omega_body])) >= SPIN_FRACTION * pb.equilibrium.spin_rate
    if substeps is None and not spinning:
        pb = build(FROM_REST_SUBSTEPS)
    from .store import find_guess

    scratch = "lqr" if spinning else "pulse"  # the from-scratch choice of auto (AUTO_RULE)
    has_guess = find_guess(pb) is not None
    auto_stored = strategy == "auto" and has_guess
    # auto from a spinning state: a failed start is replaced by the next fallback (up to all of them)
    auto_spinning = strategy == "auto" and spinning
    if strategy == "auto":
        strategy = "stored" if has_guess else scratch
    # starts: the chosen strategy first; pulse starts use different spin-up profiles; then the others
    n_pulse = int(starts) if strategy == "pulse" else 1
    rest = ("stored", scratch) + tuple(s for s in (FALLBACKS_SPINNING if spinning else FALLBACKS_REST) if s != scratch)
    order = [strategy] * n_pulse + [s for s in rest if s != strategy and (s != "stored" or has_guess)]
    pulse_cache: dict = {}
    # only pulse starts: search first, so that nothing found costs no NLP build (a compile)
    if all(s == "pulse" for s in order[: int(starts)]) and not _pulse_search(pb, n_pulse, progress, pulse_cache):
        raise OcpSolverError(f"no start converged: {_no_pulse_msg(pb)}")
    t0 = time.perf_counter()
    nlp = OcpNlp(pb, jit=jit)
    build_s = time.perf_counter() - t0
    deadline = None if time_budget is None else t_all + float(time_budget)
    nlp.tr.deadline = deadline
    runs = []
    n_run = min(int(starts), len(order))
    i = 0
    while i < n_run:
        strat = order[i]
        t1 = time.perf_counter()
        try:
            sol, stages = _run_strategy(
                nlp, strat, progress, index=order[:i].count("pulse"), n_starts=n_pulse, cache=pulse_cache
            )
            runs.append({"strategy": strat, "sol": sol, "stages": stages, "wall_s": time.perf_counter() - t1})
        except WallTimeExceeded as exc:
            raise OcpSolverError(
                f"wall-time safety net of {time_budget:g} s reached (start {i + 1}, {strat}): "
                f"{exc}; no result is returned, raise --time-budget"
            ) from None
        except SolverError as exc:
            runs.append(
                {
                    "strategy": strat,
                    "sol": None,
                    "error": str(exc),
                    "wall_s": time.perf_counter() - t1,
                    "last": getattr(exc, "last", None),
                    "stages": getattr(exc, "stages", []),
                }
            )
            if progress is not None:
                progress(f"start {i + 1} ({strat}) failed: {exc}")
            if auto_spinning and n_run < len(order):
                n_run += 1  # auto, spinning x0: the next fallback takes the failed start's place
            elif i == 0 and auto_stored and n_run == 1 and len(order) > 1:
                n_run = 2  # auto: a stored guess that does not converge here falls back to the from-scratch strategy
        i += 1
    ok = [r for r in runs if r["sol"] is not None and r["sol"].success]
    nlp_first = nlp
    if not ok:
        msg = "no start converged: " + "; ".join(r.get("error", r["strategy"]) for r in runs)
        last = next((r["last"] for r in runs if r.get("last") is not None), None)
        partial = None
        if last is not None:
            partial = OcpResult(
                t=nlp.t,
                state=last.x.T.copy(),
                duty=last.u.T.copy(),
                meta={
                    "vehicle": veh.name,
                    "failed": list(pb.failed),
                    "gyro_sign": gyro_sign,
                    "success": False,
                    "status": last.status,
                    "error": msg,
                    "horizon": pb.horizon,
                    "intervals": pb.intervals,
                    "max_altitude_loss": nlp.max_altitude_loss(last.x),
                    "initialization": {"strategy": runs[0]["strategy"], "stages": runs[0].get("stages", [])},
                },
            )
        raise OcpSolverError(msg, partial)
    best = min(ok, key=lambda r: r["sol"].objective)
    sol = best["sol"]
    loss = nlp.max_altitude_loss(sol.x)
    agree = [r for r in ok if abs(nlp.max_altitude_loss(r["sol"].x) - loss) <= AGREE_ABS + AGREE_REL * abs(loss)]
    # validation-driven refinement: the interval rule uses the terminal spin rate, but the transient may
    # spin faster; if the fine re-simulation disagrees, re-solve on a grid with >= 8 intervals per
    # revolution at the fastest rate of the trajectory (at least doubling), warm-started by regridding.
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
        nlp2.tr.deadline = deadline
        t_old = nlp.t
        try:
            sol2 = refine(nlp2, t_old, sol.x, sol.u, progress=progress, stages=best["stages"])
        except WallTimeExceeded as exc:
            raise OcpSolverError(
                f"wall-time safety net of {time_budget:g} s reached (refinement to {n_new} "
                f"intervals): {exc}; no result is returned, raise --time-budget"
            ) from None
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
        loss = nlp.max_altitude_loss(sol.x)
        check = validate(pb, sol.x, sol.u, fine=validate_fine)
    resim = check.pop("states")
    r_end = pb.terminal_residual_np(sol.x[:, -1])
    final_stage = best["stages"][-1]
    lay = pb.plant.layout
    reg = pb.regularization * float(np.sum(np.diff(sol.u[list(pb.working)], axis=1) ** 2))
    meta = {
        "problem": "simultaneous rotor failure, optimal transition to the relaxed hover",
        "vehicle": veh.name,
        "vehicle_source": veh.source,
        "failed": list(pb.failed),
        "gyro_sign": gyro_sign,
        "damping": pb.vehicle.rotational_damping.tolist(),
        "objective": objective,
        "horizon": pb.horizon,
        "intervals": pb.intervals,
        "rk4_substeps": pb.substeps,
        "intervals_per_revolution": pb.intervals * 2 * np.pi / (pb.horizon * pb.equilibrium.spin_rate),
        "quick": bool(quick),
        "status": sol.status,
        "success": bool(sol.success),
        "iterations": int(final_stage["iterations"]),
        "iterations_total": int(sum(s["iterations"] for s in best["stages"])),
        "wall_time_s": time.perf_counter() - t_all,
        "build_time_s": build_s,
        "solve_time_s": best["wall_s"],
        "jit": nlp.tr.jit_info,
        "objective_value": sol.objective,
        "regularization": pb.regularization,
        "regularization_value": reg,
        "altitude_weight": pb.altitude_weight,
        "altitude_term_value": pb.altitude_weight
        * float(
            np.sum(pb.h * (sol.x[lay.position_ned.start + 2, 1:] - sol.x[lay.position_ned.start + 2, 0]) ** 2)
            / pb.horizon
        ),
        "max_altitude_loss": loss,
        "refinements": refinements,
        "final_altitude_loss": float(sol.x[lay.position_ned.start + 2, -1] - sol.x[lay.position_ned.start + 2, 0]),
        "terminal_residual": r_end.tolist(),
        "terminal_residual_names": _residual_names(pb),
        "terminal_tolerance": pb.tolerance_vector().tolist(),
        "terminal_ratio": float(np.max(np.abs(r_end) / pb.tolerance_vector())),
        "max_shooting_defect": float(np.max(np.abs(nlp.tr.defects(sol.w)[: nlp.nx * nlp.N]))),
        **check,
        "relaxed_hover": pb.equilibrium.to_json(),
        "initial_state": pb.x0.tolist(),
        "initialization": {
            "strategy": best["strategy"],
            "stages": best["stages"],
            "starts": [
                {
                    "strategy": r["strategy"],
                    "converged": r["sol"] is not None and r["sol"].success,
                    "max_altitude_loss": None if r["sol"] is None else nlp.max_altitude_loss(r["sol"].x),
                    "objective": None if r["sol"] is None else r["sol"].objective,
                    "wall_s": r["wall_s"],
                    "error": r.get("error"),
                }
                for r in runs
            ],
        },
        "starts": len(runs),
        "starts_converged": len(ok),
        "starts_agreeing": len(agree),
        # spread of the converged starts' max altitude losses (on the grid of the first solve), m
        "starts_spread": float(np.ptp([nlp_first.max_altitude_loss(r["sol"].x) for r in ok])),
        "optimality": "local optimum (IPOPT first-order KKT point of a non-convex NLP)",
    }
    from relaxhover.io import versions

    meta["versions"] = versions()
    res = OcpResult(t=nlp.t, state=sol.x.T.copy(), duty=sol.u.T.copy(), meta=meta, resim_state=resim.T.copy())
    if not meta["passed"]:
        raise OcpSolverError(
            f"converged, but the fine re-simulation disagrees (terminal ratio {meta['resim_terminal_ratio']:.1f}"
            f" > {RESIM_FACTOR:g} or altitude loss {meta['resim_max_altitude_loss']:.3f} m vs {loss:.3f} m) after "
            f"{len(refinements)} refinement(s)",
            res,
        )
    return res


def _residual_names(pb: TripleFailureProblem) -> list:
    return ["p", "q", "r"] + [f"w_rotor{j + 1}" for j in pb.working] + ["axis_n", "axis_e", "axis_d", "v_down"]
