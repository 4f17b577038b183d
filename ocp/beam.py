"""Beam search for a first guess from a slow spin: held duties, then the failure-aware LQR.

From a spinning state the relaxed-hover LQR (:mod:`relaxhover.control.lqr`) alone may not recover the
vehicle (its basin, ``docs/lqr.md``), and an open-loop duty profile (:mod:`ocp.pulse`) tends to end in the
fast flat tumble of the one-rotor dynamics. This search grows the yaw rate first, with the roll and pitch
rates kept small, and hands over to the LQR as soon as the LQR recovers from the state reached:

* a step holds one of ``n_levels`` duty levels in ``[duty_min, duty_max]`` for ``hold_k`` OCP intervals on
  the OCP's own integrator (full plant; every working rotor gets the same level);
* children with ``|p|, |q| <= pq_bound`` (body rates, FRD, rad/s) are binned in cells of (10, 10, 1, 100)
  rad/s of ``(p, q, r, w)`` (``w`` the first working rotor's speed), one per cell, the best by the yaw rate
  along the relaxed hover's (``r * sign(r_eq)``, larger is better); the beam keeps the best half of
  ``width`` and a seeded random draw of the rest;
* every ``test_every`` s each kept state is handed to the LQR (current position as reference) for the rest
  of the horizon; it passes if that rollout is near the target over the last second
  (:meth:`~relaxhover.control.LqrController.near_target`), and of the passing states the one with the least
  max altitude loss is kept.

The guess (:func:`beam_guess`) is the held duties up to the switch, then the LQR rollout: dynamically
consistent on the OCP grid and ending in the relaxed hover. Deterministic: the draw is seeded and every
rollout is one mapped CasADi call.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from relaxhover.jit import compile_function, rk4_interval

from .nlp import OcpNlp
from .warmstart import closed_loop_rollout, closed_loop_step, tail_intervals

__all__ = ["BEAM_DEFAULTS", "BeamCandidate", "beam_search", "beam_guess"]

#: Search settings: duty levels, OCP intervals per hold, beam width, roll/pitch bound as a fraction of the
#: relaxed-hover spin rate, seconds between LQR tests, seed.
BEAM_DEFAULTS = {"n_levels": 8, "hold_k": 3, "width": 400, "pq_fraction": 0.6, "test_every": 0.25, "seed": 0}


@dataclass(frozen=True)
class BeamCandidate:
    """A passing state of :func:`beam_search` and how it was reached.

    Attributes
    ----------
    k0 : int
        OCP interval at which the LQR takes over.
    hold_k : int
        OCP intervals per held level.
    levels : tuple of float
        Duty level of each hold before ``k0`` (every working rotor).
    max_altitude_loss : float
        Max altitude loss of the whole rollout (holds, then LQR), m.
    tested : int
        States handed to the LQR during the search.
    passed : int
        Of those, how many the LQR recovered from.
    """

    k0: int
    hold_k: int
    levels: tuple
    max_altitude_loss: float
    tested: int
    passed: int


def _hold_function(nlp: OcpNlp, hold_k: int) -> ca.Function:
    pb = nlp.problem
    x = ca.SX.sym("x", pb.plant.nx)
    level = ca.SX.sym("level")
    u = pb.full_duty(ca.repmat(level, len(pb.working), 1))
    xh = x
    for _ in range(hold_k):
        xh = rk4_interval(pb.plant.f, xh, u, pb.h, pb.substeps)
    return ca.Function("beam_hold", [x, level], [xh])


def _lqr_step(nlp: OcpNlp, controller) -> ca.Function:
    x = ca.SX.sym("x", nlp.problem.plant.nx)
    step = closed_loop_step(nlp, controller.law_with_reference, current_position=True)
    return ca.Function("beam_lqr", [x], [step(x, ca.DM.zeros(3))[0]])


def beam_search(nlp: OcpNlp, controller, jit: bool = True, **settings) -> BeamCandidate | None:
    """Search held duties from the problem's initial state (module docstring); None if no state passes.

    Parameters
    ----------
    nlp : OcpNlp
        The OCP (grid, integrator, initial state, failure set).
    controller : relaxhover.control.LqrController
        The relaxed-hover LQR of the problem's failure set.
    jit : bool
        Compile the hold and LQR steps with gcc (VM fallback).
    **settings
        Overrides of :data:`BEAM_DEFAULTS`.

    Returns
    -------
    BeamCandidate or None
        Of the states the LQR recovers from, the one whose whole rollout (holds, then LQR) has the least max
        altitude loss; None if the LQR recovers from none.
    """
    cfg = dict(BEAM_DEFAULTS, **settings)
    pb = nlp.problem
    lay, nx, n_int = pb.plant.layout, pb.plant.nx, pb.intervals
    hold_k, width = int(cfg["hold_k"]), int(cfg["width"])
    hold, lqr_step = _hold_function(nlp, hold_k), _lqr_step(nlp, controller)
    if jit:
        hold, _ = compile_function(hold)
        lqr_step, _ = compile_function(lqr_step)
    vehicle = pb.vehicle
    levels = np.linspace(vehicle.motor.duty_min, vehicle.motor.duty_max, int(cfg["n_levels"]))
    pq_bound = float(cfg["pq_fraction"]) * pb.equilibrium.spin_rate
    r_sign = float(np.sign(pb.equilibrium.omega_body[2])) or 1.0
    rng = np.random.default_rng(int(cfg["seed"]))
    ip, iq, ir = lay.omega_body.start, lay.omega_body.start + 1, lay.omega_body.start + 2
    iz, iw = lay.position_ned.start + 2, lay.rotor_speed.start + pb.working[0]
    z0 = pb.x0[iz]
    n_tail = tail_intervals(pb)
    k_every = max(1, int(round(float(cfg["test_every"]) / (hold_k * pb.h))))
    xs, zmax, hist = pb.x0[:, None], np.zeros(1), np.zeros((0, 1))
    mapped: dict = {}
    best, tested, passed, step = None, 0, 0, 0
    while (step + 1) * hold_k < n_int - n_tail - 10:
        m = xs.shape[1] * levels.size
        if m not in mapped:
            mapped[m] = hold.map(m, "thread", 2)
        xn = np.array(mapped[m](np.repeat(xs, levels.size, axis=1), np.tile(levels, xs.shape[1])[None, :]))
        zm = np.maximum(np.repeat(zmax, levels.size), xn[iz] - z0)
        hn = np.vstack([np.repeat(hist, levels.size, axis=1), np.tile(levels, xs.shape[1])[None, :]])
        ok = np.all(np.isfinite(xn), axis=0) & (np.abs(xn[ip]) <= pq_bound) & (np.abs(xn[iq]) <= pq_bound)
        xn, zm, hn = xn[:, ok], zm[ok], hn[:, ok]
        step += 1
        if xn.shape[1] == 0:
            break
        key = np.floor(np.vstack([xn[ip] / 10.0, xn[iq] / 10.0, xn[ir] / 1.0, xn[iw] / 100.0])).astype(np.int64)
        score = -r_sign * xn[ir]  # smaller is better: the yaw rate along the relaxed hover's
        order = np.lexsort((score, *key[::-1]))
        kk = key[:, order]
        sel = order[np.r_[True, np.any(kk[:, 1:] != kk[:, :-1], axis=0)]]  # the best of each cell
        sel = sel[np.argsort(score[sel], kind="stable")]
        if sel.size > width:
            half = width // 2
            sel = np.r_[sel[:half], np.sort(rng.choice(sel[half:], width - half, replace=False))]
        xs, zmax, hist = xn[:, sel], zm[sel], hn[:, sel]
        if step % k_every:
            continue
        k0 = step * hold_k
        roll = lqr_step.mapaccum(n_int - k0).map(xs.shape[1], "thread", 2)
        xr = np.array(roll(xs)).reshape(nx, xs.shape[1], n_int - k0).transpose(1, 2, 0)
        good = np.all(controller.near_target(xr[:, -n_tail:, :]), axis=1)
        loss = np.maximum(zmax, np.nanmax(xr[:, :, iz] - z0, axis=1))
        tested += int(xs.shape[1])
        passed += int(np.sum(good))
        if np.any(good):
            j = int(np.argmin(np.where(good, loss, np.inf)))
            if best is None or loss[j] < best[2]:
                best = (k0, tuple(float(v) for v in hist[:, j]), float(loss[j]))
    if best is None:
        return None
    return BeamCandidate(best[0], hold_k, best[1], best[2], tested, passed)


def beam_guess(nlp: OcpNlp, candidate: BeamCandidate, controller):
    """Return the first guess ``(x (nx, N+1), u (nu, N))`` of a candidate: its holds, then the LQR rollout.

    Parameters
    ----------
    nlp : OcpNlp
        The OCP the candidate was searched on (grid, integrator, initial state, working rotors).
    candidate : BeamCandidate
        A result of :func:`beam_search` on ``nlp``.
    controller : relaxhover.control.LqrController
        The relaxed-hover LQR of the search; after the holds its ``law_with_reference`` runs with the current
        NED position as the reference.

    Returns
    -------
    x : (nx, N+1) ndarray
        Plant states on the OCP grid (:class:`relaxhover.plant.StateLayout` order, SI).
    u : (nu, N) ndarray
        Duty cycles of all rotors per interval (dimensionless; failed rotors 0): the held levels up to the
        interval ``candidate.k0``, the LQR's after it.
    """
    pb = nlp.problem
    k0, hk = candidate.k0, candidate.hold_k
    u = np.zeros((pb.plant.n_rotors, pb.intervals))
    for i, level in enumerate(candidate.levels):
        u[list(pb.working), i * hk : (i + 1) * hk] = level
    x_open = nlp.rollout(u)
    xc, uc = closed_loop_rollout(nlp, controller.law_with_reference, None, x0=x_open[:, k0])
    x = np.hstack([x_open[:, :k0], xc[:, : pb.intervals - k0 + 1]])
    return x, np.hstack([u[:, :k0], uc[:, : pb.intervals - k0]])
