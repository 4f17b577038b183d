"""Basins of the stable one-rotor steady spins under their constant duty.

Which initial body rates ``(p0, q0, r0)`` (FRD, rad/s), with the working rotor at the member's steady
speed, converge to a stable member of the steady-spin family (:func:`analysis.spinup.family.steady_spin_family`)
when its steady duty is held: one CasADi ``fold`` over time of the rates subsystem's RK4 hold step
(:meth:`analysis.spinup.family.RateSubsystem.hold_step`), ``map`` over the grid of initial rates. The
physics is described in ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from analysis.spinup.family import SpinFamily
from relaxhover.errors import InputError
from relaxhover.io import load_npz, save_npz

__all__ = ["SpinBasins", "spin_basins"]


@dataclasses.dataclass
class SpinBasins:
    """Result of :func:`spin_basins`: ``converged[d, i, j, k]`` for ``duty[d]``, ``r0[i]``, ``p0[j]``, ``q0[k]``.

    Attributes
    ----------
    duty : (D,) ndarray
    target : (D, 4) ndarray
        The stable family member ``(p, q, r, w)`` of each duty (rad/s).
    r0, p0, q0 : ndarray
        Initial body rates of the grid, rad/s (FRD); the rotor starts at the member's speed.
    converged : (D, R, P, Q) bool ndarray
        ``|Omega(T) - Omega*| < tol``.
    distance : (D, R, P, Q) ndarray
        ``|Omega(T) - Omega*|``, rad/s.
    meta : dict
    """

    duty: np.ndarray
    target: np.ndarray
    r0: np.ndarray
    p0: np.ndarray
    q0: np.ndarray
    converged: np.ndarray
    distance: np.ndarray
    meta: dict

    def threshold(self, d: int, p0: float = 0.0, q0: float = 0.0) -> float:
        """Largest ``r0`` of the grid from which every ``r0' <= r0`` converges at ``(p0, q0)`` (NaN if none).

        Parameters
        ----------
        d : int
            Duty index (into ``duty``).
        p0, q0 : float
            Initial roll and pitch rate, rad/s (FRD); the nearest grid values are used.

        Returns
        -------
        float
            The threshold initial yaw rate, rad/s (FRD); NaN if the most negative ``r0`` does not converge.
        """
        j = int(np.argmin(np.abs(self.p0 - p0)))
        k = int(np.argmin(np.abs(self.q0 - q0)))
        ok = self.converged[d, :, j, k]
        order = np.argsort(self.r0)
        best = math.nan
        for i in order:
            if not ok[i]:
                break
            best = float(self.r0[i])
        return best

    def samples(self, d: int) -> np.ndarray:
        """Converged grid points of duty index ``d`` as ``(p0, q0, r0, w0)`` rows."""
        rr, pp, qq = np.meshgrid(self.r0, self.p0, self.q0, indexing="ij")
        m = self.converged[d]
        return np.column_stack([pp[m], qq[m], rr[m], np.full(int(m.sum()), self.target[d, 3])])

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "duty": self.duty,
                "target": self.target,
                "r0": self.r0,
                "p0": self.p0,
                "q0": self.q0,
                "converged": self.converged,
                "distance": self.distance,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> SpinBasins:
        """Read a file written by :meth:`to_npz`."""
        a, meta = load_npz(path)
        return cls(a["duty"], a["target"], a["r0"], a["p0"], a["q0"], a["converged"].astype(bool), a["distance"], meta)


def spin_basins(
    family: SpinFamily,
    duties=(0.14, 0.2, 0.3, 0.45),
    r0=None,
    p0=None,
    q0=None,
    duration: float = 15.0,
    dt: float = 2e-3,
    tol: float = 1.0,
    jit: bool = True,
) -> SpinBasins:
    """Basins of stable family members under their constant duty, on a grid of initial rates.

    Each run starts at ``(p0, q0, r0)`` with the rotor at the member's steady speed and holds the member's
    duty for ``duration`` s (RK4, step ``dt``): one CasADi ``fold`` over time, ``map`` over the grid (two
    threads). A run converged when its final body rates are within ``tol`` (rad/s) of the member's. This
    is conservative: a run still approaching slowly counts as not converged.

    Parameters
    ----------
    family : SpinFamily
        The steady-spin family (:func:`analysis.spinup.family.steady_spin_family`).
    duties : sequence of float
        Steady duties of the members (on the stable branch); the relaxed hover's duty is added.
    r0, p0, q0 : sequences of float, optional
        Grid of initial rates, rad/s. Defaults: r0 in [-30, 0] step 1, p0 = q0 in {-20, -10, 0, 10, 20}.
    duration : float
        Length of each run, s.
    dt : float
        Largest RK4 step, s.
    tol : float
        Convergence radius of the final body rates, rad/s.
    jit : bool
        Compile the time step with gcc (VM fallback).

    Returns
    -------
    SpinBasins
        Convergence and final distance over the grid for every duty.
    """
    if duration <= 0 or dt <= 0 or tol <= 0:
        raise InputError("duration, dt and tol must be positive")
    sub = family.subsystem()
    duties = sorted(set(float(d) for d in duties) | {float(family.meta["target_duty"])})
    targets = np.array([family.at_duty(d) for d in duties])
    r0 = np.linspace(-30.0, 0.0, 31) if r0 is None else np.asarray(r0, float)
    p0 = np.linspace(-20.0, 20.0, 5) if p0 is None else np.asarray(p0, float)
    q0 = np.linspace(-20.0, 20.0, 5) if q0 is None else np.asarray(q0, float)
    hold = 0.1
    step = sub.hold_step(hold, dt, jit)
    n_hold = int(round(duration / hold))
    xs, us = ca.MX.sym("x", 4), ca.MX.sym("u")
    fin = ca.Function("basin_run", [xs, us], [step.fold(n_hold)(xs, ca.repmat(us, 1, n_hold))])
    rr, pp, qq = np.meshgrid(r0, p0, q0, indexing="ij")
    x0, u0 = [], []
    for d, tgt in zip(duties, targets, strict=True):
        x0.append(np.vstack([pp.ravel(), qq.ravel(), rr.ravel(), np.full(rr.size, tgt[3])]))
        u0.append(np.full(rr.size, d))
    x0, u0 = np.hstack(x0), np.concatenate(u0)
    xf = np.array(fin.map(x0.shape[1], "thread", 2)(x0, u0[None, :]))
    shape = (len(duties), *rr.shape)
    dist = np.linalg.norm(xf[:3].T.reshape(shape + (3,)) - targets[:, None, None, None, :3], axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    meta = dict(family.meta, duration=duration, dt=dt, tol=tol)
    return SpinBasins(np.array(duties), targets, r0, p0, q0, dist < tol, dist, meta)
