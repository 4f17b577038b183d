"""Run one triple-failure OCP from a slow-spin state of the convergence table and print a JSON row.

Physical gyro sign, minnie, motor 3 fails at t = 0 after the double failure (2, 4). The states are those of
``benchmarks/bench_ocp.py table`` (``table_cases``, ``initial_state``). One solve per process; the row holds
the wall and the CPU (``time.process_time``) time of the whole call, including the state and the guess.

Run from the repository root: ``python research/slowspin_run.py --case "delay 0.5 s" --strategy pulse``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def main(argv=None):
    """Parse the arguments, solve once, print (and optionally append) the JSON row."""
    from bench_ocp import initial_state, table_cases

    import ocp

    ap = argparse.ArgumentParser()
    ap.add_argument("--case", required=True, help='table case name, e.g. "delay 0.5 s"')
    ap.add_argument("--sign", default="physical")
    ap.add_argument("--strategy", default="auto")
    ap.add_argument("--horizon", type=float, default=None)
    ap.add_argument("--starts", type=int, default=1)
    ap.add_argument("--budget", type=float, default=600.0)
    ap.add_argument("--full", action="store_true", help="default grid instead of quick")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--jsonl", default=None)
    args = ap.parse_args(argv)
    case = next(c for c in table_cases((args.sign,)) if c[0] == args.case)
    name, vehicle, g, gam, recipe = case
    x0 = initial_state(vehicle, g, gam, recipe)
    row = {"case": name, "sign": g, "strategy": args.strategy, "horizon": args.horizon or 6.0,
           "spin0": float(np.linalg.norm(x0[3:6]))}  # fmt: skip
    prog = None
    if args.progress:

        def prog(msg):
            m = re.search(r" iter +(\d+) ", msg)
            if m is None or int(m.group(1)) % 100 == 0:
                print(f"{time.perf_counter() - t0:7.1f} {msg}", file=sys.stderr, flush=True)

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = ocp.solve_triple_failure(vehicle, failed=(2, 3, 4), gyro_sign=g, damping=gam, x0=x0,
                                       quick=not args.full, horizon=args.horizon, strategy=args.strategy,
                                       starts=args.starts, time_budget=args.budget, progress=prog)  # fmt: skip
        m = res.meta
        row.update(converged=True, passed=bool(m["passed"]), loss=m["max_altitude_loss"],
                   iterations=m["iterations_total"], used=m["initialization"]["strategy"],
                   intervals=m["intervals"])  # fmt: skip
        row["stages"] = [(s.get("kind"), s.get("value"), s.get("iterations"), s.get("status"))
                         for s in m["initialization"]["stages"]]  # fmt: skip
    except ocp.OcpSolverError as exc:
        row.update(converged=False, error=" ".join(str(exc).split())[:400])
    row.update(wall_s=round(time.perf_counter() - t0, 1), cpu_s=round(time.process_time() - c0, 1))
    print(json.dumps(row), flush=True)
    if args.jsonl:
        with open(args.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
