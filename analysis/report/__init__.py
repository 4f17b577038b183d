"""The optimal-vs-passive comparison report.

The optimal-vs-passive comparison report (``relaxhover report``): its task plan, the tasks, the numbers,
the Markdown/HTML pages, the survivability section and the progress line.

Modules
-------
build
    The report's plan and run (``run_report``).
plots
    The report's figures.
progress
    The progress line.
render
    Markdown and HTML.
summary
    Its numbers.
survival
    The survivability section.
tasks
    The cached tasks.
"""

from .build import GAMMA_REPORT, OCP_GRIDS, ReportConfig, ReportError, build_plan, run_report
from .plots import GYRO_RANGE_RAD_S, plot_delay_sweep, plot_gamma_sweep, plot_ocp_vs_passive
from .progress import LOG_INTERVAL_S, ReportProgress, read_status, status_file, status_writer
from .render import (
    EXTRA_SECTIONS,
    add_section,
    bracket_text,
    closing_lines,
    figure_caption,
    metrics_table_md,
    publish,
    render_html,
    survival_md,
)
from .summary import (
    GYRO_RANGE_DEG_S,
    VERDICTS,
    altitude_loss_after,
    compute_summary,
    delay_bracket,
    delay_sweep,
    settle_time,
    verdict,
)
from .survival import SurvivalConfig, SurvivalSection, survival_section
from .tasks import TASK_KINDS, cache_file, code_fingerprint, mode_suffix, run_task, task_key

__all__ = [
    "EXTRA_SECTIONS",
    "GAMMA_REPORT",
    "GYRO_RANGE_DEG_S",
    "GYRO_RANGE_RAD_S",
    "LOG_INTERVAL_S",
    "OCP_GRIDS",
    "ReportConfig",
    "ReportError",
    "ReportProgress",
    "SurvivalConfig",
    "SurvivalSection",
    "TASK_KINDS",
    "VERDICTS",
    "add_section",
    "altitude_loss_after",
    "bracket_text",
    "build_plan",
    "closing_lines",
    "cache_file",
    "code_fingerprint",
    "compute_summary",
    "delay_bracket",
    "delay_sweep",
    "figure_caption",
    "metrics_table_md",
    "mode_suffix",
    "plot_delay_sweep",
    "plot_gamma_sweep",
    "plot_ocp_vs_passive",
    "publish",
    "read_status",
    "render_html",
    "run_report",
    "run_task",
    "settle_time",
    "status_file",
    "status_writer",
    "survival_md",
    "survival_section",
    "task_key",
    "verdict",
]
