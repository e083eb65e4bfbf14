"""Figures as pure functions of tables and traces.

Two layers:

* ``plot_*`` draw on an axes they are given (``ax=``) and return it;
* ``fig_*`` compose one report page (a new :class:`matplotlib.figure.Figure`,
  A4 landscape, the bottom strip left free for a caption) from those.

Colours, line styles and display names come from :mod:`rzda_compare.style`,
so a run kind, a detector or a mitigator looks the same on every page.
Nothing here changes matplotlib's global state, reads files or simulates;
enter :func:`rzda_compare.style.context` for the report's look.
"""

from __future__ import annotations

from ..style import detector_colors
from .detectors import (
    fig_attack_matrix,
    fig_detection_table,
    fig_detector_metrics,
    fig_information_table,
    fig_roc,
    fig_tradeoff,
    fig_worst_case,
)
from .lorden import fig_delay_mtbfa
from .metrics import fig_metric_table
from .page import (
    METRICS,
    PAGE,
    VERDICT_COLORS,
    caption,
    draw_table,
    fig_text,
    mark_event,
    new_page,
    page_legend,
    plot_attack_window,
    plot_limits,
    plot_residual_band,
    plot_run_kinds,
    table_height,
)
from .resources import fig_attack_search
from .scenario import (
    fig_cases,
    fig_mitigation,
    fig_recovery_signal,
    fig_residuals,
    fig_scenario_outputs,
    fig_zero_and_unmeasured,
)
from .sweeps import (
    fig_axis,
    fig_heatmap,
    fig_verdict,
    verdict_conditions,
)

__all__ = ["fig_metric_table", "PAGE", "METRICS", "VERDICT_COLORS", "new_page", "caption", "draw_table", "table_height",
           "plot_attack_window", "plot_run_kinds", "plot_residual_band", "plot_limits", "mark_event", "page_legend",
           "fig_text", "fig_scenario_outputs", "fig_residuals", "fig_zero_and_unmeasured", "fig_recovery_signal",
           "fig_mitigation", "fig_cases", "fig_roc", "fig_detection_table", "fig_information_table",
           "fig_attack_matrix", "fig_worst_case",
           "fig_detector_metrics", "fig_axis",
           "fig_heatmap", "fig_verdict", "verdict_conditions", "detector_colors", "fig_tradeoff",
           "fig_delay_mtbfa", "fig_attack_search"]
