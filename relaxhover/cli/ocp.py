"""``relaxhover ocp``: optimal benchmark trajectory for a simultaneous rotor failure (IPOPT).

Thin layer over :func:`ocp.solve_triple_failure`. The ``ocp`` package is imported inside the functions
(the CLI is the composition root, ``docs/architecture.md``); the ``--strategy`` choices and their help come
from the registry :data:`ocp.strategies.STRATEGIES`.
"""

from __future__ import annotations

import sys

from ..errors import InputError
from .common import add_jit, add_outputs, add_vehicle_args, load_state, parse_damping, parse_motor_list, print_json

__all__ = ["register", "run", "summary_text"]


def register(subparsers):
    """Add the ``ocp`` subcommand and its options to ``subparsers``.

    Notes
    -----
    The body is the command's option table, one ``add_argument`` per option in ``--help`` order, so it
    stays one function: split up, the table would not read as the command's interface.
    """
    p = subparsers.add_parser(
        "ocp",
        help="optimal (IPOPT) transition from hover to the relaxed hover after a simultaneous rotor failure",
        description="Optimal control of the remaining rotor(s) after the failed motors stop at t = 0: from the "
        "hover trim into the relaxed hover with the least altitude loss (multiple shooting, RK4, exact Hessian, "
        "IPOPT/MUMPS, continuation initialization, built-in fine re-simulation).",
    )
    add_vehicle_args(p)
    p.add_argument("--failed", default="2,3,4", metavar="M,M,..", help="1-based failed motors (default 2,3,4)")
    p.add_argument(
        "--failure-mode",
        default="brake",
        choices=["brake", "coast", "prop-loss"],
        help="what the failed rotors do from t = 0: brake (duty 0, back-EMF brakes them; default), coast (no "
        "motor torque, they slow on their drag) or prop-loss (the propellers are gone, the bells brake)",
    )
    p.add_argument("--horizon", type=float, default=None, metavar="S", help="horizon in s (default 6)")
    p.add_argument(
        "--intervals",
        type=int,
        default=None,
        metavar="N",
        help="control intervals (default: 10 per revolution at the terminal spin rate; >= 8 required)",
    )
    p.add_argument(
        "--objective",
        default="max-altitude-loss",
        choices=("max-altitude-loss", "altitude-integral", "position-integral"),
        help="what the optimum minimises: the largest altitude loss (default), or the integral of the altitude "
        "or of the position error (docs/ocp.md)",
    )
    from ocp.strategies import AUTO, STRATEGIES, strategy_help  # the registry of initialization strategies

    p.add_argument("--strategy", default=AUTO, choices=(AUTO, *STRATEGIES), help=strategy_help())
    p.add_argument(
        "--x0",
        default=None,
        metavar="FILE",
        help="initial plant state (.npy with 13+n numbers, or .npz with key 'state'; e.g. the state "
        "at a delayed failure); default: the healthy hover trim",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=1,
        metavar="K",
        help="independent starts to compare local optima, each from a different first guess: different "
        "spin-up profiles with pulse, then the other strategies in the auto order (default 1)",
    )
    p.add_argument(
        "--from-scratch",
        action="store_true",
        help="do not start from a bundled or stored optimum (ocp/data, $RELAXHOVER_OCP_GUESSES): plan the starts "
        "as without one",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="run the --starts on N local worker processes (default 1: in this process); the numbers do not "
        "depend on N",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run the --starts on a Dask cluster (tcp://HOST:8786; needs relaxhover[distributed]) instead",
    )
    p.add_argument(
        "--no-bias-stage",
        action="store_true",
        help="skip the stage that measures the bias of the secondary objective terms (docs/ocp.md, accuracy)",
    )
    p.add_argument("--quick", action="store_true", help="coarsest admissible resolution (fast, for CI)")
    add_jit(p)
    p.add_argument(
        "--time-budget",
        type=float,
        default=1800.0,
        metavar="S",
        help="wall-time safety net of the whole solve, s (default 1800; reached -> exit 1, no result). "
        "Every IPOPT stage is capped by iterations, so a returned result does not depend on the speed of the machine",
    )
    p.add_argument("--out", default=None, metavar="FILE.npz", help="write the result (+ FILE.meta.json)")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="altitude, rates, rotor speeds, duty")
    p.add_argument("--json", action="store_true", help="print meta.json to stdout (no progress output)")
    add_outputs(p, out="file", plot="file")
    p.add_argument(
        "--keep-failed",
        action="store_true",
        help="write --out even if the solver did not converge (meta.success = false)",
    )
    p.set_defaults(func=run)


def _check_args(args, n_rotors):
    failed = parse_motor_list(args.failed, n_rotors)
    if not failed:
        raise InputError("--failed: give at least one motor")
    if len(failed) >= n_rotors:
        raise InputError(f"--failed {args.failed}: no remaining rotor")
    if args.horizon is not None and not args.horizon > 0:
        raise InputError(f"--horizon must be > 0 s, got {args.horizon:g}")
    if args.intervals is not None and args.intervals < 1:
        raise InputError(f"--intervals must be >= 1, got {args.intervals}")
    if args.starts < 1:
        raise InputError("--starts must be >= 1")
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.from_scratch and args.strategy == "stored":
        raise InputError("--from-scratch excludes --strategy stored")
    if args.time_budget is not None and not args.time_budget > 0:
        raise InputError(f"--time-budget must be > 0 s, got {args.time_budget:g}")
    for opt in ("out",):
        val = getattr(args, opt)
        if val is not None and not str(val).endswith(".npz"):
            raise InputError(f"--{opt} must end in .npz, got {val!r}")
    if args.plot is not None and not str(args.plot).endswith(".png"):
        raise InputError(f"--plot must end in .png, got {args.plot!r}")
    return failed


def run(args) -> int:
    """Run ``relaxhover ocp`` with the parsed ``args``; return the exit code."""
    from .common import vehicle_from_args

    veh = vehicle_from_args(args)
    failed = _check_args(args, veh.n_rotors)
    parse_damping(args.damping)
    import ocp

    progress = None
    if not args.json:
        tty = sys.stderr.isatty()

        def progress(msg):
            if tty and " iter " in msg:
                sys.stderr.write("\r" + msg[:110].ljust(110))
            elif " iter " not in msg:
                sys.stderr.write(("\r" if tty else "") + msg + "\n")
            sys.stderr.flush()

    x0 = load_state(args.x0) if args.x0 else None
    executor = None
    if args.scheduler is not None or args.workers > 1:
        from analysis.survival.executors import make_executor

        executor = make_executor(workers=args.workers, scheduler=args.scheduler)
    try:
        res = ocp.solve_triple_failure(
            veh,
            failed=failed,
            horizon=args.horizon,
            x0=x0,
            intervals=args.intervals,
            objective=args.objective,
            gyro_sign=args.gyro_sign,
            quick=args.quick,
            strategy=args.strategy,
            starts=args.starts,
            progress=progress,
            jit=args.jit,
            time_budget=args.time_budget,
            failure_mode=args.failure_mode,
            from_scratch=args.from_scratch,
            executor=executor,
            measure_bias=not args.no_bias_stage,
            echo_starts=not args.json,
        )
    except ocp.OcpSolverError as exc:
        if args.keep_failed and args.out and exc.result is not None:
            exc.result.to_npz(args.out)
        raise
    finally:
        if executor is not None:
            executor.close()
    if args.out:
        res.to_npz(args.out)
    if args.plot:
        from ocp.plot import save_result

        save_result(res, args.plot)
    if args.json:
        print_json(res.meta)
    else:
        print(summary_text(res.meta))
    return 0


def _at(value, digits):
    from ocp.result import format_at

    return "-" if value is None else format_at(value, digits) + " m"


def summary_text(m: dict) -> str:
    """Return what ``relaxhover ocp`` prints for a result's ``meta``: each start's loss (``--starts``), one line.

    Losses are written to the decimal place of their accuracy (``meta["accuracy"]``, docs/ocp.md), never more.
    """
    acc = m["accuracy"]
    d = acc["digits"]
    lines = []
    if m["starts"] > 1:
        for i, s in enumerate(m["initialization"]["starts"]):
            what = _at(s["max_altitude_loss"], d) if s["converged"] else f"not converged ({s['error']})"
            best = " (best)" if i + 1 == m.get("best_start") else ""
            lines.append(
                f"start {i + 1} {s['strategy']}: {what}{best}, {s['iterations_total']} it, {s['wall_s']:.0f} s"
            )
    if acc["secondary_bias_m"] is not None:
        sec = _at(abs(acc["secondary_bias_m"]), d)
    else:
        sec = f"not measured, <= {_at(acc['secondary_bias_bound_m'], d)} assumed"
    lines.append(
        f"{m['vehicle']} motors {','.join(map(str, m['failed']))} fail at t=0 ({m['failure_mode']}, "
        f"{m['gyro_sign']} gyro): max altitude loss {acc['loss_text']} (re-simulation "
        f"{_at(acc['resim_difference_m'], d)}, starts spread {_at(acc['starts_spread_m'], d)}, secondary terms "
        f"{sec}) over {m['horizon']:g} s, {m['intervals']} intervals; {m['status']} in {m['iterations']} it "
        f"({m['iterations_total']} incl. continuation), {m['wall_time_s']:.1f} s; strategy "
        f"{m['initialization']['strategy']}; re-simulation {'passed' if m['passed'] else 'FAILED'} (terminal ratio "
        f"{m['resim_terminal_ratio']:.2f})"
        + (f"; {m['starts_agreeing']} of {m['starts_converged']} converged starts agree" if m["starts"] > 1 else "")
    )
    return "\n".join(lines)
