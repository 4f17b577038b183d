"""``relaxhover export-controller``: the passive controller step as standalone C.

A thin layer over :func:`relaxhover.export.export_controller`.
"""

from __future__ import annotations

import sys

from ..errors import InputError
from .common import add_outputs, print_json

__all__ = ["register", "run"]


def register(subparsers):
    """Add the ``export-controller`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "export-controller",
        help="export the compiled passive controller step as standalone C (flight code)",
        description="Write NAME.c/NAME.h (CasADi code of the controller step with the vehicle and controller "
        "parameters as constants, and the documented wrapper NAME_step), example_main.c, a Makefile, a "
        "CMakeLists.txt fragment, test_vectors.csv (a closed-loop Fig. 7 run of the Python step) and a "
        "README. The folder appears only when complete.",
    )
    p.add_argument(
        "--vehicle",
        default="minnie",
        metavar="V",
        help="bundled vehicle name or path to a vehicle TOML file (default: minnie)",
    )
    p.add_argument("--params", default=None, metavar="FILE.toml", help="controller parameters (default: paper Table 2)")
    p.add_argument("--out", default=None, metavar="DIR", help="folder to create (default: ./NAME)")
    p.add_argument(
        "--prefix", default="relaxhover_ctrl", metavar="NAME", help="C name prefix (default relaxhover_ctrl)"
    )
    p.add_argument(
        "--scenario",
        default="fig7",
        metavar="NAME",
        help="closed-loop scenario of the test vectors (default fig7: 2,4 fail at 1 s, 3 at 2 s)",
    )
    p.add_argument(
        "--gyro-sign",
        choices=("physical", "paper"),
        default="paper",
        help="plant gyro sign of the test-vector run (default paper: its Fig. 7 run recovers and exercises "
        "every branch; the physical-sign run is lost). The controller does not depend on it.",
    )
    p.add_argument("--steps", default="2000", metavar="N", help="controller steps in test_vectors.csv (default 2000)")
    p.add_argument("--no-check", action="store_true", help="do not compile and replay the export after writing it")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty --out folder")
    add_outputs(p, force=False, out="dir")
    p.add_argument("--json", action="store_true", help="print the export summary as JSON")
    p.set_defaults(func=run)
    return p


def _steps(text):
    try:
        n = int(text)
    except (TypeError, ValueError):
        raise InputError(f"--steps: expected an integer, got {text!r}") from None
    if not 2 <= n <= 10**6:
        raise InputError(f"--steps: must be between 2 and 1000000, got {n}")
    return n


def run(args) -> int:
    """Export the controller as the parsed ``args`` ask; returns the exit code (1 if the self-check fails)."""
    from ..export import export_controller
    from ..export.codegen import validate_prefix

    prefix = validate_prefix(args.prefix)
    steps = _steps(args.steps)
    out = args.out if args.out is not None else prefix
    progress = None if args.json else (lambda msg: print(f"  {msg} ...", file=sys.stderr, flush=True))
    res = export_controller(
        out,
        args.vehicle,
        args.params,
        prefix=prefix,
        scenario=args.scenario,
        gyro_sign=args.gyro_sign,
        steps=steps,
        check=not args.no_check,
        overwrite=args.force,
        progress=progress,
    )
    man = res.manifest
    if args.json:
        keep = (
            "prefix",
            "vehicle",
            "sizes",
            "work",
            "ops",
            "cortex_m4f",
            "cost_cases",
            "vectors",
            "check",
            "float_tolerance",
        )
        print_json({"out": str(res.out), "files": res.files, **{k: man.get(k) for k in keep}})
        return 0
    s = res.sizes
    print(
        f"relaxhover export-controller: {man['vehicle']} -> {res.out}/ ({', '.join(res.files)})\n"
        f"  {prefix}_step: NX {s['nx']}, NM {s['nm']}, NS {s['ns']}, NU {s['nu']}, ND {s['nd']}; "
        f"{res.ops['total']} instructions ({res.ops['flops']} arithmetic) in the worst case, every "
        f"{1e3 * man['ts']:g} ms"
    )
    for case in ("best", "typical", "worst"):
        c = man["cost_cases"].get(case)
        if c is None:
            continue
        m4 = c["cortex_m4f"]
        print(
            f"  Cortex-M4F 168 MHz estimate, {case} case ({c['iterations']:.3g} WLS iterations"
            f"{', mean of the test-vector run' if case == 'typical' else ''}): float "
            f"{m4['single']['time_us']:.0f} us ({100 * m4['single']['fraction_of_period']:.0f} % of the period), "
            f"double {m4['double']['time_us']:.0f} us ({100 * m4['double']['fraction_of_period']:.0f} %)"
        )
    chk = res.check or {}
    for real in ("double", "float"):
        if real in chk:
            c = chk[real]
            print(f"  check {real}: text {c['size']['text']} B; " + (c["replay"][0] if c["replay"] else "no replay"))
    if "skipped" in chk:
        print(f"  check skipped: {chk['skipped']}")
    bad = [r for r in ("double", "float") if r in chk and not (chk[r]["replay_ok"] and chk[r]["only_math"])]
    if bad:
        print(f"  warning: self-check failed for {', '.join(bad)} (see {res.out}/README.md)", file=sys.stderr)
        return 1
    return 0
