"""The detectors compared at one condition: the table, the scores with their intervals, ROC curves
and the trade-off between false alarms and delay."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd

from ..conclusions import set_order
from ..metrics import auc, roc_from_maxima
from ..stats import INTERVALS
from ..style import detector_colors, detector_name, fmt
from .page import (
    caption,
    draw_table,
    new_page,
    table_height,
)


# --- detector statistics ------------------------------------------------------------------------
def _missed_or_late(r):
    """The verdict's missed-or-late rate of a summary row (older tables: missed plus late)."""
    if "missed_or_late" in r:  # nan: every attacked run alarmed before the onset, nothing to say of misses
        v = r["missed_or_late"]
        return float(v) if v is not None else np.nan
    late = r.get("late_rate", 0.0)
    return float(r.get("missed_rate", np.nan)) + (float(late) if late is not None and np.isfinite(late) else 0.0)


def _bounds(row, c):
    """``(lo, hi)`` of score ``c`` in a summary row, or ``None`` (no interval columns, or undefined)."""
    lo, hi = row.get(f"{c}_lo", np.nan), row.get(f"{c}_hi", np.nan)
    try:
        return (float(lo), float(hi)) if np.isfinite(lo) and np.isfinite(hi) else None
    except TypeError:
        return None


def _notes(ok):
    """The distinct calibration notes of a summary (``[]`` when it has none or predates them)."""
    if "calibration_note" not in ok:
        return []
    return list(dict.fromkeys(n for n in ok["calibration_note"].dropna().astype(str) if n))


def _pct(v, nd=3):
    if not np.isfinite(v):
        return "-"
    x = 100 * v
    return f"{x:.0f} %" if x >= 10 else f"{x:.{nd}g} %"


def _cell(row, c):
    """A table cell of a summary score: value and interval; "not detected" for a delay of no detection."""
    v = row.get(c, np.nan)
    if not isinstance(v, (float, int, np.floating)) or isinstance(v, bool):
        return str(v)
    rate = c in ("far", "missed_rate", "late_rate", "far_calibration", "detected_rate")
    if c.startswith("delay") and not np.isfinite(v):
        return "not detected" if row.get("missed_rate", 0) == 1 else "-"
    text = _pct(v) if rate else fmt(v)
    if rate and c == "missed_rate" and v == 1:
        text = "100 % (all missed)"
    b = _bounds(row, c)
    if b and np.isfinite(v):
        text += f"\n[{_pct(b[0], 2)}, {_pct(b[1], 2)}]" if rate else f"\n[{fmt(b[0])}, {fmt(b[1])}]"
    return text


#: columns of the detector table: (summary column, header, width)
_TABLE_COLS = (("detector", "detector", 0.14), ("information", "uses", 0.1), ("threshold", "threshold", 0.07),
               ("far", "false alarms", 0.1), ("detected_rate", "detected by the deadline", 0.1),
               ("late_rate", "late", 0.1), ("missed_rate", "missed", 0.1),
               ("delay_median", "delay median [s]", 0.09), ("delay_max", "delay max [s]", 0.06),
               ("auc", "AUC", 0.08), ("auc_early", "AUC, early window", 0.08))


def fig_detection_table(summary, title, subtitle=""):
    """Threshold, false alarms, misses, delay and AUC per detector, as a table (each score with its
    95 % interval when the summary has ``<score>_lo``/``_hi``); a calibration note goes under it."""
    ok = summary[summary["status"] == "ok"] if "status" in summary else summary
    cols = [c for c in _TABLE_COLS if c[0] in ok or c[0] in ("detector",)]
    widths = np.array([c[2] for c in cols])
    widths = list(widths / widths.sum())
    rows = []
    for _, row in ok.iterrows():
        line = [detector_name(row["detector"]) if c == "detector" else _cell(row, c) for c, _, _ in cols]
        rows.append(line)
    target = ok["target_far"].dropna().iloc[0] if "target_far" in ok and ok["target_far"].notna().any() else None
    note = f"thresholds calibrated at a false-alarm probability of {target:g} per run" if target else ""
    fig, axes = new_page(1, 1, title=f"{title}: detectors compared", subtitle=note or subtitle, bottom=0.14)
    ax = axes[0, 0]
    colors = {}
    names = [c[0] for c in cols]
    for i, (_, row) in enumerate(ok.iterrows()):
        if _missed_or_late(row) >= 1 - 1e-12 and "detected_rate" in names:
            colors[(i, names.index("detected_rate"))] = "#f6d5d2"
        budget = row.get("far_budget", row.get("target_far", np.nan))
        if np.isfinite(budget) and float(row.get("far", 0.0)) > budget + 1e-12:
            colors[(i, names.index("far"))] = "#fbe3c4"
    header = [c[1] for c in cols]
    size = 8.0
    while size > 5.5 and table_height(fig, ax, rows, widths, fontsize=size, header=header) > 1.0:
        size -= 0.5  # many detectors: a smaller type rather than a table running into the caption
    draw_table(ax, rows, widths, header=header, fontsize=size, colors=colors)
    two = any("\n[" in c for line in rows for c in line)
    dl = ok["deadline"].dropna() if "deadline" in ok else pd.Series(dtype=float)
    detected = ("Detected: the first alarm after the onset that the attack-free twin run does not raise, within the "
                f"deadline ({float(dl.iloc[0]):g} s after the onset, or before the plant failed)" if len(dl)
                else "Detected: an alarm after the onset")
    foot = ([f"Each detector's threshold and scores. {detected}; late: after it; red: no run detected by the "
             "deadline; orange: false alarms above the budget."] + ([f"In brackets: {INTERVALS}."] if two else [])
            + [f"note: {n}" for n in _notes(ok)])
    caption(fig, "\n".join(foot))
    return fig


def fig_detector_metrics(summary, title, subtitle=""):
    """Delay, false alarms, misses and early AUC per detector as dots with 95 % interval bars.

    A detector that misses every attack has no delay: it is written "not detected" instead of a dot,
    and its missed rate is labelled "missed 100 %".
    """
    ok = summary[summary["status"] == "ok"] if "status" in summary else summary
    dets = list(ok["detector"])
    colors = detector_colors(dets)
    fig, axes = new_page(1, 4, title=f"{title}: detector scores with 95 % intervals", subtitle=subtitle,
                         wspace=0.12, left=0.17)
    for k, (ax, m) in enumerate(zip(axes[0], ("delay_median", "far", "missed_rate", "auc_early"), strict=True)):
        rate = m in ("far", "missed_rate")
        scale = 100.0 if rate else 1.0
        for i, (_, row) in enumerate(ok.iterrows()):
            v = float(row.get(m, np.nan))
            b = _bounds(row, m)
            c = colors[row["detector"]]
            if not np.isfinite(v):
                ax.text(0.02, i, "not detected" if row.get("missed_rate", 0) == 1 else "undefined",
                        transform=ax.get_yaxis_transform(), va="center", fontsize=7.5, color="0.3")
                continue
            if b:
                ax.plot([b[0] * scale, b[1] * scale], [i, i], color=c, lw=2.0, alpha=0.7)
            ax.plot([v * scale], [i], marker="o", ms=6, color=c, ls="none")
            if m == "missed_rate" and v == 1:
                ax.text(v * scale, i - 0.3, "missed 100 %", ha="right", va="bottom", fontsize=7.5, color="0.2")
            late = float(row.get("late_rate", 0) or 0) if m == "missed_rate" else 0.0  # missed or late: hollow
            if np.isfinite(late) and late > 0:
                ax.plot([(v + late) * scale], [i], marker="o", ms=6, mfc="white", mec=c, ls="none")
        ax.set_yticks(range(len(dets)), [detector_name(d) for d in dets] if k == 0 else [""] * len(dets))
        ax.set_ylim(len(dets) - 0.5, -0.7)
        label = {"far": "false alarms [%]", "missed_rate": "missed (dot), or late (hollow) [%]",
                 "delay_median": "detection delay, median [s]", "auc_early": "AUC, early window [-]"}[m]
        ax.set_xlabel(label)
        if m == "far":
            his = [b[1] for _, r in ok.iterrows() if (b := _bounds(r, m))] + list(ok[m].astype(float))
            ax.set_xlim(-1, 100 * min(1.0, max(his + [0.05]) * 1.15))
        elif rate:
            ax.set_xlim(-3, 103)
        elif m == "auc_early":
            ax.set_xlim(-0.03, 1.03)
            ax.axvline(0.5, color="0.6", lw=0.8, ls=":")
        else:
            ax.set_xlim(left=0)
        ax.grid(axis="y", visible=False)
    target = ok["target_far"].dropna() if "target_far" in ok else pd.Series(dtype=float)
    if len(target):
        axes[0, 1].axvline(100 * target.iloc[0], color="0.3", lw=0.9, ls="--")
    r = fig.canvas.get_renderer()  # room on the left for the longest detector name, measured
    widest = max((t.get_window_extent(r).width for t in axes[0, 0].get_yticklabels()), default=0.0)
    fig.subplots_adjust(left=min(0.4, (widest + 12) / fig.bbox.width + 0.01))
    return fig


def fig_roc(results, title, cases=None, labels=None, subtitle=""):
    """ROC per detector, from the per-run maxima of a results table.

    Without ``cases`` (one case): two panels, the whole attack window and its early window (the first
    ``evaluation.early`` seconds).  With ``cases``: one panel per case (the early window), titled by
    ``labels[case]``.
    """
    ok = results[(results["status"] == "ok") & results["kind"].isin(["normal", "attacked"])]
    colors = detector_colors(ok["detector"].unique())
    if cases is None:
        panels = [(ok, "max_window", "whole attack window"), (ok, "max_early", "early attack window")]
    else:
        panels = [(ok[ok["case"] == c], "max_early", (labels or {}).get(c, f"case {c}")) for c in cases]
    fig, axes = new_page(1, len(panels), title=f"{title}: ROC curves", subtitle=subtitle, wspace=0.25, top=0.84,
                         bottom=0.4)
    for ax, (data, col, name) in zip(axes[0], panels, strict=True):
        for det, g in data.groupby("detector", sort=False):
            _, pfa, pd_ = roc_from_maxima(g[g.kind == "normal"][col], g[g.kind == "attacked"][col])
            ax.plot(pfa, pd_, lw=1.5, color=colors[det], label=f"{detector_name(det)} (AUC {auc(pfa, pd_):.2f})",
                    clip_on=False)
        ax.plot([0, 1], [0, 1], color="0.5", ls=":", lw=0.8)
        ax.set_xlabel("false-alarm probability in the window [-]")
        ax.set_title("\n".join(textwrap.wrap(name, 50)), fontsize=9)
        ax.set_xlim(-0.03, 1.0)  # a perfect detector's curve runs up the left edge: keep it off the spine
        ax.set_ylim(0, 1.04)
        ax.set_aspect("equal", adjustable="box")
        ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2 if len(panels) < 3 else 1,
                  frameon=False)
    axes[0, 0].set_ylabel("detection probability [-]")
    return fig


def fig_tradeoff(tradeoff, title, cases=None, labels=None, subtitle=""):
    """Detection by the deadline, and the median delay, against the held-out false-alarm rate, per detector.

    ``tradeoff`` is a study's ``tradeoff.csv``: for each calibration target, the threshold set on the
    calibration runs, the false-alarm rate it gives on the held-out attack-free runs, the share of
    attacked runs detected by their deadline (attributable alarms) and the median delay.  Without
    ``cases`` (one case): two panels, detection and delay.  With ``cases``: one detection panel per case,
    titled by ``labels[case]``.  A filled dot marks the study's own calibration target.
    """
    data = tradeoff.copy()
    colors = detector_colors(data["detector"].unique())
    if cases is None:
        panels = [(data, "detected_rate", "detected by the deadline [-]", "detection"),
                  (data, "delay_median", "median delay of the attributable alarms [s]", "delay")]
    else:
        panels = [(data[data["case"] == c], "detected_rate", "detected by the deadline [-]",
                   (labels or {}).get(c, f"case {c}")) for c in cases]
    # one legend for every panel, beside them; each detector its own colour, marker and dash (14 colours alone
    # are too alike to tell apart)
    fig, axes = new_page(1, len(panels), title=f"{title}: detection against false alarms", subtitle=subtitle,
                         wspace=0.3, top=0.84, bottom=0.3, right=0.8)
    dets = list(dict.fromkeys(data["detector"]))
    look = {det: (_MARKERS[i % len(_MARKERS)], ("-", "--", ":", "-.")[(i // len(_MARKERS)) % 4])
            for i, det in enumerate(dets)}
    for ax, (d, col, ylabel, name) in zip(axes[0], panels, strict=True):
        for det, g in d.groupby("detector", sort=False):
            g = g.sort_values("far")
            marker, dash = look[det]
            ax.plot(g["far"], g[col], lw=1.2, marker=marker, ms=3.5, mfc="white", color=colors[det], ls=dash,
                    label=detector_name(det), clip_on=False)
            own = g[g["calibrated"].astype(bool)] if "calibrated" in g else g.iloc[:0]
            ax.plot(own["far"], own[col], ls="none", marker=marker, ms=5.5, color=colors[det], clip_on=False)
        ax.set_xscale("symlog", linthresh=0.01)
        ax.set_xlim(0, 1)
        ax.set_xlabel("false-alarm rate, held-out attack-free runs [-]")
        ax.set_ylabel(ylabel)
        if col == "detected_rate":
            ax.set_ylim(0, 1.04)
        ax.set_title("\n".join(textwrap.wrap(str(name), 40)), fontsize=9)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=6.5, loc="upper left", bbox_to_anchor=(0.81, 0.84), frameon=False)
    return fig


#: markers that tell detectors of alike colours apart
_MARKERS = ("o", "s", "^", "v", "D", "P", "X")


def _one_line(row, c):
    """A score and its interval on one line (table cells of many rows)."""
    return _cell(row, c).replace("\n", " ")


def fig_information_table(info, title, group, subtitle=""):
    """What each piece of information buys, for one calibration ``group``: per information set and legitimate
    change, the set's best detector, the conditions where it holds, and its rates in the worst of them.

    Parameters
    ----------
    info : pandas.DataFrame
        :func:`~rzda_compare.conclusions.information_table`.
    title : str
    group : str
        The ``group`` (calibration policy) drawn.
    """
    t = info[info["group"] == group]
    changes = list(dict.fromkeys(t["change"]))
    order = {inf: i for i, inf in enumerate(set_order(t))}
    t = t.assign(_s=t["information"].map(order), _c=t["change"].map(changes.index)).sort_values(["_s", "_c"])
    rows, colors = [], {}
    last = None
    for i, (_, r) in enumerate(t.iterrows()):
        first = r["information"] != last
        last = r["information"]
        rows.append([(str(r["information"]) + (" (with the controller)" if r["oracle"] else "")) if first else "",
                     "no change" if r["change"] == "none" else str(r["change"]), detector_name(r["detector"]),
                     f"{r['holds']} of {r['cases']}", _one_line(r, "missed_rate"), _one_line(r, "late_rate"),
                     _one_line(r, "far"), _one_line(r, "delay_median")])
        if r["holds"] == r["cases"]:
            colors[(i, 3)] = "#e3f1e5"
        elif r["holds"] == 0:
            colors[(i, 3)] = "#fbeede"
    header = ["information set (reads; knows)", "legitimate change", "best detector of the set", "holds in",
              "missed", "late", "false alarms", "median delay [s]"]
    widths = [0.19, 0.12, 0.14, 0.06, 0.15, 0.12, 0.12, 0.1]
    fig, axes = new_page(1, 1, title=f"{title}: what each piece of information buys ({group.replace('_', ' ')})",
                         subtitle=subtitle, bottom=0.1)
    ax = axes[0, 0]
    size = 7.5
    while size > 5.0 and table_height(fig, ax, rows, widths, fontsize=size, header=header) > 1.0:
        size -= 0.5
    draw_table(ax, rows, widths, header=header, fontsize=size, colors=colors)
    caption(fig, "Per information set and legitimate change, the detector of the set that holds in the most conditions "
                 "(design distance x model mismatch) under that change; its rates are those of its worst condition "
                 f"there (largest missed-or-late rate, then false-alarm rate). In brackets: {INTERVALS}. Green: it "
                 "holds in every condition; red: in none.")
    return fig


def fig_attack_matrix(summary, title, subtitle=""):
    """The attack x detector matrix of a study that sweeps ``attack``: per detector (rows, grouped by information
    set) and attack (columns), the conditions it holds in and its median delay where it holds.

    Parameters
    ----------
    summary : pandas.DataFrame
        The study's ``summary`` (an ``attack`` column).
    title, subtitle : str
    """
    from ..conclusions import attack_matrix_rows

    attacks, matrix = attack_matrix_rows(summary)
    rows, colors, last = [], {}, None
    for row in matrix:
        inf = row["information"]
        label = str(inf) + (" (with the controller)" if row["oracle"] else "") if inf != last else ""
        line = [label, detector_name(row["detector"])]
        last = inf
        for j, cell in enumerate(row["cells"]):
            if cell is None:
                line.append("–")
                continue
            held, cases, delay = cell
            line.append(f"{held}/{cases}" + (f", {fmt(delay, 2)} s" if held and np.isfinite(delay) else ""))
            colors[(len(rows), 2 + j)] = "#e3f1e5" if held == cases else "#fbeede" if held == 0 else "#fdf8e4"
        rows.append(line)
    header = ["information set (reads; knows)", "detector"] + [str(a) for a in attacks]
    w = 0.67 / max(1, len(attacks))
    widths = [0.2, 0.13] + [w] * len(attacks)
    fig, axes = new_page(1, 1, title=f"{title}: attack x detector", subtitle=subtitle, bottom=0.1)
    ax = axes[0, 0]
    size = 8.5

    def too_big(size):  # taller than the page, or a word of an attack's name wider than its column
        longest = max((len(word) for a in attacks for word in str(a).split()), default=0)
        return (table_height(fig, ax, rows, widths, fontsize=size, header=header) > 1.0
                or longest * 0.6 * size / 72 > w * fig.get_figwidth() * 0.84 - 0.1)

    while size > 4.5 and too_big(size):
        size -= 0.5
    draw_table(ax, rows, widths, header=header, fontsize=size, colors=colors)
    caption(fig, "Per detector and attack: the legitimate conditions in which the detector holds (sees the attack by "
                 "its deadline within the false-alarm budget), and the median of its median delays there. Green: it "
                 "holds in every condition; red: in none. The damage and every rate with its interval: the study's "
                 "summary.csv and docs/results.md.")
    return fig


def fig_worst_case(table, title, unit="", subtitle=""):
    """The detector-aware attack under each detector: the damage it does unseen, in its worst condition.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`~rzda_compare.conclusions.worst_case_table`.
    title, unit, subtitle : str
        ``unit``: the zero coordinates' unit.
    """
    t = table.iloc[::-1].reset_index(drop=True)
    fig, axes = new_page(1, 2, title=f"{title}: the most damaging attack each detector does not see",
                         subtitle=subtitle, bottom=0.16, left=0.22, wspace=0.1, width_ratios=(1.0, 1.1))
    ax, tab = axes[0, 0], axes[0, 1]
    y = np.arange(len(t))
    v = t["damage_median"].to_numpy(float)
    floor = max(np.nanmin(v[v > 0]) / 10 if (v > 0).any() else 1e-12, 1e-15)
    shown = np.where(v > 0, v, floor)
    lo = np.clip(t["damage_median_lo"].to_numpy(float), floor, None)
    hi = np.clip(t["damage_median_hi"].to_numpy(float), floor, None)
    fails = t["success_rate"].fillna(0).to_numpy(float) > 0
    ax.barh(y, shown, color=np.where(fails, "#c0392b", "#5b8db8"), height=0.6)
    ax.errorbar(shown, y, xerr=[np.clip(shown - lo, 0, None), np.clip(hi - shown, 0, None)], fmt="none",
                ecolor="k", lw=0.8, capsize=2)
    ax.set_xscale("log")
    for yi, (x, val) in enumerate(zip(np.maximum(shown, hi), v, strict=True)):  # the value at the end of each bar
        ax.text(x * 1.6, yi, fmt(val, 2) if val > 0 else "0", va="center", fontsize=6)
    ax.set_xlim(right=np.nanmax(np.maximum(shown, hi)) * 40)
    ax.set_yticks(y, [detector_name(d) + (" (with the controller)" if o else "")
                      for d, o in zip(t["detector"], t["oracle"], strict=True)], fontsize=7)
    ax.set_xlabel(f"damage under stealth{f' [{unit.strip()}]' if unit else ''}: max |z - z_0| (median of the runs)",
                  fontsize=7)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(axis="x", alpha=0.3)
    rows = []
    for _, r in table.iterrows():
        rate = (f"{_pct(r['stealthy_rate'])} [{_pct(r['stealthy_rate_lo'])}, {_pct(r['stealthy_rate_hi'])}]"
                if np.isfinite(r.get("stealthy_rate_lo", np.nan)) else _pct(r["stealthy_rate"]))
        rows.append([detector_name(r["detector"]), str(r["condition"]), rate,
                     (f"{fmt(r['delta0'], 2)}, {fmt(r['gain'], 2)}" if r["found"] else "none stealthy")])
    draw_table(tab, rows, [0.3, 0.24, 0.27, 0.19], header=["detector", "worst condition", "stealthy runs",
                                                          "delta0, gain"], fontsize=6)
    caption(fig, "For each detector and legitimate condition, the scaled robust ZDA (offset delta0 along the unstable "
                 "zero-dynamics direction, gain on its input) that moves the zero dynamics furthest from their "
                 "attack-free course while no alarm is attributable to it, searched by differential evolution on the "
                 "attacker's own runs and scored on the case's evaluation runs; the condition where it does the most. "
                 f"Red: the plant fails before any alarm in some runs. In brackets: {INTERVALS}.")
    return fig
