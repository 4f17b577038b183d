"""Wall time of the comparison report, per stage, for --quick and the full settings (targets:
full < 15 min, quick < 3 min on this 2-core machine).

    python benchmarks/bench_report.py            # quick and full, fresh output folders
    python benchmarks/bench_report.py --quick    # quick only

Each run uses a fresh temporary output folder (no cache reuse) and the default worker count.
"""

import argparse
import tempfile
import time

from analysis.report.build import ReportConfig, run_report


def bench(quick: bool, workers):
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_report(ReportConfig(out=tmp, quick=quick, workers=workers, quiet=True))
        wall = time.perf_counter() - t0
    label = "quick" if quick else "full"
    print(f"\n== {label}: total wall time {wall:.1f} s with {summary['timing']['workers']} workers")
    print(f"{'stage':<12}{'tasks':>7}{'computed':>10}{'sum of task times [s]':>24}")
    for stage, st in summary["timing"]["stages"].items():
        print(f"{stage:<12}{st['tasks']:>7}{st['computed']:>10}{st['task_seconds']:>24.1f}")
    return wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the quick report")
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    walls = {"quick": bench(True, args.workers)}
    if not args.quick:
        walls["full"] = bench(False, args.workers)
    print("\n" + ", ".join(f"{k}: {v:.1f} s" for k, v in walls.items()))


if __name__ == "__main__":
    main()
