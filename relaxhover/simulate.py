"""Closed-loop simulation: controller + sensors + plant + rotor failures.

Timing
------
The controller runs at ``Ts = controller.Ts`` (2.5 ms, 400 Hz). At ``t_k = k Ts`` it samples the measured
plant state (the true state through the sensor models of :mod:`relaxhover.sensors`; ideal sensors by
default) and computes the duty command ``u_cmd,k``, held over ``[t_k, t_k+1)`` (zero-order hold, no extra
delay). The plant is integrated with ``m = plant_rate * Ts`` explicit Heun (ode2) steps of
``h = 1/plant_rate`` per controller step (default 1200 Hz, m = 3; 800 Hz, m = 2, reproduces the authors'
code). On plant step ``j`` (start time ``t_j = t_k + j h``) the plant input is ``u_cmd,k * f(t_j)**2`` with
the failure factors ``f`` of :mod:`relaxhover.failures`, held over that plant step.

Evaluation
----------
:func:`run_closed_loop` evaluates the loop step of :mod:`relaxhover.loop` chunk by chunk (a fixed number of
controller steps unrolled with ``mapaccum``, built once per configuration), one CasADi call per chunk,
carrying the controller, plant and sensor states: the cost is linear in the duration. ``jit=True``
compiles the step with gcc (:func:`relaxhover.jit.compile_function`, cached on disk); without a working
compiler it warns and stays in the CasADi virtual machine. :func:`build_step_function` and
:func:`build_run_function` build the sensor-free step and its whole-run unrolling for other uses (e.g.
the Floquet analysis).

Records are taken at the controller rate: sample k holds the plant state at ``t_k``, the command computed
from it, the duty actually applied at ``t_k``, the controller diagnostics of step k and the gyro reading
the controller used.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections import OrderedDict

import casadi as ca
import numpy as np

from .errors import InputError
from .failures import failure_arrays, failure_modes, parse_failure, parse_failure_mode, validate_failures
from .frames import dcm_from_quat_np
from .io import to_jsonable, versions
from .loop import (
    DEFAULT_CHUNK,
    LEGACY_LAYOUT,
    ChunkRunner,
    build_run_function,
    build_step_function,
    get_runner,
    substeps_for,
)
from .metrics import LossCriteria, StreamingSummary, ned_z_components, summarize
from .parameters import resolve_param_scale, scaled_vehicle
from .plant import Plant, gyro_factor
from .scenarios import StickSchedule, get_scenario
from .sensors import SensorConfig, noise_block
from .sim_result import NPZ_KEYS, SimulationResult

__all__ = [
    "SimulationResult",
    "simulate",
    "run_closed_loop",
    "substeps_for",
    "build_step_function",
    "build_run_function",
    "NPZ_KEYS",
]

log = logging.getLogger(__name__)

# In-process cache of passive controllers per configuration in simulate().
_CACHE_SIZE = 8
_BUILDS: OrderedDict = OrderedDict()

#: Controllers :func:`simulate` builds by name: the passive INDI/WLS controller of the paper, and the
#: failure-aware relaxed-hover LQR scheduled over the failure phases.


def _cache_get(cache: OrderedDict, key, make):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = make()
    cache[key] = value
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


# ------------------------------------------------------------------------------------------------ running

# Chunk runners of prebuilt legacy step Functions (strong references keep the ids valid).
_LEGACY: OrderedDict = OrderedDict()


def _positive_int(value, name) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def run_closed_loop(
    plant: Plant,
    controller,
    *,
    duration: float,
    failures=(),
    sticks: StickSchedule | None = None,
    plant_rate: float = 1200.0,
    x0=None,
    xc0=None,
    u_trim=None,
    jit: bool = False,
    cache_dir=None,
    step_function: ca.Function | None = None,
    sensors: SensorConfig | None = None,
    seed: int = 0,
    param_scale=None,
    record_every: int = 1,
    chunk: int = DEFAULT_CHUNK,
    gyro_range_deg_s: float = 2000.0,
    criteria: LossCriteria | None = None,
) -> SimulationResult:
    """Simulate ``plant`` under ``controller`` for ``duration`` seconds, one CasADi call per chunk.

    The loop step (controller, sensors, ``m`` Heun steps) is unrolled over a fixed chunk of controller
    steps once per configuration and called repeatedly with the carried state (:mod:`relaxhover.loop`), so
    the cost is linear in the duration and a new duration costs no new build.

    Parameters
    ----------
    plant : Plant
        The plant (vehicle, damping and gyro sign); ``param_scale`` perturbs it.
    controller : object
        ``Ts``, ``nxc``, ``step``, ``diag_names`` and ``initial_state(x_plant, u_trim)`` (the
        :class:`relaxhover.control.PassiveController` interface).
    duration : float
        s, > 0. Records at ``t_k = k Ts`` for ``k = 0 .. round(duration/Ts)``.
    failures : iterable of MotorFailure (or ``"M@T[:S][:MODE]"`` strings)
        Rotor failures (times in s, slews in 1/s, 1-based motors).
    sticks : StickSchedule, optional
        Pilot stick inputs over time; zero sticks if None.
    plant_rate : float
        Hz, an integer multiple of ``1/Ts``.
    x0 : (nx,) array, optional
        Plant state at t = 0 (:class:`relaxhover.plant.StateLayout`); default the static hover trim of the
        (true) healthy vehicle.
    xc0 : (nxc,) array, optional
        Controller state at t = 0; default ``controller.initial_state(x0, u_trim)``.
    u_trim : (n,) array, optional
        Duty cycles for the controller initialisation; default the hover-trim duty.
    jit : bool
        Compile the loop step with gcc (cached); VM fallback with a warning.
    cache_dir : str or Path, optional
        jit cache folder (default :func:`relaxhover.jit.default_cache_dir`).
    step_function : ca.Function, optional
        A prebuilt :func:`build_step_function` result (must match ``plant_rate``; ideal sensors only).
    sensors : SensorConfig, optional
        Sensor models between plant and controller (:mod:`relaxhover.sensors`); None = ideal sensors.
    seed : int
        Seed of the sensor noise.
    param_scale : mapping, optional
        Relative factors of the plant parameters (:data:`relaxhover.parameters.PARAMETER_FACTORS`); the
        controller is not changed.
    record_every : int
        Keep every ``record_every``-th controller sample in the records (1 = all); the summary metrics
        always use every sample.
    chunk : int
        Controller steps per chunk.
    gyro_range_deg_s : float
        Gyro range of the summary metrics, deg/s.
    criteria : LossCriteria, optional
        Thresholds of the lost criterion of the summary metrics. Both are used for the summary computed
        while running (``meta["summary"]``, only with ``record_every > 1``).

    Returns
    -------
    SimulationResult
        Records at the kept controller samples (plant state, commanded and applied duty, failure factors,
        controller diagnostics, gyro reading) and ``meta`` with the options, vehicle, versions and timing.
    """
    from .trim import hover_trim

    ts = float(controller.Ts)
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        raise InputError(f"duration must be a number of seconds, got {duration!r}") from None
    if not np.isfinite(duration) or duration <= 0:
        raise InputError(f"duration must be a finite number > 0 s, got {duration:g}")
    m = substeps_for(plant_rate, ts)
    every = _positive_int(record_every, "record_every")
    chunk = _positive_int(chunk, "chunk")
    n, lay = plant.n_rotors, plant.layout
    fails = validate_failures(failures, n)
    sens = SensorConfig.ideal() if sensors is None else sensors
    if not isinstance(sens, SensorConfig):
        raise InputError(f"sensors must be a SensorConfig, got {type(sens).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    factors = resolve_param_scale(param_scale or {})
    true_vehicle = scaled_vehicle(plant.vehicle, factors)
    modes = failure_modes(fails, n)
    if step_function is not None and (not sens.is_ideal or factors or any(m != "brake" for m in modes)):
        raise InputError("a prebuilt step_function supports ideal sensors, the nominal plant and braking failures only")
    if x0 is None or u_trim is None:
        trim = hover_trim(true_vehicle)
        x0 = trim.state if x0 is None else x0
        u_trim = trim.duty if u_trim is None else u_trim
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (lay.nx,):
        raise InputError(f"x0 must have {lay.nx} entries, got {x0.shape}")
    xc0 = controller.initial_state(x0, np.asarray(u_trim, float)) if xc0 is None else xc0
    xc0 = np.asarray(xc0, dtype=float).reshape(-1)

    n_rec = int(round(duration / ts)) + 1
    t = np.arange(n_rec) * ts
    sched = sticks if sticks is not None else StickSchedule.zero()
    stick_vals = sched.at(t)
    ftime, fslew = failure_arrays(fails, n)
    names = list(getattr(controller, "diag_names", []))
    nd = int(controller.step.size1_out(2))

    t_build = time.perf_counter()
    if step_function is not None:
        key = (id(step_function), bool(jit), str(cache_dir), chunk)
        if key not in _LEGACY:
            _LEGACY[key] = (step_function, ChunkRunner(step_function, chunk, jit, cache_dir, LEGACY_LAYOUT))
            while len(_LEGACY) > 8:
                _LEGACY.popitem(last=False)
            reused = False
        else:
            _LEGACY.move_to_end(key)
            reused = True
        runner = _LEGACY[key][1]
        info = dict(runner.info, reused_in_process=reused)
        if reused:
            info.update(compile_s=0.0, cached=info["jit"])
        state = [xc0[None], x0[None]]
        per_run = [ftime[None], fslew[None]]
        noise = None
        nn = 0
    else:
        runner, smodel, pplant, info = get_runner(
            plant.vehicle,
            controller,
            m,
            sens.structure(plant_rate),
            records="full",
            jit=jit,
            cache_dir=cache_dir,
            chunk=chunk,
            failure_modes=modes,
        )
        info = dict(info, compile_s=info.pop("compile_s_now"))
        theta = pplant.theta(plant.gyro_sign, None, factors)
        spar = smodel.parameters(sens)
        state = [xc0[None], x0[None], smodel.initial_state(x0, spar)[None]]
        per_run = [ftime[None], fslew[None], theta[None], spar[None]]
        nn = smodel.n_noise
        rng = np.random.default_rng(int(seed))

        def noise(k):
            return [noise_block(rng, k, nn)[None]]

    build_s = time.perf_counter() - t_build

    n_keep = -(-n_rec // every)
    xk = np.empty((n_keep, lay.nx))
    u_cmd = np.empty((n_keep, n))
    u_app = np.empty((n_keep, n))
    fac = np.empty((n_keep, n))
    diag = np.empty((n_keep, nd))
    om_meas = np.empty((n_keep, 3))
    stream = None
    if every > 1:
        stream = StreamingSummary(1, ts, n_rec, gyro_range_deg_s=gyro_range_deg_s, criteria=criteria)

    def on_records(start, outs):
        if step_function is not None:
            parts = [o[0] for o in outs]
            rec_x = parts[0]
            cols = parts
        else:
            r = outs[0][0]
            o = np.cumsum([0, lay.nx, n, n, n, nd, 3])
            cols = [r[:, o[i] : o[i + 1]] for i in range(6)]
            rec_x = cols[0]
        j0 = (-start) % every
        d0 = (start + j0) // every
        for dst, src in zip((xk, u_cmd, u_app, fac, diag, om_meas), cols, strict=False):
            sel = src[j0::every]
            dst[d0 : d0 + len(sel)] = sel
        if step_function is not None:
            om_meas[d0 : d0 + len(rec_x[j0::every])] = rec_x[j0::every, lay.omega_body]
        if stream is not None:
            vz, axis_z = ned_z_components(rec_x[:, lay.quaternion_bg], rec_x[:, lay.velocity_body])
            dcol_c = cols[4][:, names.index("wls_converged")] if "wls_converged" in names else np.ones(len(rec_x))
            stream.update(
                rec_x[None, :, lay.position_ned],
                rec_x[None, :, lay.omega_body],
                vz[None],
                axis_z[None],
                dcol_c[None],
            )

    out = runner.run(state, per_run, [t, stick_vals], noise, on_records=on_records)
    build_s += out["build_s"]
    run_s = out["run_s"]
    cpu_s = out["cpu_s"]

    t_rec = t[::every]

    def dcol(name, default):
        return diag[:, names.index(name)] if name in names else np.full(n_keep, default)

    q = xk[:, lay.quaternion_bg]
    m_bg = dcm_from_quat_np(q)
    v_b = xk[:, lay.velocity_body]
    meta = {
        "kind": "relaxhover.simulate",
        "vehicle": plant.vehicle.to_dict(),
        "versions": versions(),
        "diag_names": names,
        "controller_rate_hz": 1.0 / ts,
        "plant_rate_hz": float(plant_rate),
        "plant_substeps": m,
        "integrator": "heun",
        "failures": [f.to_dict() for f in fails],
        "sticks": sched.to_dict(),
        "gyro_sign": plant.gyro_sign,
        "damping": plant.vehicle.rotational_damping.tolist(),
        "sensors": sens.to_dict(),
        "seed": int(seed),
        "param_scale": factors,
        "record_every": every,
        "x0": x0.tolist(),
        "timing": {"build_s": build_s, "run_s": run_s, "cpu_s": cpu_s, "steps_run": n_rec, "chunk": chunk, **info},
    }
    if stream is not None:
        meta["summary"] = stream.result()[0]
    res = SimulationResult(
        t=t_rec,
        position_ned=xk[:, lay.position_ned],
        velocity_ned=np.einsum("nji,nj->ni", m_bg, v_b),
        velocity_body=v_b,
        omega_body=xk[:, lay.omega_body],
        quaternion_bg=q,
        motor_speed=xk[:, lay.rotor_speed],
        duty_command=u_cmd,
        duty_applied=u_app,
        failure_factor=fac,
        thrust_axis_ned=-m_bg[:, 2, :],
        delta_w_z=dcol("delta_w_z", np.nan),
        wls_iterations=dcol("wls_iterations", np.nan),
        wls_converged=dcol("wls_converged", 1.0),
        controller_diag=diag,
        omega_measured=om_meas,
        meta=meta,
    )
    bad = np.flatnonzero(res.wls_converged < 0.5)
    if bad.size:
        log.warning(
            "WLS allocation did not converge in %d of %d (recorded) controller steps (first at t = %s s)",
            bad.size,
            n_keep,
            ", ".join(f"{t_rec[i]:.4f}" for i in bad[:5]),
        )
    return res


def simulate(
    vehicle="minnie",
    scenario="hover",
    failures=None,
    duration=None,
    damping=None,
    gyro_sign: str = "physical",
    plant_rate: float = 1200.0,
    jit: bool = False,
    sticks: StickSchedule | None = None,
    controller_params=None,
    x0=None,
    gyro_range_deg_s: float = 2000.0,
    loss_criteria: LossCriteria | None = None,
    cache_dir=None,
    sensors: SensorConfig | None = None,
    seed: int = 0,
    param_scale=None,
    controller="passive",
    record_every: int = 1,
    failure_mode: str | None = None,
) -> SimulationResult:
    """Closed-loop run of a controller (default the passive INDI/WLS controller) on the plant.

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        Bundled name or vehicle file (default ``minnie``).
    scenario : str or Scenario
        ``hover``, ``double``, ``fig7``, ``triple-simultaneous`` or ``square``
        (:mod:`relaxhover.scenarios`): default failures, damping, duration and sticks.
    failures : iterable, optional
        Replaces the scenario's failures (``[]`` = none); MotorFailure, ``"M@T[:SLEW][:MODE]"`` or tuples.
    duration : float, optional
        s; default the scenario's.
    damping : float or 3 floats, optional
        Gamma, N m s/rad; default the scenario's, else the vehicle file's.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (see :mod:`relaxhover.plant`).
    plant_rate : float
        Heun rate, Hz (default 1200; 800 reproduces the authors' code).
    jit : bool
        gcc-compile the loop step (cached; VM fallback with a warning).
    sticks : StickSchedule, optional
        Replaces the scenario's stick schedule.
    controller_params : ControllerParams, optional
        For the passive controller.
    x0 : (13+n,) array, optional
        Initial plant state (default: healthy hover trim at the origin).
    gyro_range_deg_s : float
        Gyro range for ``first_gyro_saturation_time`` when the gyro does not clip (default 2000 deg/s);
        with a clipping gyro its range is used.
    loss_criteria : LossCriteria, optional
        Thresholds of the lost criterion of the summary (default :class:`relaxhover.metrics.LossCriteria`).
    cache_dir : str or Path, optional
        jit cache folder (default :func:`relaxhover.jit.default_cache_dir`).
    sensors : SensorConfig, optional
        Sensors between plant and controller; None = ideal (the controller sees the true state).
    seed : int
        Seed of the sensor noise.
    param_scale : mapping, optional
        Relative factors of the true plant parameters (names of :data:`relaxhover.batch.PARAM_ALIASES` or
        :data:`relaxhover.parameters.PARAMETER_FACTORS`); the controller keeps the nominal vehicle.
    controller : {"passive", "lqr"} or controller object
        ``"passive"``: the INDI/WLS controller of the paper (it does not know the failures); ``"lqr"``: the
        failure-aware relaxed-hover LQR (:class:`relaxhover.control.ScheduledLqrController`, one design per
        failure phase, switching at the failure times; sticks are ignored, it holds its start position);
        or any object with ``Ts``, ``nxc``, ``step``, ``diag_names`` and ``initial_state``.
    record_every : int
        Record every n-th controller sample (the summary always uses all samples).
    failure_mode : {"brake", "coast", "prop-loss"}, optional
        Mode of the scenario's failures and of failure strings that name none (docs/model.md §M11); None =
        ``brake``. MotorFailure objects keep their own mode.

    Returns
    -------
    SimulationResult
        With ``meta`` holding all options, the vehicle, versions and the summary metrics.
    """
    from .controllers import build_controller, controller_kind
    from .vehicle import load_vehicle

    sc = get_scenario(scenario)
    veh = load_vehicle(vehicle)
    gamma = damping if damping is not None else sc.damping
    if gamma is not None:
        veh = veh.with_damping(gamma)
    fails = sc.failures if failures is None else tuple(failures)
    if failure_mode is not None:
        mode = parse_failure_mode(failure_mode)
        if failures is None:
            fails = [dataclasses.replace(f, mode=mode) for f in fails]
        else:
            fails = [parse_failure(f, mode) if isinstance(f, str) else f for f in fails]
    fails = validate_failures(fails, veh.n_rotors)
    dur = sc.duration if duration is None else duration
    sched = sticks if sticks is not None else sc.sticks
    rate = float(plant_rate) if isinstance(plant_rate, int | float) else plant_rate
    gyro_factor(gyro_sign)
    if sensors is not None and not isinstance(sensors, SensorConfig):
        raise InputError(f"sensors must be a SensorConfig, got {type(sensors).__name__}")
    metric_range = gyro_range_deg_s
    if sensors is not None and sensors.gyro_range_deg_s is not None:
        metric_range = sensors.gyro_range_deg_s

    if isinstance(controller, str):
        kind = controller_kind(controller)  # unknown names and misplaced params: build_controller says why
        vkey = json.dumps(to_jsonable(veh.to_dict()), sort_keys=True)
        design = (gyro_sign, repr(fails)) if kind.failure_aware else ()
        ckey = (controller, vkey, repr(controller_params), *design)
        ctrl = _cache_get(
            _BUILDS,
            ckey,
            lambda: build_controller(controller, veh, failures=fails, gyro_sign=gyro_sign, params=controller_params),
        )
    else:
        ctrl = controller
    plant = Plant(veh, gyro_sign=gyro_sign)
    res = run_closed_loop(
        plant,
        ctrl,
        duration=dur,
        failures=fails,
        sticks=sched,
        plant_rate=rate,
        x0=x0,
        jit=jit,
        cache_dir=cache_dir,
        sensors=sensors,
        seed=seed,
        param_scale=param_scale,
        record_every=record_every,
        gyro_range_deg_s=metric_range,
        criteria=loss_criteria,
    )
    params = getattr(ctrl, "params", controller_params)
    meta = dict(res.meta)
    meta.update(
        {
            "scenario": sc.name,
            "scenario_definition": sc.to_dict(),
            "options": {
                "scenario": sc.name,
                "failures": [str(f) for f in fails],
                "failure_modes": sorted({f.mode for f in fails}),
                "duration": float(dur),
                "damping": None if gamma is None else np.atleast_1d(gamma).tolist(),
                "gyro_sign": gyro_sign,
                "plant_rate": float(plant_rate),
                "jit": bool(jit),
                "gyro_range_deg_s": float(metric_range),
                "sensors": None if sensors is None else sensors.to_dict(),
                "seed": int(seed),
                "param_scale": res.meta["param_scale"],
                "controller": controller if isinstance(controller, str) else type(controller).__name__,
                "record_every": int(record_every),
            },
            "controller_params": _params_dict(params),
        }
    )
    res = dataclasses.replace(res, meta=meta)
    if int(record_every) == 1:
        meta["summary"] = summarize(res, gyro_range_deg_s=metric_range, criteria=loss_criteria)
    return res


def _params_dict(params):
    if params is None:
        return None
    if dataclasses.is_dataclass(params):
        items = dataclasses.asdict(params).items()
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in items}
    return str(params)
