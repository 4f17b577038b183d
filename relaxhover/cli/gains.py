"""``relaxhover gains``: design the inner-loop feedback gains and analyse the discrete loop.

Prints the lean and yaw gains (LQR of docs/model.md §M25 or pole placement), the tabulated position
gains, the reference models with their delay filters, and the margins of the ideally inverted
continuous loop and of the discrete loop at Ts = 2.5 ms (``analysis.design.gains``, ``analysis.design.loops``).
"""

from __future__ import annotations

import math

from ..errors import InputError
from .common import add_outputs, add_vehicle_args, print_json, vehicle_from_args

__all__ = ["register", "run"]


def register(subparsers):
    """Add the ``gains`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "gains",
        help="design the feedback gains (LQR / pole placement) and analyse the discrete inner loop",
        description="Design the lean and yaw feedback gains on the ideally inverted chain of integrators "
        "with a first-order lag (docs/model.md §M25; LQR reproduces paper Table 2), list the tabulated "
        "position gains and the reference models, and report the margins of the discrete inner loop.",
    )
    add_vehicle_args(p, damping=True, gyro=False)
    p.add_argument("--design", choices=("lqr", "place"), default="lqr", help="design method (default: lqr)")
    p.add_argument(
        "--lag",
        default="table",
        metavar="T_H",
        help="lag T_h of the design plant: 'table' (0.032 s, reproduces Table 2; default), 'derived' "
        "(T_mot + 2/omega_sf of the controller) or seconds",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plots", metavar="DIR", default=None, help="write Bode, step and margin-sweep PNGs to DIR")
    add_outputs(p, plots="dir")
    p.set_defaults(func=run)


def _fmt(v, nd=4):
    return "inf" if v == math.inf else ("-inf" if v == -math.inf else f"{v:.{nd}f}")


def run(args) -> int:
    """Run ``relaxhover gains``; return the exit code."""
    import numpy as np

    from analysis.design.gains import design_gains
    from analysis.design.loops import with_discrete_margins

    vehicle = vehicle_from_args(args)
    lag = args.lag
    if lag not in ("table", "derived"):
        try:
            lag = float(lag)
        except ValueError:
            raise InputError(f"--lag: expected 'table', 'derived' or seconds, got {args.lag!r}") from None
        if not (math.isfinite(lag) and lag > 0):
            raise InputError(f"--lag: must be a positive number of seconds, got {args.lag!r}")
    res = with_discrete_margins(design_gains(args.design, lag=lag, vehicle=vehicle), vehicle)
    if args.plots:
        _plots(args.plots, res, vehicle)
    if args.json:
        print_json(res.to_dict())
        return 0
    rm = res.reference_model.to_dict()
    print(f"feedback gains ({res.method}), vehicle {vehicle.name}")
    print(f"{'channel':<9} {'k':>10} {'k_dot':>10} {'k_ddot':>10}   T_h [s]   Table 2")
    for ch in ("lean", "yaw"):
        g = getattr(res, ch)
        t2 = res.table2[ch]
        print(f"{ch:<9} {g[0]:10.4f} {g[1]:10.4f} {g[2]:10.4f}   {res.lags[ch]:.6f}  {list(t2)}")
    g = res.position
    print(f"{'position':<9} {g[0]:10.4f} {g[1]:10.4f} {g[2]:10.4f}   ({res.position_source})")
    src = res.design_inputs.get("lag_sources")
    if src:
        mt = src["motor_time_constants_s"]
        print(
            f"T_h: table {src['table_s']:g} s (default, reproduces Table 2); derived T_mot + 2/omega_sf = "
            f"{src['derived_T_mot_plus_2_over_omega_sf_s']:.7f} s (--lag derived); vehicle motor time constants: "
            f"R J/K_T^2 = {mt['paper']:.5f} s, linearised at hover {mt['linearized']:.5f} s, controller "
            f"{mt['controller']:g} s"
        )
    print("closed-loop poles of the ideally inverted loop [1/s]:")
    for ch, poles in res.poles.items():
        print(f"  {ch:<5} " + ", ".join(f"{p.real:.3f}{p.imag:+.3f}j" for p in np.asarray(poles)))
    print("reference models:")
    print(
        f"  lean PT2 omega={rm['lean']['omega']:g} rad/s zeta={rm['lean']['zeta']:g}; vertical PT2 "
        f"omega={rm['vertical']['omega']:g} zeta={rm['vertical']['zeta']:g}; yaw-rate PT1 "
        f"T={rm['yaw_rate']['time_constant']:g} s"
    )
    ad, pd = rm["attitude_delay"], rm["position_delay"]
    print(
        f"  attitude delay PT2 omega=2/T_att={ad['omega']:.4f} rad/s (T_att={ad['T_att']:.7f} s); "
        f"position delay PT2 omega={pd['omega']:.4f} rad/s (T_inner={pd['T_inner']:.6f} s)"
    )
    print("margins (ideal: continuous chain, loop at nu; discrete: Ts loop at the duty command):")
    for ch in ("lean", "yaw"):
        ideal, disc = res.margins[ch]["ideal"], res.margins[ch]["discrete"]
        print(
            f"  {ch:<5} ideal: GM {_fmt(ideal['gain_margin_db'], 1)} dB, PM {ideal['phase_margin_deg']:.1f} deg "
            f"at {ideal['crossover_rad_s']:.1f} rad/s"
        )
        print(
            f"        discrete: GM +{_fmt(disc['gain_margin_db'], 1)} / {_fmt(disc['gain_margin_lower_db'], 1)} dB, "
            f"PM {disc['phase_margin_deg']:.1f} deg at {disc['crossover_rad_s']:.1f} rad/s, bandwidth "
            f"{disc['bandwidth_rad_s']:.2f} rad/s, max|z| {disc['spectral_radius']:.4f}, overshoot "
            f"{disc['overshoot_pct']:.1f} %, settling {disc['settling_time_s']:.3f} s"
        )
    if args.plots:
        print(f"plots written to {args.plots}")
    return 0


def _plots(folder, res, vehicle):
    from pathlib import Path

    import numpy as np
    from matplotlib.figure import Figure

    from analysis.design.loop_model import LoopConfig
    from analysis.design.loops import margins_vs_lag, margins_vs_sensor_filter
    from analysis.plots import plot_bode, plot_margin_sweep, plot_step

    from ..plotting import save_png

    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"--plot: {folder} exists and is not a directory")
    cfgs = {ch: LoopConfig.from_vehicle(vehicle, ch) for ch in ("lean", "yaw")}
    figs = {}
    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.subplots(2, 1, sharex=True)
    for ch, cfg in cfgs.items():
        plot_bode(cfg, getattr(res, ch), ax=ax)
    figs["bode.png"] = fig
    fig = Figure(figsize=(6.5, 3.5))
    ax = fig.subplots()
    for ch, cfg in cfgs.items():
        plot_step(cfg, getattr(res, ch), ax=ax)
    figs["step.png"] = fig
    fig = Figure(figsize=(6.5, 3.5))
    ax = plot_margin_sweep(margins_vs_lag(cfgs["lean"], np.linspace(0.015, 0.06, 10)), ax=fig.subplots())
    ax.set_title("lean loop: LQR redesigned for each T_h (Table 2 error limits)")
    figs["margins_vs_lag.png"] = fig
    fig = Figure(figsize=(6.5, 3.5))
    # forward Euler: the controller's u0/motor-model loop is unstable above ~650 rad/s, the filter
    # itself above 2/Ts = 800 rad/s (marked in the plot)
    sweep = margins_vs_sensor_filter(cfgs["lean"], np.linspace(150.0, 750.0, 13), res.lean)
    ax = plot_margin_sweep(sweep, ax=fig.subplots())
    ax.set_title("lean loop: sensor-filter frequency (T_att follows)")
    figs["margins_vs_sensor_filter.png"] = fig
    for name, fig in figs.items():
        save_png(fig, out / name, dpi=120, tight=True)
