"""``relaxhover equilibrium``: relaxed-hover equilibria for a failure set or all of them."""

from __future__ import annotations

import math

from .common import add_vehicle_args, parse_motor_list, print_json, vehicle_from_args

__all__ = ["register", "run", "format_table"]

_HELP = """Solve for the relaxed hover (spin about a vertical body axis n_b with Omega_b = lambda n_b) of
a vehicle with some rotors failed. Square systems (one rotor left on a quadrotor) are solved by
Newton's method; families (two or more rotors left) are searched with IPOPT for the member that
minimises the objective. Motor numbers are 1-based. Exit code 0 whenever the computation ran
(also if no equilibrium exists), 2 for bad input."""


def register(sub):
    """Add the ``equilibrium`` subcommand to ``sub``."""
    p = sub.add_parser("equilibrium", help="relaxed-hover equilibria for a failure set", description=_HELP)
    add_vehicle_args(p)
    p.add_argument(
        "--failed", default="", metavar="2,3,4", help="failed motors, 1-based, comma separated (default: none)"
    )
    p.add_argument(
        "--objective",
        choices=("min-power", "min-spin"),
        default="min-power",
        help="selects the family member when rotors are left over: aerodynamic power sum d w^3 (default) or |lambda|",
    )
    p.add_argument(
        "--thrust-ratio",
        action="append",
        default=[],
        metavar="I/J=R",
        help="pin the family: thrust of motor I = R x thrust of motor J (repeatable)",
    )
    p.add_argument("--all", action="store_true", help="solve every failure set with up to three failed rotors")
    p.add_argument("--json", action="store_true", help="print JSON (an object; a list with --all)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``relaxhover equilibrium``; return the exit code."""
    from ..equilibrium import failure_sets, parse_thrust_ratio, solve_equilibrium
    from ..errors import InputError

    veh = vehicle_from_args(args)
    if args.all and (args.failed or args.thrust_ratio):
        raise InputError("--all cannot be combined with --failed or --thrust-ratio")
    if args.all:
        sets = failure_sets(veh.n_rotors, 3)
        ratios = []
    else:
        failed = parse_motor_list(args.failed, veh.n_rotors)
        if len(failed) >= veh.n_rotors:
            raise InputError("--failed: all rotors failed, no equilibrium can exist")
        sets = [failed]
        ratios = [parse_thrust_ratio(t, veh.n_rotors) for t in args.thrust_ratio]
    results = [
        solve_equilibrium(veh, failed=fs, gyro_sign=args.gyro_sign, objective=args.objective, thrust_ratios=ratios)
        for fs in sets
    ]
    if args.json:
        print_json([r.to_json() for r in results] if args.all else results[0].to_json())
    else:
        print(format_table(veh, results, args.gyro_sign))
    return 0


#: Residuals below this are rounding (the equations are solved to 1e-13 absolute): printed as a bound.
RESIDUAL_FLOOR = 1e-12


def _residual(value: float) -> str:
    return f"<{RESIDUAL_FLOOR:.0e}" if value < RESIDUAL_FLOOR else f"{value:.1e}"


def format_table(vehicle, results, gyro_sign) -> str:
    """Format the equilibria as a readable table (one row per failure set, any number of rotors).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (its name and damping Gamma, N m s/rad, head the table).
    results : sequence of Equilibrium
        One per row: failed set, existence, feasibility, body rates (rad/s, FRD), spin rate, tilt (deg),
        rotor speeds (rad/s), duty cycles, power (W) and residual.
    gyro_sign : str
        Gyro sign of the results (printed in the heading).

    Returns
    -------
    str
        The table (lines joined by newlines), with a closing line naming the failure sets whose spin rate
        exceeds a 2000 deg/s gyro range.
    """
    g = vehicle.rotational_damping
    n = vehicle.n_rotors
    wsw, duw = max(28, 7 * n), max(26, 6 * n)  # column widths: 6 + 1 and 5 + 1 characters per rotor
    lines = [
        f"vehicle {vehicle.name}  gyro sign {gyro_sign}  "
        f"damping Gamma = [{g[0]:.4g}, {g[1]:.4g}, {g[2]:.4g}] N m s/rad",
        f"{'failed':<10}{'exists':<8}{'feas.':<7}{'p,q,r [rad/s]':<26}{'|Omega|':>9}{'tilt':>7}  "
        f"{'rotor speed [rad/s]':<{wsw}}{'duty':<{duw}}{'power':>8}{'residual':>10}",
    ]
    for r in results:
        failed = ",".join(str(m) for m in r.failed) or "-"
        if not r.exists:
            lines.append(f"{failed:<10}{'no':<8}{'-':<7}{r.reason}")
            continue
        om = "[" + ", ".join(f"{round(v, 2) + 0.0:7.2f}" for v in r.omega_body) + "]"  # no "-0.00"
        ws = " ".join(f"{v:6.0f}" for v in r.rotor_speed)
        du = " ".join(f"{v:5.3f}" for v in r.duty)
        lines.append(
            f"{failed:<10}{'yes':<8}{('yes' if r.feasible else 'NO'):<7}{om:<26}{r.spin_rate:9.2f}{r.tilt_deg:6.1f}d  "
            f"{ws:<{wsw}}{du:<{duw}}{r.power:7.1f}W{_residual(r.residual):>10}"
        )
        if not r.feasible:
            lines.append(f"{'':<10}{r.reason}")
    gyro = math.radians(2000.0)
    fast = [",".join(map(str, r.failed)) for r in results if r.exists and r.spin_rate > gyro]
    if fast:
        lines.append(f"spin rate above a 2000 deg/s gyro range for failed sets: {'; '.join(fast)}")
    return "\n".join(lines)
