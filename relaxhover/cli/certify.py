"""``relaxhover certify``: a rigorous proof that no duty signal recovers the vehicle, or why there is none.

Thin layer over :func:`analysis.certificate.certify` (imported inside :func:`run`, docs/architecture.md).
"""

from __future__ import annotations

import math

from ..errors import InputError
from .common import add_outputs, add_vehicle_args, load_state, parse_damping, parse_motor_list, print_json

__all__ = ["register", "run"]

_HELP = """Search a barrier certificate that proves that, after the failure, no duty signal of the one working
rotor can bring the body rates and its speed near the relaxed hover (within 20 % of |Omega*| and of w*), on
any horizon, and check it rigorously (exact rational dynamics, interval branch and bound over a proven
invariant domain; docs/certificate.md). Prints "certified: no recovery exists" with the margins, or "not
certified" with the reason (no barrier of this degree, or the rigorous check failed at a named box). The
answer holds within the model: the rates subsystem of docs/model.md (no body aerodynamics)."""


def register(sub):
    """Add the ``certify`` subcommand to ``sub``."""
    p = sub.add_parser("certify", help="prove that no recovery exists (barrier certificate)", description=_HELP)
    add_vehicle_args(p)
    p.add_argument("--failed", default="2,3,4", metavar="M,M,..", help="1-based failed motors (default 2,3,4)")
    start = p.add_mutually_exclusive_group()
    start.add_argument(
        "--delay",
        default=None,
        metavar="D",
        help="start at the third failure, D s after the double failure flown by the passive controller from "
        "hover (motors 2 and 4 at 1 s, then motor 3, in the same failure mode); default: from hover",
    )
    start.add_argument(
        "--from-relaxed-hover",
        default=None,
        metavar="M,M",
        help="start in the relaxed hover with these motors failed (e.g. 2,4) when the others fail",
    )
    start.add_argument(
        "--x0",
        default=None,
        metavar="FILE",
        help="start state: .npy with p, q, r and the rotor speeds (or a 13+n plant state), or .npz with key 'state'",
    )
    p.add_argument(
        "--failure-mode",
        default="brake",
        choices=["brake", "coast", "prop-loss"],
        help="what the failed rotors do (docs/model.md §M11; default brake)",
    )
    p.add_argument(
        "--degree", default="4", metavar="K", help="degree of the barrier polynomial, even, 2..8 (default 4)"
    )
    p.add_argument(
        "--max-boxes",
        default=None,
        metavar="N",
        help="cap of the rigorous branch and bound per condition (boxes; default the checker's)",
    )
    p.add_argument(
        "--iterations",
        default=None,
        metavar="N",
        help="cap of the sum-of-squares iterations of the search (default 40)",
    )
    p.add_argument("--no-stored", action="store_true", help="search anew even where a stored certificate exists")
    p.add_argument(
        "--evidence",
        action="store_true",
        help="when not certified, add labelled numerical evidence: the Hamilton-Jacobi backward-reachable set of "
        "the target on an over-approximating reduction (hj_reachability, pip install -e '.[reach]'; 1 s horizon, "
        "and recoveries within its domain over 2 s; minutes; not a proof)",
    )
    p.add_argument("--out", default=None, metavar="FILE.json", help="write the certificate (only when certified)")
    add_outputs(p, out="file")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)
    return p


def _int(text, option) -> int:
    try:
        return int(str(text))
    except ValueError:
        raise InputError(f"{option}: expected an integer, got {text!r}") from None


def run(args) -> int:
    """Run ``relaxhover certify`` with the parsed ``args``; return the exit code."""
    from ..vehicle import load_vehicle

    veh = load_vehicle(args.vehicle)
    failed = parse_motor_list(args.failed, veh.n_rotors)
    damping = parse_damping(args.damping)
    if args.out is not None and not str(args.out).endswith(".json"):
        raise InputError(f"--out must end in .json, got {args.out!r}")
    delay = None
    if args.delay is not None:
        try:
            delay = float(args.delay)
        except ValueError:
            raise InputError(f"--delay: expected seconds, got {args.delay!r}") from None
        if not math.isfinite(delay) or delay < 0:
            raise InputError(f"--delay: must be a finite number >= 0 s, got {args.delay!r}")
    from_failed = None
    if args.from_relaxed_hover is not None:
        from_failed = parse_motor_list(args.from_relaxed_hover, veh.n_rotors, "--from-relaxed-hover")
    x0 = load_state(args.x0) if args.x0 else None
    degree = _int(args.degree, "--degree")
    max_boxes = None if args.max_boxes is None else _int(args.max_boxes, "--max-boxes")
    if max_boxes is not None and max_boxes < 1:
        raise InputError("--max-boxes must be >= 1")
    iterations = None if args.iterations is None else _int(args.iterations, "--iterations")
    if iterations is not None and iterations < 1:
        raise InputError("--iterations must be >= 1")

    import sys

    from analysis.certificate import certify

    def progress(msg):
        # progress lines go to stderr in both modes: with --json, stdout holds only the JSON document
        print(msg, file=sys.stderr, flush=True)

    res = certify(
        veh,
        failed=failed,
        gyro_sign=args.gyro_sign,
        damping=None if damping is None else (damping[0] if len(damping) == 1 else damping),
        failure_mode=args.failure_mode,
        delay=delay,
        x0=x0,
        from_failed=from_failed,
        degree=degree,
        max_boxes=max_boxes,
        iterations=iterations,
        use_stored=not args.no_stored,
        progress=progress,
    )
    evidence = []
    if args.evidence and not res.certified:
        from analysis.certificate.reach import backward_reachable_set

        start = {"delay": delay} if delay is not None else {"from_failed": from_failed} if from_failed else None
        if x0 is not None:
            start = {"x0": x0}
        for horizon, exit_rule in ((1.0, "reentry"), (2.0, "avoid")):
            progress(f"[evidence] backward-reachable set, {horizon:g} s, exit rule {exit_rule}")
            r = backward_reachable_set(
                veh,
                failed=failed,
                gyro_sign=args.gyro_sign,
                damping=res.case["damping"],
                failure_mode=args.failure_mode,
                start=start,
                horizon=horizon,
                exit=exit_rule,
            )
            evidence.append(
                {
                    "horizon_s": horizon,
                    "exit": exit_rule,
                    "value_at_start": float(r.value_at_start),
                    "outside": bool(r.outside),
                    "verdict": r.verdict,
                    "wall_s": float(r.wall_time),
                }
            )
    wrote = None
    if args.out and res.certified:
        from ..io import write_json

        wrote = write_json(args.out, res.document)
    if args.json:
        print_json(res.to_dict() | {"wrote": None if wrote is None else str(wrote), "evidence": evidence})
        return 0
    c = res.case
    print(f"{res.verdict}" + ("" if res.certified else f": {res.reason}"))
    print(
        f"  {c['vehicle']}, motors {','.join(map(str, c['failed']))} failed ({c['failure_mode']}), motor "
        f"{c['working']} working, {c['gyro_sign']} gyro sign, Gamma {', '.join(f'{g:g}' for g in c['damping'])} "
        "N m s/rad"
    )
    print(f"  start: {c['start_origin']}; target: within {100 * c['target_radius_scaled']:.0f} % of the relaxed hover")
    if res.certified:
        print(f"  {res.reason}")
    times = ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in res.timing.items())
    print(f"  barrier degree {res.degree}; times: {times}")
    for e in evidence:
        print(f"  {e['verdict']}")
    if args.out:
        print(f"  wrote {wrote}" if wrote else "  no certificate written (not certified)")
    return 0
