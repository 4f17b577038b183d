"""Accuracy of the optimal loss: the bias of the secondary objective terms, and one stated uncertainty.

The objective of ``max-altitude-loss`` (:mod:`ocp.problem`) is ``F = L + S``: the max altitude loss ``L`` (m)
plus two secondary terms, the altitude term ``mu (1/T) sum_k h (z_k - z_0)^2`` (``altitude_weight`` mu =
0.01 1/m) and the control-rate regularisation ``rho sum_k |u_{k+1} - u_k|^2`` (rho = 1e-4 m). They pick one
trajectory out of a degenerate family, and they can bias the loss: the optimum of ``F`` need not be the least
``L``.

**The measured bias** (:func:`pure_loss_stage`). After the final stage (and the refinement), one more IPOPT
stage on the same grid, warm-started primal-dual from the optimum and capped at :data:`PURE_MAX_ITER`
iterations, minimises ``G = L + R_p``: the altitude term dropped and the regularisation scaled by
:data:`PURE_REGULARIZATION_FACTOR`, i.e. ``R_p = 0``: none is needed, at a KKT tolerance of 1e-6 instead of
the final stage's 1e-4 (:data:`PURE_IPOPT`). Its loss is ``loss_pure`` and ``secondary_bias = loss - loss_pure``.

*Sign and size.* Write ``S' = F - G`` (the altitude term plus ``rho - rho_p`` times the regularisation sum),
``x*`` the optimum of ``F`` and ``x_p`` that of ``G``, both minimisers over the same feasible set (or over a
common neighbourhood, for local ones). ``G(x_p) <= G(x*)`` and ``F(x*) <= F(x_p)`` give::

    -R_p(x*) <= L(x*) - L(x_p) <= S'(x_p) - S'(x*) + R_p(x_p)

The pure problem is not a relaxation (it has the same feasible set, another objective); the bias is >= 0 (up
to ``R_p(x*)``, here 0, and the solver tolerances) because ``x*`` is feasible for it, and it is at most what
the dropped terms gain at the pure optimum. Both sides are recorded (``bias_bounds_m``); a bias outside them
(beyond the tolerances) means that the stage did not end next to ``x*`` and is flagged (``within_bounds``).

*No bound without the pure stage.* The value of the secondary terms at the optimum, ``S(x*)``, does **not**
bound the bias: in ``min x + mu (x - a)^2`` over ``x >= 0`` with ``a > 1/(2 mu)`` the optimum is ``x* = a -
1/(2 mu)``, ``S(x*) = 1/(4 mu)``, and the bias ``x*`` is as large as one likes. The bound above needs
``S'(x_p)``; an a-priori bound on it (the climb the remaining rotor allows within the horizon, about 12.8 m/s^2
for minnie) is of the order of 100 m, i.e. none. So when the pure stage does not converge the bias is reported
as not measured (``secondary_bias_m = None``, with the reason), and the uncertainty uses
the stated fallback ``secondary_bias_bound_m`` = :data:`FALLBACK_BIAS_FACTOR` ``x (LOSS_ABS + LOSS_REL loss)``,
the size of the benchmark accuracy: an empirical bound, not a proof (docs/ocp.md, "Accuracy of the optimal
loss", compares it with the biases of the benchmark cases).

**The uncertainty** (:func:`accuracy_block`, the rule :data:`UNCERTAINTY_RULE`)::

    uncertainty = resim_tolerance + |secondary_bias| + starts_spread

``resim_tolerance = LOSS_ABS + LOSS_REL loss`` (:mod:`ocp.validate`): the accuracy claimed for a benchmark value,
which the fine re-simulation checked (``resim_difference`` <= it; it also covers the grid, whose doubling
changes the loss by less, ``tests/test_ocp.py``); ``|secondary_bias|`` as measured (or the fallback);
``starts_spread`` the range of the losses of the converged starts (0 with one start, which says nothing about
other local optima). A worst-case sum of three different sources: how far the reported number could move with
a finer integration or grid, without the secondary terms, or from another of the planned first guesses.
:func:`ocp.result.format_loss` rounds it.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from relaxhover.errors import SolverError

from .initialization import FINAL_IPOPT, WARM
from .nlp import OcpNlp
from .problem import TripleFailureProblem
from .result import format_loss, loss_decimals
from .transcription import NlpSolution, WallTimeExceeded
from .validate import LOSS_ABS, LOSS_REL, resimulate

__all__ = [
    "FALLBACK_BIAS_FACTOR",
    "PURE_MAX_ITER",
    "PURE_REGULARIZATION_FACTOR",
    "UNCERTAINTY_RULE",
    "accuracy_block",
    "pure_loss_stage",
    "secondary_terms",
]

#: The pure-loss stage keeps this fraction of the control-rate regularisation: none (module docstring).
PURE_REGULARIZATION_FACTOR = 0.0
#: Iteration cap of the pure-loss stage (warm-started primal-dual from the optimum).
PURE_MAX_ITER = 200
#: IPOPT settings of the pure-loss stage: the final stage's, warm-started primal-dual, a tighter KKT tolerance.
PURE_IPOPT = dict(FINAL_IPOPT, **WARM, max_iter=PURE_MAX_ITER, tol=1e-6)
#: Fallback of an unmeasured bias in the uncertainty: this times LOSS_ABS + LOSS_REL loss (module docstring).
FALLBACK_BIAS_FACTOR = 1.0
UNCERTAINTY_RULE = (
    "resim_tolerance_m + abs(secondary_bias_m, or the fallback secondary_bias_bound_m when not measured) "
    "+ starts_spread_m (0 with one start)"
)


def secondary_terms(problem: TripleFailureProblem, x: np.ndarray, u: np.ndarray) -> dict:
    """Values (m) of the altitude term and of the control-rate regularisation of ``problem`` at ``(x, u)``.

    ``x (nx, N+1)``, ``u (nu, N)`` on the problem's grid; the same sums as the NLP's objective (:mod:`ocp.nlp`).

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP: its grid (``h``, ``horizon``), working rotors, ``altitude_weight`` (mu, 1/m) and
        ``regularization`` (rho, m per unit duty squared).
    x : (nx, N+1) ndarray
        Plant states on the grid (:class:`relaxhover.plant.StateLayout` order, SI; NED position in m).
    u : (nu, N) ndarray
        Duty cycles of all rotors per interval (dimensionless); only the working rotors' enter.

    Returns
    -------
    dict
        ``altitude`` (``mu (1/T) sum_k h (z_k - z_0)^2``, m), ``regularization`` (``rho sum_k |u_{k+1} -
        u_k|^2`` over the working rotors, m) and ``total`` (their sum, m).
    """
    iz = problem.plant.layout.position_ned.start + 2
    dz = x[iz, 1:] - x[iz, 0]
    alt = problem.altitude_weight * float(np.sum(problem.h * dz**2) / problem.horizon)
    reg = problem.regularization * float(np.sum(np.diff(u[list(problem.working)], axis=1) ** 2))
    return {"altitude": alt, "regularization": reg, "total": alt + reg}


def pure_loss_stage(
    problem: TripleFailureProblem,
    sol: NlpSolution,
    *,
    jit: bool = True,
    deadline=None,
    progress=None,
    validate_fine: int = 32,
    ipopt=None,
    regularization_factor: float = PURE_REGULARIZATION_FACTOR,
) -> dict:
    """Minimise the max altitude loss alone from the optimum ``sol`` of ``problem`` (module docstring).

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP that ``sol`` solves; the pure-loss problem is a copy with ``altitude_weight = 0`` and the
        regularisation scaled by ``regularization_factor``. An objective other than ``max-altitude-loss``
        has no secondary terms: the record says so and no stage runs.
    sol : NlpSolution
        The optimum of ``problem`` on its grid: the primal-dual warm start (states, duties, epigraph variable
        ``extra[0]`` in m, multipliers).
    jit : bool
        Compile the pure-loss NLP's interval functions with gcc (VM fallback).
    deadline : float, optional
        Wall-time safety net, a ``time.perf_counter()`` value; None: no limit.
    progress : callable, optional
        Receives one-line progress messages (one per IPOPT iteration and per stage).
    validate_fine : int
        RK4 sub-steps per interval of the fine re-simulation of the pure-loss optimum.
    ipopt : dict, optional
        IPOPT options that override :data:`PURE_IPOPT` (``max_iter`` and ``tol`` are recorded).
    regularization_factor : float
        Fraction of the control-rate regularisation rho that the pure-loss problem keeps (dimensionless).

    Returns
    -------
    dict
        The record ``meta["accuracy"]["pure_stage"]``: ``converged``, ``status``, ``iterations``,
        ``max_iter``, ``wall_s``, ``altitude_weight``, ``regularization``, ``intervals``, ``loss_pure_m`` (on the
        grid), ``resim_loss_pure_m`` (its fine re-simulation), ``bias_m`` and ``bias_bounds_m`` (the interval of
        the module docstring), ``within_bounds``, ``reason`` (why not measured, else None).

    Raises
    ------
    WallTimeExceeded
        The safety net ``deadline`` (a ``time.perf_counter()`` value) was reached: no record, the caller raises.

    Notes
    -----
    One function because every exit (no secondary terms, IPOPT aborted, not converged, measured) returns the
    same record, filled in step by step.
    """
    rec = {
        "objective": "max altitude loss alone",
        "altitude_weight": 0.0,
        "regularization": problem.regularization * regularization_factor,
        "intervals": problem.intervals,
        "max_iter": int((ipopt or {}).get("max_iter", PURE_MAX_ITER)),
        "tol": float((ipopt or {}).get("tol", PURE_IPOPT["tol"])),
        "converged": False,
        "status": None,
        "iterations": 0,
        "wall_s": 0.0,
        "loss_pure_m": None,
        "resim_loss_pure_m": None,
        "bias_m": None,
        "bias_bounds_m": None,
        "within_bounds": None,
        "reason": None,
    }
    if problem.objective != "max-altitude-loss":
        rec["reason"] = f"objective {problem.objective}: no secondary terms to remove"
        return rec
    pure = dataclasses.replace(problem, altitude_weight=0.0, regularization=rec["regularization"])
    t0 = time.perf_counter()
    nlp = OcpNlp(pure, jit=jit)
    nlp.tr.deadline = deadline
    opts = dict(PURE_IPOPT, **(ipopt or {}))
    if progress is not None:
        progress(
            f"[pure loss] the max altitude loss alone (altitude weight 0, rho x {regularization_factor:g}) "
            f"on {problem.intervals} intervals, from the optimum"
        )
    try:
        s = nlp.solve(
            sol.x,
            sol.u,
            hard=True,
            loss=float(sol.extra[0]),
            lam=(sol.lam_g, sol.lam_x),
            ipopt=opts,
            progress=progress,
            label="[pure loss]",
        )
    except WallTimeExceeded:
        raise
    except SolverError as exc:
        rec.update(wall_s=time.perf_counter() - t0, reason=f"IPOPT aborted: {exc}")
        return rec
    rec.update(status=s.status, iterations=int(s.iterations), wall_s=time.perf_counter() - t0)
    if not s.success:
        rec["reason"] = f"the pure-loss stage did not converge ({s.status}, {s.iterations} iterations)"
        return rec
    loss, loss_p = nlp.max_altitude_loss(sol.x), nlp.max_altitude_loss(s.x)
    full_opt, full_p = secondary_terms(problem, sol.x, sol.u), secondary_terms(problem, s.x, s.u)
    rp_opt = secondary_terms(pure, sol.x, sol.u)["regularization"]
    rp_p = secondary_terms(pure, s.x, s.u)["regularization"]
    lower = -rp_opt
    upper = (full_p["total"] - rp_p) - (full_opt["total"] - rp_opt) + rp_p
    bias = loss - loss_p
    iz = problem.plant.layout.position_ned.start + 2
    xr = resimulate(problem, s.u, validate_fine)
    slack = 1e-4 * max(1.0, abs(loss))  # the final stages' tolerances (scaled KKT error 1e-4)
    rec.update(
        converged=True,
        loss_pure_m=loss_p,
        resim_loss_pure_m=float(np.max(xr[iz] - xr[iz, 0])),
        bias_m=bias,
        bias_bounds_m=[lower, upper],
        within_bounds=bool(lower - slack <= bias <= upper + slack),
        secondary_terms_pure_m=full_p,
    )
    if progress is not None:
        progress(
            f"[pure loss]: {s.status}, {s.iterations} it, loss {loss_p:.4f} m (optimum {loss:.4f} m, bias {bias:.4f} m)"
        )
    return rec


def accuracy_block(loss: float, resim_loss: float, start_losses, secondary: dict, pure: dict) -> dict:
    """Return the ``meta["accuracy"]`` block of an optimum (module docstring; the rule :data:`UNCERTAINTY_RULE`).

    Parameters
    ----------
    loss : float
        Max altitude loss of the optimum (m, on its grid).
    resim_loss : float
        The same of its fine re-simulation (m).
    start_losses : list of float
        Losses of the converged starts (on the grid of the first solve).
    secondary : dict
        :func:`secondary_terms` at the optimum.
    pure : dict
        :func:`pure_loss_stage`'s record.

    Returns
    -------
    dict
        ``loss_m``, ``resim_loss_m``, ``resim_difference_m``, ``resim_tolerance_m`` (``LOSS_ABS + LOSS_REL
        loss``), ``starts_spread_m`` (range of ``start_losses``; None with one start, counted as 0),
        ``starts_converged``, ``loss_pure_m``, ``secondary_bias_m`` (None when not measured),
        ``secondary_bias_reason``, ``secondary_bias_bound_m`` (the fallback; None when the bias was measured),
        ``secondary_terms_m``, ``uncertainty_m``, ``uncertainty_rule``, ``digits`` (:func:`ocp.result.loss_decimals`
        of the uncertainty), ``loss_text`` (:func:`ocp.result.format_loss`) and ``pure_stage`` (``pure``); lengths
        in m.
    """
    tol = LOSS_ABS + LOSS_REL * abs(loss)
    spread = float(np.ptp(start_losses)) if len(start_losses) > 1 else None
    bias = pure.get("bias_m") if pure.get("converged") else None
    bound = None if bias is not None else FALLBACK_BIAS_FACTOR * tol
    u = tol + abs(bias if bias is not None else bound) + (spread or 0.0)
    return {
        "loss_m": loss,
        "resim_loss_m": resim_loss,
        "resim_difference_m": abs(resim_loss - loss),
        "resim_tolerance_m": tol,
        "starts_spread_m": spread,
        "starts_converged": len(start_losses),
        "loss_pure_m": pure.get("loss_pure_m"),
        "secondary_bias_m": bias,
        "secondary_bias_reason": pure.get("reason"),
        "secondary_bias_bound_m": bound,
        "secondary_terms_m": secondary,
        "uncertainty_m": u,
        "uncertainty_rule": UNCERTAINTY_RULE,
        "digits": loss_decimals(u),
        "loss_text": format_loss(loss, u),
        "pure_stage": pure,
    }
