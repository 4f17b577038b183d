"""Throughput of closed-loop scenario batches: one mapped CasADi call per chunk vs one run at a time.

Usage::

    python benchmarks/bench_sweep.py [--runs 1000] [--duration 10] [--threads 2] [--before-runs 20]
                                     [--no-jit] [--keep-cache]

Scenarios: the ``fig7`` failures (2 and 4 at 1 s) with the third failure delayed over 0.5 .. 2.5 s and the
damping Gamma over 1e-3 .. 3e-3 N m s/rad, both gyro signs, 1200 Hz plant. Printed side by side:

- "before": one run at a time through the whole-run Function of
  :func:`relaxhover.simulate.build_run_function` (built once for the duration and reused, jit step), the
  path of a per-run process pool; ``--before-runs`` runs are timed and the rate extrapolated;
- "after": :func:`relaxhover.batch.run_batch` (all runs in one mapped call per 400-step chunk, metrics
  accumulated in the compiled loop, ``--threads`` threads);
- the single-run real-time factor: the whole-run jit call vs :func:`relaxhover.simulate.run_closed_loop`.

Targets (2 cores, compile excluded and printed separately): 1000 runs of 10 s in under 10 s; a single jit
run at >= 1000x real time. Wall times on a shared machine are noisy; the CPU columns are per-process CPU
time (all threads).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from relaxhover.batch import RunSpec, passive_controller, run_batch
from relaxhover.failures import failure_arrays, validate_failures
from relaxhover.jit import compile_function
from relaxhover.loop import call_buffered
from relaxhover.plant import Plant
from relaxhover.simulate import build_run_function, build_step_function, run_closed_loop, substeps_for
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle


def make_specs(runs):
    """Grid over the delay of the third failure, the damping and the gyro sign (cycled to ``runs``)."""
    delays = np.linspace(0.5, 2.5, 25)
    gammas = np.linspace(1e-3, 3e-3, 20)
    specs = []
    for i in range(runs):
        d, g, s = delays[i % 25], gammas[(i // 25) % 20], ("paper", "physical")[(i // 500) % 2]
        specs.append(RunSpec(failures=("2@1", "4@1", f"3@{1 + d:.6g}"), damping=float(g), gyro_sign=s))
    return specs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--before-runs", type=int, default=20)
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--keep-cache", action="store_true")
    args = ap.parse_args()
    jit = not args.no_jit
    tmp = None if args.keep_cache else tempfile.TemporaryDirectory(prefix="relaxhover-bench-")
    cache = None if tmp is None else tmp.name
    dur = args.duration
    specs = make_specs(args.runs)
    veh = load_vehicle("minnie")
    ctrl = passive_controller(veh)
    m = substeps_for(1200.0, ctrl.Ts)
    n_rec = int(round(dur / ctrl.Ts)) + 1
    print(f"{args.runs} runs x {dur:g} s at 1200 Hz ({'jit' if jit else 'VM'}), {args.threads} threads")

    # ---- before: one run at a time, whole-run Function per duration (built once), jit step
    t0 = time.perf_counter()
    steps = {}
    for sign in ("paper", "physical"):
        st = build_step_function(Plant(veh.with_damping(1e-3), gyro_sign=sign), ctrl, m)
        steps[sign] = st
    build_b = time.perf_counter() - t0
    t0 = time.perf_counter()
    if jit:
        steps = {k: compile_function(v, cache_dir=cache)[0] for k, v in steps.items()}
    compile_b = time.perf_counter() - t0
    t0 = time.perf_counter()
    runs_b = {k: build_run_function(v, n_rec) for k, v in steps.items()}
    build_b += time.perf_counter() - t0
    trim = hover_trim(veh)
    xc0 = ctrl.initial_state(trim.state, trim.duty)
    # the first runs of the grid all have Gamma = 1e-3 and the paper sign, the constants of the old step
    nb = min(args.before_runs, len(specs), 25)
    c0, t0 = time.process_time(), time.perf_counter()
    for s in specs[:nb]:
        run, n_pad = runs_b[s.gyro_sign]
        ft, fs = failure_arrays(validate_failures(s.failures, 4), 4)
        call_buffered(
            run,
            [xc0, trim.state, np.arange(n_pad) * ctrl.Ts, np.zeros((n_pad, 4)), np.tile(ft, (n_pad, 1)),
             np.tile(fs, (n_pad, 1))],
        )  # fmt: skip
    wall_b = (time.perf_counter() - t0) / nb * len(specs)
    cpu_b = (time.process_time() - c0) / nb * len(specs)

    # ---- after: warm-up (compile, build the chunk Functions), then the timed batch
    t0 = time.perf_counter()
    warm = run_batch(veh, specs[:1], duration=0.01, jit=jit, cache_dir=cache, threads=1)
    compile_a = warm.meta["timing"]["compile_s"]
    t0 = time.perf_counter()
    res = run_batch(veh, specs, duration=dur, jit=jit, cache_dir=cache, threads=args.threads)
    wall_a = time.perf_counter() - t0
    tm = res.meta["timing"]

    same = run_batch(veh, specs[:nb], duration=dur, jit=jit, cache_dir=cache, threads=1)
    same_cpu = same.meta["timing"]["cpu_s"]
    same_wall = same.meta["timing"]["run_s"]
    check = run_batch(veh, specs[:: max(1, len(specs) // 20)], duration=dur, jit=jit, cache_dir=cache, threads=1)
    sub = res.lost[:: max(1, len(specs) // 20)]
    bitwise = np.array_equal(check.lost, sub) and np.array_equal(
        check.max_altitude_loss, res.max_altitude_loss[:: max(1, len(specs) // 20)]
    )

    # ---- single run: whole-run call vs chunked run_closed_loop
    plant = Plant(veh.with_damping(0.0019), gyro_sign="paper")
    run, n_pad = runs_b["paper"]
    ft, fs = failure_arrays(validate_failures(("2@1", "4@1", "3@2"), 4), 4)
    single_args = [xc0, trim.state, np.arange(n_pad) * ctrl.Ts, np.zeros((n_pad, 4))]
    single_args += [np.tile(ft, (n_pad, 1)), np.tile(fs, (n_pad, 1))]
    best_b = best_a = cpu_sb = cpu_sa = float("inf")
    run_closed_loop(plant, ctrl, duration=dur, failures=("2@1", "4@1", "3@2"), jit=jit, cache_dir=cache)
    for _ in range(3):
        c0, t0 = time.process_time(), time.perf_counter()
        call_buffered(run, single_args)
        best_b, cpu_sb = min(best_b, time.perf_counter() - t0), min(cpu_sb, time.process_time() - c0)
        r = run_closed_loop(plant, ctrl, duration=dur, failures=("2@1", "4@1", "3@2"), jit=jit, cache_dir=cache)
        best_a, cpu_sa = min(best_a, r.meta["timing"]["run_s"]), min(cpu_sa, r.meta["timing"]["cpu_s"])

    sim = len(specs) * dur
    print()
    print(f"{'':<44}{'before':>14}{'after':>14}{'ratio':>9}")
    rows = [
        (f"{len(specs)} runs, wall [s] (compile excluded)", wall_b, wall_a),
        (f"{len(specs)} runs, CPU [s] (all threads)", cpu_b, tm["cpu_s"]),
        (f"the same {nb} runs, 1 thread, CPU [s]", cpu_b / len(specs) * nb, same_cpu),
        (f"the same {nb} runs, 1 thread, wall [s]", wall_b / len(specs) * nb, same_wall),
        ("runs per second (wall)", len(specs) / wall_b, len(specs) / wall_a),
        ("aggregate real-time factor (wall)", sim / wall_b, sim / wall_a),
        (f"single run {dur:g} s, x real time (wall, best of 3)", dur / best_b, dur / best_a),
        (f"single run {dur:g} s, x real time (CPU)", dur / cpu_sb, dur / cpu_sa),
    ]
    for name, b, a in rows:
        ratio = (b / a) if "[s]" in name else (a / b)
        print(f"{name:<44}{b:>14.2f}{a:>14.2f}{ratio:>8.1f}x")
    print()
    print(f"after: build {tm['build_s']:.2f} s, CasADi calls {tm['run_s']:.2f} s, groups {tm['groups']}, "
          f"lost {int(res.lost.sum())} of {len(res)}")  # fmt: skip
    print(f"every {max(1, len(specs) // 20)}th run recomputed in a batch of 20 (1 thread): "
          f"{'bit-identical' if bitwise else 'DIFFERENT'}")  # fmt: skip
    print(f"compile (gcc, excluded above): before {compile_b:.1f} s, after {compile_a:.1f} s; "
          f"before build (whole-run unrolling) {build_b:.2f} s")  # fmt: skip
    ok_batch = "met" if wall_a < 10 else "NOT met"
    ok_single = "met" if dur / best_a >= 1000 else "NOT met"
    print(f"targets (wall): {len(specs)} x {dur:g} s under 10 s -> {ok_batch} ({wall_a:.1f} s); "
          f"single jit run >= 1000x -> {ok_single} ({dur / best_a:.0f}x)")  # fmt: skip
    print(f"(CPU-time equivalents: {len(specs)} runs {tm['cpu_s']:.1f} CPU-s on {args.threads} threads, single run "
          f"{dur / cpu_sa:.0f}x; on a loaded machine the wall time exceeds the CPU time)")  # fmt: skip
    load = os.getloadavg()[0]
    print(f"load average at the end: {load:.2f} on {os.cpu_count()} cores (shared machine: timings noisy)")


if __name__ == "__main__":
    main()
