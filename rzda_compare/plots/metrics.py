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


def fig_metric_table(summary, metrics, cases, title, subtitle=""):
    """The median over the attacked runs of each metric, with its interval, one row per case.

    Parameters
    ----------
    summary : pandas.DataFrame
        The study's summary table (a metric's columns are the same on every detector's row of a case).
    metrics : sequence of (label, kind, meaning)
        The metrics in spec order.
    cases : dict
        ``{case: label}`` of the swept values.
    title, subtitle : str
    """
    ok = summary[summary["status"] == "ok"] if "status" in summary else summary
    first = ok.drop_duplicates("case").sort_values("case")
    header = ["case"] + [f"{label}\n({kind})" for label, kind, _ in metrics]
    widths = [0.34] + [0.66 / max(len(metrics), 1)] * len(metrics)
    rows = [[str(cases.get(int(r["case"]), r["case"]))] + [_cell(r, label) for label, _, _ in metrics]
            for _, r in first.iterrows()]
    fig, axes = new_page(1, 1, title=f"{title}: the study's metrics", subtitle=subtitle, bottom=0.14)
    ax = axes[0, 0]
    size = 8.0
    while size > 5.5 and table_height(fig, ax, rows, widths, fontsize=size, header=header) > 1.0:
        size -= 0.5
    draw_table(ax, rows, widths, header=header, fontsize=size)
    caption(fig, "Each metric's median over the attacked runs of the case, in brackets its 95 % percentile "
            "bootstrap interval over runs. " + " ".join(f"{label}: {meaning}." for label, _, meaning in metrics))
    return fig
