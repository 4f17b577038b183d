"""``relaxhover sweep``: survival probability over a grid of settings times a seeded Monte Carlo.

A thin layer over :func:`analysis.survival.plan.make_plan` and :func:`analysis.survival.results.run_sweep`.
"""

from __future__ import annotations

from .common import add_jit, add_outputs

__all__ = ["register", "run"]

_HELP = """Closed-loop survivability sweep of the successive triple failure of the paper's Fig. 7: motors 2 and 4 fail
abruptly at 1 s, motor 3 DELAY seconds later (base 1 s), rotational damping Gamma (base 0.0019 N m s/rad,
all axes), the controller reading ideal sensors (the true state; --set gyro_range=2000 for a gyro that clips
at 2000 deg/s, and the other sensor dimensions below). Every grid cell (the Cartesian product of the --vary
dimensions) runs --samples Monte-Carlo samples whose plant parameters are perturbed by --uncertainty (the
controller keeps the nominal model); per-run seeds derive from --seed, so a sweep is reproducible wherever
it runs. Writes DIR/sweep.npz (+ sweep.meta.json), DIR/sweep.csv (one row per run), DIR/summary.json
(survival probability with its 95 % Wilson interval and altitude-loss quantiles per cell) and heat maps
DIR/survival_<sign>_<controller>.png."""

_EPILOG = """dimensions for --vary and --set: delay (s), damping, damping_x, damping_y, damping_z (N m s/rad),
gyro_sign (physical, paper), failure_mode (brake, coast, prop-loss), controller (passive, lqr),
gyro_range (deg/s or none), gyro_noise (rad/s), gyro_bias (rad/s), gyro_delay (s), accel_range (g or none),
accel_noise (m/s^2), attitude (ideal, complementary), attitude_gain (rad/s).
--uncertainty parameters (relative standard deviation, normal truncated at 3 sigma): mass, inertia,
k, d, rotor_inertia, torque_constant, resistance, battery_voltage.
example: relaxhover sweep --vary delay=0:2:9 --vary damping=0.001:0.003:5 --samples 50
         --uncertainty mass=5%,inertia=10% --gyro-sign both --out DIR"""


def register(sub):
    """Add the ``sweep`` subcommand to the subparsers ``sub``."""
    import argparse

    p = sub.add_parser(
        "sweep",
        help="survival probability over delay, damping, sensors, parameter uncertainty (local or Dask)",
        description=_HELP,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--vehicle", default="minnie", metavar="V", help="bundled vehicle name or TOML path (default: minnie)"
    )
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="NAME=A:B:N|V1,V2",
        help="grid dimension: N evenly spaced values from A to B, or a list; repeatable",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="base value of a dimension that is not varied (e.g. delay=0.5, gyro_range=none); repeatable",
    )
    p.add_argument("--damping", default=None, metavar="G", help="base Gamma, N m s/rad: one value or Gx,Gy,Gz")
    p.add_argument(
        "--gyro-sign",
        choices=("physical", "paper", "both"),
        default="physical",
        help="rotor gyroscopic moment sign; both = a grid dimension (default physical)",
    )
    p.add_argument("--samples", default="1", metavar="N", help="Monte-Carlo samples per grid cell (default 1)")
    p.add_argument(
        "--uncertainty", default=None, metavar="P=S%,...", help="relative standard deviations, e.g. mass=5%%,k=3%%"
    )
    p.add_argument("--seed", default="0", metavar="S", help="master seed (default 0)")
    p.add_argument("--duration", default="10", metavar="S", help="run length in s (default 10)")
    p.add_argument("--plant-rate", default="1200", metavar="HZ", help="Heun rate, Hz (default 1200)")
    add_jit(p)
    p.add_argument("--chunk-size", default="8", metavar="N", help="runs per task (default 8)")
    p.add_argument("--workers", default=None, metavar="N", help="local worker processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="run on a Dask cluster, e.g. tcp://HOST:8786")
    p.add_argument("--retries", default="3", metavar="N", help="retries of a failed or lost task (default 3)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (a sweep folder is replaced with --force)"
    )
    add_outputs(p, out="dir")
    p.add_argument("--no-plots", action="store_true", help="do not draw the heat maps")
    p.add_argument(
        "--progress", choices=("auto", "bar", "log", "off"), default="auto", help="progress display (default auto)"
    )
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.set_defaults(func=run)
    return p


def _int(text, option, minimum):
    from ..errors import InputError

    try:
        v = int(str(text))
    except ValueError:
        raise InputError(f"{option}: expected an integer, got {text!r}") from None
    if v < minimum:
        raise InputError(f"{option}: must be >= {minimum}, got {v}")
    return v


def run(args) -> int:
    """Run ``relaxhover sweep`` (InputError before any work on bad input); returns the exit code."""
    from analysis.survival.executors import make_executor
    from analysis.survival.plan import make_plan
    from analysis.survival.results import run_sweep

    from ..errors import InputError
    from .common import parse_damping, print_json

    base = {}
    for item in args.set:
        name, sep, value = str(item).partition("=")
        if not sep:
            raise InputError(f"--set: expected NAME=VALUE, got {item!r}")
        base[name.strip()] = value.strip()
    damping = parse_damping(args.damping)
    if damping is not None:
        if len(damping) == 1:
            base["damping"] = damping[0]
        else:
            base.update(damping_x=damping[0], damping_y=damping[1], damping_z=damping[2])
    vary = list(args.vary)
    if args.gyro_sign == "both":
        if any(str(v).strip().startswith("gyro_sign") for v in vary):
            raise InputError("--gyro-sign both and --vary gyro_sign=... given together")
        vary.append("gyro_sign=physical,paper")
    else:
        base.setdefault("gyro_sign", args.gyro_sign)
    plan = make_plan(
        vehicle=args.vehicle,
        vary=vary,
        samples=_int(args.samples, "--samples", 1),
        uncertainty=args.uncertainty,
        seed=_int(args.seed, "--seed", 0),
        base=base,
        duration=args.duration,
        plant_rate=args.plant_rate,
        jit=args.jit,
        chunk_size=_int(args.chunk_size, "--chunk-size", 1),
    )
    workers = None if args.workers is None else _int(args.workers, "--workers", 1)
    progress = "off" if args.json else args.progress
    with make_executor(workers, args.scheduler, retries=_int(args.retries, "--retries", 0)) as executor:
        result = run_sweep(plan, executor=executor, out=args.out, progress=progress, plots=not args.no_plots)
    if args.json:
        print_json(result.summary)
        return 0
    print(_table(result, args.out))
    return 0


def _table(result, out) -> str:
    s = result.summary
    names = [n for n, _ in s["grid"]]
    head = "  ".join(f"{n:>10}" for n in names)
    lines = [
        f"relaxhover sweep: {len(s['cells'])} cells x {s['samples']} samples = {s['overall']['runs']} runs, "
        f"{s['overall']['survived']} survived; {result.meta['executor']['kind']} executor, "
        f"{result.meta['timing']['wall_s']:.1f} s",
        f"  {head}  {'P(survive)':>10}  {'Wilson 95 %':>15}  {'loss q50 [m]':>12}",
    ]
    for c in s["cells"]:
        vals = "  ".join(
            f"{c['params'][n]!s:>10}" if isinstance(c["params"][n], str) else f"{c['params'][n]:>10.4g}" for n in names
        )
        lo, hi = c["wilson95"]
        q50 = c["altitude_loss_quantiles"]["q50"]
        lines.append(
            f"  {vals}  {c['survival_probability']:>10.3f}  [{lo:.3f}, {hi:.3f}]  "
            + (f"{q50:>12.2f}" if q50 is not None else f"{'inf':>12}")
        )
    lines.append(f"  wrote {out}/ (sweep.npz, sweep.csv, summary.json, heat maps)")
    return "\n".join(lines)
