"""``relaxhover stability``: Floquet stability of the passive closed loop at the relaxed hover.

Thin layer over :mod:`analysis.stability.relaxed_hover`: one analysis (multipliers, dominant modes, confirmation by
simulation) or a one-parameter sweep (``--sweep PARAM=START:STOP:N``). Bad input (unknown parameter,
empty range, bad motor list) exits with code 2 and one line before anything is computed or written.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .common import add_outputs, add_vehicle_args, parse_damping, parse_motor_list, print_json, vehicle_from_args

__all__ = ["register", "run", "parse_sweep"]

_HELP = """Linearise the compiled closed loop (passive INDI + WLS controller and plant) about its steady
relaxed-hover motion after the given failures and report the Floquet multipliers of one revolution
(AD Jacobian of the closed-loop step, product over one spin period in the co-rotating frame), the
dominant modes and a confirmation by simulation (a small perturbation along the dominant mode decays
or grows as predicted). With --sweep, the spectral radius is computed over one design parameter
(continuation from the nominal design). The damping defaults to the paper's Fig. 7 value 0.0019."""


def register(sub):
    """Add the ``stability`` subcommand to ``sub``."""
    from analysis.stability.relaxed_hover import SWEEP_PARAMETERS

    p = sub.add_parser(
        "stability", help="Floquet stability of the passive closed loop at the relaxed hover", description=_HELP
    )
    add_vehicle_args(p)
    p.add_argument("--failed", default="2,4", metavar="2,4", help="failed motors, 1-based (default: 2,4)")
    p.add_argument(
        "--sweep",
        default=None,
        metavar="PARAM=START:STOP:N",
        help=f"sweep one parameter over N values; PARAM in {', '.join(SWEEP_PARAMETERS)}",
    )
    p.add_argument(
        "--settle",
        type=float,
        default=20.0,
        metavar="S",
        help="settling time of the simulations (from hover, and per sweep point), s (default 20)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write a PNG (multipliers, or the sweep)")
    add_outputs(p, plot="file")
    p.set_defaults(func=run)
    return p


def parse_sweep(text: str) -> tuple[str, np.ndarray]:
    """``"PARAM=START:STOP:N"`` -> (param, values). Unknown parameter or empty range -> InputError."""
    from analysis.stability.relaxed_hover import SWEEP_PARAMETERS

    if "=" not in str(text):
        raise InputError(f"--sweep: expected PARAM=START:STOP:N, got {text!r}")
    name, rng = (s.strip() for s in str(text).split("=", 1))
    if name not in SWEEP_PARAMETERS:
        raise InputError(f"--sweep: unknown parameter {name!r} (choose from {', '.join(SWEEP_PARAMETERS)})")
    parts = rng.split(":")
    if len(parts) != 3:
        raise InputError(f"--sweep {name}: expected START:STOP:N, got {rng!r}")
    try:
        start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise InputError(f"--sweep {name}: START, STOP must be numbers and N an integer, got {rng!r}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise InputError(f"--sweep {name}: START and STOP must be finite")
    if num < 1 or (num > 1 and start == stop):
        raise InputError(f"--sweep {name}: empty range {rng!r} (need N >= 1 and START != STOP for N > 1)")
    return name, np.linspace(start, stop, num)


def run(args) -> int:
    """Run ``relaxhover stability``; return the exit code."""
    from ..control import ControllerParams

    veh = vehicle_from_args(args)
    failed = parse_motor_list(args.failed, veh.n_rotors)
    if not failed or len(failed) >= veh.n_rotors:
        raise InputError("--failed: give the failed motors, leaving at least one working (e.g. 2,4)")
    if not (math.isfinite(args.settle) and args.settle > 0):
        raise InputError(f"--settle: must be a positive number of seconds, got {args.settle!r}")
    damping = parse_damping(args.damping)
    if damping is not None:
        if len(set(damping)) != 1:
            raise InputError("--damping: the stability analysis takes one value for all three axes")
        damping = damping[0]
    sweep_request = parse_sweep(args.sweep) if args.sweep is not None else None
    if args.plot is not None and not str(args.plot).lower().endswith(".png"):
        raise InputError(f"--plot: expected a .png file name, got {args.plot!r}")

    from matplotlib.figure import Figure

    from analysis.plots import plot_multipliers, plot_sweep
    from analysis.stability.closed_loop_model import GAMMA_DEFAULT
    from analysis.stability.relaxed_hover import analyse, apply_parameter, sweep

    from ..plotting import save_png

    if sweep_request is not None:
        name, values = sweep_request
        for v in values:  # all values valid before the long computation (one-line error otherwise)
            apply_parameter(ControllerParams(), GAMMA_DEFAULT if damping is None else damping, name, float(v))
        res = sweep(veh, name, values, failed, args.gyro_sign, damping, settle=args.settle)
        if args.plot:
            fig = Figure(figsize=(6.5, 3.8))
            plot_sweep(res, ax=fig.subplots())
            save_png(fig, args.plot, dpi=120, tight=True)
        if args.json:
            print_json(res)
            return 0
        print(
            f"sweep of {name}: failed {','.join(map(str, failed))}, {args.gyro_sign} gyro, "
            f"Gamma = {res['damping']:g} (nominal {name} = {res['nominal_value']:g}, rho = "
            f"{res['nominal_spectral_radius']:.4f})"
        )
        print(f"{name:>16} {'spectral radius':>16} {'spin [rad/s]':>13} {'periodicity':>12}  orbit       verdict")
        rows = zip(
            values,
            res["spectral_radius"],
            res["spin_rate"],
            res["periodicity_residual"],
            res["refined"],
            res["diverged"],
            res["stable"],
            res["limit_cycle_ptp"],
            strict=True,
        )
        for v, r, s, p, ref, d, st, lc in rows:
            verdict = "diverged" if d else ("stable" if st else "unstable")
            verdict += f" (limit cycle, spin ptp {lc:.2f} rad/s)" if lc > 0 else ""
            orbit = "-" if d else ("refined" if ref else "settled")
            print(f"{v:16.6g} {r:16.4f} {s:13.2f} {p:12.2e}  {orbit:<10}  {verdict}")
        return 0
    res, _ = analyse(veh, failed, args.gyro_sign, damping, settle=args.settle)
    if args.plot:
        fig = Figure(figsize=(5, 5))
        plot_multipliers(res, ax=fig.subplots())
        save_png(fig, args.plot, dpi=120, tight=True)
    if args.json:
        print_json(res.to_dict())
        return 0
    c = res.confirmation
    print(
        f"relaxed hover of the passive closed loop: failed {','.join(map(str, res.failed))}, {res.gyro_sign} gyro, "
        f"Gamma = {res.damping:g}"
    )
    print(
        f"  spin rate {res.spin_rate:.3f} rad/s, {res.steps_per_revolution:.2f} controller steps per revolution, "
        f"periodicity residual {res.residual:.2e}"
    )
    print(f"  spectral radius per revolution {res.spectral_radius:.5f} -> {'STABLE' if res.stable else 'UNSTABLE'}")
    if res.limit_cycle_ptp > 0:
        print(
            f"  the settled motion keeps oscillating (spin-rate peak-to-peak {res.limit_cycle_ptp:.3f} rad/s): "
            "the relaxed hover does not attract"
        )
    for d in res.dominant:
        mu = complex(*d["multiplier"])
        print(f"  mode |mu| = {d['modulus']:.5f} (mu = {mu.real:+.4f}{mu.imag:+.4f}j): {', '.join(d['states'])}")
    if res.bound_multipliers is not None and len(res.bound_multipliers):
        mx = float(np.max(np.abs(res.bound_multipliers)))
        print(f"  dead-motor command modes (not in the verdict): max |mu| = {mx:.5f}")
    print(
        f"  simulation: dominant-mode amplitude per revolution {c['measured_modulus']:.5f} "
        f"(predicted {c['predicted_modulus']:.5f}) -> {'agrees' if c['agrees'] else 'DISAGREES'}"
    )
    return 0
