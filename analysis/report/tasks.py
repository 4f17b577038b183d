"""The independent computations of the comparison report, as picklable task descriptions.

A task is a plain-JSON dict ``{"kind": ..., "name": ..., "args": {...}}``; :func:`run_task` runs it
(in a worker process or in-process) and writes its result atomically to ``cache_dir/<key>.npz``
(+ ``.meta.json``), where ``key`` is the SHA-256 of the task description, the vehicle parameters and the
source code of relaxhover, ocp and analysis (:func:`task_key`). A rerun reuses a cached file only
when that key is identical, i.e. when every input of the computation and the code are unchanged.

Fault injection (for the resilience tests): with ``RELAXHOVER_FAIL_TASK_KIND=<kind>`` in the
environment every non-cached task of that kind raises.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["task_key", "code_fingerprint", "run_task", "cache_file", "TASK_KINDS", "mode_suffix"]

TASK_KINDS = ("equilibria", "gamma_sweep", "sim", "ocp", "lqr", "certify")


def mode_suffix(mode: str) -> str:
    """Return the task-name suffix of a failure mode: none for ``brake`` (braking task names stay stable)."""
    return "" if mode == "brake" else "_" + mode.replace("-", "")


@cache
def code_fingerprint() -> str:
    """SHA-256 over the source files of the relaxhover, ocp and analysis packages."""
    import analysis
    import ocp
    import relaxhover

    h = hashlib.sha256()
    for pkg in (relaxhover, ocp, analysis):
        root = Path(next(iter(pkg.__path__)))
        for p in sorted(root.rglob("*")):
            if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(root.parent)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def task_key(spec: dict, vehicle_dict: dict) -> str:
    """Cache key of a task: its description, the vehicle parameters and the code fingerprint.

    Parameters
    ----------
    spec : dict
        The task description (plain JSON: ``kind`` and ``args``).
    vehicle_dict : dict
        :meth:`relaxhover.vehicle.Vehicle.to_dict` of the vehicle (its ``source`` is left out of the key).

    Returns
    -------
    str
        The first 24 hex digits of the SHA-256 of the task description, the vehicle parameters and
        :func:`code_fingerprint`.
    """
    veh = {k: v for k, v in vehicle_dict.items() if k != "source"}
    blob = json.dumps({"spec": spec, "vehicle": veh, "code": code_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def cache_file(cache_dir, key: str) -> Path:
    """Return the path of the cached result (``<key>.npz``) of a task in ``cache_dir``.

    Parameters
    ----------
    cache_dir : str or Path
        Cache folder (``<report>/.cache``).
    key : str
        The task's :func:`task_key`.

    Returns
    -------
    Path
        ``cache_dir/<key>.npz``.
    """
    return Path(cache_dir) / f"{key}.npz"


def run_task(spec: dict, vehicle_dict: dict, vehicle_source: str, cache_dir: str) -> str:
    """Run one task unless cached; return the path of its result file (npz + meta.json).

    Parameters
    ----------
    spec : dict
        The task description: ``kind`` (one of :data:`TASK_KINDS`) and ``args``.
    vehicle_dict : dict
        :meth:`relaxhover.vehicle.Vehicle.to_dict` of the vehicle (for the cache key).
    vehicle_source : str
        What :func:`relaxhover.vehicle.load_vehicle` loads in the worker (``Vehicle.source``: bundled name or
        vehicle file path).
    cache_dir : str
        Cache folder; the result is written to :func:`cache_file` of the task's key, the status file of an OCP
        next to it.

    Returns
    -------
    str
        Path of the result file.
    """
    from relaxhover.vehicle import load_vehicle

    key = task_key(spec, vehicle_dict)
    path = cache_file(cache_dir, key)
    if path.exists():
        return str(path)
    if os.environ.get("RELAXHOVER_FAIL_TASK_KIND") == spec["kind"]:  # fault injection, for the resilience tests
        raise RuntimeError(f"injected failure of a {spec['kind']} task")
    veh = load_vehicle(vehicle_source)
    kind, args = spec["kind"], spec["args"]
    if kind == "equilibria":
        _equilibria(veh, args, path)
    elif kind == "gamma_sweep":
        _gamma_sweep(veh, args, path)
    elif kind == "sim":
        _sim(veh, args, path)
    elif kind == "ocp":
        _ocp(veh, args, path, cache_dir)
    elif kind == "lqr":
        _lqr(veh, args, path, cache_dir)
    elif kind == "certify":
        _certify(veh, args, path, cache_dir)
    else:  # pragma: no cover - specs are built by analysis.report.build
        raise ValueError(f"unknown task kind {kind!r}")
    return str(path)


def _equilibria(veh, args, path):
    from relaxhover.equilibrium import solve_all
    from relaxhover.io import save_npz

    rows = [e.to_dict() for e in solve_all(veh, gyro_sign=args["gyro_sign"], damping=args.get("damping"))]
    save_npz(
        path,
        {"spin_rate": np.array([np.nan if r["spin_rate"] is None else r["spin_rate"] for r in rows])},
        {"rows": rows, "spec": args},
    )


def _gamma_sweep(veh, args, path):
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.io import save_npz

    gammas = np.asarray(args["gammas"], dtype=float)
    spin = np.full(gammas.size, np.nan)
    feasible = np.zeros(gammas.size, dtype=bool)
    for i, g in enumerate(gammas):
        e = solve_equilibrium(veh, failed=tuple(args["failed"]), gyro_sign=args["gyro_sign"], damping=float(g))
        if e.exists:
            spin[i] = e.spin_rate
            feasible[i] = e.feasible
    save_npz(path, {"gamma": gammas, "spin_rate": spin, "feasible": feasible}, {"spec": args})


def _sim(veh, args, path):
    from relaxhover.simulate import simulate

    res = simulate(
        veh,
        scenario="hover",
        failures=[tuple(f) for f in args["failures"]],
        duration=args["duration"],
        damping=args["damping"],
        gyro_sign=args["gyro_sign"],
        plant_rate=args.get("plant_rate", 1200.0),
    )
    res.to_npz(path)


def _ocp(veh, args, path, cache_dir):
    import ocp
    from relaxhover.simulate import SimulationResult

    x0 = None
    if args.get("x0_from") is not None:  # state of a (cached) passive run at a given time
        src = SimulationResult.from_npz(cache_file(cache_dir, args["x0_from"]["key"]))
        x0 = _state_at(src, float(args["x0_from"]["time"]), veh.n_rotors)
    from analysis.report.progress import status_file, status_writer
    from relaxhover.errors import SolverError
    from relaxhover.io import save_npz

    status = status_file(path)
    try:
        res = ocp.solve_triple_failure(
            veh,
            failed=tuple(args["failed"]),
            gyro_sign=args["gyro_sign"],
            damping=args["damping"],
            x0=x0,
            quick=bool(args.get("quick", False)),
            time_budget=args.get("time_budget"),
            starts=int(args.get("starts", 1)),
            progress=status_writer(status, f"ocp {args['gyro_sign']} d={args.get('delay', 0.0):.2f} s"),
            failure_mode=args.get("failure_mode", "brake"),
        )
    except SolverError as exc:  # an honest "no optimum found" result, shown as such in the report
        save_npz(path, {"converged": np.array(False)}, {"converged": False, "error": " ".join(str(exc).split())})
        return
    finally:
        status.unlink(missing_ok=True)
    res.to_npz(path)


def _lqr(veh, args, path, cache_dir):
    """Run the closed loop in which the failure-aware relaxed-hover LQR takes over at the last failure.

    The LQR of :mod:`relaxhover.control.lqr` takes over when the last rotor fails, from the same state as
    the OCP (the passive run's state at that time, or the hover trim); the result is written to ``path``.
    """
    from relaxhover.control import LqrController
    from relaxhover.plant import Plant
    from relaxhover.simulate import SimulationResult, run_closed_loop

    x0 = None
    if args.get("x0_from") is not None:
        src = SimulationResult.from_npz(cache_file(cache_dir, args["x0_from"]["key"]))
        x0 = _state_at(src, float(args["x0_from"]["time"]), veh.n_rotors)
    plant = Plant(veh, gyro_sign=args["gyro_sign"], damping=args["damping"])
    ctrl = LqrController(vehicle=plant.vehicle, failed=tuple(args["failed"]), gyro_sign=args["gyro_sign"])
    mode = args.get("failure_mode", "brake")
    res = run_closed_loop(
        plant,
        ctrl,
        duration=float(args["duration"]),
        x0=x0,
        jit=True,
        failures=[f"{m}@0:{mode}" for m in args["failed"]],
    )
    res.to_npz(path)


def _certify(veh, args, path, cache_dir):
    """Check the stored no-recovery certificate of the state at the third failure, rigorously.

    No barrier is searched here (``relaxhover certify`` does that and stores the file); the answer is
    "certified" only if a stored certificate of exactly this state passes the rigorous check.
    """
    from analysis.certificate import certify
    from relaxhover.io import save_npz
    from relaxhover.simulate import SimulationResult

    x0 = None
    if args.get("x0_from") is not None:
        src = SimulationResult.from_npz(cache_file(cache_dir, args["x0_from"]["key"]))
        x0 = _state_at(src, float(args["x0_from"]["time"]), veh.n_rotors)
    res = certify(
        veh,
        failed=tuple(args["failed"]),
        gyro_sign=args["gyro_sign"],
        damping=args["damping"],
        failure_mode=args.get("failure_mode", "brake"),
        x0=x0,
        search=False,
    )
    save_npz(path, {"certified": np.array(res.certified)}, res.to_dict())


def _state_at(sim, time: float, n_rotors: int) -> np.ndarray:
    """Plant state of a simulation result at the recorded time nearest ``time``."""
    from relaxhover.plant import StateLayout

    i = int(np.argmin(np.abs(sim.t - time)))
    lay = StateLayout(n_rotors)
    x = np.zeros(lay.nx)
    x[lay.velocity_body] = sim.velocity_body[i]
    x[lay.omega_body] = sim.omega_body[i]
    q = np.asarray(sim.quaternion_bg[i], dtype=float)
    x[lay.quaternion_bg] = q / np.linalg.norm(q)  # the plant keeps |q| = 1 only up to integration error
    x[lay.position_ned] = sim.position_ned[i]
    x[lay.rotor_speed] = sim.motor_speed[i]
    return x
