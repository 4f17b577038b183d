"""Cost of a closed-loop ``fig7`` run against its duration: the chunked loop vs one whole-run ``mapaccum``.

Usage::

    python benchmarks/bench_simulate.py [--durations 10,100,1000,3600] [--before-max 100] [--no-jit]
                                        [--gyro-sign physical] [--keep-cache]

For every duration of the ladder it prints, side by side, the build time (everything before the CasADi
call: unrolling, for jit also loading the compiled step), the run time (the CasADi calls), the process CPU
time of the run and the real-time factor (simulated s / run s), for

- "before": the whole-run Function of :func:`relaxhover.simulate.build_run_function` (nested
  ``mapaccum`` over all steps, built anew for every duration; only up to ``--before-max`` s because its
  build grows faster than the step count);
- "after": :func:`relaxhover.simulate.run_closed_loop` (a fixed chunk Function built once per
  configuration, called repeatedly; full records kept).

Both in the CasADi VM and with the gcc-compiled step (compile time printed separately, measured in a
fresh cache folder unless ``--keep-cache``). Timings are wall-clock on a possibly shared machine: the CPU
column is the better estimate of the time on an idle machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from relaxhover.control import PassiveController
from relaxhover.failures import failure_arrays
from relaxhover.jit import JIT_FLAGS, compile_function
from relaxhover.loop import call_buffered
from relaxhover.plant import Plant
from relaxhover.scenarios import get_scenario
from relaxhover.simulate import build_run_function, build_step_function, run_closed_loop, substeps_for
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle


def before_run(step, ctrl, trim, fails, duration, n_rotors):
    """Today's whole-run path: build the nested mapaccum for this duration, then one call."""
    ts = ctrl.Ts
    n_rec = int(round(duration / ts)) + 1
    t0 = time.perf_counter()
    run, n_pad = build_run_function(step, n_rec)
    build = time.perf_counter() - t0
    ft, fs = failure_arrays(fails, n_rotors)
    args = [ctrl.initial_state(trim.state, trim.duty), trim.state, np.arange(n_pad) * ts, np.zeros((n_pad, 4))]
    args += [np.tile(ft, (n_pad, 1)), np.tile(fs, (n_pad, 1))]
    c0, t0 = time.process_time(), time.perf_counter()
    out = call_buffered(run, args)
    return build, time.perf_counter() - t0, time.process_time() - c0, out[2][:n_rec]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="10,100,1000,3600", help="comma-separated run lengths, s")
    ap.add_argument("--before-max", type=float, default=100.0, help="longest duration of the 'before' path, s")
    ap.add_argument("--plant-rate", type=float, default=1200.0)
    ap.add_argument("--gyro-sign", default="paper", choices=("physical", "paper"))
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--keep-cache", action="store_true", help="use ~/.cache/relaxhover (compile time may be 0)")
    args = ap.parse_args()
    durations = [float(d) for d in args.durations.split(",")]

    sc = get_scenario("fig7")
    veh = load_vehicle("minnie").with_damping(sc.damping)
    plant = Plant(veh, gyro_sign=args.gyro_sign)
    ctrl = PassiveController(veh)
    m = substeps_for(args.plant_rate, ctrl.Ts)
    trim = hover_trim(veh)
    step = build_step_function(plant, ctrl, m)
    tmp = None if args.keep_cache else tempfile.TemporaryDirectory(prefix="relaxhover-bench-")
    cache = None if tmp is None else tmp.name
    print(
        f"fig7 (failures {', '.join(str(f) for f in sc.failures)}), gyro sign {args.gyro_sign}, plant "
        f"{args.plant_rate:g} Hz ({m} Heun steps per controller step), chunk 400 controller steps"
    )
    modes = ["vm"] + ([] if args.no_jit else ["jit"])
    compile_s = {}
    if "jit" in modes:
        t0 = time.perf_counter()
        step_jit, info = compile_function(step, cache_dir=cache)
        compile_s["before"] = (time.perf_counter() - t0, info["cached"])
        t0 = time.perf_counter()
        run_closed_loop(plant, ctrl, duration=0.01, failures=sc.failures, jit=True, cache_dir=cache)
        compile_s["after"] = (time.perf_counter() - t0, False)
    steps = {"vm": step, "jit": step_jit if "jit" in modes else None}

    hdr = f"{'duration':>9} {'mode':>4} | {'before: build':>13} {'run':>8} {'cpu':>8} {'x RT':>7} |"
    hdr += f" {'after: build':>12} {'run':>8} {'cpu':>8} {'x RT':>7} | {'max |dx|':>9}"
    print()
    print(hdr)
    print("-" * len(hdr))
    for dur in durations:
        for mode in modes:
            jit = mode == "jit"
            # the first call of a configuration builds the chunk Functions; this is the per-duration cost
            t0 = time.perf_counter()
            res = run_closed_loop(plant, ctrl, duration=dur, failures=sc.failures, jit=jit, cache_dir=cache)
            total = time.perf_counter() - t0
            tm = res.meta["timing"]
            a_build, a_run, a_cpu = tm["build_s"], tm["run_s"], tm["cpu_s"]
            line = f"{dur:>9g} {mode:>4} |"
            diff = ""
            if dur <= args.before_max:
                b_build, b_run, b_cpu, xk = before_run(steps[mode], ctrl, trim, sc.failures, dur, veh.n_rotors)
                line += f" {b_build:>13.3f} {b_run:>8.3f} {b_cpu:>8.3f} {dur / b_run:>7.0f} |"
                st = np.hstack(
                    [res.velocity_body, res.omega_body, res.quaternion_bg, res.position_ned, res.motor_speed]
                )
                diff = f" {float(np.nanmax(np.abs(st - xk))):>9.1e}"
            else:
                line += f" {'(skipped)':>13} {'':>8} {'':>8} {'':>7} |"
            line += f" {a_build:>12.3f} {a_run:>8.3f} {a_cpu:>8.3f} {dur / a_run:>7.0f} |{diff}"
            print(line + f"   (after, whole call {total:.2f} s)")
            del res
    print()
    for k, (sec, cached) in compile_s.items():
        print(f"jit compile, {k} (gcc {' '.join(JIT_FLAGS)}): {sec:.1f} s{' (cached)' if cached else ''}")
    print("build = unrolling before the CasADi call (before: per duration; after: the chunk Functions, once per")
    print("configuration and remainder length), run = the CasADi calls, cpu = their process CPU time,")
    print("x RT = simulated s / run s; max |dx| = largest state difference after vs before (0 = bit-identical)")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine)")


if __name__ == "__main__":
    main()
