"""``relaxhover report``: the optimal-vs-passive comparison report (the main job)."""

from __future__ import annotations

from .common import add_outputs

__all__ = ["register", "run"]

_HELP = """Compute and write the comparison report for a vehicle: relaxed-hover equilibria of every
failure set (both gyro signs), spin rate against the rotational damping, passive closed-loop runs
(double failure, the paper's Fig. 7, the simultaneous triple failure), a sweep over the delay of
the third failure with the optimal (IPOPT) response from the state at the third failure, and the
optimal benchmark for the simultaneous triple failure. Writes DIR/report.md, DIR/report.html,
DIR/summary.json, DIR/results/*.npz and DIR/figures/*.png. Finished tasks are cached in DIR/.cache
and reused when their inputs and the code are identical."""


def register(sub):
    """Add the ``report`` subcommand and its options to ``sub``."""
    p = sub.add_parser("report", help="optimal-vs-passive comparison report (main job)", description=_HELP)
    p.add_argument(
        "--vehicle", default="minnie", metavar="V", help="bundled vehicle name or TOML path (default: minnie)"
    )
    p.add_argument(
        "--out", default="relaxhover-report", metavar="DIR", help="output folder (default: ./relaxhover-report)"
    )
    p.add_argument("--quick", action="store_true", help="coarser sweeps, shorter runs, quick OCP settings (CI-sized)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (default: CPU count)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="Dask scheduler address (tcp://HOST:8786): run the tasks and the survivability sweeps on "
        "that cluster (pip install -e '.[distributed]'; the workers need DIR on a shared file system)",
    )
    p.add_argument("--no-survival", action="store_true", help="leave out the survivability section")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--ocp-starts",
        type=int,
        default=1,
        metavar="K",
        help="independent starts per OCP (different first guesses; the report gives the best, how many "
        "agree and their spread; default 1)",
    )
    p.add_argument(
        "--ocp-grid",
        choices=("quick", "default"),
        default="quick",
        help="resolution of the OCPs: quick (8 intervals per terminal revolution, refined where the fine "
        "re-simulation asks for it; default) or default (10 per revolution, as relaxhover ocp; slower)",
    )
    add_outputs(p, out="cache")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``relaxhover report`` with the parsed ``args``; return the exit code."""
    import sys

    from analysis.report.build import ReportConfig, ReportError, run_report

    cfg = ReportConfig(
        vehicle=args.vehicle,
        out=args.out,
        quick=args.quick,
        workers=args.workers,
        quiet=args.quiet,
        ocp_starts=args.ocp_starts,
        ocp_grid=args.ocp_grid,
        scheduler=args.scheduler,
        survival=not args.no_survival,
    )
    try:
        summary = run_report(cfg)
    except ReportError as exc:
        print(f"relaxhover report: error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        from analysis.report.render import closing_lines

        print("\n".join(closing_lines(summary)))
    return 0
