"""Closed-loop simulation: passive INDI/WLS controller + plant + rotor failures (issue 3, spec 1.10, 2).

Timing (spec 1.10, decision 5)
------------------------------
The controller runs at ``Ts = controller.Ts`` (2.5 ms, 400 Hz). At ``t_k = k Ts`` it samples the true plant
state (noise free) and computes the duty command ``u_cmd,k``, which is held over ``[t_k, t_k+1)`` (zero-order
hold, no extra delay). The plant is integrated with ``m = plant_rate * Ts`` explicit Heun (ode2) steps of
``h = 1/plant_rate`` per controller step (default 1200 Hz, m = 3; 800 Hz, m = 2, reproduces the authors'
code). On plant step ``j`` (start time ``t_j = t_k + j h``) the plant input is ``u_cmd,k * f(t_j)**2`` with
the failure factors ``f`` of :mod:`relaxhover.failures`, held over that plant step.

One CasADi call per run
-----------------------
:func:`build_step_function` builds one SX Function per controller step (controller step, failure factors,
``m`` Heun steps); :func:`build_run_function` unrolls it with ``mapaccum`` over all controller steps, with
time, stick inputs and failure parameters as mapped inputs, so a whole run is a single call. ``jit=True``
compiles the step Function with gcc (:func:`compile_function`; the shared object is cached under
``~/.cache/relaxhover/jit`` by a hash of the serialized Function, flags, CasADi version and CPU) and maps the
compiled function; without a working compiler it warns and stays in the CasADi virtual machine. The run is
evaluated through CasADi's zero-copy ``Function.buffer`` on NumPy arrays.

Records are taken at the controller rate: sample k holds the plant state at ``t_k``, the command computed
from it, the duty actually applied at ``t_k`` and the controller diagnostics of step k.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import InputError
from .failures import failure_arrays, failure_factor_expr, validate_failures
from .frames import dcm_from_quat_np
from .io import load_npz, save_npz, to_jsonable, versions
from .jit import JIT_FLAGS, compile_function, default_cache_dir
from .metrics import LossCriteria, summarize
from .plant import Plant, gyro_factor
from .scenarios import StickSchedule, get_scenario

__all__ = [
    "SimulationResult",
    "simulate",
    "run_closed_loop",
    "substeps_for",
    "build_step_function",
    "build_run_function",
    "compile_function",
    "default_cache_dir",
    "JIT_FLAGS",
    "NPZ_KEYS",
]

log = logging.getLogger(__name__)

# In-process caches (strong references keep the ids valid): compiled externals per step Function, unrolled
# run Functions per (step, steps), and controller/step builds per configuration in simulate().
_CACHE_SIZE = 8
_COMPILED: OrderedDict = OrderedDict()
_RUNS: OrderedDict = OrderedDict()
_BUILDS: OrderedDict = OrderedDict()


def _cache_get(cache: OrderedDict, key, make):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = make()
    cache[key] = value
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value

NPZ_KEYS = (
    "t",
    "position_ned",
    "velocity_ned",
    "velocity_body",
    "omega_body",
    "quaternion_bg",
    "motor_speed",
    "duty_command",
    "duty_applied",
    "failure_factor",
    "thrust_axis_ned",
    "delta_w_z",
    "wls_iterations",
    "wls_converged",
    "controller_diag",
)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of a closed-loop run, sampled at the controller instants ``t_k``.

    Attributes
    ----------
    t : (N,) s
    position_ned : (N, 3) m, NED (z down)
    velocity_ned : (N, 3) m/s, NED
    velocity_body : (N, 3) m/s, FRD
    omega_body : (N, 3) rad/s, body rates [p, q, r] (FRD)
    quaternion_bg : (N, 4) q_bg, scalar first
    motor_speed : (N, n) rad/s
    duty_command : (N, n) controller output (before the failure factor)
    duty_applied : (N, n) duty applied to the plant at t_k (command times f(t_k)^2)
    failure_factor : (N, n) f(t_k)
    thrust_axis_ned : (N, 3) unit thrust direction -z_b in NED (z < 0: up)
    delta_w_z : (N,) adaptive vertical weight of paper Eq. (28)
    wls_iterations : (N,) active-set iterations of the allocation
    wls_converged : (N,) 1 if the allocation converged within the iteration cap
    controller_diag : (N, nd) all controller diagnostics (names in ``meta["diag_names"]``)
    meta : dict
        Options, vehicle, gyro sign, failures, timings, versions, ``summary`` (see :mod:`relaxhover.metrics`).
    """

    t: np.ndarray
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    velocity_body: np.ndarray
    omega_body: np.ndarray
    quaternion_bg: np.ndarray
    motor_speed: np.ndarray
    duty_command: np.ndarray
    duty_applied: np.ndarray
    failure_factor: np.ndarray
    thrust_axis_ned: np.ndarray
    delta_w_z: np.ndarray
    wls_iterations: np.ndarray
    wls_converged: np.ndarray
    controller_diag: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def summary(self) -> dict:
        """Summary metrics stored at creation (``meta["summary"]``), recomputed if absent."""
        return self.meta.get("summary") or summarize(self)

    def diag(self, name: str) -> np.ndarray:
        """One controller diagnostic by name."""
        names = list(self.meta.get("diag_names", []))
        if name not in names:
            raise KeyError(f"no controller diagnostic {name!r} (have {names})")
        return self.controller_diag[:, names.index(name)]

    def to_npz(self, path) -> Path:
        """Write ``path`` (.npz, keys :data:`NPZ_KEYS`) and ``path.meta.json`` atomically."""
        arrays = {k: getattr(self, k) for k in NPZ_KEYS}
        return save_npz(path, arrays, self.meta)

    @classmethod
    def from_npz(cls, path) -> SimulationResult:
        arrays, meta = load_npz(path)
        missing = [k for k in NPZ_KEYS if k not in arrays]
        if missing:
            raise InputError(f"{path}: not a relaxhover simulation result (missing {', '.join(missing)})")
        return cls(**{k: arrays[k] for k in NPZ_KEYS}, meta=meta)


# ----------------------------------------------------------------------------------------------- building


def substeps_for(plant_rate: float, ts: float) -> int:
    """Number of plant Heun steps per controller step; ``plant_rate * ts`` must be a positive integer."""
    try:
        rate = float(plant_rate)
    except (TypeError, ValueError):
        raise InputError(f"plant rate must be a number in Hz, got {plant_rate!r}") from None
    m = rate * ts
    if not np.isfinite(m) or m < 0.5 or abs(m - round(m)) > 1e-9 * max(1.0, m):
        raise InputError(
            f"plant rate {rate:g} Hz is not a positive integer multiple of the controller rate {1 / ts:g} Hz"
        )
    return int(round(m))


def build_step_function(plant: Plant, controller, substeps: int) -> ca.Function:
    """The per-controller-step SX Function of the closed loop.

    ``cl_step(xc[nxc], x[nx], t, sticks[4], fail_time[n], fail_slew[n])
    -> (xc_next, x_next, x_k, u_cmd, u_applied, factor, diag)``

    ``x_k``, ``u_cmd``, ``u_applied = u_cmd * f(t)^2`` and ``factor = f(t)`` are the records at ``t``.

    Parameters
    ----------
    plant : Plant
    controller : object with ``Ts``, ``nxc`` and ``step``
        (``ca.Function`` ``(xc, x, sticks) -> (u, xc', diag)``)
    substeps : int
        Heun steps per controller step.
    """
    n, nx = plant.n_rotors, plant.nx
    ts = float(controller.Ts)
    h = ts / substeps
    # SX (inlined, one flat instruction list) for an SX controller; MX for an MX controller (e.g. one that
    # short-circuits work with MX if_else / conditional Functions), which SX cannot call
    is_sx = controller.step.is_a("SXFunction")
    sym = ca.SX.sym if is_sx else ca.MX.sym
    xc = sym("xc", int(controller.nxc))
    x = sym("x", nx)
    t = sym("t")
    sticks = sym("sticks", 4)
    ftime = sym("fail_time", n)
    fslew = sym("fail_slew", n)
    u_cmd, xc_next, diag = controller.step(xc, x, sticks)
    heun = plant.heun(h, 1)
    xj = x
    fac0 = None
    for j in range(substeps):
        fac = failure_factor_expr(t + j * h, ftime, fslew)
        if j == 0:
            fac0 = fac
        xj = heun(xj, u_cmd * fac**2)
    # cse: merge the expressions that controller and plant build separately (e.g. M_bg), ~10 % fewer ops
    return ca.Function(
        "cl_step",
        [xc, x, t, sticks, ftime, fslew],
        [ca.densify(e) for e in (xc_next, xj, x, u_cmd, u_cmd * fac0**2, fac0, diag)],
        ["xc", "x", "t", "sticks", "fail_time", "fail_slew"],
        ["xc_next", "x_next", "x_k", "u_cmd", "u_applied", "factor", "diag"],
        {"cse": True} if is_sx else {},
    )


def build_run_function(step: ca.Function, n_steps: int, chunk: int = 64) -> tuple[ca.Function, int]:
    """Unroll ``step`` over (at least) ``n_steps`` controller steps in one Function (xc and x accumulated).

    Nested ``mapaccum``: an inner ``mapaccum`` over ``chunk`` steps, mapped-accumulated ``ceil(n/chunk)``
    times (for 4000 steps this builds in ~0.06 s against ~0.1 s for one flat ``mapaccum``; evaluation costs
    the same, ~2 us per step of CasADi overhead). The run is padded to a multiple of ``chunk``; returns
    ``(function, n_padded)`` and the caller drops the samples beyond ``n_steps``. Building is the "cold"
    cost of a run; :func:`run_closed_loop` caches the result per (step Function, steps).
    """
    n_steps = int(n_steps)
    k = max(1, min(int(chunk), n_steps))
    n_chunks = -(-n_steps // k)
    if n_chunks == 1:
        return step.mapaccum("cl_run", k, 2), k
    return step.mapaccum("cl_chunk", k, 2).mapaccum("cl_run", n_chunks, 2), k * n_chunks


# ------------------------------------------------------------------------------------------------ running


def _call_buffered(fn: ca.Function, args) -> list[np.ndarray]:
    """Evaluate ``fn`` on NumPy arrays without DM conversions (CasADi's zero-copy ``Function.buffer``).

    CasADi matrices are column-major, so an (rows, N) argument or result is a C-ordered (N, rows) array:
    exactly the (time, channel) layout of the records. Every argument must have the full input size.
    """
    args = [np.ascontiguousarray(a, dtype=float) for a in args]
    outs = [np.empty((fn.size2_out(i), fn.size1_out(i))) for i in range(fn.n_out())]
    dense = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
        fn.sparsity_out(i).is_dense() for i in range(fn.n_out())
    )
    try:
        if not dense:
            raise AttributeError("sparse input/output: no buffer")
        buf, trigger = fn.buffer()
    except (AttributeError, RuntimeError):  # older CasADi or a sparse signature: plain call
        res = fn(*[ca.DM(a.reshape(fn.size2_in(i), fn.size1_in(i)).T) for i, a in enumerate(args)])
        return [np.asarray(ca.densify(r)).T for r in res]
    for i, a in enumerate(args):
        if a.size != fn.nnz_in(i):
            raise ValueError(f"argument {i} of {fn.name()} has {a.size} entries, expected {fn.nnz_in(i)}")
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    trigger()
    return outs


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
) -> SimulationResult:
    """Simulate ``plant`` under ``controller`` for ``duration`` seconds in one CasADi call.

    Parameters
    ----------
    plant : Plant
    controller : object
        ``Ts``, ``nxc``, ``step``, ``diag_names`` and ``initial_state(x_plant, u_trim)`` (the
        :class:`relaxhover.control.PassiveController` interface).
    duration : float
        s, > 0. Records at ``t_k = k Ts`` for ``k = 0 .. round(duration/Ts)``.
    failures : iterable of MotorFailure (or ``"M@T[:S]"`` strings)
    sticks : StickSchedule, optional (zero sticks if None)
    plant_rate : float
        Hz, an integer multiple of ``1/Ts``.
    x0 : (nx,) plant state at t = 0; default the static hover trim of the healthy vehicle.
    xc0 : (nxc,) controller state; default ``controller.initial_state(x0, u_trim)``.
    u_trim : (n,) duty for the controller initialisation; default the hover-trim duty.
    jit : bool
        Compile the step Function with gcc (cached); VM fallback with a warning.
    step_function : ca.Function, optional
        A prebuilt :func:`build_step_function` result (must match ``plant_rate``).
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
    n, lay = plant.n_rotors, plant.layout
    fails = validate_failures(failures, n)
    if x0 is None or u_trim is None:
        trim = hover_trim(plant.vehicle)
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

    t_build = time.perf_counter()
    step = step_function if step_function is not None else build_step_function(plant, controller, m)
    info = {"jit": False, "cached": False, "compile_s": 0.0, "path": None}
    if jit:
        key = (id(step), str(cache_dir))
        reused = key in _COMPILED
        _, step, info = _cache_get(_COMPILED, key, lambda: (step, *compile_function(step, cache_dir=cache_dir)))
        info = dict(info, reused_in_process=reused, compile_s=0.0 if reused else info["compile_s"])
    _, run, n_pad = _cache_get(_RUNS, (id(step), n_rec), lambda: (step, *build_run_function(step, n_rec)))
    build_s = time.perf_counter() - t_build
    t_pad = np.arange(n_pad) * ts
    stick_pad = np.vstack([stick_vals, np.repeat(stick_vals[-1:], n_pad - n_rec, axis=0)])
    args = [xc0, x0, t_pad, stick_pad, np.tile(ftime, (n_pad, 1)), np.tile(fslew, (n_pad, 1))]
    t_run = time.perf_counter()
    out = _call_buffered(run, args)
    run_s = time.perf_counter() - t_run

    xk = out[2][:n_rec]
    u_cmd = out[3][:n_rec]
    u_app = out[4][:n_rec]
    fac = out[5][:n_rec]
    diag = out[6].reshape(n_pad, -1)[:n_rec]
    names = list(getattr(controller, "diag_names", []))

    def dcol(name, default):
        return diag[:, names.index(name)] if name in names else np.full(n_rec, default)

    q = xk[:, lay.quaternion_bg]
    m_bg = dcm_from_quat_np(q)
    v_b = xk[:, lay.velocity_body]
    res = SimulationResult(
        t=t,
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
        meta={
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
            "x0": x0.tolist(),
            "timing": {"build_s": build_s, "run_s": run_s, "steps_run": n_pad, **info},
        },
    )
    bad = np.flatnonzero(res.wls_converged < 0.5)
    if bad.size:
        log.warning(
            "WLS allocation did not converge in %d of %d controller steps (first at t = %s s)",
            bad.size,
            n_rec,
            ", ".join(f"{t[i]:.4f}" for i in bad[:5]),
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
) -> SimulationResult:
    """Closed-loop run of the passive INDI/WLS controller (spec section 3) on the plant (section 1).

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        Bundled name or vehicle file (default ``minnie``).
    scenario : str or Scenario
        ``hover``, ``double``, ``fig7``, ``triple-simultaneous`` or ``square``
        (:mod:`relaxhover.scenarios`): default failures, damping, duration and sticks.
    failures : iterable, optional
        Replaces the scenario's failures (``[]`` = none); MotorFailure, ``"M@T[:SLEW]"`` or tuples.
    duration : float, optional
        s; default the scenario's.
    damping : float or 3 floats, optional
        Gamma, N m s/rad; default the scenario's, else the vehicle file's.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (spec decision 4).
    plant_rate : float
        Heun rate, Hz (default 1200; 800 reproduces the authors' code).
    jit : bool
        gcc-compile the step Function (cached; VM fallback with a warning).
    sticks : StickSchedule, optional
        Replaces the scenario's stick schedule.
    controller_params : ControllerParams, optional
    x0 : (13+n,) optional initial plant state (default: healthy hover trim at the origin).
    gyro_range_deg_s : float
        Gyro range for ``first_gyro_saturation_time`` (default 2000 deg/s).
    loss_criteria : LossCriteria, optional

    Returns
    -------
    SimulationResult
        With ``meta`` holding all options, the vehicle, versions and the summary metrics.
    """
    from .control import PassiveController
    from .vehicle import load_vehicle

    sc = get_scenario(scenario)
    veh = load_vehicle(vehicle)
    gamma = damping if damping is not None else sc.damping
    if gamma is not None:
        veh = veh.with_damping(gamma)
    fails = sc.failures if failures is None else tuple(failures)
    fails = validate_failures(fails, veh.n_rotors)
    dur = sc.duration if duration is None else duration
    sched = sticks if sticks is not None else sc.sticks
    rate = float(plant_rate) if isinstance(plant_rate, int | float) else plant_rate

    def build():
        plant = Plant(veh, gyro_sign=gyro_sign)
        ctrl = PassiveController(veh, params=controller_params)
        return plant, ctrl, build_step_function(plant, ctrl, substeps_for(rate, ctrl.Ts))

    key = (json.dumps(to_jsonable(veh.to_dict()), sort_keys=True), gyro_sign, repr(rate), repr(controller_params))
    gyro_factor(gyro_sign)
    plant, ctrl, step = _cache_get(_BUILDS, key, build)
    res = run_closed_loop(
        plant,
        ctrl,
        duration=dur,
        failures=fails,
        sticks=sched,
        plant_rate=plant_rate,
        x0=x0,
        jit=jit,
        cache_dir=cache_dir,
        step_function=step,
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
                "duration": float(dur),
                "damping": None if gamma is None else np.atleast_1d(gamma).tolist(),
                "gyro_sign": gyro_sign,
                "plant_rate": float(plant_rate),
                "jit": bool(jit),
                "gyro_range_deg_s": float(gyro_range_deg_s),
            },
            "controller_params": _params_dict(params),
        }
    )
    res = dataclasses.replace(res, meta=meta)
    meta["summary"] = summarize(res, gyro_range_deg_s=gyro_range_deg_s, criteria=loss_criteria)
    return res


def _params_dict(params):
    if params is None:
        return None
    if dataclasses.is_dataclass(params):
        items = dataclasses.asdict(params).items()
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in items}
    return str(params)
