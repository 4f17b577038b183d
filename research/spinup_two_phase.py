"""Two-phase physical-sign spin-up from rest on the rates subsystem (exploratory; not part of the package).

Phase 1: a multiple-shooting OCP on ``x = (p, q, r, w)`` of the one working rotor (RK4 intervals of
:class:`analysis.spinup.family.RateSubsystem`), from rest (hover rotor speed, zero rates) to a verified
basin sample of a stable member of the steady-spin family (``analysis.spinup.basins.spin_basins``).
Phase 2: hold the member's duty, then ramp the duty slowly along the stable family to the relaxed hover;
checked by forward simulation of the rates subsystem and then of the full plant.

Run: ``python research/spinup_two_phase.py --damping 1e-3``.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import casadi as ca
import numpy as np

from analysis.spinup.basins import spin_basins
from analysis.spinup.family import rate_subsystem, steady_spin_family


def phase1(sub, x0, target, horizon, h=0.02, substeps=8, weight=None, u0=None, pq_max=400.0, max_iter=1500, box=None):
    """min |W (x(T) - target)|^2 + 1e-3 sum du^2, duty in [0, 1]; optional hard terminal box."""
    n = int(round(horizon / h))
    step = rate_subsystem_step(sub, h, substeps)
    X = ca.MX.sym("X", 4, n + 1)
    U = ca.MX.sym("U", 1, n)
    sc = ca.DM([1.0, 1.0, 1.0, 100.0])
    Xs = X * ca.repmat(sc, 1, n + 1)
    defect = (step.map(n)(Xs[:, :-1], U) - Xs[:, 1:]) / ca.repmat(sc, 1, n)
    wgt = ca.DM(weight if weight is not None else [1.0, 1.0, 1.0, 1e-4])
    e = Xs[:, -1] - ca.DM(target)
    J = ca.sumsqr(ca.sqrt(wgt) * e) + 1e-3 * ca.sumsqr(U[:, 1:] - U[:, :-1])
    g = [ca.vec(defect), Xs[:, 0] - ca.DM(x0)]
    lbg = [np.zeros(4 * n), np.zeros(4)]
    ubg = [np.zeros(4 * n), np.zeros(4)]
    if box is not None:
        g.append(e)
        lbg.append(-np.asarray(box))
        ubg.append(np.asarray(box))
    w = ca.veccat(X, U)
    nlp = {"x": w, "f": J, "g": ca.vertcat(*g)}
    solver = ca.nlpsol(
        "p1", "ipopt", nlp, {"ipopt": {"max_iter": max_iter, "print_level": 0, "tol": 1e-8}, "print_time": False}
    )
    if u0 is None:
        u0 = np.full(n, 0.2)
    xg = rollout(sub, x0, u0, h, substeps)
    lbx = np.concatenate(
        [np.tile([-pq_max, -pq_max, -400.0, 0.0], n + 1) / np.tile(sc.full().ravel(), n + 1), np.zeros(n)]
    )
    ubx = np.concatenate(
        [np.tile([pq_max, pq_max, 400.0, 4000.0], n + 1) / np.tile(sc.full().ravel(), n + 1), np.ones(n)]
    )
    w0 = np.concatenate([(xg / sc.full()).T.ravel(), u0])
    sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    st = solver.stats()
    wv = np.array(sol["x"]).ravel()
    u = wv[4 * (n + 1) :]
    return {
        "u": u,
        "status": st["return_status"],
        "iter": st["iter_count"],
        "obj": float(sol["f"]),
        "x": rollout(sub, x0, u, h, substeps),
    }


def phase1_hold(sub, x0, member, duty, t1, t2, tail=3.0, h=0.02, substeps=8, u0=None, max_iter=1500):
    """Free duty over ``t1``, then the member's ``duty`` held for ``t2``; fit the rates over the last ``tail`` s.

    min mean_{t >= t1 + t2 - tail} |Omega - Omega*|^2 + 1e-4 (w - w*)^2 + 1e-3 sum du^2 (multiple shooting)."""
    n1, n2 = int(round(t1 / h)), int(round(t2 / h))
    n = n1 + n2
    k_tail = n - int(round(tail / h))
    step = rate_subsystem_step(sub, h, substeps)
    X = ca.MX.sym("X", 4, n + 1)
    U = ca.MX.sym("U", 1, n1)
    sc = ca.DM([1.0, 1.0, 1.0, 100.0])
    Xs = X * ca.repmat(sc, 1, n + 1)
    Uall = ca.horzcat(U, ca.DM.ones(1, n2) * duty)
    defect = (step.map(n)(Xs[:, :-1], Uall) - Xs[:, 1:]) / ca.repmat(sc, 1, n)
    e = Xs[:, k_tail:] - ca.repmat(ca.DM(member), 1, n + 1 - k_tail)
    J = (ca.sumsqr(e[:3, :]) + 1e-4 * ca.sumsqr(e[3, :])) / (n + 1 - k_tail) + 1e-3 * ca.sumsqr(U[:, 1:] - U[:, :-1])
    g = ca.vertcat(ca.vec(defect), Xs[:, 0] - ca.DM(x0))
    solver = ca.nlpsol(
        "p1h",
        "ipopt",
        {"x": ca.veccat(X, U), "f": J, "g": g},
        {"ipopt": {"max_iter": max_iter, "print_level": 0, "tol": 1e-8}, "print_time": False},
    )
    u0 = np.full(n1, 0.2) if u0 is None else np.asarray(u0, float)
    uall = np.r_[u0, np.full(n2, duty)]
    xg = rollout(sub, x0, uall, h, substeps)
    scv = sc.full().ravel()
    lbx = np.r_[np.tile([-400.0, -400.0, -400.0, 0.0], n + 1) / np.tile(scv, n + 1), np.zeros(n1)]
    ubx = np.r_[np.tile([400.0, 400.0, 400.0, 4000.0], n + 1) / np.tile(scv, n + 1), np.ones(n1)]
    sol = solver(x0=np.r_[(xg / scv[:, None]).T.ravel(), u0], lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    st = solver.stats()
    u = np.array(sol["x"]).ravel()[4 * (n + 1) :]
    xr = rollout(sub, x0, np.r_[u, np.full(n2, duty)], h, substeps)
    return {
        "u": u,
        "status": st["return_status"],
        "iter": st["iter_count"],
        "obj": float(sol["f"]),
        "x": xr,
        "final_err": float(np.linalg.norm(xr[:3, -1] - np.asarray(member)[:3])),
    }


_STEPS = {}


def rate_subsystem_step(sub, h, substeps):
    key = (id(sub), h, substeps)
    if key not in _STEPS:
        _STEPS[key] = sub.step(h, substeps)
    return _STEPS[key]


def rollout(sub, x0, u, h, substeps):
    step = rate_subsystem_step(sub, h, substeps)
    xs = np.array(step.mapaccum(len(u))(np.asarray(x0, float), np.asarray(u, float)[None, :]))
    return np.hstack([np.asarray(x0, float)[:, None], xs])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--damping", type=float, default=1e-3)
    ap.add_argument("--horizons", default="1,2,3")
    ap.add_argument("--duty", type=float, default=0.14)
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--select", choices=("small", "yaw0"), default="yaw0")
    ap.add_argument("--targets", type=int, default=3)
    ap.add_argument("--out", default="/tmp/spinup_two_phase.json")
    ap.add_argument("--mode", choices=("target", "hold"), default="target")
    ap.add_argument("--warm", default=None, help="basin_beam.py JSON: its most negative-r path is one more start")
    ap.add_argument(
        "--warm-key",
        choices=("r", "dist"),
        default="r",
        help="which beam path: the most negative r, or the closest to a basin sample",
    )
    ap.add_argument("--box", type=float, default=None, help="hard terminal box half-width on p, q, r (rad/s)")
    ap.add_argument("--t2", type=float, default=10.0)
    a = ap.parse_args()
    t0 = time.time()
    sub = rate_subsystem("minnie", (2, 3, 4), "physical", a.damping)
    fam = steady_spin_family(damping=a.damping)
    veh = sub.vehicle
    w_hover = math.sqrt(veh.mass * veh.gravity / 4 / veh.rotors.thrust_coefficient[0])
    x0 = np.array([0.0, 0.0, 0.0, w_hover])
    grid = np.linspace(-30, 30, 13)
    b = spin_basins(fam, duties=(a.duty,), r0=np.linspace(-12, 0, 13), p0=grid, q0=grid)
    d = int(np.argmin(np.abs(b.duty - a.duty)))
    conv = b.converged[d]
    # deep samples: all 6 grid neighbours converged too
    deep = conv.copy()
    for ax in range(3):
        for s in (-1, 1):
            deep &= np.roll(conv, s, axis=ax)
    idx = np.argwhere(deep)
    samples = np.array([[b.p0[j], b.q0[k], b.r0[i], b.target[d, 3]] for i, j, k in idx])
    if a.select == "small":  # smallest |Omega| (closest to rest)
        samples = samples[np.argsort(np.linalg.norm(samples[:, :3], axis=1))][:6]
    else:  # r0 closest to 0, then smallest |(p, q)|
        samples = samples[np.lexsort((np.linalg.norm(samples[:, :2], axis=1), -samples[:, 2]))]
        picked = []
        for smp in samples:
            if all(np.linalg.norm(smp[:3] - q[:3]) > 7 for q in picked):
                picked.append(smp)
        samples = np.array(picked[:6])
    print("deep basin samples (closest to rest):", samples.tolist(), flush=True)
    rng = np.random.default_rng(0)
    results = []
    if a.mode == "hold":
        member = fam.at_duty(a.duty)
        for t1 in [float(s) for s in a.horizons.split(",")]:
            n1 = int(round(t1 / 0.02))
            for s in range(a.starts):
                u0 = np.full(n1, 0.15) if s == 0 else rng.uniform(0, 1, n1)
                r = phase1_hold(sub, x0, member, a.duty, t1, a.t2, u0=u0)
                x1 = r["x"][:, n1]
                results.append(
                    {
                        "t1": t1,
                        "t2": a.t2,
                        "start": s,
                        "status": r["status"],
                        "iter": r["iter"],
                        "obj": r["obj"],
                        "final_err": r["final_err"],
                        "x_t1": x1.tolist(),
                        "x_end": r["x"][:, -1].tolist(),
                        "u": r["u"].tolist(),
                    }
                )
                print(
                    f"hold t1={t1} t2={a.t2} s={s} {r['status']} it={r['iter']} obj={r['obj']:.3g} "
                    f"x(t1)={np.round(x1, 2)} x(end)={np.round(r['x'][:, -1], 2)} err={r['final_err']:.2f} "
                    f"({time.time() - t0:.0f} s)",
                    flush=True,
                )
        with open(a.out, "w") as fh:
            json.dump(results, fh)
        return
    for T in [float(s) for s in a.horizons.split(",")]:
        n = int(round(T / 0.02))
        warm = None
        if a.warm:
            with open(a.warm) as fh:
                lg = [e for e in json.load(fh)["log"] if e["t"] <= T + 1e-9]
            if lg:
                e = min(lg, key=lambda e: e["best"][2] if a.warm_key == "r" else e["best_dist"])
                k = int(round(e.get("hold", 0.04) / 0.02))
                warm = np.r_[np.repeat(e["best_duty"], k), np.full(n, a.duty)][:n]
        for tgt in samples[: a.targets]:
            for s in range(a.starts + (warm is not None)):
                if s == a.starts:
                    u0 = warm
                else:
                    u0 = np.clip(rng.uniform(0, 1, n) if s else np.full(n, 0.15), 0, 1)
                box = None if a.box is None else [a.box, a.box, a.box, 1000.0]
                r = phase1(sub, x0, tgt, T, u0=u0, box=box)
                xT = r["x"][:, -1]
                err = xT - tgt
                results.append(
                    {
                        "T": T,
                        "target": tgt.tolist(),
                        "start": s,
                        "status": r["status"],
                        "iter": r["iter"],
                        "xT": xT.tolist(),
                        "err_rates": float(np.linalg.norm(err[:3])),
                        "err_w": float(err[3]),
                        "u": r["u"].tolist(),
                    }
                )
                print(
                    f"T={T} tgt={np.round(tgt, 1)} s={s} {r['status']} it={r['iter']} xT={np.round(xT, 2)} "
                    f"|dOmega|={np.linalg.norm(err[:3]):.2f} dw={err[3]:.0f}  ({time.time() - t0:.0f} s)",
                    flush=True,
                )
    with open(a.out, "w") as fh:
        json.dump(results, fh)


if __name__ == "__main__":
    main()
