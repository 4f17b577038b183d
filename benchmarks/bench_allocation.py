"""Cost of the WLS allocation and of the closed-loop step, per solver variant, CasADi VM and gcc jit.

Usage::

    python benchmarks/bench_allocation.py [--duration 10] [--gyro-sign physical] [--repeats 5]
                                          [--problems 2000] [--no-jit] [--keep-cache]

Variants, side by side in one run:

- ``before``: the previous branch-free formulation of the active-set iteration (every select a full
  ``if_else``, one-hot arg-min by selects, two divisions per bound distance, a select in the Householder
  scale), all iterations unrolled; reproduced below for the comparison;
- ``unrolled``: the current iteration, all ``wls_max_iter`` iterations unrolled (``wls_early_exit=False``);
- ``early exit``: the default, iterations after convergence skipped by a call node of nested conditionals;
- ``early exit + warm``: also started from the previous step's working set (``wls_warm_start=True``).

Printed: SX instruction counts (load-independent; for early exit the iterations inside the call node are
not counted, only the first one), microseconds per WLS solve on random G1-like problems (one mapped call),
and for a ``fig7`` run (controller + 3 Heun plant steps per 2.5 ms controller step at 1200 Hz): us per
controller step, the real-time factor, the iteration statistics and the largest deviation from ``before``.
The first three variants perform the same floating-point operations on every value that matters and agree
bit for bit; the warm start agrees with them to rounding per allocation, and a run that amplifies rounding
(a lost, tumbling vehicle) then follows its own trajectory. The gcc compile time is printed separately.
Wall times on a shared 2-core machine are noisy (best of ``--repeats``); the instruction counts are not.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import casadi as ca
import numpy as np

import relaxhover.control.controller as controller_module
from relaxhover.control import ControllerParams, PassiveController, control_effectiveness
from relaxhover.control.allocation import EPS, wls_function, wls_solve_sx
from relaxhover.jit import compile_function
from relaxhover.plant import Plant
from relaxhover.scenarios import get_scenario
from relaxhover.simulate import build_step_function, run_closed_loop
from relaxhover.vehicle import load_vehicle

VARIANTS = {
    "before": None,
    "unrolled": {"wls_early_exit": False},
    "early exit": {},
    "early exit + warm": {"wls_warm_start": True},
}


# ------------------------------------------------------------------------------------ previous formulation
def _householder_before(rows, rhs):
    R = [list(row) for row in rows]
    y = list(rhs)
    nr, m = len(R), len(R[0])
    for j in range(m):
        col = [R[i][j] for i in range(j, nr)]
        normx = ca.sqrt(sum(c * c for c in col))
        x0 = col[0]
        alpha = ca.if_else(x0 >= 0, -normx, normx)
        v = [x0 - alpha] + col[1:]
        vtv = 2.0 * normx * (normx + ca.fabs(x0))
        beta = ca.if_else(vtv > 0, 2.0 / vtv, 0.0)
        for c in range(j + 1, m):
            s = beta * sum(v[i - j] * R[i][c] for i in range(j, nr))
            for i in range(j, nr):
                R[i][c] = R[i][c] - s * v[i - j]
        s = beta * sum(v[i - j] * y[i] for i in range(j, nr))
        for i in range(j, nr):
            y[i] = y[i] - s * v[i - j]
        R[j][j] = alpha
    p = [None] * m
    for j in reversed(range(m)):
        acc = y[j] - sum((R[j][c] * p[c] for c in range(j + 1, m)), ca.SX(0))
        p[j] = acc / R[j][j]
    return p


def _argmin_before(vals):
    best = vals[0]
    onehot = [ca.SX(1.0)] + [ca.SX(0.0)] * (len(vals) - 1)
    for i in range(1, len(vals)):
        c = vals[i] < best
        best = ca.if_else(c, vals[i], best)
        onehot = [ca.if_else(c, 1.0 if j == i else 0.0, onehot[j]) for j in range(len(vals))]
    return best, onehot


def wls_before(B, v, umin, umax, Wv, Wu, ud, gamma, n_iter, tol=EPS, W0=None, early_exit=False):
    """The previous unrolled SX solver (cold start only), with the signature of ``wls_solve_sx``."""
    B = ca.SX(B)
    k, m = B.shape
    sg = ca.sqrt(gamma)
    wv = ca.SX(Wv)
    wu = np.broadcast_to(np.asarray(Wu, dtype=float), (m,)) if not isinstance(Wu, ca.SX) else Wu
    A = [[sg * wv[i] * B[i, j] for j in range(m)] for i in range(k)]
    A += [[(ca.SX(wu[i]) if i == j else ca.SX(0.0)) for j in range(m)] for i in range(m)]
    b = [sg * wv[i] * v[i] for i in range(k)] + [wu[i] * ud[i] for i in range(m)]
    lo, hi = [umin[i] for i in range(m)], [umax[i] for i in range(m)]
    u = [(lo[i] + hi[i]) / 2 for i in range(m)]
    W = [ca.SX(0.0)] * m
    done, iters, nr = ca.SX(0.0), ca.SX(0.0), k + m

    def nz(e):
        return not (isinstance(e, ca.SX) and e.is_zero())

    def residual(uu):
        return [b[r] - sum(A[r][j] * uu[j] for j in range(m) if nz(A[r][j])) for r in range(nr)]

    for _ in range(n_iter):
        free = [ca.if_else(W[i] == 0, 1.0, 0.0) for i in range(m)]
        d = residual(u)
        rows = [[A[r][j] * free[j] for j in range(m)] for r in range(k)]
        rows += [
            [(A[k + i][i] * free[i] + (1 - free[i])) if i == j else ca.SX(0.0) for j in range(m)] for i in range(m)
        ]
        rhs = d[:k] + [d[k + i] * free[i] for i in range(m)]
        p = [pi * fi for pi, fi in zip(_householder_before(rows, rhs), free, strict=True)]
        u_opt = [u[i] + p[i] for i in range(m)]
        n_inf = sum(free[i] * ca.if_else(ca.logic_or(u_opt[i] < lo[i], u_opt[i] > hi[i]), 1.0, 0.0) for i in range(m))
        infeasible = n_inf > 0
        d1 = residual(u_opt)
        lam = [W[j] * sum(A[r][j] * d1[r] for r in range(nr) if nz(A[r][j])) for j in range(m)]
        optimal = sum(ca.if_else(lam[j] >= -tol, 0.0, 1.0) for j in range(m)) == 0
        _, neg = _argmin_before(lam)
        W_feas = [ca.if_else(optimal, W[j], W[j] * (1 - neg[j])) for j in range(m)]
        dist = []
        for i in range(m):
            dl = (lo[i] - u[i]) / ca.if_else(p[i] < 0, p[i], -1.0)
            dh = (hi[i] - u[i]) / ca.if_else(p[i] > 0, p[i], 1.0)
            dist.append(ca.if_else(free[i] * (p[i] < 0), dl, ca.if_else(free[i] * (p[i] > 0), dh, 1.0)))
        alpha, blk = _argmin_before(dist)
        sgn = [ca.if_else(p[i] < 0, -1.0, 1.0) for i in range(m)]
        u_inf = [ca.if_else(blk[i], ca.if_else(p[i] < 0, lo[i], hi[i]), u[i] + alpha * p[i]) for i in range(m)]
        W_inf = [ca.if_else(blk[i], sgn[i], W[i]) for i in range(m)]
        active = 1 - done
        u = [ca.if_else(active, ca.if_else(infeasible, u_inf[i], u_opt[i]), u[i]) for i in range(m)]
        W = [ca.if_else(active, ca.if_else(infeasible, W_inf[i], W_feas[i]), W[i]) for i in range(m)]
        done = ca.if_else(done, 1.0, ca.if_else(infeasible, 0.0, ca.if_else(optimal, 1.0, 0.0)))
        iters = iters + active
    return ca.vertcat(*u), ca.vertcat(*W), iters, done


# ------------------------------------------------------------------------------------ helpers
def best_of(fn, repeats):
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def make_controller(veh, variant):
    """PassiveController of a variant (``before``: the previous solver patched in for this build only)."""
    if VARIANTS[variant] is None:
        controller_module.wls_solve_sx = wls_before
        try:
            return PassiveController(veh, ControllerParams(wls_early_exit=False))
        finally:
            controller_module.wls_solve_sx = wls_solve_sx
    return PassiveController(veh, ControllerParams(**VARIANTS[variant]))


def random_problems(n, seed=1):
    """G1-like problems (minnie's effectiveness, random scaling, demands and bounds), stacked for ``map``."""
    rng = np.random.default_rng(seed)
    p = ControllerParams()
    eff = control_effectiveness(load_vehicle("minnie"))
    base = eff.ny_du_red + eff.ny_du_dt / p.ts
    cols = {key: [] for key in ("B", "v", "umin", "umax", "Wv", "Wu", "ud", "gamma")}
    for _ in range(n):
        x_ref = rng.uniform(0.1, 1.0, 4)
        wv = np.array(p.w_v)
        wv[3] += rng.uniform(0, 300)
        cols["B"].append(base * rng.uniform(0.3, 3.0, size=(1, 4)) * rng.uniform(0.8, 1.2, size=(4, 4)))
        cols["v"].append(rng.normal(size=4) * np.array([300.0, 300.0, 60.0, 15.0]) * rng.choice([0.1, 1.0, 5.0]))
        cols["umin"].append(p.u_min - x_ref)
        cols["umax"].append(p.u_max - x_ref)
        cols["Wv"].append(wv)
        cols["Wu"].append(np.ones(4))
        cols["ud"].append(p.u_d - x_ref)
        cols["gamma"].append(np.array([p.gamma]))
    return [np.hstack(cols["B"])] + [np.column_stack(cols[k]) for k in list(cols)[1:]]


def wls_alone(variant, cap):
    if variant == "before":
        syms = [ca.SX.sym("B", 4, 4)] + [ca.SX.sym(nm, 4) for nm in ("v", "umin", "umax", "Wv", "Wu", "ud")]
        syms.append(ca.SX.sym("gamma"))
        u, _, it, conv = wls_before(*syms, cap)
        return ca.Function("wls_alloc", syms, [u, it, conv])
    return wls_function(4, 4, cap, early_exit=variant != "unrolled")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--gyro-sign", default="physical", choices=("physical", "paper"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--problems", type=int, default=2000)
    ap.add_argument("--no-jit", action="store_true")
    ap.add_argument("--keep-cache", action="store_true", help="use ~/.cache/relaxhover (compile time may be 0)")
    args = ap.parse_args()
    jit = not args.no_jit
    tmp = None if args.keep_cache else tempfile.TemporaryDirectory(prefix="relaxhover-bench-")
    cache = None if tmp is None else tmp.name
    sc = get_scenario("fig7")
    veh = load_vehicle("minnie").with_damping(sc.damping)
    plant = Plant(veh, gyro_sign=args.gyro_sign)
    cap = ControllerParams().wls_iterations_for(4)
    names = list(VARIANTS)
    print(
        f"WLS cap {cap}; fig7 {args.duration:g} s, gyro sign {args.gyro_sign}, plant 1200 Hz (3 Heun steps per "
        f"controller step); best of {args.repeats}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )

    # ---- WLS alone on random problems
    data = random_problems(args.problems)
    wls = {v: wls_alone(v, cap) for v in names[:3]}
    it_ref = None
    rows_wls = {}
    for v, f in wls.items():
        fm = f.map(args.problems)
        out = fm(*data)
        it_ref = np.array(out[1]).ravel() if it_ref is None else it_ref
        t_vm = best_of(lambda fm=fm: fm(*data), args.repeats) / args.problems
        t_jit = c_s = float("nan")
        if jit:  # the mapped Function is compiled as a whole (a C loop over the problems)
            t0 = time.perf_counter()
            fjm, info = compile_function(fm, cache_dir=cache)
            c_s = time.perf_counter() - t0
            t_jit = best_of(lambda fjm=fjm: fjm(*data), args.repeats) / args.problems if info["jit"] else t_jit
        rows_wls[v] = (f.n_instructions(), t_vm * 1e6, t_jit * 1e6, c_s)
    print(
        f"\nWLS alone, {args.problems} random G1-like problems (iterations used: mean {it_ref.mean():.2f}, "
        f"max {it_ref.max():.0f})"
    )
    print(f"{'':<22}" + "".join(f"{v:>18}" for v in rows_wls))
    for j, label in enumerate(["SX instructions", "VM us per solve", "jit us per solve", "gcc compile [s]"]):
        fmt = "{:>18.0f}" if j == 0 else "{:>18.2f}"
        print(f"{label:<22}" + "".join(fmt.format(r[j]) for r in rows_wls.values()))

    # ---- closed-loop fig7 run
    rows, ref = {}, None
    for v in names:
        ctrl = make_controller(veh, v)
        step = build_step_function(plant, ctrl, 3)
        kw = dict(duration=args.duration, failures=sc.failures, step_function=step, cache_dir=cache)
        r_vm = run_closed_loop(plant, ctrl, **kw)
        t_vm = min(run_closed_loop(plant, ctrl, **kw).meta["timing"]["run_s"] for _ in range(args.repeats))
        t_jit = cpu_jit = c_s = float("nan")
        r = r_vm
        if jit:
            r = run_closed_loop(plant, ctrl, jit=True, **kw)
            c_s = r.meta["timing"]["compile_s"]
            timings = [run_closed_loop(plant, ctrl, jit=True, **kw).meta["timing"] for _ in range(args.repeats)]
            t_jit = min(tm["run_s"] for tm in timings)
            cpu_jit = min(tm.get("cpu_s", np.nan) for tm in timings)
        n = r.t.size
        ref = r if ref is None else ref
        dev = max(
            float(np.max(np.abs(getattr(r, k) - getattr(ref, k))))
            for k in ("position_ned", "omega_body", "quaternion_bg", "motor_speed", "duty_command")
        )
        it = r.wls_iterations
        rows[v] = [
            ctrl.step.n_instructions(),
            step.n_instructions(),
            t_vm / n * 1e6,
            t_jit / n * 1e6,
            args.duration / t_jit,
            args.duration / cpu_jit,
            c_s,
            it.mean(),
            it.max(),
            int(np.sum(r.wls_converged < 0.5)),
            dev,
        ]
    print(f"\nclosed loop fig7 {args.duration:g} s ({n} controller steps)")
    print(f"{'':<34}" + "".join(f"{v:>18}" for v in rows))
    labels = [
        ("controller step SX instructions", "{:>18.0f}"),
        ("closed-loop step SX instructions", "{:>18.0f}"),
        ("VM us per controller step", "{:>18.2f}"),
        ("jit us per controller step", "{:>18.3f}"),
        ("jit x real time (wall)", "{:>18.0f}"),
        ("jit x real time (CPU time)", "{:>18.0f}"),
        ("gcc compile [s]", "{:>18.1f}"),
        ("WLS iterations, mean", "{:>18.2f}"),
        ("WLS iterations, max", "{:>18.0f}"),
        ("steps not converged", "{:>18d}"),
        ("max |state - before|", "{:>18.2e}"),
    ]
    for j, (label, fmt) in enumerate(labels):
        print(f"{label:<34}" + "".join(fmt.format(r[j]) for r in rows.values()))
    if jit:
        best = rows["early exit"][4]
        print(
            f"\ntarget single jit run >= 1000x real time (default solver): "
            f"{'met' if best >= 1000 else 'NOT met'} ({best:.0f}x; before {rows['before'][4]:.0f}x)"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
