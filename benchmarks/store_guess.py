"""Store converged OCP results as bundled warm starts (``ocp/data``, see :mod:`ocp.store`).

    relaxhover ocp --gyro-sign paper --quick --out paper.npz     # solve from scratch (pulse strategy)
    python benchmarks/store_guess.py paper.npz [more.npz ...] [--folder DIR]

The problem is rebuilt from the result's ``meta.json`` (vehicle, failed motors, gyro sign, damping,
initial state, horizon, objective), so the guess is found again by any later solve of the same problem at
any resolution; that solve still runs IPOPT's final stage and the re-simulation check. Only converged,
validated results are stored; the strategy that found the guess is recorded as ``found_by``.
"""

import argparse
import sys

from ocp import OcpResult
from ocp.problem import make_problem
from ocp.store import DATA_DIR, store_guess
from relaxhover.vehicle import load_vehicle


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="OcpResult .npz files (with their meta.json)")
    ap.add_argument("--folder", default=str(DATA_DIR), help=f"target folder (default {DATA_DIR})")
    args = ap.parse_args(argv)
    for path in args.results:
        res = OcpResult.from_npz(path)
        m = res.meta
        if not (m.get("success") and m.get("passed")):
            print(f"{path}: not a converged, validated optimum; skipped", file=sys.stderr)
            continue
        veh = load_vehicle(m["vehicle_source"] or m["vehicle"])
        pb = make_problem(
            veh,
            failed=tuple(m["failed"]),
            horizon=m["horizon"],
            intervals=m["intervals"],
            objective=m["objective"],
            gyro_sign=m["gyro_sign"],
            damping=m["damping"],
            x0=m["initial_state"],
            substeps=m["rk4_substeps"],
        )
        out = store_guess(pb, res.t, res.state.T, res.duty.T, m, folder=args.folder)
        print(
            f"{path}: stored {out} (max altitude loss {m['max_altitude_loss']:.3f} m, found by "
            f"{m['initialization']['strategy']})"
        )


if __name__ == "__main__":
    main()
