"""Cost of the exported C controller step: us per step, code size, work sizes, FLOPs, Cortex-M4F estimate.

Usage::

    python benchmarks/bench_export.py [--reps 5] [--vehicle minnie] [--out FILE]

Exports the controller (``relaxhover.export.export_controller``, test vectors of the paper-sign Fig. 7
run), compiles it with gcc at -O2 and -O3, in double and single precision, and replays the 2000 test
vectors ``--reps`` times through each build (a loop in C; best of the passes). Side by side: the same
steps in the CasADi VM (``map`` over the vectors, one call). Also reports the object sizes (``size``),
the work sizes and the stack frames (``gcc -fstack-usage``), the instruction counts per kind in the best
(1 WLS iteration), typical (mean over the 10 s paper-sign Fig. 7 run) and worst case (the iteration cap)
with the share of the WLS iterations, the single-precision accuracy (one step, and the whole closed loop
in C) and the Cortex-M4F estimate of :mod:`relaxhover.export.cost` for the three cases.

The result is one Markdown block, printed on standard output or written to ``--out``: the benchmark
section of docs/export.md, stored as ``docs/results/export/bench_export.txt`` by
``python -m tools.docgen make export.bench`` and rendered into the page by ``python -m tools.docgen write``.
Progress and the machine load go to standard error.

Timings are wall-clock on a shared machine and noisy under load; the load average is reported.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from relaxhover.control import PassiveController
from relaxhover.export import (
    COUNT_KINDS,
    M4F_DOUBLE,
    M4F_SINGLE,
    build_harness,
    cortex_m4f_estimate,
    export_controller,
    has_conditionals,
    plant_step_function,
    read_vectors_csv,
    text_size,
    wls_cost_cases,
    wls_share,
)
from relaxhover.export.harness import find_compiler
from relaxhover.failures import failure_arrays
from relaxhover.scenarios import get_scenario
from relaxhover.simulate import simulate
from relaxhover.trim import hover_trim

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


def stack_frames(src_dir, prefix, real, tmp):
    """Sum of the stack frames of all functions of ``prefix.c`` (gcc -O2 -fstack-usage), bytes.

    No generated function is recursive and each appears at most once on a call chain, so the sum bounds
    the deepest chain from above. Returns ``(sum, largest frame, number of functions, all static)``.
    """
    import subprocess

    cc = find_compiler()
    obj = Path(tmp) / f"su_{real}.o"
    cmd = [cc, "-std=c99", "-O2", "-fstack-usage", f"-D{prefix.upper()}_REAL={real}", f"-I{src_dir}"]
    subprocess.run([*cmd, "-c", str(Path(src_dir) / f"{prefix}.c"), "-o", str(obj)], check=True, cwd=tmp)
    rows = [line.split("\t") for line in obj.with_suffix(".su").read_text().splitlines() if line.strip()]
    sizes = [int(r[1]) for r in rows]
    return sum(sizes), max(sizes), len(sizes), all(r[2].strip() == "static" for r in rows)


def main():
    """Run the benchmark; print its Markdown block (or write it to ``--out``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--vehicle", default="minnie")
    ap.add_argument("--out", metavar="FILE", help="write the Markdown block to FILE (default: standard output)")
    args = ap.parse_args()

    lines = []

    def say(s=""):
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

        # the load goes to standard error only, not into the block of the docs
        print(f"(load average {load:.1f} on {os.cpu_count()} cores while measuring)", file=sys.stderr, flush=True)
        say(f"Measured by `benchmarks/bench_export.py` on {platform.processor() or platform.machine()}, ")
        say(f"gcc (wall clock, best of {args.reps} passes of the {n} test vectors). Export took {t_export:.0f} s.")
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
        w = res.work
        su = {real: stack_frames(res.out, PREFIX, real, tmp) for real in ("double", "float")}
        say(
            f"Ratio VM / C -O2 double: {us_vm / (1e6 * builds[('-O2', 'double')][1]):.1f}x. "
            f"Work: {w['sz_arg']} argument and {w['sz_res']} result pointers, {w['sz_iw']} integers, "
            f"{w['sz_w']} reals of work array (on the stack of `{PREFIX}_step`). Stack frames (gcc -O2 "
            f"-fstack-usage, x86-64, {su['double'][2]} functions): at most {su['double'][0]} B in double and "
            f"{su['float'][0]} B in float for the whole call chain (sum of all frames; largest frame "
            f"{su['double'][1]} B / {su['float'][1]} B)."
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

        # typical WLS iterations: the whole 10 s paper-sign Fig. 7 run of the simulator
        sim = simulate(args.vehicle, "fig7", gyro_sign="paper")
        its = np.asarray(sim.wls_iterations, dtype=float)
        cases = wls_cost_cases(ctrl, its)
        order = [c for c in ("best", "typical", "worst") if c in cases]
        share = wls_share(ctrl)
        early = has_conditionals(ctrl.step)
        vec_its = diag[:, man["names"]["diag"].index("wls_iterations")]
        if early:
            say(
                f"WLS with early exit (cap {ctrl.wls_max_iter}): the cost depends on the iterations used. Fig. 7 "
                f"(paper sign, 10 s, {its.size} steps): mean {its.mean():.2f} iterations, at most {int(its.max())}, "
                f"1 iteration in {100 * np.mean(its == 1):.0f} % of the steps, at the cap in "
                f"{100 * np.mean(its == ctrl.wls_max_iter):.1f} %; the 2000 test vectors: mean {vec_its.mean():.2f}. "
                f"The timings above replay the test vectors (their mix of iterations)."
            )
        else:
            say(f"WLS unrolled ({ctrl.wls_max_iter} iterations, branch-free): every step costs the same.")
        say()
        say("Operations executed per step (calls into the nested WLS Functions followed along the path):")
        say()
        head = " | ".join(f"{c} ({cases[c]['iterations']:.3g} it.)" for c in order)
        say(f"| kind | {head} | M4F float cycles each | M4F double cycles each |")
        say("|---|" + "---|" * len(order) + "---|---|")
        for k in COUNT_KINDS:
            vals = " | ".join(f"{cases[c]['counts'][k]:.0f}" for c in order)
            say(f"| {k} | {vals} | {M4F_SINGLE[k]} | {M4F_DOUBLE[k]} |")
        tot = " | ".join(f"{cases[c]['counts']['total']:.0f}" for c in order)
        say(f"| total | {tot} | | |")
        say(
            f"| (load/store per computing instruction) | {' | '.join('-' for _ in order)} | {M4F_SINGLE['memory']} "
            f"| {M4F_DOUBLE['memory']} |"
        )
        say()
        pct = 100 * share["wls_iterations_total"] / share["total"]
        say(
            f"WLS: {share['per_iteration']} operations per active-set iteration"
            + (" (a nested iteration with its call, conditional and copies)" if early else " (unrolled)")
            + f"; {share['iterations']} iterations = {share['wls_iterations_total']} ({pct:.0f} % of the worst-case "
            f"step); the rest of the controller and the allocation set-up: {share['rest']}."
        )
        say()
        say("Cortex-M4F at 168 MHz (estimate from the counts; assumptions in the section above):")
        say()
        say(
            "| case | WLS iterations | float: cycles | float: us (share of 2.5 ms) | double: cycles "
            "| double: us (share) |"
        )
        say("|---|---|---|---|---|---|")
        for c in order:
            e1 = cortex_m4f_estimate(cases[c]["counts"], "single", period_s=ts)
            e2 = cortex_m4f_estimate(cases[c]["counts"], "double", period_s=ts)
            say(
                f"| {c} | {cases[c]['iterations']:.3g} | {e1['cycles']:.3g} | {e1['time_us']:.0f} "
                f"({100 * e1['fraction_of_period']:.0f} %) | {e2['cycles']:.3g} | {e2['time_us']:.0f} "
                f"({100 * e2['fraction_of_period']:.0f} %) |"
            )
        say()

    block = "\n".join(lines).rstrip() + "\n"
    if args.out:
        Path(args.out).write_text(block)
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(block)


if __name__ == "__main__":
    main()
