"""Benchmark of the triple-failure OCP: build time, solve time and iterations, default vs --quick.

Run: ``/work/venv/bin/python benchmarks/bench_ocp.py [--gyro-sign physical|paper] [--only quick|default]
[--strategy auto|stored|pulse|state|delay] [--hover] [--no-timing]``

Also measures, side by side in the same run, one exact-Hessian evaluation of the default NLP with the
gcc-compiled interval functions and with the CasADi VM (the ratio is what the jit buys).
Target: the default problem solved in under 2 minutes on a 2-core machine.

Cases: ``/d``, the triple failure at a delayed third failure (motors 2, 4 failed earlier, vehicle in their
relaxed hover, motor 3 fails at t = 0; strategy ``direct``), 4 s horizon; ``/h`` (with ``--hover``), the
simultaneous failure from the hover trim, 6 s horizon (``auto``: the bundled warm start if there is one,
else the pulse search; ``--strategy pulse`` solves from scratch). Both at the default (10 intervals per
revolution) and ``--quick`` (8 per revolution) resolutions. To bundle a new from-hover optimum as a warm
start, solve it with ``relaxhover ocp ... --out R.npz`` and run ``benchmarks/store_guess.py R.npz``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _hessian_timing(jit: bool, reps: int = 10):
    from ocp.nlp import OcpNlp
    from ocp.problem import make_problem
    from relaxhover.vehicle import load_vehicle

    pb = make_problem(load_vehicle("minnie"), failed=(2, 3, 4), horizon=6.0)
    t0 = time.perf_counter()
    nlp = OcpNlp(pb, jit=jit)
    build = time.perf_counter() - t0
    u = np.tile(pb.equilibrium.duty[:, None], (1, pb.intervals))
    w = nlp.tr.pack(nlp.rollout(u), u, [0.0])
    lam = np.random.default_rng(0).normal(size=nlp.tr.ng)
    hes, jac = nlp.tr._derivs["hess_lag"], nlp.tr._derivs["jac_g"]
    hes(w, [0.0], 1.0, lam)
    t0 = time.perf_counter()
    for _ in range(reps):
        hes(w, [0.0], 1.0, lam)
    th = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        jac(w, [0.0])
    tj = (time.perf_counter() - t0) / reps
    return pb.intervals, build, th, tj


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--gyro-sign", default="physical", choices=("physical", "paper"))
    ap.add_argument("--only", default=None, choices=("quick", "default"))
    ap.add_argument("--strategy", default="auto", choices=("auto", "stored", "pulse", "state", "delay"))
    ap.add_argument("--no-timing", action="store_true", help="skip the Hessian timing comparison")
    ap.add_argument("--hover", action="store_true", help="also try the simultaneous failure from hover")
    ap.add_argument("--hover-budget", type=float, default=900.0, help="time budget of the hover case, s")
    args = ap.parse_args()
    import ocp
    from relaxhover.vehicle import load_vehicle

    rows = {}
    if not args.no_timing:
        print("exact-Hessian / Jacobian evaluation of the default NLP (minnie, 6 s):")
    for jit in (() if args.no_timing else (True, False)):
        n, build, th, tj = _hessian_timing(jit)
        rows[jit] = th
        print(f"  {'gcc jit' if jit else 'CasADi VM':9s}: N={n}, build {build:6.2f} s, hessian {th * 1e3:7.2f} ms, "
              f"jacobian {tj * 1e3:7.2f} ms")
    if rows:
        print(f"  VM / jit hessian time ratio: {rows[False] / rows[True]:.1f}")
        print()
    print(f"{'setting':9s} {'N':>5s} {'build s':>8s} {'solve s':>8s} {'wall s':>8s} {'iter final':>10s} "
          f"{'iter total':>10s} {'loss m':>8s} status")
    from relaxhover.equilibrium import solve_equilibrium

    x_dbl = solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign=args.gyro_sign).plant_state()
    for quick in (True, False):
        name = "quick" if quick else "default"
        if args.only and args.only != name:
            continue
        res = ocp.solve_triple_failure("minnie", quick=quick, gyro_sign=args.gyro_sign, x0=x_dbl, horizon=4.0,
                                       strategy="direct" if args.strategy == "auto" else args.strategy)
        _row(f"{name}/d", res.meta)
    if args.hover:
        for quick in (True, False):
            name = "quick" if quick else "default"
            if args.only and args.only != name:
                continue
            try:
                res = ocp.solve_triple_failure("minnie", gyro_sign=args.gyro_sign, strategy=args.strategy,
                                               quick=quick, time_budget=args.hover_budget)
                _row(f"{name}/h", res.meta)
                print(f"          (strategy {res.meta['initialization']['strategy']}, RK4 sub-steps "
                      f"{res.meta['rk4_substeps']}, re-simulation passed: {res.meta['passed']})")
            except ocp.OcpSolverError as exc:
                print(f"{name}/h   not converged within {args.hover_budget:.0f} s: {exc}")
    print("(/d: third failure from the double-failure relaxed hover; /h: simultaneous failure from hover)")


def _row(name, m):
    print(f"{name:9s} {m['intervals']:5d} {m['build_time_s']:8.2f} {m['solve_time_s']:8.2f} "
          f"{m['wall_time_s']:8.2f} {m['iterations']:10d} {m['iterations_total']:10d} "
          f"{m['max_altitude_loss']:8.3f} {m['status']}")


if __name__ == "__main__":
    main()
