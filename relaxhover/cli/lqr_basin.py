"""``relaxhover lqr-basin``: the initial spins and third-failure delays the failure-aware LQR recovers from.

Thin layer over :func:`analysis.design.lqr_basin.lqr_basin` (docs/lqr.md). Writes, into ``--out`` when
given: ``lqr_basin_<sign>.npz`` (each with its ``.meta.json``) and ``lqr_basin.png``; everything is written
in a temporary folder next to ``--out`` and moved in at the end, so a failed run leaves no partial output.
"""

from __future__ import annotations

import sys

from .common import add_jit, add_outputs, add_vehicle_args, parse_damping, print_json, staged_folder

__all__ = ["register", "run"]

_HELP = """Basin of the failure-aware relaxed-hover LQR after the triple failure 2,3,4 (docs/lqr.md): from a grid
of initial body rates (r0 x p0 x q0) at the relaxed-hover attitude, which runs the LQR brings into the
relaxed hover; and, for the third-failure delays of the paper's Fig. 7 sweep, whether the LQR recovers when
it takes over from the passive controller's state at the third failure, and when it flies every phase."""


def register(sub):
    """Add the ``lqr-basin`` subcommand and its options to ``sub``."""
    p = sub.add_parser("lqr-basin", description=_HELP, help="initial spins and delays the failure-aware LQR recovers")
    add_vehicle_args(p, damping=False, gyro=False)
    p.add_argument(
        "--damping",
        default="0.0019",
        metavar="G",
        help="rotational damping Gamma in N m s/rad: one value for all axes or Gx,Gy,Gz (default 0.0019, the "
        "paper's Fig. 7 value)",
    )
    p.add_argument(
        "--gyro-sign",
        choices=("physical", "paper", "both"),
        default="both",
        help="rotor gyroscopic moment: physical, paper or both (default)",
    )
    add_jit(p)
    add_outputs(p, out="dir")
    p.add_argument("--out", default=None, metavar="DIR", help="folder for the .npz results and lqr_basin.png")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    p.set_defaults(func=run)
    return p


def _summary(res) -> dict:
    counts = res.recovered.sum(axis=(1, 2))
    return {
        "gyro_sign": res.gyro_sign,
        "fraction_recovered": res.fraction_recovered(),
        "recovered_per_r0": {f"{r:g}": int(n) for r, n in zip(res.r0, counts, strict=True)},
        "starts_per_r0": int(res.recovered[0].size),
        "delays": [
            {
                "delay_s": float(d),
                "from_passive_state": {"recovered": bool(a), "altitude_loss_m": float(b)},
                "lqr_every_phase": {"recovered": bool(c), "altitude_loss_m": float(e)},
            }
            for d, a, b, c, e in zip(
                res.delays,
                res.delay_recovered,
                res.delay_altitude_loss,
                res.scheduled_recovered,
                res.scheduled_altitude_loss,
                strict=True,
            )
        ],
        "smallest_recovered_delay_s": res.smallest_recovered_delay(),
        "smallest_recovered_delay_every_phase_s": res.smallest_recovered_delay(scheduled=True),
    }


def _text(s: dict) -> str:
    counts = ", ".join(f"{r}: {n}" for r, n in s["recovered_per_r0"].items())
    lines = [
        f"{s['gyro_sign']}: {s['fraction_recovered']:.0%} of the rate grid recovers; recovered of "
        f"{s['starts_per_r0']} starts per r0 [rad/s]: {counts}"
    ]
    for d in s["delays"]:
        a, b = (
            f"{x['altitude_loss_m']:7.2f} m" if x["recovered"] else "   lost  "
            for x in (d["from_passive_state"], d["lqr_every_phase"])
        )
        lines.append(f"  d = {d['delay_s']:4.2f} s: from the passive state {a}, LQR in every phase {b}")
    return "\n".join(lines)


def run(args) -> int:
    """Run ``relaxhover lqr-basin`` with the parsed ``args``; return the exit code."""
    from matplotlib.figure import Figure

    from analysis.design.lqr_basin import lqr_basin
    from analysis.design.lqr_plots import plot_basin, plot_delays

    from ..plotting import save_png

    damping = parse_damping(args.damping)
    damping = damping[0] if damping and len(set(damping)) == 1 else damping
    signs = ("physical", "paper") if args.gyro_sign == "both" else (args.gyro_sign,)
    results = [lqr_basin(args.vehicle, gyro_sign=g, damping=damping, jit=args.jit) for g in signs]
    summaries = [_summary(r) for r in results]
    if args.out:
        with staged_folder(args.out, ".lqr-basin-") as tmp:  # checked before the run (check_outputs)
            fig = Figure(figsize=(12, 4 * len(results)))
            ax = fig.subplots(len(results), 2, squeeze=False)
            for k, res in enumerate(results):
                res.to_npz(tmp / f"lqr_basin_{res.gyro_sign}.npz")
                plot_basin(res, ax=ax[k, 0])
                plot_delays(res, ax=ax[k, 1])
            fig.tight_layout()
            save_png(fig, tmp / "lqr_basin.png", dpi=70)
        print(f"lqr-basin: wrote {len(results)} npz and lqr_basin.png to {args.out}", file=sys.stderr)
    if args.json:
        print_json(summaries if len(summaries) > 1 else summaries[0])
    else:
        print("\n".join(_text(s) for s in summaries))
    return 0
