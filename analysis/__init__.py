"""Design, analysis and reports on top of relaxhover and the optimal benchmark (paper section 3, docs/model.md).

The package imports :mod:`relaxhover` and :mod:`ocp`, never the other way round (``docs/architecture.md``).
Import the modules themselves; this file only lists them.

Modules
-------
gains
    Feedback-gain design on the ideally inverted chain of integrators with a first-order lag
    (LQR of docs/model.md §M25, pole placement), reference models and their delay filters.
loop_model, loops
    The discrete single-channel inner INDI loop at Ts = 2.5 ms (python-control models) and its metrics:
    margins, bandwidth, poles, sweeps.
closed_loop_model, floquet, stability
    Floquet stability of the passive closed loop at the relaxed hover: the sampled closed-loop model, the
    monodromy and its multipliers, the analysis and parameter sweeps.
lqr_basin
    Which initial spins and third-failure delays the failure-aware relaxed-hover LQR recovers from.
spinup_family, spin_basins, spin_reach, spinup_evidence
    The one-rotor steady-spin family with its fold and stability, the basins of its stable part, the yaw
    rate reachable from rest, and the evidence section drawn from them (``docs/ocp-from-hover.md``).
spinup_basin
    Where a single-rotor spin-up can start: precession and polhode diagnostics, and the basin of a
    quasi-static spin-up law on the rates subsystem.
sweep, sweep_run, sweep_stats, sweep_results, executors
    Survivability maps: grid x Monte Carlo plans, batched runs, statistics, results, and the serial,
    process-pool and Dask executors.
report, report_tasks, report_summary, report_render, report_survival, report_progress
    The optimal-vs-passive comparison report: its task plan, the tasks, the numbers, the Markdown/HTML
    pages, the survivability section and the progress line.
certificate
    No-recovery certificates: the polynomial rates subsystem after a failure, the sum-of-squares search for a
    barrier, the independent rigorous checker of the certificate file, and the labelled numerical evidence of a
    Hamilton-Jacobi backward-reachable set (docs/certificate.md).
plots
    Every figure of the package (functions take ``ax=`` or ``axes=`` and return them).
"""

__all__ = [
    "certificate",
    "closed_loop_model",
    "executors",
    "floquet",
    "gains",
    "loop_model",
    "loops",
    "lqr_basin",
    "plots",
    "report",
    "report_progress",
    "report_render",
    "report_summary",
    "report_survival",
    "report_tasks",
    "spin_basins",
    "spin_reach",
    "spinup_basin",
    "spinup_evidence",
    "spinup_family",
    "stability",
    "sweep",
    "sweep_results",
    "sweep_run",
    "sweep_stats",
]
