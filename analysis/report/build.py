"""``relaxhover report``: compare the passive controller with the best possible (optimal) response.

Stages (each a set of independent tasks of :mod:`analysis.report.tasks`, run in worker processes):

1. ``equilibria``: relaxed hovers of every failure set with up to three failed rotors, both gyro signs.
2. ``gamma``: spin rate of the relaxed hover against the rotational damping Gamma (double failure
   2,4 and triple failure 2,3,4), with the 2000 deg/s gyro range.
3. ``passive``: closed-loop runs of the passive INDI/WLS controller: double failure (2, 4), the
   paper's Fig. 7 successive triple failure and the simultaneous triple failure, both gyro signs.
4. ``delay``: the third failure (motor 3) ``d`` seconds after motors 2 and 4, for a sweep of ``d``:
   passive max altitude loss after the third failure and lost/recovered.
5. ``ocp``: the optimal (IPOPT) response from the state the vehicle is in when the third rotor fails
   (the healthy hover for ``d = 0``: the simultaneous-triple-failure benchmark).

All runs use the Fig. 7 damping Gamma = 0.0019 N m s/rad unless the config says otherwise.
Metrics are recomputed from the result files when the report is written, so ``summary.json``
equals what the npz files give. Definitions (also printed in the report):

* altitude loss after the last failure: ``max_t>=t_f (z(t) - z(t_f))`` (NED z is down), m;
* settle time: time after the last failure from which the spin rate ``|Omega|`` stays within
  10 % of the relaxed-hover spin rate (same failure set, Gamma, gyro sign) and the vertical speed
  below 0.5 m/s until the end of the run; ``None`` if that never happens;
* ratio: passive over optimal altitude loss after the last failure (``None`` if the optimum loses
  less than 1 mm).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from analysis.report.progress import ReportProgress, read_status, status_file
from analysis.report.summary import compute_summary
from analysis.report.tasks import cache_file, mode_suffix, run_task, task_key
from relaxhover.errors import InputError

__all__ = ["ReportConfig", "ReportError", "build_plan", "run_report", "GAMMA_REPORT", "OCP_GRIDS"]

GAMMA_REPORT = 0.0019  # N m s/rad: the paper's Fig. 7 damping
#: Resolutions of the report's OCPs (:attr:`ReportConfig.ocp_grid`).
OCP_GRIDS = ("quick", "default")


class ReportError(RuntimeError):
    """A stage of the report failed (one-line message; the previous report is left intact)."""


@dataclass(frozen=True)
class ReportConfig:
    """Options of the comparison report.

    Attributes
    ----------
    vehicle : str
        Bundled name or vehicle file path.
    out : str
        Output folder (default ``relaxhover-report``).
    quick : bool
        Coarser sweeps, shorter runs and the OCP's ``quick`` settings (CI-sized).
    workers : int or None
        Worker processes (None: the CPU count; 1: run in this process).
    scheduler : str or None
        Address of a Dask scheduler (``tcp://HOST:8786``): the tasks and the survivability sweeps run on
        that cluster (:mod:`analysis.survival.executors`; the task results go through ``out/.cache``, so the
        workers need the report folder on a shared file system).
    survival : bool
        Include the survivability section (:func:`analysis.report.survival.survival_section`).
    quiet : bool
        No progress lines.
    gyro_signs : tuple of str
    damping : float
        Gamma for the closed-loop runs and the OCPs, N m s/rad.
    first_failure_s : float
        Time of the double failure (motors 2 and 4), s.
    delays : tuple of float or None
        Third-failure delays, s (None: the default sweep for ``quick``).
    gammas : tuple of float or None
        Damping values of the spin-rate sweep (None: default).
    ocp_starts : int
        Independent starts per OCP (:func:`ocp.solve_triple_failure` ``starts``).
    ocp_grid : {"quick", "default"}
        Resolution of the OCPs: ``quick`` (8 intervals per terminal revolution, refined where the fine
        re-simulation asks for it; the default) or ``default`` (10 per revolution, the default of
        ``relaxhover ocp``; slower). Every optimum passes the same re-simulation check either way.
    failure_modes : tuple of str or None
        Failure modes of the delay sweep with the physical gyro sign (docs/model.md §M11); the paper's sign
        reproduces the paper, whose rotors brake. None: all three (``brake`` only with ``quick``).
    """

    vehicle: str = "minnie"
    out: str = "relaxhover-report"
    quick: bool = False
    workers: int | None = None
    scheduler: str | None = None
    survival: bool = True
    quiet: bool = False
    gyro_signs: tuple = ("physical", "paper")
    damping: float = GAMMA_REPORT
    first_failure_s: float = 1.0
    delays: tuple | None = None
    gammas: tuple | None = None
    failed_double: tuple = (2, 4)
    failed_triple: tuple = (2, 3, 4)
    ocp_starts: int = 1
    ocp_grid: str = "quick"
    failure_modes: tuple | None = None

    def resolved_failure_modes(self, gyro_sign: str) -> tuple:
        """Return the failure modes of the delay sweep for ``gyro_sign`` (``brake`` first).

        Parameters
        ----------
        gyro_sign : {"physical", "paper"}

        Returns
        -------
        tuple of str
            ``("brake",)`` for the paper's sign; for the physical sign :attr:`failure_modes`, by default
            all of :data:`relaxhover.failures.FAILURE_MODES` (``brake`` alone with ``quick``).
        """
        from relaxhover.failures import FAILURE_MODES, parse_failure_mode

        if gyro_sign != "physical":
            return ("brake",)
        modes = self.failure_modes
        if modes is None:
            modes = ("brake",) if self.quick else FAILURE_MODES
        modes = tuple(dict.fromkeys(parse_failure_mode(m) for m in modes))
        return ("brake", *[m for m in modes if m != "brake"])

    def resolved_delays(self) -> tuple:
        """Return the delays between the two failures of the delayed-failure scenario, s.

        Returns
        -------
        tuple of float
            ``delays`` if given, otherwise the default grid (a short one with ``quick``).
        """
        if self.delays is not None:
            return tuple(float(d) for d in self.delays)
        return (0.0, 1.0) if self.quick else (0.0, 0.25, 0.5, 1.0, 1.5, 2.0)

    def resolved_gammas(self) -> tuple:
        """Return the rotational damping values Gamma of the gamma stage, N m s/rad.

        Returns
        -------
        tuple of float
            ``gammas`` if given, otherwise a geometric grid from 3e-4 to 6e-3 (8 points with ``quick``, else 25).
        """
        if self.gammas is not None:
            return tuple(float(g) for g in self.gammas)
        n = 8 if self.quick else 25
        return tuple(float(g) for g in np.geomspace(3e-4, 6e-3, n))

    @property
    def ocp_time_budget_s(self) -> float:
        """Wall-time safety net per OCP, s: reaching it reports the OCP as not converged (with that reason).

        Every IPOPT stage is capped by iterations, so the report's numbers do not depend on the machine load.
        """
        return 900.0 if self.quick else 1800.0

    @property
    def after_last_failure_s(self) -> float:
        """How long the closed-loop runs continue after the last failure, s."""
        return 3.0 if self.quick else 6.0

    def validate(self, n_rotors: int):
        """Check the configuration against a vehicle with ``n_rotors`` rotors.

        Parameters
        ----------
        n_rotors : int
            Rotor count of the vehicle the report runs on.

        Raises
        ------
        InputError
            If a gyro sign, the OCP start count, the worker count, the damping (N m s/rad), a failed motor
            (1-based) or the delays (s, must include 0) are invalid.
        """
        for s in self.gyro_signs:
            if s not in ("physical", "paper"):
                raise InputError(f"gyro sign {s!r}: choose physical or paper")
        if self.ocp_grid not in OCP_GRIDS:
            raise InputError(f"--ocp-grid {self.ocp_grid!r}: choose {' or '.join(OCP_GRIDS)}")
        if int(self.ocp_starts) < 1:
            raise InputError(f"--ocp-starts must be >= 1, got {self.ocp_starts}")
        if self.workers is not None and self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {self.workers}")
        if not (self.damping >= 0 and math.isfinite(self.damping)):
            raise InputError(f"damping must be a finite number >= 0, got {self.damping}")
        for m in (*self.failed_double, *self.failed_triple):
            if not 1 <= m <= n_rotors:
                raise InputError(f"motor {m} does not exist on a vehicle with {n_rotors} rotors")
        if any(d < 0 for d in self.resolved_delays()):
            raise InputError("delays must be >= 0 s")
        if 0.0 not in self.resolved_delays():
            raise InputError("delays must include 0 (the simultaneous triple failure, the benchmark)")


@dataclass
class _Task:
    name: str
    stage: str
    spec: dict
    deps: tuple = ()
    key: str = ""
    path: str = ""
    seconds: float = 0.0
    cached: bool = False


@dataclass
class _Plan:
    tasks: dict = field(default_factory=dict)

    def add(self, name, stage, spec, vehicle_dict, deps=()):
        t = _Task(name, stage, spec, tuple(deps))
        t.key = task_key(spec, vehicle_dict)
        self.tasks[name] = t
        return t


def _fails(motors, t, mode="brake"):
    return [[int(m), float(t)] if mode == "brake" else [int(m), float(t), None, mode] for m in motors]


def build_plan(cfg: ReportConfig, vehicle) -> _Plan:
    """All tasks of the report and their dependencies (names are stable file stems).

    Parameters
    ----------
    cfg : ReportConfig
        Failure sets, failure time (s), damping (N m s/rad), gyro signs, delays (s), failure modes and OCP options.
    vehicle : relaxhover.vehicle.Vehicle
        The vehicle; its parameters enter every task's cache key (:func:`analysis.report.tasks.task_key`).

    Returns
    -------
    _Plan
        ``tasks``: task name -> task (stage, JSON spec, names of the tasks it depends on, cache key).
    """
    vd = vehicle.to_dict()
    plan = _Plan()
    t1 = cfg.first_failure_s
    tail = cfg.after_last_failure_s
    third = [m for m in cfg.failed_triple if m not in cfg.failed_double]
    for g in cfg.gyro_signs:
        plan.add(f"equilibria_{g}", "equilibria", {"kind": "equilibria", "args": {"gyro_sign": g}}, vd)
        for fs in (cfg.failed_double, cfg.failed_triple):
            label = "".join(map(str, fs))
            args = {"gyro_sign": g, "failed": list(fs), "gammas": list(cfg.resolved_gammas())}
            plan.add(f"gamma_{label}_{g}", "gamma", {"kind": "gamma_sweep", "args": args}, vd)

        def sim(name, failures, duration, g=g):
            args = {"failures": failures, "duration": duration, "damping": cfg.damping, "gyro_sign": g}
            return plan.add(name, "passive", {"kind": "sim", "args": args}, vd)

        sim(f"sim_double_{g}", _fails(cfg.failed_double, t1), t1 + tail)
        sim(f"sim_fig7_{g}", _fails(cfg.failed_double, t1) + _fails(third, t1 + 1.0), t1 + 1.0 + tail)
        sim(f"sim_triple_{g}", _fails(cfg.failed_triple, t1), t1 + tail)
        for mode in cfg.resolved_failure_modes(g):
            sfx = mode_suffix(mode)
            for d in cfg.resolved_delays():
                fails = _fails(cfg.failed_double, t1, mode) + _fails(third, t1 + d, mode)
                sargs = {"failures": fails, "duration": t1 + d + tail, "damping": cfg.damping, "gyro_sign": g}
                s = plan.add(f"delay_{d:.2f}_{g}{sfx}", "delay", {"kind": "sim", "args": sargs}, vd)
                ocp_args = {
                    "failed": list(cfg.failed_triple),
                    "gyro_sign": g,
                    "damping": cfg.damping,
                    "quick": cfg.ocp_grid == "quick",
                    "time_budget": cfg.ocp_time_budget_s,
                    "delay": d,
                    "starts": int(cfg.ocp_starts),
                }
                lqr_args = {"failed": list(cfg.failed_triple), "gyro_sign": g, "damping": cfg.damping, "duration": tail}
                if mode != "brake":
                    ocp_args["failure_mode"] = lqr_args["failure_mode"] = mode
                deps = ()
                if d > 0:  # the OCP and the LQR start from the passive run's state at the third failure
                    ocp_args["x0_from"] = lqr_args["x0_from"] = {"key": s.key, "time": t1 + d}
                    deps = (s.name,)
                # d = 0: all three fail in hover, the OCP starts in the hover trim (the benchmark)
                plan.add(f"ocp_{d:.2f}_{g}{sfx}", "ocp", {"kind": "ocp", "args": ocp_args}, vd, deps=deps)
                # the failure-aware LQR takes over at the third failure, from the same state as the OCP
                plan.add(f"lqr_{d:.2f}_{g}{sfx}", "lqr", {"kind": "lqr", "args": lqr_args}, vd, deps=deps)
                # a stored no-recovery certificate of that state, checked rigorously
                cert_args = {k: v for k, v in ocp_args.items() if k in ("failed", "gyro_sign", "damping", "x0_from")}
                cert_args["failure_mode"] = mode
                plan.add(f"certify_{d:.2f}_{g}{sfx}", "certify", {"kind": "certify", "args": cert_args}, vd, deps=deps)
    return plan


def _execute(plan: _Plan, cfg: ReportConfig, vehicle, cache_dir: Path, progress: ReportProgress, executor=None):
    """Run every task (cached ones are skipped), dependencies first; raise ReportError on failure."""
    vd = vehicle.to_dict()
    todo = {}
    by_stage: dict = {}
    for t in plan.tasks.values():
        by_stage.setdefault(t.stage, []).append(t)
        t.path = str(cache_file(cache_dir, t.key))
        if Path(t.path).exists():
            t.cached = True
        else:
            todo[t.name] = t
    n_cached = len(plan.tasks) - len(todo)
    progress(f"{len(plan.tasks)} tasks in {len(by_stage)} stages ({n_cached} reused from {cache_dir})")
    done_count = {s: sum(1 for t in ts if t.cached) for s, ts in by_stage.items()}
    workers = cfg.workers or os.cpu_count() or 1
    # long tasks first: the delay runs the OCPs start from (fractions of a second), then the OCPs (those from
    # a delayed failure first: they converge and may refine, the from-hover ones end at their budget), then
    # the other simulations
    order = {"delay": 0, "ocp": 1, "certify": 2, "lqr": 3, "passive": 4, "gamma": 5, "equilibria": 6}

    def priority(t):
        return (order[t.stage], "x0_from" not in t.spec.get("args", {}), t.name)

    def ready(t):
        return all(plan.tasks[d].cached or plan.tasks[d].name not in todo for d in t.deps)

    def finished(t, seconds):
        t.seconds = seconds
        todo.pop(t.name, None)
        done_count[t.stage] += 1
        progress(f"{t.stage}: {done_count[t.stage]}/{len(by_stage[t.stage])} {t.name} ({seconds:.1f} s)")

    if workers == 1 and cfg.scheduler is None:
        # in-process, one task at a time; a thread runs it so that this loop can show its progress
        executor = _InProcess()
    running: dict = {}
    while todo:
        for t in sorted((t for t in todo.values() if ready(t) and t.name not in running.values()), key=priority):
            if isinstance(executor, _InProcess) and running:
                break
            fut = executor.submit(_timed_task, t.spec, vd, vehicle.source, str(cache_dir))
            running[fut] = t.name
        done, _ = executor.wait_first(list(running), timeout=POLL_S)
        if not done:
            progress.status(_running_status([plan.tasks[n] for n in running.values()]))
        for fut in done:
            t = plan.tasks[running.pop(fut)]
            try:
                _, seconds = fut.result()
            except Exception as exc:  # noqa: BLE001 - reported as one line
                raise ReportError(f"task {t.name} failed: {type(exc).__name__}: {_one_line(exc)}") from exc
            finished(t, seconds)
    if isinstance(executor, _InProcess):
        executor.close()


#: Seconds between two looks at the running tasks' status files.
POLL_S = 1.0


class _InProcess:
    """One task at a time in a thread of this process (the serial report), with ``submit``/``wait_first``."""

    def __init__(self):
        self._pool = ThreadPoolExecutor(max_workers=1)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def wait_first(self, futures, timeout=None):
        return wait(list(futures), timeout=timeout, return_when=FIRST_COMPLETED)

    def close(self):
        self._pool.shutdown()


def _running_status(tasks) -> list:
    """Return what the submitted tasks are doing, one entry per reporting task.

    The latest line of each task that reports (OCP: stage, IPOPT iteration, objective, infeasibility; from
    its status file), then how many others are queued or run silently.
    """
    parts = [msg for msg in (read_status(status_file(t.path)) for t in tasks) if msg]
    others = len(tasks) - len(parts)
    return parts + ([f"{others} other task(s) queued or running"] if others else [])


def _timed_task(spec, vd, source, cache_dir):
    t0 = time.perf_counter()
    path = run_task(spec, vd, source, cache_dir)
    return path, time.perf_counter() - t0


def _one_line(exc) -> str:
    return " ".join(str(exc).split())[:300]


def run_report(cfg: ReportConfig) -> dict:
    """Compute (reusing cached stages) and write the report; return ``summary.json``'s content.

    Raises
    ------
    InputError
        Bad configuration or vehicle.
    ReportError
        A task failed; nothing of the previous report in ``cfg.out`` was changed.
    """
    from analysis.report.render import publish
    from relaxhover.io import versions
    from relaxhover.vehicle import load_vehicle

    veh = load_vehicle(cfg.vehicle)
    cfg.validate(veh.n_rotors)
    out = Path(cfg.out)
    cache_dir = out / ".cache"
    cache_dir.mkdir(parents=True, exist_ok=True)
    progress = ReportProgress(cfg.quiet)
    t0 = time.perf_counter()
    plan = build_plan(cfg, veh)
    from analysis.survival.executors import make_executor

    with make_executor(cfg.workers, cfg.scheduler) as executor:
        _execute(plan, cfg, veh, cache_dir, progress, executor)
        progress("computing metrics from the result files")
        summary = compute_summary(cfg, veh, plan)
        survival = None
        if cfg.survival:
            from analysis.report.survival import survival_section

            t_surv = time.perf_counter()
            progress("survivability: delay x damping maps and a Monte Carlo at the Fig. 7 point")
            survival = survival_section(out, vehicle=veh, quick=cfg.quick, executor=executor, progress=progress)
            survival_s = time.perf_counter() - t_surv
    stage_times: dict = {}
    for t in plan.tasks.values():
        st = stage_times.setdefault(t.stage, {"tasks": 0, "computed": 0, "task_seconds": 0.0})
        st["tasks"] += 1
        st["computed"] += 0 if t.cached else 1
        st["task_seconds"] += t.seconds
    summary["options"] = asdict(cfg) | {"delays": list(cfg.resolved_delays()), "gammas": list(cfg.resolved_gammas())}
    summary["options"].pop("out")
    summary["options"].pop("quiet")
    summary["options"].pop("workers")
    summary["options"].pop("scheduler")
    summary["vehicle"] = veh.to_dict()
    summary["versions"] = versions()
    summary["timing"] = {"stages": stage_times, "total_wall_s": None, "workers": cfg.workers or os.cpu_count()}
    if survival is not None:
        summary["survivability"] = survival.summary
        summary["timing"]["stages"]["survival"] = {"tasks": 1, "computed": 1, "task_seconds": survival_s}
    summary["files"] = {t.name: f"results/{t.name}.npz" for t in plan.tasks.values()}
    summary["cache_keys"] = {t.name: t.key for t in plan.tasks.values()}
    progress("writing report files")
    publish(out, cfg, veh, plan, summary, t0, extra=survival)
    progress(f"report written to {out}/ (report.md, report.html, summary.json)")
    return summary
