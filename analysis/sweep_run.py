"""Running the closed-loop runs of a sweep: one chunk of run points -> one summary row per run.

:func:`run_chunk` is the task an executor runs (in a worker process or on a Dask worker); its arguments are
plain picklable data (a :class:`SweepContext` and a list of :class:`~analysis.sweep.RunPoint`), never CasADi
objects: every process builds and caches its own CasADi Functions (one closed-loop step Function per
configuration, keyed by the nominal and plant vehicles, gyro sign, controller and plant rate).

A run: the plant is the (perturbed) vehicle of the Monte-Carlo sample with the run's damping Gamma and gyro
sign; the controller is built on the nominal vehicle with the same Gamma; both start in the plant's healthy
static hover trim (NED origin, level, rotors at trim speed). The double failure (motors 2 and 4) is abrupt at
``first_failure_s``, the third (motor 3) abrupt ``delay`` seconds later. Metrics and the lost criterion are
those of :func:`relaxhover.metrics.summarize` with the run's gyro range.
"""

from __future__ import annotations

import importlib
import json
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from relaxhover.errors import InputError
from relaxhover.metrics import LossCriteria

__all__ = [
    "SweepContext",
    "run_chunk",
    "run_point",
    "sensors_supported",
    "controller_factory",
    "passive_controller",
    "lqr_controller",
    "summary_row",
    "ROW_METRICS",
]

#: Per-run numeric metrics of a sweep row (NaN where the summary gives None), in column order.
ROW_METRICS = (
    "max_altitude_loss",
    "final_altitude_offset",
    "max_horizontal_deviation",
    "max_abs_p",
    "max_abs_q",
    "max_abs_r",
    "first_gyro_saturation_time",
    "gyro_saturated_time",
    "steady_spin_rate",
    "wls_not_converged_steps",
)

_BUILDS: OrderedDict = OrderedDict()
_BUILD_CACHE_SIZE = 16


@dataclass(frozen=True, eq=False)
class SweepContext:
    """What every run of a sweep shares (picklable).

    Attributes
    ----------
    vehicle : Vehicle
        Nominal vehicle.
    duration : float
        s.
    first_failure_s : float
        Double-failure time, s.
    double_motors : tuple of int
        1-based motors failing at ``first_failure_s``.
    third_motor : int
        1-based motor failing ``delay`` s later.
    plant_rate : float
        Hz.
    jit : bool
    criteria : LossCriteria
    """

    vehicle: object
    duration: float
    first_failure_s: float
    double_motors: tuple
    third_motor: int
    plant_rate: float = 1200.0
    jit: bool = False
    criteria: LossCriteria = field(default_factory=LossCriteria)


def sensors_supported() -> bool:
    """True when :func:`run_point` feeds modelled sensors to the controller.

    The direct closed loop of :func:`relaxhover.simulate.run_closed_loop` gives the controller the true
    state, so sensor settings other than the gyro range of the metrics are not available on this path.
    """
    return False


def passive_controller(vehicle, *, failed=(), gyro_sign="physical"):
    """The passive INDI + WLS controller of the paper (failure-agnostic: ``failed`` and ``gyro_sign`` unused)."""
    from relaxhover.control import PassiveController

    return PassiveController(vehicle)


def lqr_controller(vehicle, *, failed=(), gyro_sign="physical"):
    """The failure-aware LQR of :mod:`relaxhover.control.lqr` holding the relaxed hover of ``failed``."""
    from relaxhover.control import LqrController

    return LqrController(vehicle=vehicle, failed=tuple(failed), gyro_sign=gyro_sign)


def controller_factory(name: str):
    """The controller factory registered as ``name`` in :data:`analysis.sweep.CONTROLLERS`."""
    from .sweep import CONTROLLERS

    if name not in CONTROLLERS:
        raise InputError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
    target = CONTROLLERS[name]
    if not isinstance(target, str):
        return target
    mod, _, attr = target.partition(":")
    return getattr(importlib.import_module(mod), attr)


def _key(veh) -> str:
    from relaxhover.io import to_jsonable

    d = {k: v for k, v in veh.to_dict().items() if k != "source"}
    return json.dumps(to_jsonable(d), sort_keys=True)


def _build(nominal, plant_vehicle, gyro_sign: str, controller: str, plant_rate: float, failed: tuple):
    from relaxhover.plant import Plant
    from relaxhover.simulate import build_step_function, substeps_for

    key = (_key(nominal), _key(plant_vehicle), gyro_sign, controller, repr(float(plant_rate)), tuple(failed))
    if key in _BUILDS:
        _BUILDS.move_to_end(key)
        return _BUILDS[key]
    plant = Plant(plant_vehicle, gyro_sign=gyro_sign)
    ctrl = controller_factory(controller)(nominal, failed=tuple(sorted(failed)), gyro_sign=gyro_sign)
    step = build_step_function(plant, ctrl, substeps_for(plant_rate, ctrl.Ts))
    _BUILDS[key] = (plant, ctrl, step)
    while len(_BUILDS) > _BUILD_CACHE_SIZE:
        _BUILDS.popitem(last=False)
    return _BUILDS[key]


def run_point(ctx: SweepContext, point) -> dict:
    """Simulate one run point; returns its :func:`relaxhover.metrics.summarize` dictionary."""
    from relaxhover.failures import MotorFailure
    from relaxhover.metrics import summarize
    from relaxhover.simulate import run_closed_loop
    from relaxhover.trim import hover_trim

    from .sweep import perturb_vehicle

    p = point.params
    gamma = [p["damping_x"], p["damping_y"], p["damping_z"]]
    nominal = ctx.vehicle.with_damping(gamma)
    plant_vehicle = perturb_vehicle(nominal, point.factors)
    t1 = float(ctx.first_failure_s)
    fails = [MotorFailure(int(m), t1) for m in ctx.double_motors]
    fails.append(MotorFailure(int(ctx.third_motor), t1 + float(p["delay"])))
    failed = tuple(sorted(f.motor for f in fails))
    plant, ctrl, step = _build(nominal, plant_vehicle, p["gyro_sign"], p["controller"], ctx.plant_rate, failed)
    trim = hover_trim(plant_vehicle)
    res = run_closed_loop(
        plant,
        ctrl,
        duration=ctx.duration,
        failures=fails,
        plant_rate=ctx.plant_rate,
        x0=trim.state,
        u_trim=trim.duty,
        jit=ctx.jit,
        step_function=step,
    )
    return summarize(res, gyro_range_deg_s=float(p["gyro_range"]), criteria=ctx.criteria)


def summary_row(summary: dict) -> dict:
    """The numeric metrics (:data:`ROW_METRICS`, NaN for None), ``lost`` and ``lost_reason`` of a run."""
    rates = summary.get("max_abs_rates") or [None] * 3
    vals = dict(summary)
    vals.update(max_abs_p=rates[0], max_abs_q=rates[1], max_abs_r=rates[2])
    row = {k: (np.nan if vals.get(k) is None else float(vals[k])) for k in ROW_METRICS}
    row["lost"] = bool(summary["lost"])
    row["lost_reason"] = summary["lost_reason"] or ""
    return row


def run_chunk(ctx: SweepContext, points: list) -> list[dict]:
    """Run the points of one chunk in order; returns one :func:`summary_row` per point (same order)."""
    return [summary_row(run_point(ctx, p)) for p in points]
