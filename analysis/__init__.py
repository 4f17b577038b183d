"""Design, analysis and reports on top of relaxhover and the optimal benchmark (paper section 3, docs/model.md).

The package imports :mod:`relaxhover` and :mod:`ocp`, never the other way round, and its subpackages by
concern do not import each other, except the report, which composes them (``docs/architecture.md``; checked
by the import-linter contracts of ``pyproject.toml``). Import the subpackages themselves; this file only
lists them.

Subpackages
-----------
design
    Feedback-gain design (LQR of docs/model.md §M25, pole placement), the discrete inner INDI loop at
    Ts = 2.5 ms (python-control models) and its margins, and which initial spins and third-failure delays the
    failure-aware relaxed-hover LQR recovers from.
stability
    Floquet stability of the passive closed loop at the relaxed hover: the sampled closed-loop model, the
    monodromy and its multipliers, the analysis and parameter sweeps.
spinup
    The one-rotor steady-spin family with its fold and stability, the basins of its stable part, the yaw
    rate reachable from rest, a quasi-static spin-up law, and the evidence section drawn from them
    (``docs/ocp-from-hover.md``).
survival
    Survivability maps: grid x Monte Carlo plans, the controllers they fly, batched runs, statistics,
    results, and the serial, process-pool and Dask executors.
certificate
    No-recovery certificates: the polynomial rates subsystem after a failure, the sum-of-squares search for a
    barrier, the independent rigorous checker of the certificate file, and the labelled numerical evidence of a
    Hamilton-Jacobi backward-reachable set (docs/certificate.md).
report
    The optimal-vs-passive comparison report: its task plan, the tasks, the numbers, the Markdown/HTML
    pages, the survivability section and the progress line.
plots
    Every figure of the package in one namespace (re-exports of each subpackage's ``plots`` module;
    functions take ``ax=`` or ``axes=`` and return them).
"""

__all__ = ["certificate", "design", "plots", "report", "spinup", "stability", "survival"]
