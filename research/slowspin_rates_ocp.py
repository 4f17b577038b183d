"""Can the body rates reach the relaxed hover's at all from a slow-spin state? (rates-only relaxation).

The body rates and the rotor speeds form a closed subsystem (``relaxhover.plant.rotational_dynamics``:
Euler's equations with the rotor wrench and the motor law, paper Eqs. 7-9; no attitude, velocity or
position). The terminal body rates and working-rotor speed of the triple-failure OCP are those of the
relaxed hover, so reaching them on this subsystem within the horizon is a *necessary* condition for the
OCP to be feasible (it drops the attitude, vertical-speed and altitude parts).

This script solves, from the plant state of a convergence-table case (all four rotor speeds, motor 3
still turning when it fails at t = 0, motors 2 and 4 already stopped), the least-squares problem

    min  |Omega(T) - Omega_eq|^2 + 1e-4 (w_1(T) - w_1,eq)^2 + 1e-3 sum (u_{k+1} - u_k)^2

over the duty ``u`` of rotor 1 in [0, 1] (others 0), multiple shooting, ``h`` = 20 ms intervals with 8 RK4
sub-steps, from several first guesses (constant duties, seeded random piecewise-constant profiles, full
duty then the relaxed-hover duty). The smallest terminal error of the converged local minima is printed;
zero (below 0.1 rad/s) means the rates can be brought to the relaxed hover and the duty is a candidate
spin-up for the full OCP; a clearly positive minimum from every start is evidence (not proof) that no
feasible point of the OCP exists on that horizon.

Outcome: neither the least-squares form nor the continuation (``--continuation``) is reliable here: from the
delay 1.5 s state, where the relaxed-hover LQR recovers, the least-squares starts end in flat-spin local minima
(51-214 rad/s) and the continuation stalls at alpha = 0.125, so their failures are no evidence.

Run from the repository root, e.g. ``python research/slowspin_rates_ocp.py --case "delay 0.5 s" --horizons 6,10``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def subsystem(case_name, sign="physical"):
    """Return ``(step_fn factory inputs)``: vehicle (with damping), gyro sign, x0 = (Omega, w), Omega_eq, w_eq, u_eq."""
    from bench_ocp import initial_state, table_cases

    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.vehicle import load_vehicle

    case = next(c for c in table_cases((sign,)) if c[0] == case_name)
    _, vehicle, g, gam, recipe = case
    x0 = initial_state(vehicle, g, gam, recipe)
    veh = load_vehicle(vehicle).with_damping(gam)
    eq = solve_equilibrium(veh, failed=(2, 3, 4), gyro_sign=g)
    n = veh.n_rotors
    z0 = np.concatenate([x0[3:6], x0[13 : 13 + n]])
    return veh, g, z0, np.asarray(eq.omega_body), float(eq.rotor_speed[0]), float(eq.duty[0])


def make_step(veh, sign, h, substeps):
    """RK4 step ``F(z[3+n], u1) -> z`` of the rates subsystem with rotor 1's duty ``u1`` (others 0)."""
    from relaxhover.jit import rk4_interval
    from relaxhover.plant import rotational_dynamics

    n = veh.n_rotors
    z = ca.SX.sym("z", 3 + n)
    u1 = ca.SX.sym("u1")
    u = ca.vertcat(u1, ca.SX.zeros(n - 1))

    def f(zz, uu):
        od, wd, _ = rotational_dynamics(veh, zz[:3], zz[3:], uu, sign)
        return ca.vertcat(od, wd)

    return ca.Function("rates_step", [z, u1], [rk4_interval(f, z, u, h, substeps)])


def rollout(step, z0, u):
    """States ``(3+n, len(u)+1)`` under the duty sequence ``u``."""
    xs = np.array(step.mapaccum(len(u))(z0, np.asarray(u, float)[None, :]))
    return np.hstack([z0[:, None], xs])


def solve_ls(step, z0, om_eq, w_eq, u0, max_iter=1000):
    """Least-squares terminal problem (module docstring) from duty guess ``u0``; returns a dict."""
    nz = z0.size
    n = len(u0)
    sc = ca.DM([1.0, 1.0, 1.0] + [100.0] * (nz - 3))
    X = ca.MX.sym("X", nz, n + 1)
    U = ca.MX.sym("U", 1, n)
    Xs = X * ca.repmat(sc, 1, n + 1)
    defect = (step.map(n)(Xs[:, :-1], U) - Xs[:, 1:]) / ca.repmat(sc, 1, n)
    e_om = Xs[:3, -1] - ca.DM(om_eq)
    e_w = Xs[3, -1] - w_eq
    J = ca.sumsqr(e_om) + 1e-4 * e_w**2 + 1e-3 * ca.sumsqr(U[:, 1:] - U[:, :-1])
    g = ca.vertcat(ca.vec(defect), Xs[:, 0] - ca.DM(z0))
    opts = {"ipopt": {"max_iter": max_iter, "print_level": 0, "tol": 1e-8}, "print_time": False}
    solver = ca.nlpsol("rates_ls", "ipopt", {"x": ca.veccat(X, U), "f": J, "g": g}, opts)
    xg = rollout(step, z0, u0)
    w0 = np.concatenate([(xg / sc.full()).T.ravel(), u0])
    lbx = np.concatenate([np.full(nz * (n + 1), -np.inf), np.zeros(n)])
    ubx = np.concatenate([np.full(nz * (n + 1), np.inf), np.ones(n)])
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    st = solver.stats()
    w = np.array(sol["x"]).ravel()
    u = w[nz * (n + 1) :]
    x = rollout(step, z0, u)  # re-simulate (defects are ~0 at a converged point)
    err = float(np.linalg.norm(x[:3, -1] - om_eq))
    return {"status": st["return_status"], "iterations": int(st["iter_count"]), "rate_error": err,
            "w_error": float(x[3, -1] - w_eq), "final_rates": x[:3, -1].tolist(), "u": u,
            "max_spin": float(np.max(np.linalg.norm(x[:3], axis=0)))}  # fmt: skip


def feasibility_solver(step, nz, n, om_eq, w_eq, tol_om=0.01, tol_w=0.1, max_iter=500):
    """Hard terminal relaxed-hover rates from a parametric initial state ``z0`` (min 1e-3 sum du^2).

    Returns ``solve(z0, x_guess (nz, n+1), u_guess (n,)) -> (success, status, iterations, x, u)``. Rotor
    speeds are bounded below by 0 only for the working rotor (the stopped ones stay at 0 exactly).
    """
    sc = ca.DM([1.0, 1.0, 1.0] + [100.0] * (nz - 3))
    X = ca.MX.sym("X", nz, n + 1)
    U = ca.MX.sym("U", 1, n)
    Z0 = ca.MX.sym("Z0", nz)
    Xs = X * ca.repmat(sc, 1, n + 1)
    defect = (step.map(n)(Xs[:, :-1], U) - Xs[:, 1:]) / ca.repmat(sc, 1, n)
    e = ca.vertcat((Xs[:3, -1] - ca.DM(om_eq)) / tol_om, (Xs[3, -1] - w_eq) / tol_w)
    J = 1e-3 * ca.sumsqr(U[:, 1:] - U[:, :-1])
    g = ca.vertcat(ca.vec(defect), Xs[:, 0] - Z0, e)
    ng = g.shape[0]
    solver = ca.nlpsol("rates_feas", "ipopt", {"x": ca.veccat(X, U), "f": J, "g": g, "p": Z0},
                       {"ipopt": {"max_iter": max_iter, "print_level": 0, "tol": 1e-6,
                                  "warm_start_init_point": "yes"}, "print_time": False})  # fmt: skip
    lbx = np.concatenate([np.full(nz * (n + 1), -np.inf), np.zeros(n)])
    ubx = np.concatenate([np.full(nz * (n + 1), np.inf), np.ones(n)])
    lbg = np.concatenate([np.zeros(ng - 4), -np.ones(4)])
    ubg = np.concatenate([np.zeros(ng - 4), np.ones(4)])

    def solve(z0, xg, ug, lam=None):
        w0 = np.concatenate([(xg / sc.full()).T.ravel(), ug])
        kw = {} if lam is None else {"lam_g0": lam[0], "lam_x0": lam[1]}
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=z0, **kw)
        st = solver.stats()
        w = np.array(sol["x"]).ravel()
        x = (w[: nz * (n + 1)].reshape(n + 1, nz).T) * sc.full()
        lam = (np.array(sol["lam_g"]).ravel(), np.array(sol["lam_x"]).ravel())
        return bool(st["success"]), st["return_status"], int(st["iter_count"]), x, w[nz * (n + 1) :], lam

    return solve


def rates_continuation(step, z0, z_eq, u_eq, om_eq, w_eq, n, min_step=2e-3, max_stages=80):
    """Continuation in the initial rates state from the relaxed hover (alpha = 1) to ``z0`` (alpha = 0).

    Stage alpha solves :func:`feasibility_solver` from ``z(alpha) = alpha z_eq + (1 - alpha) z0``,
    warm-started from the last converged stage (its trajectory with the new initial state); a failed step
    is halved down to ``min_step``. Returns the rows of the stages and the smallest converged alpha.
    """
    solve = feasibility_solver(step, z0.size, n, om_eq, w_eq)
    u = np.full(n, u_eq)
    x = rollout(step, z_eq, u)
    lam = None
    a_ok, a_try, rows = 1.0, 1.0, []
    da = 0.1
    best = None
    for _ in range(max_stages):
        za = a_try * z_eq + (1 - a_try) * z0
        xg = x.copy()
        xg[:, 0] = za
        ok, status, it, xs, us, lm = solve(za, xg, u, lam)
        rows.append({"alpha": a_try, "success": ok, "status": status, "iterations": it,
                     "r0": float(za[2]), "w3_0": float(za[5]) if za.size > 5 else None})  # fmt: skip
        if ok:
            a_ok, x, u, lam, best = a_try, xs, us, lm, (xs, us)
            if a_ok == 0.0:
                break
            a_try = max(0.0, a_ok - da)
        else:
            da /= 2
            if da < min_step:
                break
            a_try = a_ok - da
    return rows, a_ok, best


def guesses(n, h, u_eq, seed=0, n_random=4):
    """Named first guesses of rotor 1's duty on ``n`` intervals of ``h`` s."""
    out = {f"const {d:g}": np.full(n, d) for d in (0.2, 0.45, u_eq, 1.0)}
    k = int(round(0.5 / h))
    u = np.full(n, u_eq)
    u[:k] = 1.0
    out["full 0.5 s, then u_eq"] = u
    u = np.full(n, u_eq)
    u[: int(round(1.0 / h))] = np.linspace(0.2, u_eq, int(round(1.0 / h)))
    out["ramp 0.2->u_eq 1 s"] = u
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        u = np.empty(n)
        k = 0
        while k < n:
            k2 = min(n, k + int(rng.integers(2, 30)))
            u[k:k2] = rng.uniform()
            k = k2
        out[f"random {i}"] = u
    return out


def main(argv=None):
    """Solve the rates-only problem for each horizon and guess; print and append JSON rows."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", required=True)
    ap.add_argument("--horizons", default="6")
    ap.add_argument("--h", type=float, default=0.02)
    ap.add_argument("--substeps", type=int, default=8)
    ap.add_argument("--random", type=int, default=4)
    ap.add_argument("--jsonl", default=None)
    ap.add_argument("--continuation", action="store_true", help="rates-only state continuation instead")
    ap.add_argument("--save-best", default=None, help="npz with the best duty (per horizon suffix)")
    args = ap.parse_args(argv)
    veh, sign, z0, om_eq, w_eq, u_eq = subsystem(args.case)
    step = make_step(veh, sign, args.h, args.substeps)
    if args.continuation:
        z_eq = np.concatenate([om_eq, [w_eq], np.zeros(z0.size - 4)])
        for T in (float(s) for s in args.horizons.split(",")):
            n = int(round(T / args.h))
            t0, c0 = time.perf_counter(), time.process_time()
            rows, a_min, _ = rates_continuation(step, z0, z_eq, u_eq, om_eq, w_eq, n)
            za = a_min * z_eq + (1 - a_min) * z0
            out = {"case": args.case, "mode": "continuation", "horizon": T, "alpha_min": a_min,
                   "reached_x0": a_min == 0.0, "r0_at_alpha_min": float(za[2]), "z_at_alpha_min": za.round(2).tolist(),
                   "stages": len(rows), "last_fail": next((r for r in rows[::-1] if not r["success"]), None),
                   "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}  # fmt: skip
            print(json.dumps(out), flush=True)
            if args.jsonl:
                with open(args.jsonl, "a") as f:
                    f.write(json.dumps(out) + "\n")
        return
    for T in (float(s) for s in args.horizons.split(",")):
        n = int(round(T / args.h))
        t0, c0 = time.perf_counter(), time.process_time()
        rows = []
        for name, u0 in guesses(n, args.h, u_eq, n_random=args.random).items():
            r = solve_ls(step, z0, om_eq, w_eq, u0)
            r["guess"] = name
            rows.append(r)
            print(f"{args.case} T={T:g} {name:24s} {r['status']:28s} it {r['iterations']:5d} rate error "
                  f"{r['rate_error']:8.3f} rad/s  final {np.round(r['final_rates'], 2)}  max|Om| "
                  f"{r['max_spin']:.0f}", flush=True)  # fmt: skip
        best = min(rows, key=lambda r: r["rate_error"])
        out = {"case": args.case, "horizon": T, "h": args.h, "substeps": args.substeps,
               "best_rate_error": best["rate_error"], "best_guess": best["guess"],
               "errors": {r["guess"]: [r["status"], round(r["rate_error"], 3)] for r in rows},
               "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}  # fmt: skip
        print(json.dumps(out), flush=True)
        if args.jsonl:
            with open(args.jsonl, "a") as f:
                f.write(json.dumps(out) + "\n")
        if args.save_best:
            np.savez(f"{args.save_best}_T{T:g}.npz", u=best["u"], h=args.h, rate_error=best["rate_error"])


if __name__ == "__main__":
    main()
