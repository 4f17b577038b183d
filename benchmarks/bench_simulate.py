"""Real-time factor of a 10 s ``fig7`` closed-loop run: CasADi VM vs gcc jit vs a Python per-step loop.

Usage::

    python benchmarks/bench_simulate.py [--duration 10] [--plant-rate 1200] [--gyro-sign physical]
                                        [--repeats 3] [--keep-cache]

All three variants evaluate the same per-controller-step Function (controller step + failure factors
+ Heun substeps); VM and jit unroll it with ``mapaccum`` in one call, the loop calls it once per step
from Python. The jit compile time is measured in a fresh cache folder (unless ``--keep-cache``) and
printed separately. Targets on a 2-core machine: jit >= 500x real time, VM >= 30x.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import casadi as ca
import numpy as np

from relaxhover.control import PassiveController
from relaxhover.failures import failure_arrays
from relaxhover.plant import Plant
from relaxhover.scenarios import get_scenario
from relaxhover.simulate import (
    JIT_FLAGS,
    build_step_function,
    compile_function,
    run_closed_loop,
    substeps_for,
)
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle

CPU = {}


def best_of(fn, repeats, tag=None):
    """(best wall time, output of that run); the CPU time of the best run goes to ``CPU[tag]``."""
    best, out = float("inf"), None
    for _ in range(max(1, repeats)):
        c0 = time.process_time()
        t0 = time.perf_counter()
        res = fn()
        dt = time.perf_counter() - t0
        dc = time.process_time() - c0
        if dt < best:
            best, out = dt, res
            CPU[tag] = dc
    return best, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--plant-rate", type=float, default=1200.0)
    ap.add_argument("--gyro-sign", default="physical", choices=("physical", "paper"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--keep-cache", action="store_true", help="use ~/.cache/relaxhover (compile time may be 0)")
    args = ap.parse_args()

    sc = get_scenario("fig7")
    veh = load_vehicle("minnie").with_damping(sc.damping)
    plant = Plant(veh, gyro_sign=args.gyro_sign)
    t0 = time.perf_counter()
    ctrl = PassiveController(veh)
    t_ctrl = time.perf_counter() - t0
    m = substeps_for(args.plant_rate, ctrl.Ts)
    t0 = time.perf_counter()
    step = build_step_function(plant, ctrl, m)
    t_step = time.perf_counter() - t0
    print(f"fig7, {args.duration:g} s, plant {args.plant_rate:g} Hz ({m} Heun steps per controller step), "
          f"gyro sign {args.gyro_sign}")
    print(f"controller build {t_ctrl:.2f} s, closed-loop step Function build {t_step:.2f} s, "
          f"{step.n_instructions()} SX instructions per controller step")

    kw = dict(duration=args.duration, failures=sc.failures, plant_rate=args.plant_rate, step_function=step)
    t0 = time.perf_counter()
    run_closed_loop(plant, ctrl, **kw)  # cold: also unrolls the mapaccum (cached for the warm runs)
    cold_vm = time.perf_counter() - t0
    t_vm, r_vm = best_of(lambda: run_closed_loop(plant, ctrl, **kw), args.repeats, "vm")
    run_vm = r_vm.meta["timing"]["run_s"]

    tmp = None if args.keep_cache else tempfile.TemporaryDirectory(prefix="relaxhover-bench-")
    cache = None if tmp is None else tmp.name
    t0 = time.perf_counter()
    _, info = compile_function(step, cache_dir=cache)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    r_cold = run_closed_loop(plant, ctrl, jit=True, cache_dir=cache, **kw)  # loads the .so, unrolls
    cold_jit = time.perf_counter() - t0
    assert r_cold.meta["timing"]["jit"], "jit fell back to the VM"
    t_jit, r_jit = best_of(
        lambda: run_closed_loop(plant, ctrl, jit=True, cache_dir=cache, **kw), args.repeats, "jit"
    )
    run_jit = r_jit.meta["timing"]["run_s"]

    # the same step Function called once per controller step from Python (what the toolkit never does)
    trim = hover_trim(veh)
    xc = ca.DM(ctrl.initial_state(trim.state, trim.duty))
    x = ca.DM(trim.state)
    ftime, fslew = (ca.DM(a) for a in failure_arrays(sc.failures, veh.n_rotors))
    sticks = ca.DM.zeros(4)
    n_rec = int(round(args.duration / ctrl.Ts)) + 1

    def loop():
        xc_, x_ = xc, x
        xs = np.empty((n_rec, plant.nx))
        for k in range(n_rec):
            out = step(xc_, x_, k * ctrl.Ts, sticks, ftime, fslew)
            xs[k] = np.asarray(out[2]).ravel()
            xc_, x_ = out[0], out[1]
        return xs

    t_loop, xs_loop = best_of(loop, 1, "loop")
    st_vm = np.hstack([r_vm.velocity_body, r_vm.omega_body, r_vm.quaternion_bg, r_vm.position_ned, r_vm.motor_speed])
    st_jit = np.hstack(
        [r_jit.velocity_body, r_jit.omega_body, r_jit.quaternion_bg, r_jit.position_ned, r_jit.motor_speed]
    )
    d_loop = float(np.nanmax(np.abs(xs_loop - st_vm)))
    d_jit = float(np.nanmax(np.abs(st_jit - st_vm)))

    sim = args.duration
    print()
    hdr = ["cold [s]", "warm [s]", "call [s]", "cpu [s]", "x RT warm", "x RT call", "x RT cpu"]
    print(f"{'variant':<27}" + "".join(f"{h:>10}" for h in hdr))
    rows = [
        ("VM, one mapaccum call", cold_vm, t_vm, run_vm, CPU["vm"]),
        ("jit (gcc), one call", cold_jit, t_jit, run_jit, CPU["jit"]),
        ("Python loop, VM per step", t_loop, t_loop, t_loop, CPU["loop"]),
    ]
    for name, cold, warm, call, cpu in rows:
        print(
            f"{name:<27}{cold:>10.3f}{warm:>10.3f}{call:>10.3f}{cpu:>10.3f}"
            f"{sim / warm:>10.0f}{sim / call:>10.0f}{sim / cpu:>10.0f}"
        )
    print()
    state = "cached" if info["cached"] else "fresh build"
    print(f"jit compile (gcc {' '.join(JIT_FLAGS)}): {t_compile:.1f} s ({state})")
    print(f"ratios (warm): jit/VM {t_vm / t_jit:.1f}x faster, VM/loop {t_loop / t_vm:.1f}x faster")
    print(f"max |state difference|: jit vs VM {d_jit:.2e}, loop vs VM {d_loop:.2e}")
    print("cold = first run_closed_loop (unrolls the mapaccum; jit: loads the .so), warm = best of repeats")
    print("(reuses the unrolled Function), call = the CasADi call alone; cpu = process CPU time of the warm run")
    print("(all single-threaded; on a loaded machine cpu is the better estimate of the unloaded wall time)")
    try:
        import os

        print(f"load average during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    except OSError:
        pass
    if tmp is not None:
        tmp.cleanup()
    print(f"targets: jit >= 500x ({'met' if sim / t_jit >= 500 else 'NOT met'} warm), "
          f"VM >= 30x ({'met' if sim / t_vm >= 30 else 'NOT met'} warm)")


if __name__ == "__main__":
    main()
