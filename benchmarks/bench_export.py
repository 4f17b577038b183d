"""Cost of the exported C controller step: us per step, code size, work sizes, FLOPs, Cortex-M4F estimate.

Usage::

    python benchmarks/bench_export.py [--reps 5] [--no-docs] [--vehicle minnie]

Exports the controller (``relaxhover.export.export_controller``, test vectors of the paper-sign Fig. 7
run), compiles it with gcc at -O2 and -O3, in double and single precision, and replays the 2000 test
vectors ``--reps`` times through each build (a loop in C; best of the passes). Side by side: the same
steps in the CasADi VM (``map`` over the vectors, one call). Also prints the object sizes (``size``),
the work sizes, the SX instruction counts per kind with the share of the unrolled WLS iterations, the
single-precision accuracy (one step, and the whole closed loop in C) and the Cortex-M4F estimate of
:mod:`relaxhover.export.cost`. Unless ``--no-docs`` it rewrites the generated block of docs/export.md.

Timings are wall-clock on a shared machine and noisy under load; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import tempfile
import time
from pathlib import Path

import numpy as np

from relaxhover.control import PassiveController
from relaxhover.export import (
    build_harness,
    cortex_m4f_estimate,
    export_controller,
    op_counts,
    plant_step_function,
    read_vectors_csv,
    text_size,
    wls_share,
)
from relaxhover.failures import failure_arrays
from relaxhover.scenarios import get_scenario
from relaxhover.trim import hover_trim

DOCS = Path(__file__).resolve().parents[1] / "docs" / "export.md"
BEGIN, END = "<!-- bench_export:begin -->", "<!-- bench_export:end -->"
PREFIX = "relaxhover_ctrl"


def split(data, s):
    """Split test-vector rows into x_ctrl, meas, sticks, u_cmd, x_ctrl_next, diag."""
    o, parts = 2, []
    for n in (s["nx"], s["nm"], s["ns"], s["nu"], s["nx"], s["nd"]):
        parts.append(data[:, o : o + n])
        o += n
    return parts


def scaled_dev(c, e):
    """Max |c - e| / (1 + max_k |e|) per column, over all columns."""
    return float(np.max(np.abs(c - e) / (1.0 + np.max(np.abs(e), axis=0))))


def main():
    """Run the benchmark and print (and document) the results."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--vehicle", default="minnie")
    ap.add_argument("--no-docs", action="store_true", help="do not rewrite the generated block of docs/export.md")
    args = ap.parse_args()

    lines = []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        res = export_controller(tmp / "exp", args.vehicle, prefix=PREFIX, check=False)
        t_export = time.perf_counter() - t0
        s, man = res.sizes, res.manifest
        ts = man["ts"]
        _, data = read_vectors_csv(res.out / "test_vectors.csv")
        xc, meas, st, u, xn, diag = split(data, s)
        n = xc.shape[0]
        ctrl = PassiveController(args.vehicle)

        # CasADi VM, same steps, one call
        xp = np.zeros((n, s["plant_nx"]))
        xp[:, res.meas_index] = meas
        fmap = ctrl.step.map(n)
        best_vm = float("inf")
        for _ in range(max(1, args.reps)):
            t1 = time.perf_counter()
            fmap(xc.T, xp.T, st.T)
            best_vm = min(best_vm, time.perf_counter() - t1)
        us_vm = 1e6 * best_vm / n

        say(f"Measured by `benchmarks/bench_export.py` on {platform.processor() or platform.machine()}, ")
        say(f"gcc, load average {load:.1f} on {os.cpu_count()} cores (wall clock, best of {args.reps} passes of")
        say(f"the {n} test vectors; noisy under load). Export took {t_export:.0f} s.")
        say()
        say(f"| build | us per step | share of the {1e3 * ts:g} ms period | text [bytes] | max deviation |")
        say("|---|---|---|---|---|")
        builds, builds_s = {}, {}
        veh = ctrl.vehicle.with_damping(get_scenario("fig7").damping)
        plant = plant_step_function(veh, "paper", ts, 1200.0, f"{PREFIX}_plant")
        for opt in ("-O2", "-O3"):
            for real in ("double", "float"):
                flags = ("-std=c99", opt, "-Wall", "-Wextra", "-Werror")
                t1 = time.perf_counter()
                h = build_harness(
                    res.out,
                    tmp / f"b{opt}{real}",
                    prefix=PREFIX,
                    sizes=s,
                    meas_index=res.meas_index,
                    flags=flags,
                    real=real,
                    plant=plant if opt == "-O2" else None,
                )
                t_build = time.perf_counter() - t1
                cu, cxn, cd = h.replay(xc, meas, st)
                per = min(h.bench(xc, meas, st, 1) for _ in range(max(1, args.reps)))
                size = text_size(h.core_object)
                if real == "double":
                    dev = max(float(np.max(np.abs(c - e))) for c, e in ((cu, u), (cxn, xn), (cd, diag)))
                    dtxt = f"{dev:.3g} (abs)"
                else:
                    dev = max(scaled_dev(c, e) for c, e in ((cu, u), (cxn, xn), (cd, diag)))
                    dtxt = f"{dev:.2g} (scaled), u_cmd {np.max(np.abs(cu - u)):.2g} (abs)"
                builds[(opt, real)] = (h, per, size, dev)
                builds_s[(opt, real)] = t_build
                say(f"| gcc {opt} {real} | {1e6 * per:.2f} | {100 * per / ts:.3f} % | {size['text']} | {dtxt} |")
        say(f"| CasADi VM (map, double) | {us_vm:.2f} | {100e-6 * us_vm / ts:.3f} % | - | reference |")
        say()
        say(
            "Text sizes are of the position-independent (-fPIC) objects. Compile times: "
            + ", ".join(f"{o} {r} {t:.0f} s" for (o, r), t in builds_s.items())
            + "."
        )
        say(
            f"Ratio VM / C -O2 double: {us_vm / (1e6 * builds[('-O2', 'double')][1]):.1f}x. "
            f"Work: {res.work['sz_arg']} argument and {res.work['sz_res']} result pointers, {res.work['sz_iw']} "
            f"integers, {res.work['sz_w']} reals of work array; {res.work['registers']} real registers held as "
            f"locals of the step (~{8 * (res.work['registers'] + 3 * s['nx'])} B of stack in double)."
        )
        say()

        # closed loop in C, double and float, against each other (double = simulate, bit for bit)
        tr = hover_trim(veh)
        ft, fs = failure_arrays(get_scenario("fig7").failures, ctrl.n)
        n_cl = int(round(get_scenario("fig7").duration / ts)) + 1
        xc0 = ctrl.initial_state(tr.state, tr.duty)
        xd, ud = builds[("-O2", "double")][0].closed_loop(n_cl, tr.state, xc0, np.zeros((n_cl, 4)), ft, fs, ts)
        xf, uf = builds[("-O2", "float")][0].closed_loop(n_cl, tr.state, xc0, np.zeros((n_cl, 4)), ft, fs, ts)
        z = slice(12, 13)
        say(
            f"Closed loop in C, Fig. 7, paper gyro sign, 10 s: largest altitude below the start {xd[:, z].max():.4f} m "
            f"with the double step, {xf[:, z].max():.4f} m with the float step (largest |u_double - u_float| "
            f"{np.max(np.abs(ud - uf)):.2g} duty; states {np.max(np.abs(xd - xf)):.2g} at most)."
        )
        say()

        ops = op_counts(ctrl.step)
        share = wls_share(ctrl.vehicle, ctrl.params)
        say(f"SX instructions of the step: {ops['total']} ({ops['flops']} arithmetic):")
        say()
        say("| kind | count | M4F float cycles each | M4F double cycles each |")
        say("|---|---|---|---|")
        from relaxhover.export import M4F_DOUBLE, M4F_SINGLE

        for k in (
            "add",
            "mul",
            "div",
            "sqrt",
            "abs",
            "compare",
            "select",
            "minmax",
            "round",
            "transcendental",
            "constant",
            "move",
            "other",
        ):
            say(f"| {k} | {ops[k]} | {M4F_SINGLE[k]} | {M4F_DOUBLE[k]} |")
        say(f"| (load/store per instruction) | - | {M4F_SINGLE['memory']} | {M4F_DOUBLE['memory']} |")
        say()
        pct = 100 * share["wls_iterations_total"] / share["total"]
        say(
            f"WLS: {share['per_iteration']} instructions per unrolled active-set iteration, "
            f"{share['iterations']} iterations = {share['wls_iterations_total']} ({pct:.0f} % of the step); "
            f"the rest of the controller and the allocation set-up: {share['rest']}."
        )
        say()
        say("Cortex-M4F at 168 MHz (estimate from the counts; assumptions in the section above):")
        say()
        say("| precision | cycles | us per step | share of 2.5 ms | of which WLS iterations |")
        say("|---|---|---|---|---|")
        for prec in ("single", "double"):
            est = cortex_m4f_estimate(ops, prec, period_s=ts)
            say(
                f"| {prec} | {est['cycles']:.3g} | {est['time_us']:.0f} | {100 * est['fraction_of_period']:.0f} % | "
                f"~{pct:.0f} % |"
            )
        say()

    if not args.no_docs:
        text = DOCS.read_text() if DOCS.is_file() else f"{BEGIN}\n{END}\n"
        block = BEGIN + "\n" + "\n".join(lines).rstrip() + "\n" + END
        text = re.sub(re.escape(BEGIN) + r".*?" + re.escape(END), lambda m: block, text, flags=re.S)
        DOCS.write_text(text)
        print(f"wrote {DOCS}")


if __name__ == "__main__":
    main()
