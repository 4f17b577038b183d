"""Pulse search: dynamically consistent spin-up guesses from a non-spinning initial state.

From the hover the remaining rotor cannot simply be set to its relaxed-hover duty: the thrust moment
(~14x the yaw torque for minnie) tips the vehicle into a fast tumble (hundreds of rad/s) long before the
yaw rate is built (see ``docs/ocp-from-hover.md``). A short duty pulse, a coast and a long full-duty
phase can instead start a tumble whose precession turns (p, q) into the quadrant where the inertia
asymmetry ``(I_xx - I_yy) p q`` adds yaw torque of the right sign, and the yaw rate then reaches the
basin of the relaxed hover.

:func:`pulse_candidates` draws open-loop duty profiles of the working rotors, each a few constant
segments followed by the relaxed-hover duty until the end of the horizon, simulates all of them in one
mapped CasADi call from ``problem.x0`` with the OCP's own integrator (piecewise-constant duty on the
control grid, the same RK4 sub-steps; compiled with gcc when available), and keeps
the profiles whose final body rates are within ``rate_tol`` of the relaxed hover's, best first. The
attitude and altitude are ignored here (the vehicle typically ends up falling with a tilted spin axis);
the OCP's soft then hard stages fix those. Searching on the OCP's grid matters: the tumble is
chaotic, and a profile found with another step length can end elsewhere on the OCP's grid.
Two families are drawn, half each:

* ``pulse``: level ``u_a`` for ``t_a``, ``u_b`` for ``t_b`` (a coast), ``u_c`` for ``t_c``;
* ``segments``: ``n_segments`` random segments of 20-600 ms, levels uniform or bang-bang.

The draw is seeded (``seed``), so a search is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from relaxhover.jit import compile_function

from .problem import TripleFailureProblem

__all__ = ["PulseCandidate", "pulse_candidates", "sample_on_grid"]


@dataclass(frozen=True, eq=False)
class PulseCandidate:
    """One spin-up profile of the working rotors.

    Attributes
    ----------
    duty : (n_working, N) ndarray
        Duty of the working rotors on the OCP grid (piecewise constant).
    dt : float
        Interval length, s.
    rate_error : float
        ``|Omega(T) - Omega_eq|`` of its rollout, rad/s (body frame).
    family : str
        ``"pulse"`` or ``"segments"`` (module docstring).
    params : dict
        Segment durations (s) and levels of the draw.
    """

    duty: np.ndarray
    dt: float
    rate_error: float
    family: str
    params: dict


def _draw(rng, n_steps, dt, n_work, eq_duty, n_segments):
    u = np.empty((n_work, n_steps))
    if rng.uniform() < 0.5:
        fam = "pulse"
        lev = np.stack([rng.uniform(0.3, 1.0, n_work), rng.uniform(0.0, 0.3, n_work), rng.uniform(0.6, 1.0, n_work)])
        durs = np.array([rng.uniform(0.05, 0.5), rng.uniform(0.0, 0.5), rng.uniform(0.2, 2.0)])
    else:
        fam = "segments"
        lev = rng.uniform(0.0, 1.0, (n_segments, n_work))
        if rng.uniform() < 0.5:
            lev = (lev > 0.5).astype(float)
        durs = rng.uniform(0.02, 0.6, n_segments)
    k = 0
    for d, lv in zip(durs, lev, strict=True):
        k2 = min(n_steps, k + int(round(d / dt)))
        u[:, k:k2] = lv[:, None]
        k = k2
    u[:, k:] = np.asarray(eq_duty)[:, None]
    return u, fam, {"durations_s": durs.tolist(), "levels": np.asarray(lev).tolist()}


def pulse_candidates(
    problem: TripleFailureProblem,
    samples: int = 4000,
    seed: int = 0,
    rate_tol: float = 2.0,
    n_segments: int = 5,
    jit: bool = True,
    max_keep: int = 16,
    progress=None,
) -> list:
    """Search spin-up duty profiles (module docstring); returns up to ``max_keep`` candidates, best first.

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP: its grid, RK4 sub-steps, initial state, working rotors and relaxed hover.
    samples : int
        Profiles drawn.
    seed : int
        Seed of the draw.
    rate_tol : float
        Accepted |Omega(T) - Omega_eq| (rad/s, body frame) at the end of the horizon.
    n_segments : int
        Segments of a ``segments`` profile.
    jit : bool
        Compile the integrator step with gcc (VM fallback).
    max_keep : int
        Most candidates returned.
    progress : callable, optional
        Receives the search's one-line summary.

    Returns
    -------
    list of PulseCandidate
        The profiles within ``rate_tol``, by increasing final rate error.
    """
    pl = problem.plant
    lay = pl.layout
    working = list(problem.working)
    n_work = len(working)
    eq = problem.equilibrium
    n_steps, dt = problem.intervals, problem.h
    x = ca.SX.sym("x", pl.nx)
    uw = ca.SX.sym("u", n_work)
    step = ca.Function("pulse_step", [x, uw], [pl.rk4(dt, problem.substeps)(x, problem.full_duty(uw))])
    if jit:
        step, _ = compile_function(step)
    xs = ca.MX.sym("x", pl.nx)
    us = ca.MX.sym("u", n_work, n_steps)
    traj = step.mapaccum(n_steps)(xs, us)
    final = ca.Function("pulse_final", [xs, us], [traj[lay.omega_body, -1]])
    rng = np.random.default_rng(seed)
    drawn = [_draw(rng, n_steps, dt, n_work, eq.duty[working], n_segments) for _ in range(samples)]
    u_all = np.hstack([d[0] for d in drawn])
    om = np.array(final.map(samples, "thread", 2)(np.tile(problem.x0[:, None], (1, samples)), u_all))
    err = np.linalg.norm(om - np.asarray(eq.omega_body)[:, None], axis=0)
    err = np.where(np.isfinite(err), err, np.inf)
    keep = [int(i) for i in np.argsort(err) if err[i] <= rate_tol][:max_keep]
    if progress is not None:
        progress(
            f"[pulse search] {samples} profiles from seed {seed}: {int(np.sum(err <= rate_tol))} reach the "
            f"relaxed-hover rates within {rate_tol:g} rad/s (best {float(np.min(err)):.2f} rad/s)"
        )
    return [
        PulseCandidate(duty=drawn[i][0], dt=dt, rate_error=float(err[i]), family=drawn[i][1], params=drawn[i][2])
        for i in keep
    ]


def sample_on_grid(candidate: PulseCandidate, problem: TripleFailureProblem, n_rotors: int) -> np.ndarray:
    """Duty ``(n_rotors, N)`` of a candidate found on ``problem``'s grid (failed rotors 0).

    Parameters
    ----------
    candidate : PulseCandidate
        A profile searched on ``problem`` (its ``duty`` has one row per working rotor).
    problem : TripleFailureProblem
        The OCP of the search (grid and working rotors).
    n_rotors : int
        Rotors of the vehicle.

    Returns
    -------
    (n_rotors, N) ndarray
        Duty cycles of all rotors per interval (dimensionless).
    """
    u = np.zeros((n_rotors, problem.intervals))
    for i, j in enumerate(problem.working):
        u[j] = candidate.duty[i]
    return u
