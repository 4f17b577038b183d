"""Many closed-loop runs in one mapped CasADi call per chunk: the scenario batch behind sweeps.

A run is a :class:`RunSpec` (failures, damping, gyro sign, sensors, noise seed, relative uncertainty of the
TRUE plant, controller). :func:`run_batch` groups the runs by structure (sensor structure, controller and the
failure modes of the motors; the gyro sign, damping, failure times and plant factors are numeric inputs)
and evaluates every group chunk by chunk with one ``Function.map`` call over its runs
(:class:`relaxhover.loop.ChunkRunner`). No full time history is stored: the summary metrics of
:func:`relaxhover.metrics.summarize` are accumulated from each chunk's records
(:class:`relaxhover.metrics.StreamingSummary`).

Every run is evaluated by the same compiled code whatever the batch size and thread count, so its
numbers do not depend on the batch it is in (run i of 1000 equals run i alone, bit for bit), nor on the
process (noise from ``numpy.random.default_rng(seed)``).

The true plant of a run starts in the static hover trim of the *true* (scaled) vehicle, with the
controller initialised at that trim; the controller itself always uses the nominal vehicle.
"""

from __future__ import annotations

import json
import os
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .failures import failure_arrays, failure_modes, parse_failure, validate_failures
from .io import load_npz, save_npz, to_jsonable, versions
from .loop import DEFAULT_CHUNK, get_runner, substeps_for
from .metrics import METRIC_STATE, SUMMARY_KEYS, LossCriteria, metric_state0, summary_from_metric_state
from .parameters import PARAM_ALIASES, resolve_param_scale, scaled_vehicle
from .plant import GYRO_SIGNS, StateLayout
from .scenarios import StickSchedule
from .sensors import SensorConfig, noise_block

__all__ = [
    "PARAM_ALIASES",
    "passive_controller",
    "RunSpec",
    "BatchResult",
    "run_batch",
    "resolve_param_scale",
    "BATCH_KEYS",
]

#: Per-run arrays of a :class:`BatchResult` (aligned with the specs): the summary metrics of
#: :func:`relaxhover.metrics.summarize`.
BATCH_KEYS = SUMMARY_KEYS


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of a batch.

    Attributes
    ----------
    failures : tuple of MotorFailure (``"M@T[:SLEW]"`` strings accepted)
    damping : tuple of 3 floats or None
        Gamma, N m s/rad (one number is used for all axes); None = the vehicle file's.
    gyro_sign : {"physical", "paper"}
    sensors : SensorConfig
        Default: ideal sensors (the controller sees the true state).
    seed : int
        Seed of the sensor noise (``numpy.random.default_rng(seed)``).
    param_scale : tuple of (name, factor)
        Relative factors of the true plant (a mapping is accepted; names of
        :data:`relaxhover.parameters.PARAMETER_FACTORS` or :data:`PARAM_ALIASES`); the controller keeps the
        nominal vehicle.
    controller : str or controller object
        ``"passive"`` (:class:`relaxhover.control.PassiveController` of the nominal vehicle) or an object
        with ``Ts``, ``nxc``, ``step``, ``diag_names`` and ``initial_state``.
    """

    failures: tuple = ()
    damping: tuple | None = None
    gyro_sign: str = "physical"
    sensors: SensorConfig = field(default_factory=SensorConfig.ideal)
    seed: int = 0
    param_scale: tuple = ()
    controller: object = "passive"

    def __post_init__(self):
        """Parse and validate the fields (InputError on bad input)."""
        fails = tuple(parse_failure(f) if isinstance(f, str) else f for f in self.failures)
        object.__setattr__(self, "failures", fails)
        if self.damping is not None:
            g = np.atleast_1d(np.asarray(self.damping, dtype=float))
            g = np.repeat(g, 3) if g.shape == (1,) else g
            if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g < 0):
                raise InputError(f"damping must be one or three non-negative numbers, got {self.damping!r}")
            object.__setattr__(self, "damping", tuple(float(v) for v in g))
        if self.gyro_sign not in GYRO_SIGNS:
            raise InputError(f"gyro sign must be one of {', '.join(GYRO_SIGNS)}, got {self.gyro_sign!r}")
        if not isinstance(self.sensors, SensorConfig):
            raise InputError(f"sensors must be a SensorConfig, got {type(self.sensors).__name__}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "param_scale", tuple(sorted(resolve_param_scale(self.param_scale).items())))
        if isinstance(self.controller, str) and self.controller != "passive":
            raise InputError(f"controller must be 'passive' or a controller object, got {self.controller!r}")

    def to_dict(self) -> dict:
        """Plain-Python representation (for meta.json)."""
        return {
            "failures": [str(f) for f in self.failures],
            "damping": None if self.damping is None else list(self.damping),
            "gyro_sign": self.gyro_sign,
            "sensors": self.sensors.to_dict(),
            "seed": self.seed,
            "param_scale": dict(self.param_scale),
            "controller": self.controller if isinstance(self.controller, str) else type(self.controller).__name__,
        }


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Summary metrics of a batch, one entry per :class:`RunSpec` (same order).

    Attributes
    ----------
    max_altitude_loss, final_altitude_offset, max_horizontal_deviation : (R,) m (NaN if no finite sample)
    max_abs_rates : (R, 3) rad/s, [p, q, r] of the true body rates
    first_gyro_saturation_time : (R,) s, NaN if the true rate never exceeds the gyro range
    gyro_saturated_time : (R,) s
    gyro_range_deg_s : (R,) deg/s (the sensor range, 2000 for an unclipped gyro)
    steady_spin_rate : (R,) rad/s, mean ||Omega|| over the last second
    lost : (R,) bool; lost_reason : (R,) str ("" if not lost)
    wls_not_converged_steps : (R,) int
    meta : dict
        ``specs`` (dicts), ``duration``, ``plant_rate_hz``, ``vehicle``, ``criteria``, ``timing``, versions.
    """

    max_altitude_loss: np.ndarray
    final_altitude_offset: np.ndarray
    max_horizontal_deviation: np.ndarray
    max_abs_rates: np.ndarray
    first_gyro_saturation_time: np.ndarray
    gyro_saturated_time: np.ndarray
    gyro_range_deg_s: np.ndarray
    steady_spin_rate: np.ndarray
    lost: np.ndarray
    lost_reason: np.ndarray
    wls_not_converged_steps: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        """Return the number of runs."""
        return int(self.lost.shape[0])

    def summary(self, i: int) -> dict:
        """Run ``i`` as a :func:`relaxhover.metrics.summarize` dict (None for NaN)."""

        def num(v):
            v = float(v)
            return None if np.isnan(v) else v

        return {
            "max_altitude_loss": num(self.max_altitude_loss[i]),
            "final_altitude_offset": num(self.final_altitude_offset[i]),
            "max_horizontal_deviation": num(self.max_horizontal_deviation[i]),
            "max_abs_rates": [num(v) for v in self.max_abs_rates[i]],
            "first_gyro_saturation_time": num(self.first_gyro_saturation_time[i]),
            "gyro_saturated_time": num(self.gyro_saturated_time[i]),
            "gyro_range_deg_s": float(self.gyro_range_deg_s[i]),
            "steady_spin_rate": num(self.steady_spin_rate[i]),
            "lost": bool(self.lost[i]),
            "lost_reason": str(self.lost_reason[i]) or None,
            "wls_not_converged_steps": int(self.wls_not_converged_steps[i]),
        }

    @classmethod
    def from_summaries(cls, summaries, meta=None) -> BatchResult:
        """Collect per-run summary dicts into arrays.

        Parameters
        ----------
        summaries : sequence of dict
            Per-run dicts with the keys of :func:`relaxhover.metrics.summarize` (None values become NaN).
        meta : dict, optional
            Metadata of the batch (copied).

        Returns
        -------
        BatchResult
            One entry per summary, in order.
        """

        def col(key, width=None):
            vals = [s[key] for s in summaries]
            if width:
                return np.array([[np.nan if v is None else v for v in row] for row in vals], dtype=float).reshape(
                    -1, width
                )
            return np.array([np.nan if v is None else v for v in vals], dtype=float)

        return cls(
            max_altitude_loss=col("max_altitude_loss"),
            final_altitude_offset=col("final_altitude_offset"),
            max_horizontal_deviation=col("max_horizontal_deviation"),
            max_abs_rates=col("max_abs_rates", 3),
            first_gyro_saturation_time=col("first_gyro_saturation_time"),
            gyro_saturated_time=col("gyro_saturated_time"),
            gyro_range_deg_s=col("gyro_range_deg_s"),
            steady_spin_rate=col("steady_spin_rate"),
            lost=np.array([bool(s["lost"]) for s in summaries], dtype=bool),
            lost_reason=np.array([s["lost_reason"] or "" for s in summaries], dtype=str),
            wls_not_converged_steps=np.array([s["wls_not_converged_steps"] for s in summaries], dtype=np.int64),
            meta=dict(meta or {}),
        )

    def to_npz(self, path) -> Path:
        """Write ``path`` (.npz, keys :data:`BATCH_KEYS`) and ``path.meta.json`` atomically."""
        arrays = {k: getattr(self, k) for k in BATCH_KEYS}
        arrays["lost_reason"] = arrays["lost_reason"].astype(str)
        return save_npz(path, arrays, self.meta)

    @classmethod
    def from_npz(cls, path) -> BatchResult:
        """Read a file written by :meth:`to_npz`."""
        arrays, meta = load_npz(path)
        missing = [k for k in BATCH_KEYS if k not in arrays]
        if missing:
            raise InputError(f"{path}: not a relaxhover batch result (missing {', '.join(missing)})")
        return cls(**{k: arrays[k] for k in BATCH_KEYS}, meta=meta)


_PASSIVE: OrderedDict = OrderedDict()
_TRIMS: OrderedDict = OrderedDict()


def passive_controller(vehicle, params=None):
    """Return the passive controller of ``vehicle``, cached in-process per vehicle and parameters.

    The controller does not use the damping, so runs with any damping share it.

    Parameters
    ----------
    vehicle : Vehicle
        Nominal vehicle of the controller.
    params : ControllerParams, optional
        Controller parameters (default: those of :class:`relaxhover.control.PassiveController`).

    Returns
    -------
    relaxhover.control.PassiveController
        The (shared) controller.
    """
    from .control import PassiveController

    vdict = vehicle.to_dict()
    vdict.pop("rotational_damping", None)
    key = (json.dumps(to_jsonable(vdict), sort_keys=True), repr(params))
    if key not in _PASSIVE:
        _PASSIVE[key] = PassiveController(vehicle, params=params)
        while len(_PASSIVE) > 4:
            _PASSIVE.popitem(last=False)
    return _PASSIVE[key]


def _true_trim(vehicle, param_scale):
    """Hover trim of the true (scaled) vehicle, cached per vehicle and factors."""
    from .trim import hover_trim

    key = (id(vehicle), param_scale)
    if key not in _TRIMS:
        _TRIMS[key] = (vehicle, hover_trim(scaled_vehicle(vehicle, dict(param_scale))))
        while len(_TRIMS) > 4096:
            _TRIMS.popitem(last=False)
    return _TRIMS[key][1]


def _threads(threads) -> int:
    if threads is None:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:
            return max(1, os.cpu_count() or 1)
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InputError(f"threads must be a positive integer, got {threads!r}")
    return threads


def _duration(duration) -> float:
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise InputError(f"duration must be a number of seconds, got {duration!r}") from None
    if not np.isfinite(d) or d <= 0:
        raise InputError(f"duration must be a finite number > 0 s, got {duration!r}")
    return d


def run_batch(
    vehicle,
    specs,
    *,
    duration,
    plant_rate: float = 1200.0,
    jit: bool = False,
    threads: int | None = None,
    criteria: LossCriteria | None = None,
    progress=None,
    sticks: StickSchedule | None = None,
    controller_params=None,
    chunk: int = DEFAULT_CHUNK,
    cache_dir=None,
) -> BatchResult:
    """Run every :class:`RunSpec` for ``duration`` s and return their summary metrics.

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        Nominal vehicle (bundled name, file or object).
    specs : sequence of RunSpec
        The runs (failure motors checked against the vehicle).
    duration : float
        s, > 0; records at ``t_k = k Ts``, ``k = 0 .. round(duration/Ts)``, as in
        :func:`relaxhover.simulate.run_closed_loop`.
    plant_rate : float
        Heun rate, Hz (an integer multiple of the controller rate).
    jit : bool
        gcc-compile the loop step (cached on disk; VM fallback with a warning).
    threads : int, optional
        Threads of the mapped call (default: the CPUs available to the process).
    criteria : LossCriteria, optional
        Thresholds of the lost criterion (default :class:`LossCriteria`).
    progress : callable ``(runs_done_steps, total_steps)``, optional
        Called after every chunk with controller steps done and total (over all runs).
    sticks : StickSchedule, optional
        Stick inputs shared by all runs (default zero sticks).
    controller_params : ControllerParams, optional
        For ``controller="passive"``.
    chunk : int
        Controller steps per chunk (default 400).
    cache_dir : str or Path, optional
        jit cache folder (default :func:`relaxhover.jit.default_cache_dir`).

    Returns
    -------
    BatchResult
        Summary metrics per run (order of ``specs``); ``meta`` records the specs, vehicle, versions and
        the wall and CPU times of the build, compilation and run.
    """
    from .vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    specs = list(specs)
    if not specs:
        raise InputError("run_batch: no runs given")
    for s in specs:
        if not isinstance(s, RunSpec):
            raise InputError(f"run_batch: expected RunSpec entries, got {type(s).__name__}")
        validate_failures(s.failures, veh.n_rotors)
    dur = _duration(duration)
    n_threads = _threads(threads)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise InputError(f"chunk must be a positive integer, got {chunk!r}")
    passive = None
    groups: dict = {}
    for i, s in enumerate(specs):
        if isinstance(s.controller, str):
            if passive is None:
                passive = passive_controller(veh, controller_params)
            ctrl = passive
        else:
            ctrl = s.controller
        ts = float(ctrl.Ts)
        m = substeps_for(plant_rate, ts)
        key = (id(ctrl), s.sensors.structure(plant_rate), m, failure_modes(s.failures, veh.n_rotors))
        groups.setdefault(key, (ctrl, m, []))[2].append(i)

    sched = sticks if sticks is not None else StickSchedule.zero()
    lay = StateLayout(veh.n_rotors)
    summaries: list = [None] * len(specs)
    timing = {"build_s": 0.0, "compile_s": 0.0, "run_s": 0.0, "cpu_s": 0.0, "groups": len(groups)}
    total_steps = 0
    plan = []
    for key, (ctrl, m, idx) in groups.items():
        ts = float(ctrl.Ts)
        n_rec = int(round(dur / ts)) + 1
        total_steps += n_rec * len(idx)
        plan.append((key, ctrl, m, idx, ts, n_rec))
    done = 0
    crit = criteria or LossCriteria()
    for key, ctrl, m, idx, ts, n_rec in plan:
        t0 = time.perf_counter()
        runner, sensors, pplant, info = get_runner(
            veh, ctrl, m, key[1], records="metrics", jit=jit, cache_dir=cache_dir, chunk=chunk, failure_modes=key[3]
        )
        timing["build_s"] += time.perf_counter() - t0 - info["compile_s_now"]
        timing["compile_s"] += info["compile_s_now"]
        timing["jit"] = bool(info["jit"])
        r = len(idx)
        ranges = [specs[i].sensors.gyro_range_deg_s or 2000.0 for i in idx]
        xc0 = np.empty((r, ctrl.nxc))
        x0 = np.empty((r, lay.nx))
        xs0 = np.empty((r, sensors.nxs))
        xm0 = np.empty((r, len(METRIC_STATE)))
        ftime = np.empty((r, veh.n_rotors))
        fslew = np.empty((r, veh.n_rotors))
        theta = np.empty((r, pplant.n_theta))
        spar = np.empty((r, sensors.n_par))
        rngs = []
        for j, i in enumerate(idx):
            s = specs[i]
            factors = dict(s.param_scale)
            trim = _true_trim(veh, s.param_scale)
            x0[j] = trim.state
            xc0[j] = ctrl.initial_state(trim.state, trim.duty)
            xm0[j] = metric_state0(trim.state[lay.position_ned], n_rec, ts, ranges[j], crit)
            ftime[j], fslew[j] = failure_arrays(s.failures, veh.n_rotors)
            theta[j] = pplant.theta(s.gyro_sign, s.damping, factors)
            spar[j] = sensors.parameters(s.sensors)
            xs0[j] = sensors.initial_state(trim.state, spar[j])
            rngs.append(np.random.default_rng(s.seed))
        nn = sensors.n_noise
        zeros = {}

        def noise_source(k, rngs=rngs, nn=nn, zeros=zeros):
            if nn == 0:
                if k not in zeros:
                    zeros[k] = np.zeros((len(rngs), k, 1))
                return [zeros[k]]
            return [np.stack([noise_block(g, k, nn) for g in rngs])]

        def on_chunk(start, outs, r=r, n_rec=n_rec, k_chunk=runner.chunk):
            nonlocal done
            done += r * min(k_chunk, n_rec - start)
            if progress is not None:
                progress(done, total_steps)

        t_grid = np.arange(n_rec) * ts
        out = runner.run(
            [xc0, x0, xs0, xm0],
            [ftime, fslew, theta, spar],
            [t_grid, sched.at(t_grid)],
            noise_source,
            on_records=on_chunk,
            threads=min(n_threads, r),
        )
        timing["run_s"] += out["run_s"]
        timing["cpu_s"] += out["cpu_s"]
        timing["build_s"] += out["build_s"]
        xm = out["state"][3]
        for j, i in enumerate(idx):
            summaries[i] = summary_from_metric_state(xm[j], n_rec, ts, ranges[j], crit)
    timing["runs"] = len(specs)
    timing["threads"] = n_threads
    meta = {
        "kind": "relaxhover.batch",
        "vehicle": veh.to_dict(),
        "versions": versions(),
        "duration": dur,
        "plant_rate_hz": float(plant_rate),
        "jit": bool(jit),
        "specs": [s.to_dict() for s in specs],
        "sticks": sched.to_dict(),
        "criteria": (criteria or LossCriteria()).__dict__,
        "timing": timing,
    }
    return BatchResult.from_summaries(summaries, meta=json.loads(json.dumps(to_jsonable(meta))))
