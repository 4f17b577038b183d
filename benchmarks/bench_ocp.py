"""Benchmark of the triple-failure OCP: build time, solve time and iterations, default vs --quick.

Run: ``/work/venv/bin/python benchmarks/bench_ocp.py [--gyro-sign physical|paper] [--only quick|default]
[--strategy auto|stored|state|delay] [--store]``

``--strategy state --store`` solves the default problem from scratch (continuation in the initial state)
and stores the optimum as the bundled warm start of :mod:`ocp.store` (``ocp/data``).

Also measures, side by side in the same run, one exact-Hessian evaluation of the default NLP with the
gcc-compiled interval functions and with the CasADi VM (the ratio is what the jit buys).
Target: the default problem solved in under 2 minutes on a 2-core machine.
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
    ap.add_argument("--strategy", default="auto", choices=("auto", "stored", "state", "delay"))
    ap.add_argument("--store", action="store_true", help="store the default optimum as a bundled guess")
    ap.add_argument("--no-timing", action="store_true", help="skip the Hessian timing comparison")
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
    print(f"{'setting':8s} {'N':>5s} {'build s':>8s} {'solve s':>8s} {'wall s':>8s} {'iter final':>10s} "
          f"{'iter total':>10s} {'loss m':>8s} status")
    for quick in (True, False):
        name = "quick" if quick else "default"
        if args.only and args.only != name:
            continue
        res = ocp.solve_triple_failure("minnie", quick=quick, gyro_sign=args.gyro_sign, strategy=args.strategy)
        m = res.meta
        if args.store and not quick:
            from ocp.problem import make_problem
            from ocp.store import DATA_DIR, store_guess

            pb = make_problem(load_vehicle("minnie"), failed=(2, 3, 4), horizon=m["horizon"],
                              intervals=m["intervals"], gyro_sign=args.gyro_sign)
            print("stored", store_guess(pb, res.t, res.state.T, res.duty.T, m, folder=DATA_DIR))
        print(f"{name:8s} {m['intervals']:5d} {m['build_time_s']:8.2f} {m['solve_time_s']:8.2f} "
              f"{m['wall_time_s']:8.2f} {m['iterations']:10d} {m['iterations_total']:10d} "
              f"{m['max_altitude_loss']:8.3f} {m['status']}")


if __name__ == "__main__":
    main()
