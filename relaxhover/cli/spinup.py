"""``relaxhover spinup-evidence``: the one-rotor steady-spin family, its basins and the yaw rate reachable from rest.

Thin layer over :func:`analysis.spinup.evidence.evidence_section`. Writes, into ``--out``: ``spin_family.npz``,
``spin_basins.npz``, ``reachable_yaw.npz`` (each with its ``.meta.json``), three PNGs, ``summary.md`` and
``summary.json``. Everything is computed in a temporary folder next to ``--out`` and moved in at the end,
so a failed run leaves no partial output.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import InputError
from .common import add_jit, add_outputs, add_vehicle_args, parse_damping, parse_motor_list, print_json, staged_folder

__all__ = ["register", "run"]

_HELP = """Draw the evidence on why a spin-up from rest into the relaxed hover is hard with one rotor left:
the steady-spin family of the rates subsystem (p, q, r and the rotor speed, which does not depend on the
attitude) continued in duty from the relaxed hover, with its fold and eigenvalue stability; the basins of
stable members under their constant duty on a grid of initial body rates; and the most negative yaw rate a
bounded beam search over piecewise-constant duties reaches from rest (hover rotor speed, zero rates),
against time. Writes PNGs, .npz data and a markdown summary (--quick: a coarser grid, a shorter run)."""


def register(sub):
    """Add the ``spinup-evidence`` subcommand and its options to ``sub``."""
    p = sub.add_parser(
        "spinup-evidence",
        description=_HELP,
        help="steady-spin family, basins and reachable yaw rate from rest (PNG, npz, md)",
    )
    add_vehicle_args(p)
    p.add_argument(
        "--failed", default="2,3,4", metavar="2,3,4", help="failed motors, 1-based; all but one (default: 2,3,4)"
    )
    p.add_argument(
        "--out", default="spinup-evidence", metavar="DIR", help="output folder (created; default: ./spinup-evidence)"
    )
    p.add_argument("--quick", action="store_true", help="coarser basin grid and a narrower beam search")
    add_jit(p)
    add_outputs(p, out="dir")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of markdown")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``relaxhover spinup-evidence`` with the parsed ``args``; return the exit code."""
    from analysis.spinup.evidence import evidence_section

    from ..io import atomic_write_text, to_jsonable
    from ..vehicle import load_vehicle

    veh = load_vehicle(args.vehicle)
    damping = parse_damping(args.damping)
    failed = parse_motor_list(args.failed, veh.n_rotors)
    if veh.n_rotors - len(failed) != 1:
        raise InputError(f"--failed: the steady-spin family needs exactly one working rotor of {veh.n_rotors}")
    out = Path(args.out)  # checked before the run (relaxhover.cli.common.check_outputs)
    t0 = time.perf_counter()
    print(
        f"spinup-evidence: {veh.name}, failed {','.join(map(str, failed))}, {args.gyro_sign} sign"
        f"{' (quick)' if args.quick else ''} ...",
        file=sys.stderr,
        flush=True,
    )
    with staged_folder(out, ".spinup-") as tmp:
        md, figs, summary = evidence_section(tmp, veh, args.gyro_sign, damping, args.quick, failed=failed, jit=args.jit)
        import json

        atomic_write_text(tmp / "summary.md", md)
        atomic_write_text(tmp / "summary.json", json.dumps(to_jsonable(summary), indent=2) + "\n")
    if args.json:
        print_json(summary)
    else:
        print(md)
    print(
        f"spinup-evidence: wrote {len(figs)} PNGs, 3 npz and summary.md to {out} ({time.perf_counter() - t0:.0f} s)",
        file=sys.stderr,
    )
    return 0
