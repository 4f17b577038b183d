"""Small survivability sweep: survival of the passive controller over the third-failure delay and the damping.

The sweep of ``relaxhover sweep`` on a small grid: the successive triple failure of the paper's Fig. 7
(motors 2 and 4 fail at 1 s, motor 3 ``delay`` seconds later), paper gyro sign, ideal sensors (the default),
four delays times two rotational dampings, one run per cell (no parameter uncertainty), 6 s runs. The plan
comes from :func:`analysis.survival.plan.make_plan`, the runs from :func:`analysis.survival.results.run_sweep` on a
local executor with two worker processes. It prints the table of the cells and writes ``small_sweep.png``
(the heat map of the survival probability) into the folder given as the first argument (default: the
current folder).

Run it with ``python examples/small_sweep.py [OUT_DIR]``.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from analysis.plots import map_groups, plot_survival_map  # noqa: E402
from analysis.survival.executors import make_executor  # noqa: E402
from analysis.survival.plan import make_plan  # noqa: E402
from analysis.survival.results import run_sweep  # noqa: E402


def main(out: Path) -> None:
    """Run the sweep and draw its heat map into ``out/small_sweep.png``."""
    out.mkdir(parents=True, exist_ok=True)
    plan = make_plan(
        vehicle="minnie",
        vary=["delay=0,0.5,1,1.5", "damping=0.0019,0.0025"],  # grid axes (the last one varies fastest)
        samples=1,
        base={"gyro_sign": "paper"},  # every other dimension keeps its base value (docs/sweep.md)
        duration=6.0,  # s: 3.5 s after the latest third failure (1 s + 1.5 s), time to settle
        chunk_size=4,  # runs per task
    )
    with make_executor(workers=2) as executor:  # local worker processes; workers=1 runs in this process
        result = run_sweep(plan, executor=executor, progress="off")
    s = result.summary
    ex = result.meta["executor"]
    print(
        f"{plan.n_cells} cells x {plan.n_runs // plan.n_cells} sample = {s['overall']['runs']} runs, "
        f"{s['overall']['survived']} survived ({ex['kind']} executor, {ex['workers']} workers)"
    )
    print(f"{'delay [s]':>10} {'damping':>10} {'P(survive)':>11} {'loss q50 [m]':>13}")
    for c in s["cells"]:
        q50 = c["altitude_loss_quantiles"]["q50"]
        loss = "inf" if q50 is None else f"{q50:.2f}"
        p = c["params"]
        print(f"{p['delay']:>10.2f} {p['damping']:>10.4g} {c['survival_probability']:>11.2f} {loss:>13}")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_survival_map(s, map_groups(s)[0], ax=ax)
    fig.tight_layout()
    path = out / "small_sweep.png"
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "."))
