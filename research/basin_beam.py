"""Beam search from rest aimed into the basin of a stable steady spin (exploratory; not part of the package).

From rest (hover rotor speed, zero rates) every kept state is advanced by each of ``levels`` duties held
``hold`` s on the rates subsystem (:class:`analysis.spinup.family.RateSubsystem`). Children are scored by
their distance to the nearest *deep* basin sample of the duty-``d`` member (a converged grid point of
:func:`analysis.spinup.basins.spin_basins` whose six grid neighbours converged too); one child per cell, the
``width/2`` best and a seeded random ``width/2`` go on. Every ``test_every`` steps the best ``n_test``
states are tested directly: hold the member's duty for ``duration`` s and check convergence.

Run: ``python research/basin_beam.py --damping 1e-3 --horizon 10``.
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
from relaxhover.jit import compile_function


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--damping", type=float, default=1e-3)
    ap.add_argument("--duty", type=float, default=0.14)
    ap.add_argument("--horizon", type=float, default=10.0)
    ap.add_argument("--hold", type=float, default=0.04)
    ap.add_argument("--levels", type=int, default=8)
    ap.add_argument("--width", type=int, default=1500)
    ap.add_argument("--test-every", type=int, default=5)
    ap.add_argument("--n-test", type=int, default=300)
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--score",
        choices=("basin", "yaw"),
        default="basin",
        help="basin: distance to the nearest deep basin sample; yaw: most negative r",
    )
    ap.add_argument("--pq-bound", type=float, default=None, help="prune children with |p| or |q| above, rad/s")
    ap.add_argument("--out", default="/tmp/basin_beam.json")
    a = ap.parse_args()
    t0 = time.time()
    sub = rate_subsystem("minnie", (2, 3, 4), "physical", a.damping)
    veh = sub.vehicle
    fam = steady_spin_family(damping=a.damping)
    grid = np.linspace(-30, 30, 13)
    b = spin_basins(fam, duties=(a.duty,), r0=np.linspace(-14, 2, 17), p0=grid, q0=grid)
    d = int(np.argmin(np.abs(b.duty - a.duty)))
    conv = b.converged[d]
    deep = conv.copy()
    for ax in range(3):
        for s in (-1, 1):
            deep &= np.roll(conv, s, axis=ax)
    idx = np.argwhere(deep)
    samples = np.array([[b.p0[j], b.q0[k], b.r0[i]] for i, j, k in idx])
    tgt = b.target[d]
    print(f"{len(samples)} deep basin samples at duty {b.duty[d]:.3f}; member {np.round(tgt, 2)}", flush=True)
    step, _ = compile_function(sub.step(a.hold, max(1, int(round(a.hold / 2e-3)))))
    n_hold = int(round(a.duration / 0.1))
    hold_step, _ = compile_function(sub.step(0.1, 50))
    xs_, us_ = ca.MX.sym("x", 4), ca.MX.sym("u")
    test = ca.Function("t", [xs_, us_], [hold_step.fold(n_hold)(xs_, ca.repmat(us_, 1, n_hold))])
    w_hover = math.sqrt(veh.mass * veh.gravity / 4 / veh.rotors.thrust_coefficient[0])
    lv = np.linspace(0, 1, a.levels)
    rng = np.random.default_rng(a.seed)
    xs = np.array([[0.0, 0.0, 0.0, w_hover]]).T
    hist = np.zeros((1, 0), dtype=int)
    cells = np.array([5.0, 5.0, 1.0, 100.0])
    best_d, found, log = np.inf, None, []
    tested = 0
    maps = {}
    for kstep in range(int(round(a.horizon / a.hold))):
        m = xs.shape[1] * lv.size
        if m not in maps:
            maps[m] = step.map(m, "thread", 2)
        xn = np.array(maps[m](np.repeat(xs, lv.size, axis=1), np.tile(lv, xs.shape[1])[None, :]))
        parent, level = np.repeat(np.arange(xs.shape[1]), lv.size), np.tile(np.arange(lv.size), xs.shape[1])
        fin = np.all(np.isfinite(xn), axis=0)
        if a.pq_bound is not None:
            fin &= (np.abs(xn[0]) <= a.pq_bound) & (np.abs(xn[1]) <= a.pq_bound)
        xn, parent, level = xn[:, fin], parent[fin], level[fin]
        dist = np.min(np.linalg.norm(xn[:3, :, None] - samples.T[:, None, :], axis=0), axis=1)
        dist = dist + np.abs(xn[3] - tgt[3]) / 100.0
        score = dist if a.score == "basin" else xn[2]
        key = np.floor(xn / cells[:, None]).astype(np.int64)
        order = np.lexsort((score, *key[::-1]))
        kk = key[:, order]
        first = np.r_[True, np.any(kk[:, 1:] != kk[:, :-1], axis=0)]
        sel = order[first]
        sel = sel[np.argsort(score[sel], kind="stable")]
        if sel.size > a.width:
            h = a.width // 2
            sel = np.r_[sel[:h], np.sort(sel[h + rng.choice(sel.size - h, a.width - h, replace=False)])]
        xs, ds = xn[:, sel], dist[sel]
        hist = np.hstack([hist[parent[sel]], level[sel, None]])
        best_d = min(best_d, float(ds[0]))
        t = (kstep + 1) * a.hold
        if (kstep + 1) % a.test_every == 0:
            cand = xs[:, : a.n_test]
            xf = np.array(test.map(cand.shape[1], "thread", 2)(cand, np.full((1, cand.shape[1]), b.duty[d])))
            err = np.linalg.norm(xf[:3] - tgt[:3, None], axis=0)
            tested += cand.shape[1]
            ok = np.where(err < 1.0)[0]
            log.append(
                {
                    "t": t,
                    "best_dist": float(ds[0]),
                    "best": xs[:, 0].tolist(),
                    "tested": tested,
                    "best_duty": lv[hist[0]].tolist(),
                    "in_basin": int(ok.size),
                    "min_err": float(np.nanmin(err)),
                }
            )
            print(
                f"t={t:5.2f} best dist {ds[0]:6.2f} at {np.round(xs[:, 0], 2)}  tested {tested}, in basin "
                f"{ok.size}, min final error {np.nanmin(err):.2f} rad/s  ({time.time() - t0:.0f} s)",
                flush=True,
            )
            if ok.size and found is None:
                found = {"t": t, "state": cand[:, ok[0]].tolist(), "duty": lv[hist[ok[0]]].tolist(), "hold": a.hold}
                print("FOUND a basin state:", found, flush=True)
    with open(a.out, "w") as fh:
        json.dump({"args": vars(a), "log": log, "found": found, "best_dist": best_d}, fh)


if __name__ == "__main__":
    main()
