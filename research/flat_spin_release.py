"""From the flat spin into a basin by switching the rotor off (exploratory; not part of the package).

The most negative yaw rates reachable from rest occur in the flat spin (q ~ 300 rad/s, r ~ -25 rad/s). With
the rotor off there is no rotor gyroscopic term, so ``nu = (I_z - I) r / I < 0`` for r < 0: the body is on the
post-resonance side, and damping removes the body-y rate faster (``Gamma / I_yy``) than the yaw rate
(``Gamma / I_z``). This script takes the beam-search states of
:func:`analysis.spinup.reach.reachable_yaw` (the most negative r at every step), holds duty 0 for
``t_off`` s, then each member's duty for ``hold`` s, and counts the runs that converge to the member.

Run: ``python research/flat_spin_release.py --damping 1e-3``.
"""

from __future__ import annotations

import argparse
import json

import casadi as ca
import numpy as np

from analysis.spinup.family import rate_subsystem, steady_spin_family
from analysis.spinup.reach import reachable_yaw
from relaxhover.jit import compile_function


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--damping", type=float, default=1e-3)
    ap.add_argument("--duties", default="0.14,0.2,0.3,0.45")
    ap.add_argument("--t-off", default="0,0.25,0.5,1,1.5,2,3,4")
    ap.add_argument("--hold", type=float, default=15.0)
    ap.add_argument("--out", default="/tmp/flat_spin_release.json")
    a = ap.parse_args()
    sub = rate_subsystem("minnie", (2, 3, 4), "physical", a.damping)
    fam = steady_spin_family(damping=a.damping)
    reach = reachable_yaw(damping=a.damping, horizon=10.0, width=1000)
    starts = reach.best_state[np.all(np.isfinite(reach.best_state), axis=1)]
    step, _ = compile_function(sub.step(0.05, 25))
    xs, u = ca.MX.sym("x", 4), ca.MX.sym("u", 2)
    t_offs = [float(t) for t in a.t_off.split(",")]
    results = []
    for d in [float(v) for v in a.duties.split(",")]:
        if not fam.stable_branch():
            continue
        try:
            m = fam.at_duty(d)
        except Exception:  # noqa: BLE001 - outside the stable branch for this damping
            continue
        for t_off in t_offs:
            n_off, n_hold = int(round(t_off / 0.05)), int(round(a.hold / 0.05))
            x = xs
            if n_off:
                x = step.fold(n_off)(x, ca.DM.zeros(1, n_off))
            x = step.fold(n_hold)(x, ca.repmat(u[1], 1, n_hold))
            f = ca.Function("release", [xs, u], [x])
            xf = np.array(f.map(starts.shape[0], "thread", 2)(starts.T, np.tile([[0.0], [d]], starts.shape[0])))
            err = np.linalg.norm(xf[:3] - m[:3, None], axis=0)
            results.append(
                {
                    "duty": d,
                    "t_off": t_off,
                    "n": int(starts.shape[0]),
                    "in_basin": int((err < 1).sum()),
                    "min_err": float(np.nanmin(err)),
                }
            )
            print(results[-1], flush=True)
    with open(a.out, "w") as fh:
        json.dump(results, fh)


if __name__ == "__main__":
    main()
