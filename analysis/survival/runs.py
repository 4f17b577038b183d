"""Running the closed-loop runs of a sweep: one chunk of run points -> one summary row per run.

:func:`run_chunk` is the task an executor runs (in this process, a worker process or on a Dask worker). Its
arguments are plain picklable data (a :class:`SweepContext` and a list of :class:`~analysis.survival.plan.RunPoint`),
never CasADi objects. It turns the points into :class:`relaxhover.batch.RunSpec` entries and runs them in one
:func:`relaxhover.batch.run_batch` call (one mapped CasADi call per group of runs sharing a structure). A run's
numbers do not depend on which other runs share its chunk, nor on the thread count (the batch contract), so
the sweep may split its runs into chunks freely.

A run: the true plant is the nominal vehicle with the run's damping Gamma, gyro sign and the relative
parameter factors of its Monte-Carlo sample; the controller keeps the nominal model and sees the plant state
through the run's sensors (:class:`relaxhover.sensors.SensorConfig`). Every run starts in the healthy static
hover trim of its true plant. The double failure (motors 2 and 4) is abrupt at ``first_failure_s``, the third
(motor 3) abrupt ``delay`` seconds later. Metrics and the lost criterion are those of
:func:`relaxhover.metrics.summarize`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from analysis.survival.controllers import controller_factory
from analysis.survival.plan import sensor_config
from relaxhover.metrics import LossCriteria

__all__ = [
    "SweepContext",
    "run_chunk",
    "run_specs",
    "param_scale",
    "ROW_METRICS",
]

#: Per-run numeric metrics of a sweep row (NaN where a metric is undefined), in column order.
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

#: Uncertain parameter of the sweep -> parameter factors of :data:`relaxhover.parameters.PARAMETER_FACTORS`.
_PARAM_NAMES = {
    "mass": ("mass",),
    "inertia": ("inertia_x", "inertia_y", "inertia_z"),
    "k": ("thrust_coefficient",),
    "d": ("drag_coefficient",),
    "rotor_inertia": ("rotor_inertia",),
    "torque_constant": ("torque_constant",),
    "resistance": ("resistance",),
    "battery_voltage": ("battery_voltage",),
}

_CONTROLLERS: dict = {}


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
    threads : int or None
        Threads of a batch call (None: every CPU of the process; 1 inside a pool of worker processes).
    """

    vehicle: object
    duration: float
    first_failure_s: float
    double_motors: tuple
    third_motor: int
    plant_rate: float = 1200.0
    jit: bool = False
    criteria: LossCriteria = field(default_factory=LossCriteria)
    threads: int | None = None


def _controller(ctx: SweepContext, name: str, gamma: tuple, gyro_sign: str, failures: tuple):
    """One controller object per configuration and process (the batch groups runs by controller identity)."""
    key = (name, gamma, gyro_sign, repr(failures) if name != "passive" else None, id(ctx.vehicle))
    if key not in _CONTROLLERS:
        if len(_CONTROLLERS) > 32:
            _CONTROLLERS.clear()
        _CONTROLLERS[key] = controller_factory(name)(
            ctx.vehicle.with_damping(gamma), failures=failures, gyro_sign=gyro_sign
        )
    return _CONTROLLERS[key]


def param_scale(factors: dict) -> dict:
    """Relative plant factors of a sample (sweep parameter names) -> ``RunSpec.param_scale`` mapping."""
    out = {}
    for key, values in factors.items():
        names = _PARAM_NAMES[key]
        vals = np.asarray(values, dtype=float).reshape(-1)
        if vals.size != len(names):
            raise ValueError(f"parameter {key}: expected {len(names)} factors, got {vals.size}")
        out.update({n: float(v) for n, v in zip(names, vals, strict=True) if v != 1.0})
    return out


def run_specs(ctx: SweepContext, points) -> list:
    """Return the :class:`relaxhover.batch.RunSpec` of every point.

    Parameters
    ----------
    ctx : SweepContext
        What the runs share (nominal vehicle, failure times and motors).
    points : iterable of analysis.survival.plan.RunPoint
        The runs: settings, plant factors and sensor-noise seed of each.

    Returns
    -------
    list of relaxhover.batch.RunSpec
        One per point, in order: its failures (abrupt, in the run's failure mode), damping Gamma (N m s/rad,
        FRD axes), gyro sign, sensors, seed, plant factors and controller.
    """
    from relaxhover.batch import RunSpec
    from relaxhover.failures import MotorFailure

    t1 = float(ctx.first_failure_s)
    specs = []
    for pt in points:
        p = pt.params
        gamma = (float(p["damping_x"]), float(p["damping_y"]), float(p["damping_z"]))
        mode = p.get("failure_mode", "brake")
        fails = tuple(MotorFailure(int(m), t1, mode=mode) for m in ctx.double_motors) + (
            MotorFailure(int(ctx.third_motor), t1 + float(p["delay"]), mode=mode),
        )
        specs.append(
            RunSpec(
                failures=fails,
                damping=gamma,
                gyro_sign=p["gyro_sign"],
                sensors=sensor_config(p),
                seed=int(pt.seed),
                param_scale=param_scale(pt.factors),
                controller=_controller(ctx, p["controller"], gamma, p["gyro_sign"], fails),
            )
        )
    return specs


def run_chunk(ctx: SweepContext, points: list) -> list[dict]:
    """Run the points of one chunk in one batch; returns one row (metrics, ``lost``, ``lost_reason``) per point.

    Parameters
    ----------
    ctx : SweepContext
        What the runs share (picklable).
    points : list of analysis.survival.plan.RunPoint
        The runs of the chunk.

    Returns
    -------
    list of dict
        Per point, in order: the :data:`ROW_METRICS` (m, rad/s, s; NaN where undefined) as floats, ``lost``
        (bool) and ``lost_reason`` (str, empty if not lost).
    """
    from relaxhover.batch import run_batch

    res = run_batch(
        ctx.vehicle,
        run_specs(ctx, points),
        duration=ctx.duration,
        plant_rate=ctx.plant_rate,
        jit=ctx.jit,
        threads=ctx.threads,
        criteria=ctx.criteria,
    )
    rows = []
    for i in range(len(points)):
        row = {
            "max_altitude_loss": float(res.max_altitude_loss[i]),
            "final_altitude_offset": float(res.final_altitude_offset[i]),
            "max_horizontal_deviation": float(res.max_horizontal_deviation[i]),
            "max_abs_p": float(res.max_abs_rates[i, 0]),
            "max_abs_q": float(res.max_abs_rates[i, 1]),
            "max_abs_r": float(res.max_abs_rates[i, 2]),
            "first_gyro_saturation_time": float(res.first_gyro_saturation_time[i]),
            "gyro_saturated_time": float(res.gyro_saturated_time[i]),
            "steady_spin_rate": float(res.steady_spin_rate[i]),
            "wls_not_converged_steps": float(res.wls_not_converged_steps[i]),
            "lost": bool(res.lost[i]),
            "lost_reason": str(res.lost_reason[i]),
        }
        rows.append(row)
    return rows
