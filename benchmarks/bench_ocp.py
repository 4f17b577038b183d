"""Benchmark of the triple-failure OCP: build time, solve time and iterations, default vs --quick.

Run: ``python benchmarks/bench_ocp.py [--gyro-sign physical|paper] [--only quick|default]
[--strategy auto|<a name of ocp.STRATEGIES>] [--hover] [--no-timing | --timing-only]``

Convergence table from every spinning state with no stored guess (``auto``): ``python benchmarks/bench_ocp.py
table [--signs physical,paper] [--default] [--starts K] [--jsonl rows.jsonl]``: the third failure (motor 3)
0.25-2 s after the double failure (2, 4) under the passive controller (the report's delay sweep), the (2, 4)
relaxed hover at Gamma = 1e-3, 0.0019, 0.003, and the same on ``minnie-heavy``; one process per solve.

Also measures, side by side in the same run, one exact-Hessian and one constraint evaluation of the default
NLP with the gcc-compiled interval functions and with the CasADi VM (the ratios are what the jit buys), and
the interval Jacobian and Hessian built flat or by the sub-step chain rule (:mod:`ocp.interval`) for 2 and 8
RK4 sub-steps.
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
    hes, jac = nlp.tr.hess_lag_function, nlp.tr.jac_g_function
    hes(w, [0.0], 1.0, lam)
    t0 = time.perf_counter()
    for _ in range(reps):
        hes(w, [0.0], 1.0, lam)
    th = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        jac(w, [0.0])
    tj = (time.perf_counter() - t0) / reps
    g = nlp.tr.constraint_function
    p = np.zeros(nlp.tr.n_params)
    g(w, p)
    t0 = time.perf_counter()
    for _ in range(reps):
        g(w, p)
    tg = (time.perf_counter() - t0) / reps
    return pb.intervals, build, th, tj, tg


def _interval_method_timing(substeps: int, intervals: int = 313, reps: int = 10):
    """Compile time and mapped evaluation time of the interval Jacobian and Hessian, flat vs sub-step."""
    from ocp.interval import interval_functions
    from relaxhover.jit import compile_function
    from relaxhover.plant import Plant
    from relaxhover.vehicle import load_vehicle

    plant = Plant(load_vehicle("minnie"))
    rng = np.random.default_rng(0)
    x = rng.normal(size=(plant.nx, intervals)) * 0.3
    u = rng.uniform(size=(plant.n_rotors, intervals))
    lam = rng.normal(size=(plant.nx, intervals))
    out = {}
    for method in ("flat", "substep"):
        _, jac, hes = interval_functions(plant.f, np.ones(plant.nx), substeps, method=method)
        row = []
        for fn, last in ((jac, np.zeros_like(x)), (hes, lam)):
            fn, info = compile_function(fn, flags=("-O1",))
            mapped = fn.map(intervals)
            mapped(x, u, 0.02, last)
            t0 = time.perf_counter()
            for _ in range(reps):
                mapped(x, u, 0.02, last)
            row.append(((time.perf_counter() - t0) / reps, None if info["cached"] else info["compile_s"]))
        out[method] = row
    return out


def _print_interval_method_timing():
    """Print :func:`_interval_method_timing` for 2 and 8 sub-steps, with the flat / sub-step ratios."""

    def cell(v):
        return f"{v[0] * 1e3:7.2f} ms (compile {'cached' if v[1] is None else f'{v[1]:.1f} s'})"

    print("interval derivatives, flat SX vs chain rule through the RK4 sub-steps (gcc, 313 intervals):")
    for m in (2, 8):
        t = _interval_method_timing(m)
        for method in ("flat", "substep"):
            print(f"  M={m} {method:7s}: jacobian {cell(t[method][0])}, hessian {cell(t[method][1])}")
        print(f"  M={m} flat / substep time ratio: jacobian {t['flat'][0][0] / t['substep'][0][0]:.2f}, hessian "
              f"{t['flat'][1][0] / t['substep'][1][0]:.2f}")  # fmt: skip
    print()


# ------------------------------------------------------------------ convergence table (spinning states)
TABLE_DELAYS = (0.25, 0.5, 1.0, 1.5, 2.0)
TABLE_GAMMAS = (1e-3, 0.0019, 0.003)


def table_cases(signs=("physical", "paper"), vehicle2="minnie-heavy"):
    """The states of the convergence table: (name, vehicle, gyro sign, Gamma, x0 recipe)."""
    cases = []
    for g in signs:
        for d in TABLE_DELAYS:
            cases.append((f"delay {d:g} s", "minnie", g, 0.0019, ("delay", d)))
        for gam in TABLE_GAMMAS:
            cases.append((f"(2,4) hover G={gam:g}", "minnie", g, gam, ("double", gam)))
        cases.append((f"{vehicle2} (2,4) hover", vehicle2, g, 0.0019, ("double", 0.0019)))
    return cases


def initial_state(vehicle, gyro_sign, damping, recipe, first_failure_s=1.0):
    """Plant state when motor 3 fails: in the (2,4) relaxed hover, or under the passive INDI/WLS controller
    ``d`` s after motors 2 and 4 failed at ``first_failure_s`` in hover (the report's delay sweep)."""
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.simulate import simulate
    from relaxhover.vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    kind, val = recipe
    if kind == "double":
        return solve_equilibrium(veh, failed=(2, 4), gyro_sign=gyro_sign, damping=val).plant_state()
    sim = simulate(
        veh,
        scenario="hover",
        failures=[(2, first_failure_s), (4, first_failure_s)],
        duration=first_failure_s + val,
        damping=damping,
        gyro_sign=gyro_sign,
    )
    i = int(np.argmin(np.abs(sim.t - (first_failure_s + val))))
    x = np.concatenate(
        [sim.velocity_body[i], sim.omega_body[i], sim.quaternion_bg[i], sim.position_ned[i], sim.motor_speed[i]]
    )
    x[6:10] /= np.linalg.norm(x[6:10])
    return x


def run_case(case, quick=True, starts=1, time_budget=900.0):
    """Solve one table case; returns a JSON-able row (wall and CPU time include the guess and the build)."""
    import ocp

    name, vehicle, g, gam, recipe = case
    x0 = initial_state(vehicle, g, gam, recipe)
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"case": name, "vehicle": vehicle, "gyro_sign": g, "damping": gam,
           "spin0": float(np.linalg.norm(x0[3:6]))}  # fmt: skip
    try:
        res = ocp.solve_triple_failure(vehicle, failed=(2, 3, 4), gyro_sign=g, damping=gam, x0=x0, quick=quick,
                                       starts=starts, time_budget=time_budget)  # fmt: skip
        m = res.meta
        row.update(converged=True, passed=bool(m["passed"]), loss=m["max_altitude_loss"],
                   iterations=m["iterations_total"], strategy=m["initialization"]["strategy"],
                   starts=m["starts"], starts_converged=m["starts_converged"], starts_agreeing=m["starts_agreeing"],
                   losses=[s["max_altitude_loss"] for s in m["initialization"]["starts"]],
                   start_errors=[s["error"] for s in m["initialization"]["starts"] if s["error"]],
                   intervals=m["intervals"], accuracy={k: v for k, v in m["accuracy"].items() if k != "pure_stage"},
                   pure_stage=m["accuracy"]["pure_stage"])  # fmt: skip
    except ocp.OcpSolverError as exc:
        row.update(converged=False, error=" ".join(str(exc).split())[:1000])
    row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
    return row


def _bias(acc) -> str:
    """The measured secondary-term bias (m, 2 significant digits), or why it was not measured."""
    if acc["secondary_bias_m"] is None:
        return f"not measured (<= {acc['secondary_bias_bound_m']:.2g} assumed)"
    return f"{acc['secondary_bias_m']:.2g}"


def print_table(rows):
    print(
        f"{'state':24s} {'sign':8s} {'|W0|':>6s} {'conv':>5s} {'loss':>16s} {'resim dm':>9s} {'bias m':>9s} "
        f"{'pure it':>7s} {'wall s':>7s} {'cpu s':>7s} {'iter':>5s} {'agree':>6s}  strategy / reason"
    )
    for r in rows:
        if r["converged"]:
            acc = r["accuracy"]
            print(
                f"{r['case']:24s} {r['gyro_sign']:8s} {r['spin0']:6.1f} {'yes':>5s} {acc['loss_text']:>16s} "
                f"{acc['resim_difference_m']:9.2g} {_bias(acc):>9s} {r['pure_stage']['iterations']:7d} "
                f"{r['wall_s']:7.1f} {r['cpu_s']:7.1f} {r['iterations']:5d} "
                f"{r['starts_agreeing']:>2d}/{r['starts_converged']:<2d}  {r['strategy']} (loss {r['loss']:.4f} m)"
            )
        else:
            print(
                f"{r['case']:24s} {r['gyro_sign']:8s} {r['spin0']:6.1f} {'no':>5s} {'-':>16s} {'-':>9s} {'-':>9s} "
                f"{'-':>7s} {r['wall_s']:7.1f} {r['cpu_s']:7.1f} {'-':>5s} {'-':>6s}  {r['error'][:90]}"
            )


def table_main(argv):
    """``bench_ocp.py table [--signs ..] [--default] [--starts K] [--jsonl FILE] [--only SUBSTRING]``."""
    import json
    import subprocess
    import sys

    ap = argparse.ArgumentParser(prog="bench_ocp.py table")
    ap.add_argument("--signs", default="physical,paper")
    ap.add_argument("--default", action="store_true", help="default grid instead of --quick")
    ap.add_argument("--starts", type=int, default=1)
    ap.add_argument("--only", default=None, help="only cases whose name contains this")
    ap.add_argument("--cases", default=None, help="comma-separated case indices, in this order")
    ap.add_argument("--budget", type=float, default=900.0, help="wall-time safety net per solve, s")
    ap.add_argument("--jsonl", default=None, help="append rows to this file (and print the table of it)")
    ap.add_argument("--case", type=int, default=None, help=argparse.SUPPRESS)  # one case in this process
    ap.add_argument("--markdown", default=None, metavar="ROWS.jsonl",
                    help="print the docs/ocp.md table of earlier rows (no solve)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.markdown:
        with open(args.markdown) as f:
            print(markdown_table([json.loads(ln) for ln in f if ln.strip()]))
        return
    cases = table_cases(tuple(args.signs.split(",")))
    if args.case is not None:
        row = run_case(cases[args.case], quick=not args.default, starts=args.starts, time_budget=args.budget)
        print(json.dumps(row), flush=True)
        return
    rows = []
    order = range(len(cases)) if args.cases is None else [int(i) for i in args.cases.split(",")]
    for i in order:
        c = cases[i]
        if args.only and args.only not in c[0]:
            continue
        # one process per case: one solve at a time, its CPU time measured alone
        cmd = [sys.executable, __file__, "table", "--signs", args.signs, "--starts", str(args.starts),
               "--budget", str(args.budget), "--case", str(i)]  # fmt: skip
        if args.default:
            cmd.append("--default")
        out = subprocess.run(cmd, capture_output=True, text=True)
        line = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
        row = json.loads(line[-1]) if line else {"case": c[0], "gyro_sign": c[2], "spin0": float("nan"),
                                                 "converged": False, "error": out.stderr.strip()[-200:],
                                                 "wall_s": float("nan"), "cpu_s": float("nan")}  # fmt: skip
        rows.append(row)
        if args.jsonl:
            with open(args.jsonl, "a") as f:
                f.write(json.dumps(row) + "\n")
        print_table(rows[-1:])
    print()
    print_table(rows)
    print(
        "(wall and CPU time per solve include the initial state, the guess and the NLP build; timings "
        "depend on the machine load)"
    )


def markdown_table(rows) -> str:
    """The convergence table of docs/ocp.md from ``table`` rows (one line per state)."""
    out = [
        "| state (motor 3 fails) | gyro sign | abs(Omega_0) [rad/s] | converged | optimal loss | re-simulation "
        "difference [m] | secondary bias [m] | wall [s] | CPU [s] | iterations | starts agreeing | first guess "
        "(intervals) / reason |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        head = f"| {r['case']} | {r['gyro_sign']} | {r['spin0']:.1f} |"
        times = f" {r['wall_s']:.0f} | {r['cpu_s']:.0f} |"
        if r["converged"]:
            ok = "yes, re-simulation passed" if r.get("passed") else "yes, re-simulation FAILED"
            acc = r["accuracy"]
            out.append(
                f"{head} {ok} | {acc['loss_text']} | {acc['resim_difference_m']:.1g} | {_bias(acc)} |{times} "
                f"{r['iterations']} | {r['starts_agreeing']}/{r['starts_converged']} | {r['strategy']} "
                f"({r['intervals']}) |"
            )
        else:
            reason = r["error"].replace("no start converged: ", "").replace("|", "/")
            if "none found" in reason:  # the answer, without the physics sentence the docs give below the table
                reason = reason[reason.index("none found") :].split(";")[0]
            out.append(f"{head} no | - | - | - |{times} - | - | {reason} |")
    return "\n".join(out)


def main():
    from ocp.strategies import AUTO, STRATEGIES

    ap = argparse.ArgumentParser()
    ap.add_argument("--gyro-sign", default="physical", choices=("physical", "paper"))
    ap.add_argument("--only", default=None, choices=("quick", "default"))
    ap.add_argument("--strategy", default=AUTO, choices=(AUTO, *STRATEGIES))
    ap.add_argument("--no-timing", action="store_true", help="skip the Hessian timing comparison")
    ap.add_argument("--timing-only", action="store_true", help="only the evaluation timings, no solve")
    ap.add_argument("--hover", action="store_true", help="also try the simultaneous failure from hover")
    ap.add_argument("--hover-budget", type=float, default=900.0, help="time budget of the hover case, s")
    args = ap.parse_args()
    import ocp
    from relaxhover.vehicle import load_vehicle

    rows = {}
    if not args.no_timing:
        print("exact-Hessian / Jacobian / constraint evaluation of the default NLP (minnie, 6 s):")
    for jit in () if args.no_timing else (True, False):
        n, build, th, tj, tg = _hessian_timing(jit)
        rows[jit] = (th, tg)
        print(
            f"  {'gcc jit' if jit else 'CasADi VM':9s}: N={n}, build {build:6.2f} s, hessian {th * 1e3:7.2f} ms, "
            f"jacobian {tj * 1e3:7.2f} ms, constraints {tg * 1e3:7.2f} ms"
        )
    if rows:
        print(f"  VM / jit time ratio: hessian {rows[False][0] / rows[True][0]:.1f}, constraints "
              f"{rows[False][1] / rows[True][1]:.1f}")  # fmt: skip
        print()
    if not args.no_timing:
        _print_interval_method_timing()
    if args.timing_only:
        return
    print(
        f"{'setting':9s} {'N':>5s} {'build s':>8s} {'solve s':>8s} {'wall s':>8s} {'iter final':>10s} "
        f"{'iter total':>10s} {'loss m':>8s} status"
    )
    from relaxhover.equilibrium import solve_equilibrium

    x_dbl = solve_equilibrium(load_vehicle("minnie"), failed=(2, 4), gyro_sign=args.gyro_sign).plant_state()
    for quick in (True, False):
        name = "quick" if quick else "default"
        if args.only and args.only != name:
            continue
        res = ocp.solve_triple_failure(
            "minnie",
            quick=quick,
            gyro_sign=args.gyro_sign,
            x0=x_dbl,
            horizon=4.0,
            strategy="direct" if args.strategy == "auto" else args.strategy,
        )
        _row(f"{name}/d", res.meta)
    if args.hover:
        for quick in (True, False):
            name = "quick" if quick else "default"
            if args.only and args.only != name:
                continue
            try:
                res = ocp.solve_triple_failure(
                    "minnie",
                    gyro_sign=args.gyro_sign,
                    strategy=args.strategy,
                    quick=quick,
                    time_budget=args.hover_budget,
                )
                _row(f"{name}/h", res.meta)
                print(
                    f"          (strategy {res.meta['initialization']['strategy']}, RK4 sub-steps "
                    f"{res.meta['rk4_substeps']}, re-simulation passed: {res.meta['passed']})"
                )
            except ocp.OcpSolverError as exc:
                print(f"{name}/h   not converged within {args.hover_budget:.0f} s: {exc}")
    print("(/d: third failure from the double-failure relaxed hover; /h: simultaneous failure from hover)")


def _row(name, m):
    print(
        f"{name:9s} {m['intervals']:5d} {m['build_time_s']:8.2f} {m['solve_time_s']:8.2f} "
        f"{m['wall_time_s']:8.2f} {m['iterations']:10d} {m['iterations_total']:10d} "
        f"{m['max_altitude_loss']:8.3f} {m['status']}"
    )


if __name__ == "__main__":
    import sys

    if len(sys.argv) > 1 and sys.argv[1] == "table":
        table_main(sys.argv[2:])
    else:
        main()
