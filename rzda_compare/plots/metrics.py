"""The study's own metrics (``[[metrics]]``): one row per case, one column per metric."""

from __future__ import annotations

import numpy as np

from ..style import fmt
from .page import caption, draw_table, new_page, table_height


def _cell(row, label):
    label = f"metric_{label}"  # its columns (rzda_compare.study.tables.metric_column)
    v = row.get(label, np.nan)
    if f"{label}_error" in row and isinstance(row[f"{label}_error"], str) and row[f"{label}_error"]:
        return "failed"
    if v is None or not np.isfinite(v):
        return "n/a"
    lo, hi = row.get(f"{label}_lo", np.nan), row.get(f"{label}_hi", np.nan)
    unit = row.get(f"{label}_unit", "")
    unit = f" {unit}" if isinstance(unit, str) and unit else ""
    if np.isfinite(lo) and np.isfinite(hi):
        return f"{fmt(v)}{unit}\n[{fmt(lo)}, {fmt(hi)}]"
    return f"{fmt(v)}{unit}"


def fig_metric_table(summary, metrics, cases, title, subtitle="", per_detector=False):
    """The median over the attacked runs of each metric, with its interval, one row per case (or per case and
    detector, for the scores of a detector).

    Parameters
    ----------
    summary : pandas.DataFrame
        The study's summary table (a score of the runs is the same on every detector's row of a case).
    metrics : sequence of (label, kind, meaning)
        The metrics in spec order.
    cases : dict
        ``{case: label}`` of the swept values.
    title, subtitle : str
    per_detector : bool
        The metrics score a detector: one row per case and detector.
    """
    ok = summary[summary["status"] == "ok"] if "status" in summary else summary
    if per_detector:
        first = ok.sort_values(["case"], kind="stable")
        head, what = ["case", "detector"], "the detectors' metrics"
    else:
        first = ok.drop_duplicates("case").sort_values("case")
        head, what = ["case"], "the study's metrics"
    header = head + [f"{label}\n({kind})" for label, kind, _ in metrics]
    lead = [0.22, 0.22] if per_detector else [0.34]
    widths = lead + [(1 - sum(lead)) / max(len(metrics), 1)] * len(metrics)
    rows = [[str(cases.get(int(r["case"]), r["case"]))] + ([str(r["detector"])] if per_detector else []) +
            [_cell(r, label) for label, _, _ in metrics] for _, r in first.iterrows()]
    fig, axes = new_page(1, 1, title=f"{title}: {what}", subtitle=subtitle, bottom=0.14)
    ax = axes[0, 0]
    size = 8.0
    while size > 5.5 and table_height(fig, ax, rows, widths, fontsize=size, header=header) > 1.0:
        size -= 0.5
    draw_table(ax, rows, widths, header=header, fontsize=size)
    lead_text = ("Each detector's score on the attacked runs of the case, in brackets its 95 % interval where the "
                 "metric gives one. " if per_detector else
                 "Each metric's median over the attacked runs of the case, in brackets its 95 % percentile "
                 "bootstrap interval over runs. ")
    caption(fig, lead_text + " ".join(f"{label}: {meaning}." for label, _, meaning in metrics))
    return fig
