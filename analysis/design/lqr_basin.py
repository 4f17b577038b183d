"""Basin of the failure-aware relaxed-hover LQR: which spinning states and third-failure delays it recovers from.

The controller (:class:`relaxhover.control.LqrController`, the relaxed hover of the final failure set as
its target) runs in the discrete closed loop of :func:`relaxhover.simulate.run_closed_loop`: the law is
sampled every ``Ts`` (zero-order hold) and the plant integrated with ``substeps`` Heun steps per sample. One
CasADi Function rolls out all initial states at once: the closed-loop step (law + Heun steps, plus the
running maximum of the NED altitude ``z``) is folded over ``record_every`` samples, accumulated over the
records (``mapaccum``) and mapped over the initial states (``map``); there is no Python loop over time.

Two families of initial states, both entered at the instant the last rotor fails (``t = 0``, the failed
rotors' duty is 0 from then on, a still-spinning failed rotor coasts down under its back-EMF):

* a grid of body rates ``(p0, q0, r0)`` (rad/s, FRD) on a base state, by default the double-failure (2, 4)
  relaxed hover (its attitude, velocity and rotor speeds): the vehicle spins in an arbitrary way when the
  third rotor fails;
* third-failure delays ``d``: the state of a passive-controller run (:func:`relaxhover.simulate.simulate`,
  scenario ``double``: motors 2 and 4 fail at 1 s) at ``t = 1 + d``, the states the optimal benchmark starts
  from (``d = 0``: the simultaneous triple failure from the healthy hover).

A state counts as recovered when on every record of the last ``settle_window`` seconds of the run the body
rates are within ``rate_tol`` (relative, at least 1 rad/s) of the relaxed hover's, the primary axis ``n_0`` is within
``tilt_tol_deg`` of the vertical and the vertical speed is below ``vz_tol``. The altitude loss is
``max_t z(t) - z(0)`` (NED z down, m), over the whole run.
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from relaxhover.control import LqrController
from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.io import load_npz, save_npz, versions
from relaxhover.jit import compile_function
from relaxhover.plant import Plant
from relaxhover.vehicle import load_vehicle

__all__ = ["LqrBasin", "rollout_function", "rollout", "lqr_basin"]

DEFAULT_R0 = (-60.0, -50.0, -40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0)
DEFAULT_PQ0 = (-20.0, -10.0, 0.0, 10.0, 20.0)
DEFAULT_DELAYS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0)
FIRST_FAILURE_S = 1.0  # scenario "double": motors 2 and 4 fail at 1 s


def rollout_function(
    plant: Plant, controller: LqrController, n_records: int, record_every: int, substeps: int = 3, jit: bool = False
) -> ca.Function:
    """Closed-loop rollout of many initial states in one Function.

    ``lqr_rollout(x0[nx], s_ref[3]) -> (x_rec[nx, n_records], zmax)``: the plant states every
    ``record_every`` controller samples (the first record after ``record_every`` samples) and the largest
    NED altitude ``z`` (m) reached over all Heun steps. Use ``.map(M)`` for M initial states.

    Parameters
    ----------
    plant : Plant
        The plant integrated between samples (state layout docs/model.md §M2, NED position).
    controller : LqrController
        The discrete law (``law_with_reference``) and its sample time ``Ts``, s.
    n_records : int
        Number of records; the run lasts ``n_records * record_every * controller.Ts`` seconds.
    record_every : int
        Controller samples per record.
    substeps : int
        Heun steps per controller sample (``plant_rate * Ts``; 3 is 1200 Hz at 400 Hz).
    jit : bool
        Compile the closed-loop step with gcc (:func:`relaxhover.jit.compile_function`, cached; CasADi VM
        fallback with a warning).

    Returns
    -------
    casadi.Function
        ``lqr_rollout`` (signature above).
    """
    nx = plant.nx
    h = controller.Ts / substeps
    x = ca.SX.sym("x", nx)
    zmax = ca.SX.sym("zmax")
    s_ref = ca.SX.sym("s_ref", 3)
    u = controller.law_with_reference(x, s_ref)
    heun = plant.heun(h, 1)
    xj, zj = x, zmax
    for _ in range(substeps):
        xj = heun(xj, u)
        zj = ca.fmax(zj, xj[plant.layout.position_ned][2])
    step = ca.Function("lqr_cl_step", [ca.vertcat(x, zmax), s_ref], [ca.vertcat(xj, zj)], {"cse": True})
    if jit:
        step, _ = compile_function(step)
    chunk = step.fold(int(record_every))
    # mapaccum over the records: accumulated (x, zmax) is also the record
    acc = chunk.mapaccum("lqr_records", int(n_records), [0], [0])
    xa0 = ca.MX.sym("x0", nx)
    sr = ca.MX.sym("s_ref", 3)
    recs = acc(ca.vertcat(xa0, xa0[plant.layout.position_ned][2]), ca.repmat(sr, 1, int(n_records)))
    return ca.Function("lqr_rollout", [xa0, sr], [recs[:nx, :], recs[nx, -1]], ["x0", "s_ref"], ["x_rec", "zmax"])


def rollout(
    controller: LqrController,
    x0s,
    duration: float = 5.0,
    record_dt: float = 0.05,
    plant_rate=1200.0,
    parallel: int = 2,
    jit: bool = False,
):
    """Roll out the closed loop from each row of ``x0s`` (one CasADi call; ``jit``: see :func:`rollout_function`).

    Parameters
    ----------
    controller : LqrController
        The law; its vehicle and gyro sign also define the plant.
    x0s : array_like, (M, nx) or (nx,)
        Initial plant states (docs/model.md §M2), one per row.
    duration : float
        Run length, s (rounded up to whole records).
    record_dt : float
        Time between records, s (rounded to a whole number of controller samples, at least one).
    plant_rate : float
        Plant integration rate, Hz; an integer multiple of the controller rate ``1/Ts``.
    parallel : int
        Threads of the CasADi map over the initial states.
    jit : bool
        gcc-compile the closed-loop step (:func:`rollout_function`).

    Returns
    -------
    t : (R,) ndarray
        Record times, s.
    x : (M, R, nx) ndarray
        Plant states at the records.
    zmax : (M,) ndarray
        Largest NED z over the run, m.
    s_ref : (M, 3) ndarray
        Reference positions held (the initial circle centre), NED, m.

    Raises
    ------
    InputError
        If the states do not have ``nx`` entries or ``plant_rate`` is not a multiple of the controller rate.
    """
    x0s = np.atleast_2d(np.asarray(x0s, dtype=float))
    plant = Plant(controller.vehicle, gyro_sign=controller.gyro_sign)
    if x0s.shape[1] != plant.nx:
        raise InputError(f"initial states must have {plant.nx} entries, got {x0s.shape[1]}")
    ts = controller.Ts
    every = max(1, int(round(record_dt / ts)))
    n_rec = max(1, int(math.ceil(duration / (every * ts) - 1e-9)))
    m = plant_rate * ts
    if abs(m - round(m)) > 1e-9 or round(m) < 1:
        raise InputError(f"plant rate {plant_rate:g} Hz is not an integer multiple of {1 / ts:g} Hz")
    fn = rollout_function(plant, controller, n_rec, every, int(round(m)), jit=jit)
    s_ref = np.array([controller.initial_state(x) for x in x0s])
    mapped = fn.map(x0s.shape[0], "thread", max(1, int(parallel)))
    xr, zm = mapped(x0s.T, s_ref.T)
    xr = np.asarray(xr).reshape(plant.nx, x0s.shape[0], n_rec).transpose(1, 2, 0)
    t = (np.arange(n_rec) + 1) * every * ts
    return t, xr, np.asarray(zm).reshape(-1), s_ref


def scheduled_rollout_function(
    plant: Plant, controllers, n_records: int, record_every: int, substeps: int = 3, jit: bool = False
) -> ca.Function:
    """Rollout of a failure-scheduled LQR (one design per phase) with the switch times as inputs.

    ``lqr_sched_rollout(x0[nx], s_ref[3], T[K-1]) -> (x_rec[nx, n_records], zmax_after, z_at)``: phase ``k``
    (``controllers[k].law_with_reference``) is active from ``T[k-1]`` on (``t >= T - 1e-9 s``, the instant an
    abrupt failure acts; the laws give failed rotors duty 0, so no failure factor is needed for abrupt
    failures); ``zmax_after`` is the largest NED ``z`` after the last switch, ``z_at`` the ``z`` at the
    sample ``t = T[-1]`` (the switch times must be multiples of the sample time). Time starts at 0.

    Parameters
    ----------
    plant : Plant
        The plant integrated between samples (state layout docs/model.md §M2, NED position).
    controllers : sequence of LqrController
        One design per phase (K >= 2), the healthy one first; all with the sample time of the first, ``Ts`` s.
    n_records : int
        Number of records; the run lasts ``n_records * record_every * Ts`` seconds.
    record_every : int
        Controller samples per record.
    substeps : int
        Heun steps per controller sample.
    jit : bool
        gcc-compile the closed-loop step (:func:`relaxhover.jit.compile_function`).

    Returns
    -------
    casadi.Function
        ``lqr_sched_rollout`` (signature above).
    """
    nx, ts = plant.nx, controllers[0].Ts
    h = ts / substeps
    k_sw = len(controllers) - 1
    x = ca.SX.sym("x", nx)
    t, zmax, z_at = ca.SX.sym("t"), ca.SX.sym("zmax"), ca.SX.sym("z_at")
    s_ref = ca.SX.sym("s_ref", 3)
    sw = ca.SX.sym("T", k_sw)
    iz = plant.layout.position_ned.start + 2
    u = controllers[0].law_with_reference(x, s_ref)
    for k in range(1, k_sw + 1):
        u = ca.if_else(t >= sw[k - 1] - 1e-9, controllers[k].law_with_reference(x, s_ref), u)
    z_at_next = ca.if_else(ca.fabs(t - sw[k_sw - 1]) < ts / 2, x[iz], z_at)
    heun = plant.heun(h, 1)
    xj, zj = x, zmax
    for j in range(substeps):
        xj = heun(xj, u)
        zj = ca.if_else(t + (j + 1) * h >= sw[k_sw - 1] - 1e-9, ca.fmax(zj, xj[iz]), -ca.inf)
    xa = ca.vertcat(x, t, zmax, z_at)
    step = ca.Function("lqr_sched_step", [xa, s_ref, sw], [ca.vertcat(xj, t + ts, zj, z_at_next)], {"cse": True})
    if jit:
        step, _ = compile_function(step)
    acc = step.fold(int(record_every)).mapaccum("lqr_sched_records", int(n_records), [0], [0])
    x0 = ca.MX.sym("x0", nx)
    sr = ca.MX.sym("s_ref", 3)
    tsw = ca.MX.sym("T", k_sw)
    rec = acc(ca.vertcat(x0, 0.0, -ca.inf, np.nan), ca.repmat(sr, 1, int(n_records)), ca.repmat(tsw, 1, int(n_records)))
    return ca.Function(
        "lqr_sched_rollout",
        [x0, sr, tsw],
        [rec[:nx, :], rec[nx + 1, -1], rec[nx + 2, -1]],
        ["x0", "s_ref", "T"],
        ["x_rec", "zmax_after", "z_at"],
    )


def scheduled_delay_sweep(
    vehicle="minnie",
    first_failed=(2, 4),
    last_failed=(3,),
    gyro_sign: str = "physical",
    damping=0.0019,
    delays=DEFAULT_DELAYS,
    duration: float = 10.0,
    controller_kw=None,
    parallel: int = 2,
    jit: bool = False,
    rate_tol: float = 0.1,
    tilt_tol_deg: float = 20.0,
    vz_tol: float = 0.5,
    settle_window: float = 1.0,
):
    """Fly the whole scenario with the LQR: healthy hover, ``first_failed`` at 1 s, ``last_failed`` ``d`` s later.

    One design per phase (:class:`relaxhover.control.ScheduledLqrController` logic), all delays in one mapped
    call. The run lasts ``1 + max(delays) + duration`` s from the healthy hover trim at the origin. ``damping``
    (Gamma, N m s/rad; None: the vehicle file's), ``controller_kw``, ``parallel`` and ``jit`` as in :func:`lqr_basin`.

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        The vehicle (bundled name, vehicle file or object).
    first_failed : iterable of int
        Motors (1-based) that fail abruptly at 1 s.
    last_failed : iterable of int
        Motors (1-based) that fail abruptly ``d`` s later.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    damping : float or 3 floats or None
        Gamma, N m s/rad (None: the vehicle file's).
    delays : iterable of float
        Delays ``d`` of the last failure, s; >= 0 and multiples of the controller sample time.
    duration : float
        Run length after the largest delay, s.
    controller_kw : dict, optional
        Extra :class:`relaxhover.control.LqrController` arguments of every phase's design.
    parallel : int
        Threads of the CasADi map over the delays.
    jit : bool
        gcc-compile the closed-loop step (cached; VM fallback with a warning).
    rate_tol, tilt_tol_deg, vz_tol, settle_window : float
        Recovery criterion of :func:`lqr_basin`: relative, degrees, m/s, s.

    Returns
    -------
    recovered : (nd,) bool
        In the final relaxed hover over the last ``settle_window`` s (criterion of :func:`lqr_basin`).
    altitude_loss : (nd,) ndarray
        ``max z - z`` after the last failure, m.
    rates : (nd, 3) ndarray
        Body rates at the last failure, rad/s.

    Raises
    ------
    InputError
        If a delay is negative or not a multiple of the sample time.
    """
    from relaxhover.trim import hover_trim

    veh = load_vehicle(vehicle)
    if damping is not None:
        veh = veh.with_damping(damping)
    kw = controller_kw or {}
    sets = [(), tuple(sorted(first_failed)), tuple(sorted({*first_failed, *last_failed}))]
    ctrls = [LqrController(veh, s, gyro_sign, **kw) for s in sets]
    ts = ctrls[0].Ts
    delays = np.atleast_1d(np.asarray(delays, dtype=float))
    t3 = FIRST_FAILURE_S + delays
    if np.any(np.abs(t3 / ts - np.rint(t3 / ts)) > 1e-9) or np.any(delays < 0):
        raise InputError(f"delays must be >= 0 and multiples of the sample time {ts:g} s")
    every = max(1, int(round(0.05 / ts)))
    total = FIRST_FAILURE_S + float(delays.max()) + duration
    n_rec = int(math.ceil(total / (every * ts) - 1e-9))
    plant = Plant(veh, gyro_sign=gyro_sign)
    fn = scheduled_rollout_function(plant, ctrls, n_rec, every, jit=jit)
    x0 = hover_trim(veh).state
    s_ref = ctrls[0].initial_state(x0)
    sw = np.vstack([np.full(delays.size, FIRST_FAILURE_S), t3])
    mapped = fn.map(delays.size, "thread", max(1, int(parallel)))
    xr, zmax, z_at = mapped(np.tile(x0, (delays.size, 1)).T, np.tile(s_ref, (delays.size, 1)).T, sw)
    xr = np.asarray(xr).reshape(plant.nx, delays.size, n_rec).transpose(1, 2, 0)
    t = (np.arange(n_rec) + 1) * every * ts
    ok, _ = _judge(ctrls[-1], t, xr, settle_window, rate_tol, tilt_tol_deg, vz_tol)
    zmax, z_at = np.asarray(zmax).ravel(), np.asarray(z_at).ravel()
    loss = np.where(np.isfinite(zmax), np.maximum(zmax, z_at) - z_at, np.inf)
    idx = np.rint(t3 / (every * ts)).astype(int) - 1
    rates = np.where((idx >= 0)[:, None], xr[np.arange(delays.size), np.maximum(idx, 0), 3:6], 0.0)
    on_record = np.abs(t3 / (every * ts) - np.rint(t3 / (every * ts))) < 1e-9
    rates[~on_record] = np.nan
    return ok, loss, rates


@dataclasses.dataclass(frozen=True, eq=False)
class LqrBasin:
    """Result of :func:`lqr_basin` for one gyro sign.

    Attributes
    ----------
    r0, p0, q0 : (nr,), (np,), (nq,) ndarray
        Grid of initial body rates, rad/s (FRD).
    recovered : (nr, np, nq) bool ndarray
    altitude_loss : (nr, np, nq) ndarray
        ``max z - z(0)``, m.
    final_rate_error : (nr, np, nq) ndarray
        ``|Omega(T) - Omega_0|``, rad/s.
    delays : (nd,) ndarray
        Third-failure delays, s.
    delay_recovered : (nd,) bool ndarray
    delay_altitude_loss : (nd,) ndarray
        m (after the third failure).
    delay_rates : (nd, 3) ndarray
        Body rates at the third failure, rad/s.
    scheduled_recovered, scheduled_altitude_loss, scheduled_rates : (nd,), (nd,), (nd, 3) ndarray
        The same when the LQR flies the whole scenario (:func:`scheduled_delay_sweep`: healthy hover, the
        double failure at 1 s, the third ``d`` s later, one design per phase).
    target_rates : (3,) ndarray
        Relaxed-hover body rates of the final failure set, rad/s.
    meta : dict
        Vehicle, failure set, gyro sign, damping, duration, criteria, base state, timing, versions.
    """

    r0: np.ndarray
    p0: np.ndarray
    q0: np.ndarray
    recovered: np.ndarray
    altitude_loss: np.ndarray
    final_rate_error: np.ndarray
    delays: np.ndarray
    delay_recovered: np.ndarray
    delay_altitude_loss: np.ndarray
    delay_rates: np.ndarray
    scheduled_recovered: np.ndarray
    scheduled_altitude_loss: np.ndarray
    scheduled_rates: np.ndarray
    target_rates: np.ndarray
    meta: dict

    @property
    def gyro_sign(self) -> str:
        """Gyro sign of the run."""
        return self.meta["gyro_sign"]

    def fraction_recovered(self) -> float:
        """Fraction of the rate grid that recovers."""
        return float(np.mean(self.recovered))

    def smallest_recovered_delay(self, scheduled: bool = False):
        """Smallest delay from which every larger delay of the sweep recovers (None if the last one fails).

        ``scheduled``: of the runs the LQR flies from the healthy hover (else: from the passive states).
        """
        best = None
        rec = self.scheduled_recovered if scheduled else self.delay_recovered
        for d, ok in sorted(zip(self.delays, rec, strict=True), reverse=True):
            if not ok:
                break
            best = float(d)
        return best

    def to_npz(self, path) -> None:
        """Write arrays + meta.json atomically."""
        save_npz(path, {k: np.asarray(getattr(self, k)) for k in _array_fields()}, self.meta)

    @classmethod
    def from_npz(cls, path) -> LqrBasin:
        """Read a file written by :meth:`to_npz`."""
        arr, meta = load_npz(path)
        vals = {k: np.asarray(arr[k]) for k in _array_fields()}
        for k in ("recovered", "delay_recovered", "scheduled_recovered"):
            vals[k] = vals[k].astype(bool)
        return cls(**vals, meta=dict(meta))


def _array_fields() -> list[str]:
    return [f.name for f in dataclasses.fields(LqrBasin) if f.name != "meta"]


def _judge(controller: LqrController, t, x, window, rate_tol, tilt_tol_deg, vz_tol):
    """(recovered, final rate error) for records x (M, R, nx)."""
    last = t >= t[-1] - window - 1e-12
    ok = np.all(controller.near_target(x[:, last], rate_tol, tilt_tol_deg, vz_tol), axis=-1)
    err = np.linalg.norm(x[:, -1, controller.plant_layout.omega_body] - controller.equilibrium.omega_body, axis=-1)
    return ok, np.where(np.isfinite(err), err, np.inf)


def lqr_basin(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign: str = "physical",
    damping=0.0019,
    r0=DEFAULT_R0,
    p0=DEFAULT_PQ0,
    q0=DEFAULT_PQ0,
    delays=DEFAULT_DELAYS,
    duration: float = 10.0,
    base_failed=(2, 4),
    controller_kw=None,
    rate_tol: float = 0.1,
    tilt_tol_deg: float = 20.0,
    vz_tol: float = 0.5,
    settle_window: float = 1.0,
    parallel: int = 2,
    jit: bool = False,
    progress=None,
) -> LqrBasin:
    """Basin of the relaxed-hover LQR for one gyro sign (module docstring).

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        The vehicle (bundled name, vehicle file or object).
    failed : iterable of int
        Final failure set (the LQR target), 1-based.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    damping : float or 3 floats or None
        Gamma, N m s/rad (default the paper's Fig. 7 value 0.0019; None: the vehicle file's).
    r0, p0, q0 : iterables of float
        Initial body rates, rad/s.
    delays : iterable of float
        Third-failure delays after the double failure ``base_failed`` at 1 s, s (empty: skip).
    duration : float
        Run length after the last failure, s.
    base_failed : iterable of int
        Failure set whose relaxed hover is the base state of the rate grid, and which fails first in the
        delay runs (the passive controller's scenario ``double`` for minnie's (2, 4)).
    controller_kw : dict, optional
        Extra :class:`relaxhover.control.LqrController` arguments (weights, outer, limits).
    rate_tol, tilt_tol_deg, vz_tol, settle_window : float
        Recovery criterion (module docstring): relative, degrees, m/s, s.
    parallel : int
        Threads of the CasADi map.
    jit : bool
        gcc-compile the closed-loop steps (cached; VM fallback with a warning).
    progress : callable, optional
        ``progress(message)`` for long stages.

    Returns
    -------
    LqrBasin
        The rate-grid basin, the delay sweeps (from the passive states and flown by the LQR in every phase)
        and the metadata.
    """
    from relaxhover.simulate import simulate

    say = progress or (lambda _msg: None)
    veh = load_vehicle(vehicle)
    if damping is not None:
        veh = veh.with_damping(damping)
    if not (math.isfinite(duration) and duration > settle_window > 0):
        raise InputError(f"duration must exceed the settle window ({settle_window:g} s), got {duration!r}")
    ctrl = LqrController(veh, failed=failed, gyro_sign=gyro_sign, **(controller_kw or {}))
    lay = ctrl.plant_layout
    r0, p0, q0 = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (r0, p0, q0))
    delays = np.atleast_1d(np.asarray(delays, dtype=float)) if len(delays) else np.zeros(0)
    if np.any(delays < 0):
        raise InputError("delays must be >= 0 s")
    base_eq = solve_equilibrium(veh, failed=tuple(base_failed), gyro_sign=gyro_sign)
    if not base_eq.exists:
        raise InputError(f"no relaxed hover of the base failure set {tuple(base_failed)}: {base_eq.reason}")
    base = base_eq.plant_state()
    rr, pp, qq = np.meshgrid(r0, p0, q0, indexing="ij")
    grid = np.repeat(base[None, :], rr.size, axis=0)
    grid[:, lay.omega_body] = np.column_stack([pp.ravel(), qq.ravel(), rr.ravel()])
    x0s = [grid]
    if delays.size:
        say(f"passive double-failure run ({gyro_sign}) for the delay states")
        sim = simulate(
            veh,
            scenario="double",
            failures=[f"{m}@{FIRST_FAILURE_S}" for m in base_failed],
            duration=FIRST_FAILURE_S + float(delays.max()) + 0.01,
            gyro_sign=gyro_sign,
            damping=veh.rotational_damping,
        )
        idx = np.rint((FIRST_FAILURE_S + delays) / (sim.t[1] - sim.t[0])).astype(int)
        xd = np.zeros((delays.size, lay.nx))
        xd[:, lay.velocity_body] = sim.velocity_body[idx]
        xd[:, lay.omega_body] = sim.omega_body[idx]
        xd[:, lay.quaternion_bg] = sim.quaternion_bg[idx]
        xd[:, lay.position_ned] = sim.position_ned[idx]
        xd[:, lay.rotor_speed] = sim.motor_speed[idx]
        x0s.append(xd)
    allx = np.vstack(x0s)
    say(f"LQR rollouts of {allx.shape[0]} initial states over {duration:g} s ({gyro_sign})")
    t_run = time.perf_counter()
    t, xr, zmax, _ = rollout(ctrl, allx, duration=duration, parallel=parallel, jit=jit)
    run_s = time.perf_counter() - t_run
    ok, err = _judge(ctrl, t, xr, settle_window, rate_tol, tilt_tol_deg, vz_tol)
    loss = zmax - allx[:, lay.position_ned][:, 2]
    loss = np.where(np.isfinite(loss), loss, np.inf)
    ng = grid.shape[0]
    shape = rr.shape
    crit = {"rate_tol": rate_tol, "tilt_tol_deg": tilt_tol_deg, "vz_tol": vz_tol, "settle_window": settle_window}
    sched = (np.zeros(0, bool), np.zeros(0), np.zeros((0, 3)))
    if delays.size:
        say(f"LQR flying the whole scenario for {delays.size} delays ({gyro_sign})")
        last = tuple(sorted(set(ctrl.failed) - set(base_failed)))
        sched = scheduled_delay_sweep(
            veh, base_failed, last, gyro_sign, None, delays, duration, controller_kw, parallel, jit, **crit
        )
    meta = {
        "kind": "analysis.design.lqr_basin",
        "vehicle": veh.to_dict(),
        "failed": list(ctrl.failed),
        "base_failed": list(base_failed),
        "gyro_sign": gyro_sign,
        "damping": veh.rotational_damping.tolist(),
        "duration_s": float(duration),
        "criteria": crit,
        "base_state": base.tolist(),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in ctrl.design.closed_loop_eigenvalues],
        "controller_kw": {k: dataclasses.asdict(v) for k, v in (controller_kw or {}).items()},
        "timing": {"rollout_s": run_s, "states": int(allx.shape[0]), "jit": bool(jit)},
        "versions": versions(),
    }
    return LqrBasin(
        r0=r0,
        p0=p0,
        q0=q0,
        recovered=ok[:ng].reshape(shape),
        altitude_loss=loss[:ng].reshape(shape),
        final_rate_error=err[:ng].reshape(shape),
        delays=delays,
        delay_recovered=ok[ng:],
        delay_altitude_loss=loss[ng:],
        delay_rates=allx[ng:, lay.omega_body],
        scheduled_recovered=sched[0],
        scheduled_altitude_loss=sched[1],
        scheduled_rates=sched[2],
        target_rates=ctrl.equilibrium.omega_body,
        meta=meta,
    )
