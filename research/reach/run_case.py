"""Run one validation case of analysis.certificate.reach; append a JSON line to results.jsonl (this folder).

usage: python research/reach/run_case.py CASE EXIT HORIZON GRID
"""

import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from analysis.certificate.reach import backward_reachable_set, plot_reach

CASES = {
    "paper-hover": dict(gyro_sign="paper", damping=0.0019),
    "phys-24-0.0019": dict(damping=0.0019, start={"from_failed": (2, 4)}),
    "phys-hover": dict(damping=0.0019),
    "phys-delay-0.25": dict(damping=0.0019, start={"delay": 0.25}),
    "phys-delay-0.5": dict(damping=0.0019, start={"delay": 0.5}),
    "phys-24-0.003": dict(damping=0.003, start={"from_failed": (2, 4)}),
}
case, exit_, horizon, grid = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
res = backward_reachable_set(**CASES[case], exit=exit_, horizon=horizon, grid=grid)
tag = f"{case}_{exit_}_{horizon:g}_{grid}"
res.to_npz(f"/tmp/reach/{tag}.npz")
fig, axs = plt.subplots(1, 3, figsize=(16, 5))
for ax, pl in zip(axs, ["pq", "qr", "pr"], strict=True):
    plot_reach(res, ax=ax, plane=pl)
fig.tight_layout()
fig.savefig(f"/tmp/reach/{tag}.png", dpi=70)
row = dict(
    case=case,
    exit=exit_,
    horizon=horizon,
    shape=res.shape,
    spacing=res.meta["spacing"],
    v0=res.value_at_start,
    outside=res.outside,
    exterior_reached=res.meta["exterior_reached"],
    wall=round(res.wall_time, 1),
    start=res.start.round(2).tolist(),
    origin=res.meta["start_origin"],
    verdict=res.verdict,
)
with open(pathlib.Path(__file__).with_name("results.jsonl"), "a") as f:
    f.write(json.dumps(row) + "\n")
print(json.dumps(row))
