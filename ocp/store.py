"""Stored initial guesses: optima of earlier from-scratch runs, reused as warm starts.

A converged optimum found by a continuation strategy can be stored under a key of the *problem*
(vehicle parameters, failure set, gyro sign, damping, initial state, horizon, objective). A later
solve of the same problem at any resolution regrids it (:func:`ocp.initialization.regrid`) and runs
only the final, hard-constrained IPOPT stage from it; IPOPT must still converge and the built-in
re-simulation still checks the result, so a stored guess can only save time, never fake a result.
``meta.json`` records ``strategy = "stored"`` and the strategy that originally found the guess.

Bundled guesses live in ``ocp/data/guess-<key>.npz`` (written by ``benchmarks/bench_ocp.py --store``);
``$RELAXHOVER_OCP_GUESSES`` adds a user folder searched first.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from relaxhover.io import load_npz, save_npz

from .problem import TripleFailureProblem

__all__ = ["problem_key", "find_guess", "store_guess", "DATA_DIR"]

DATA_DIR = Path(__file__).resolve().parent / "data"


def problem_key(problem: TripleFailureProblem) -> str:
    """Hash of everything that defines the continuous problem (not its resolution).

    Vehicle fields that cannot change the problem (the bell inertia unless a propeller is lost, a zero bearing
    friction) and the default failure mode ``brake`` are left out, so keys of braking failures stay those of
    vehicle files without these fields.
    """
    veh = problem.vehicle.to_dict()
    for k in ("name", "description", "source"):
        veh.pop(k, None)
    if problem.failure_mode != "prop-loss":
        veh["rotors"].pop("bell_inertia", None)
    if not veh["motor"].get("friction"):
        veh["motor"].pop("friction", None)
    spec = {
        "vehicle": veh,
        "failed": list(problem.failed),
        "gyro_sign": problem.plant.gyro_sign,
        "x0": np.round(problem.x0, 9).tolist(),
        "horizon": round(problem.horizon, 9),
        "objective": problem.objective,
        "regularization": problem.regularization,
    }
    if problem.failure_mode != "brake":
        spec["failure_mode"] = problem.failure_mode
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def _folders():
    extra = os.environ.get("RELAXHOVER_OCP_GUESSES")
    return ([Path(extra)] if extra else []) + [DATA_DIR]


def find_guess(problem: TripleFailureProblem):
    """``(t, x, u, meta)`` of a stored guess for this problem, or None."""
    name = f"guess-{problem_key(problem)}.npz"
    for folder in _folders():
        path = folder / name
        if path.is_file():
            arrays, meta = load_npz(path)
            return arrays["t"], arrays["x"], arrays["u"], meta
    return None


def store_guess(problem: TripleFailureProblem, t, x, u, meta: dict, folder=None) -> Path:
    """Write a converged optimum as a guess for later solves of the same problem.

    Parameters
    ----------
    problem : TripleFailureProblem
        The problem it solves (names the file, :func:`problem_key`).
    t : (N+1,) array_like
        Grid times, s.
    x : (nx, N+1) array_like
        Plant states on the grid (:class:`relaxhover.plant.StateLayout` order, SI).
    u : (nu, N) array_like
        Duty cycles of all rotors per interval (dimensionless).
    meta : dict
        The result's metadata (``meta.json``); its ``vehicle``, ``failed``, ``gyro_sign``, ``horizon``,
        ``intervals``, ``objective``, ``max_altitude_loss``, ``status`` and the strategy that found it
        (``initialization.strategy``, stored as ``found_by``) are kept.
    folder : str or Path, optional
        Destination folder; default ``$RELAXHOVER_OCP_GUESSES`` if set, else :data:`DATA_DIR`.

    Returns
    -------
    Path
        The written ``guess-<key>.npz`` (with its ``.meta.json``).
    """
    folder = Path(folder) if folder is not None else _folders()[0]
    path = folder / f"guess-{problem_key(problem)}.npz"
    info = {
        k: meta.get(k)
        for k in ("vehicle", "failed", "gyro_sign", "horizon", "intervals", "objective", "max_altitude_loss", "status")
    }
    info["found_by"] = meta.get("initialization", {}).get("strategy")
    save_npz(path, {"t": np.asarray(t), "x": np.asarray(x), "u": np.asarray(u)}, info)
    return path
