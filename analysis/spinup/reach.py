"""The yaw rate reachable from rest with one working rotor: a bounded beam search over duty levels.

From rest (hover rotor speed, zero body rates) the rates subsystem of one working rotor
(:class:`analysis.spinup.family.RateSubsystem`) is driven by piecewise-constant duty levels; a beam
search keeps one state per cell of ``(p, q, r, w)`` and reports the most negative yaw rate found against
time (FRD, rad/s), optionally with ``|p|, |q|`` bounded. A beam search is a lower bound on what is
reachable, not a proof of what is not. The physics is described in ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from analysis.spinup.family import rate_subsystem
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.io import load_npz, save_npz

__all__ = ["ReachableYaw", "reachable_yaw"]


@dataclasses.dataclass
class ReachableYaw:
    """Result of :func:`reachable_yaw`: the most negative yaw rate found from rest against time.

    Attributes
    ----------
    t : (K,) ndarray
        Times, s.
    r_min : (K,) ndarray
        Most negative yaw rate of the beam at each time, no bound on p, q (rad/s).
    r_min_bounded : (K,) ndarray
        The same with ``|p|, |q| <= pq_bound`` along the whole path (rad/s).
    best_state, best_state_bounded : (K, 4) ndarray
        ``(p, q, r, w)`` of those states.
    meta : dict
    """

    t: np.ndarray
    r_min: np.ndarray
    r_min_bounded: np.ndarray
    best_state: np.ndarray
    best_state_bounded: np.ndarray
    meta: dict

    def at(self, t: float) -> tuple[float, float]:
        """``(r_min, r_min_bounded)`` at the grid time closest to ``t`` (s)."""
        k = int(np.argmin(np.abs(self.t - t)))
        return float(self.r_min[k]), float(self.r_min_bounded[k])

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "t": self.t,
                "r_min": self.r_min,
                "r_min_bounded": self.r_min_bounded,
                "best_state": self.best_state,
                "best_state_bounded": self.best_state_bounded,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> ReachableYaw:
        """Read a file written by :meth:`to_npz`."""
        a, meta = load_npz(path)
        return cls(a["t"], a["r_min"], a["r_min_bounded"], a["best_state"], a["best_state_bounded"], meta)


def _beam(step, x0, levels, n_steps, width, cells, r_sign, pq_bound, seed):
    """Beam search: per step every kept state x every duty level; one state per cell, best ``r_sign r``."""
    rng = np.random.default_rng(seed)
    xs = x0[:, None]
    r_best, x_best = [], []
    lv = np.asarray(levels, float)
    mapped = {}
    for _ in range(n_steps):
        m = xs.shape[1] * lv.size
        if m not in mapped:
            mapped[m] = step.map(m, "thread", 2)
        xn = np.array(mapped[m](np.repeat(xs, lv.size, axis=1), np.tile(lv, xs.shape[1])[None, :]))
        ok = np.all(np.isfinite(xn), axis=0)
        if pq_bound is not None:
            ok &= (np.abs(xn[0]) <= pq_bound) & (np.abs(xn[1]) <= pq_bound)
        xn = xn[:, ok]
        if xn.shape[1] == 0:
            r_best.append(math.nan)
            x_best.append(np.full(4, np.nan))
            break
        key = np.floor(xn / cells[:, None]).astype(np.int64)
        score = -r_sign * xn[2]
        order = np.lexsort((score, *key[::-1]))
        kk = key[:, order]
        first = np.r_[True, np.any(kk[:, 1:] != kk[:, :-1], axis=0)]
        xn = xn[:, order[first]]
        xn = xn[:, np.argsort(-r_sign * xn[2], kind="stable")]
        r_best.append(float(xn[2, 0]))
        x_best.append(xn[:, 0].copy())
        if xn.shape[1] > width:  # half the most negative r, half a seeded random draw of the other cells
            k = width // 2
            rest = k + rng.choice(xn.shape[1] - k, width - k, replace=False)
            xn = xn[:, np.r_[np.arange(k), np.sort(rest)]]
        xs = xn
    return np.array(r_best), np.array(x_best)


def reachable_yaw(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign="physical",
    damping=None,
    horizon=10.0,
    hold=0.04,
    levels=8,
    width=1000,
    pq_bound=30.0,
    dt=2e-3,
    w0=None,
    seed=0,
    jit=True,
) -> ReachableYaw:
    """Most negative yaw rate reachable from rest found by a bounded beam search (module docstring).

    From ``p = q = r = 0`` and the working rotor at ``w0`` (default: the hover speed of the intact
    vehicle, every rotor carrying ``m g / n``), each step holds one of ``levels`` evenly spaced duties in
    ``[duty_min, duty_max]`` for ``hold`` s. Of all children, one per cell of size
    ``(10, 10, 1, 100)`` in ``(p, q, r, w)`` is kept (the most negative r); of those the ``width / 2``
    most negative and a random draw (seeded: deterministic) of ``width / 2`` others go on. The search runs
    twice: without a bound on ``p, q`` and with ``|p|, |q| <= pq_bound``.
    "Most negative" is along the sign of the relaxed hover's yaw rate. The result bounds the reachable set
    from inside only.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failed : tuple of int
        1-based failed motors; all but one rotor.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override, N m s/rad (body FRD axes).
    horizon, hold, dt : float
        Search length, duty hold and largest RK4 step, s.
    levels : int
        Number of duty levels (>= 2).
    width : int
        Largest number of states kept per step (the beam width).
    pq_bound : float
        Bound on ``|p|, |q|`` of the bounded search, rad/s (FRD).
    w0 : float, optional
        Initial rotor speed, rad/s.
    seed : int
        Seed of the random half of the beam.
    jit : bool
        Compile the hold step with gcc (CasADi VM fallback).

    Returns
    -------
    ReachableYaw
        Most negative yaw rate found against time, without and with the bound on ``p, q``.
    """
    if horizon <= 0 or hold <= 0 or dt <= 0 or levels < 2 or width < 1 or not pq_bound > 0:
        raise InputError("horizon, hold, dt, pq_bound must be positive, levels >= 2 and width >= 1")
    sub = rate_subsystem(vehicle, failed, gyro_sign, damping)
    veh = sub.vehicle
    eq = solve_equilibrium(veh, failed=sub.failed, gyro_sign=gyro_sign)
    r_sign = float(np.sign(eq.omega_body[2])) if eq.exists and eq.omega_body[2] != 0 else -1.0
    if w0 is None:
        w0 = math.sqrt(veh.mass * veh.gravity / veh.n_rotors / float(veh.rotors.thrust_coefficient[sub.working]))
    step = sub.hold_step(hold, dt, jit)
    lv = np.linspace(veh.motor.duty_min, veh.motor.duty_max, int(levels))
    n_steps = int(round(horizon / hold))
    cells = np.array([10.0, 10.0, 1.0, 100.0])
    x0 = np.array([0.0, 0.0, 0.0, float(w0)])
    r1, x1 = _beam(step, x0, lv, n_steps, int(width), cells, r_sign, None, seed)
    r2, x2 = _beam(step, x0, lv, n_steps, int(width), cells, r_sign, float(pq_bound), seed)
    t = hold * np.arange(1, n_steps + 1)
    pad = lambda a, shape: np.concatenate([a, np.full((n_steps - len(a),) + shape, np.nan)])  # noqa: E731
    meta = {
        "vehicle": veh.name,
        "failed": list(sub.failed),
        "gyro_sign": gyro_sign,
        "damping": list(np.asarray(veh.rotational_damping, float)),
        "horizon": horizon,
        "hold": hold,
        "levels": int(levels),
        "width": int(width),
        "pq_bound": pq_bound,
        "dt": dt,
        "w0": float(w0),
        "r_sign": r_sign,
        "seed": int(seed),
    }
    return ReachableYaw(t, pad(r1, ()), pad(r2, ()), pad(x1, (4,)), pad(x2, (4,)), meta)
