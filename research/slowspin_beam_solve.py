"""Solve the triple-failure OCP from a beam-search-then-LQR first guess (exploratory).

``slowspin_guess.beam_then_lqr`` searches held duties of rotor 1 (40-50 ms holds, 8 levels) from the
table state, keeps a beam of the most negative yaw rates with bounded roll/pitch rates and tests every
kept state by the relaxed-hover LQR; the cheapest passing one becomes the first guess (its held duties,
then the LQR rollout), from which one soft stage and the hard stage are solved, followed by the fine
re-simulation check and the validation-driven refinement of ``ocp.solve_triple_failure``.

Run from the repository root: ``python research/slowspin_beam_solve.py --case "delay 1 s"``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv=None):
    """Search, build the guess, solve; print one JSON row (wall and CPU time of the whole run)."""
    from slowspin_guess import beam_guess, beam_then_lqr, build_problem, solve_from_guess

    from ocp.nlp import OcpNlp

    ap = argparse.ArgumentParser()
    ap.add_argument("--case", required=True)
    ap.add_argument("--horizon", type=float, default=6.0)
    ap.add_argument("--width", type=int, default=400)
    ap.add_argument("--pq-bound", type=float, default=30.0)
    ap.add_argument("--levels", type=int, default=8)
    ap.add_argument("--penalties", default="10", help="soft-stage terminal weights, comma-separated")
    ap.add_argument("--pick", default="loss", choices=("loss", "earliest"), help="which passing state")
    ap.add_argument("--warm-hard", action="store_true", help="warm-start the hard stage (primal-dual)")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--jsonl", default=None)
    args = ap.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    pb, _ = build_problem(args.case, args.horizon)
    beam = beam_then_lqr(pb, n_levels=args.levels, width=args.width, pq_bound=args.pq_bound, pick=args.pick)
    row = {"case": args.case, "horizon": args.horizon, "width": args.width, "pq_bound": args.pq_bound,
           "tested": beam["tested"], "passed": beam["passed"],
           "search_wall_s": time.perf_counter() - t0, "search_cpu_s": time.process_time() - c0}  # fmt: skip
    if beam["best"] is not None:
        nlp = OcpNlp(pb)
        gx, gu, ok, loss = beam_guess(nlp, beam["best"])
        row.update(switch_s=beam["best"]["t"], guess_reached=ok, guess_loss=loss)
        if ok:
            prog = None
            if args.progress:

                def prog(msg):
                    if " iter " not in msg or msg.split(" iter ")[1].split()[0].endswith("00"):
                        print(f"{time.perf_counter() - t0:7.1f} {msg}", file=sys.stderr, flush=True)

            pens = [float(v) for v in args.penalties.split(",")]
            r, _ = solve_from_guess(pb, gx, gu, progress=prog, nlp=nlp, penalty=pens, warm_hard=args.warm_hard)
            row["solve"] = r
    row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
    print(json.dumps(row), flush=True)
    if args.jsonl:
        with open(args.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
