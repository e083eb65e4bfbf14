"""The detectors across a sweep: scores along a swept axis, heat maps, and the verdict map (who holds
where, and with what delay)."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd

from ..conclusions import detector_sets, set_order
from ..stats import INTERVALS
from ..style import detector_colors, detector_name, field_name, fmt
from .detectors import _missed_or_late
from .page import (
    CAPTION_TOP,
    METRICS,
    TOP,
    VERDICT_COLORS,
    caption,
    new_page,
)


def _is_numeric(series):
    return pd.api.types.is_numeric_dtype(series)


def _yerr(g, m):
    """Error bar lengths ``(2, n)`` from ``m_lo``/``m_hi`` (``nan`` where undefined), or ``None`` if none is."""
    if f"{m}_lo" not in g or f"{m}_hi" not in g:
        return None
    y = g[m].to_numpy(float)
    lo, hi = g[f"{m}_lo"].to_numpy(float), g[f"{m}_hi"].to_numpy(float)
    defined = np.isfinite(y) & np.isfinite(lo) & np.isfinite(hi)
    if not defined.any():
        return None
    # a percentile interval may, rarely, not contain its estimate: never draw a bar of negative length
    err = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
    return np.where(defined, err, np.nan)


def fig_axis(summary, axis, title, metrics=("delay_median", "far", "missed_rate", "auc_early"), *, name=None,
             subtitle=""):
    """Performance against one swept axis, one line (or bar group) per detector.

    With one row per axis value and detector, and ``<metric>_lo`` / ``<metric>_hi`` columns in the
    summary, each point carries its 95 % interval as an error bar; the detectors are shifted slightly
    sideways so that their bars do not hide each other.  Several rows per axis value and detector
    (a mean over other swept axes) are averaged, without error bars.  A detector that detects nothing
    at an axis value has no delay there: a cross on the axis marks it.
    """
    ok = summary[summary["status"] == "ok"].copy()
    colors = detector_colors(ok["detector"].unique())
    name = name or field_name(axis)
    fig, axes = new_page(2, 2, title=f"{title}: against {name}", subtitle=subtitle, hspace=0.4, right=0.8)
    numeric = _is_numeric(ok[axis])
    if not numeric:
        ok[axis] = ok[axis].astype(str)
    single = not ok.duplicated([axis, "detector"]).any()
    if not single:  # a mean over the other swept axes: no interval survives averaging
        keep = [m for m in (*metrics, "late_rate") if m in ok]
        ok = ok[[axis, "detector"] + keep].groupby([axis, "detector"], as_index=False, sort=False).mean()
    dets = list(dict.fromkeys(ok["detector"]))
    cats = list(dict.fromkeys(ok[axis]))
    shown = late = False
    for ax, m in zip(axes.ravel(), metrics, strict=False):
        if numeric:
            xs = np.sort(ok[axis].unique().astype(float))
            step = float(np.min(np.diff(xs))) if xs.size > 1 else 1.0
            shift = 0.15 * step / max(len(dets) - 1, 1) if _yerr(ok, m) is not None else 0.0
            for j, det in enumerate(dets):
                g = ok[ok.detector == det].sort_values(axis)
                yerr = _yerr(g, m) if single else None
                shown |= yerr is not None
                x = g[axis].to_numpy(float) + (j - (len(dets) - 1) / 2) * shift
                y = g[m].to_numpy(float)
                ax.errorbar(x, y, yerr=yerr, color=colors[det], marker="o", ms=4, lw=1.5, elinewidth=0.8, capsize=2,
                            label=detector_name(det))
                if m == "missed_rate" and "late_rate" in g and (g["late_rate"].fillna(0) > 0).any():
                    late = True
                    ax.plot(x, y + g["late_rate"].fillna(0).to_numpy(float), color=colors[det], ls="--", lw=1.0,
                            marker="o", mfc="white", ms=4)
                if m.startswith("delay") and (~np.isfinite(y)).any():
                    ax.plot(x[~np.isfinite(y)], np.zeros((~np.isfinite(y)).sum()), marker="x", ms=7, ls="none",
                            color=colors[det], clip_on=False)
        else:
            width = 0.8 / len(dets)
            for j, det in enumerate(dets):
                g = ok[ok.detector == det].set_index(axis).reindex(cats).reset_index()
                yerr = _yerr(g, m) if single else None
                shown |= yerr is not None
                xb = np.arange(len(cats)) + (j - (len(dets) - 1) / 2) * width
                ax.bar(xb, g[m].to_numpy(float), width, yerr=yerr, color=colors[det], capsize=2,
                       error_kw={"elinewidth": 0.8}, label=detector_name(det))
                if m.startswith("delay"):
                    for xi in xb[~np.isfinite(g[m].to_numpy(float))]:
                        ax.text(xi, 0, "not detected", rotation=90, ha="center", va="bottom", fontsize=6,
                                color=colors[det])
            ax.set_xticks(np.arange(len(cats)), [textwrap.fill(str(c), 22) for c in cats], fontsize=7)
        ax.set_ylabel(METRICS.get(m, m))
        ax.set_xlabel(name)
    h, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, labs, loc="upper left", bbox_to_anchor=(0.81, TOP), fontsize=7.5, title="detector")
    notes = [f"Each panel: one score against {name}, one {'line' if numeric else 'bar'} per detector"]
    if shown:
        notes.append(f"error bars: {INTERVALS}" + ("; the detectors are shifted sideways to keep their bars apart"
                                                   if numeric else ""))
    if not single:
        notes.append("each point is the mean over the other swept fields (no interval)")
    if late:
        notes.append("dashed, hollow: missed or detected after the deadline (what the verdict counts)")
    caption(fig, "; ".join(notes) + ".")
    return fig


def fig_heatmap(summary, x, y, title, metric="auc_early", *, names=None, subtitle=""):
    """A two-axis sweep: ``metric`` over ``x`` and ``y``, one panel per detector (numbers in the cells)."""
    names = names or {}
    ok = summary[summary["status"] == "ok"]
    dets = list(dict.fromkeys(ok["detector"]))
    n = len(dets)
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = new_page(rows, cols, title=f"{title}: {METRICS.get(metric, metric)}", subtitle=subtitle,
                         hspace=0.6, wspace=0.35)
    vmax = 1.0 if "auc" in metric else float(np.nanmax(ok[metric])) if len(ok) else 1.0
    for ax, det in zip(axes.ravel(), dets, strict=False):
        g = ok[ok.detector == det].pivot_table(index=y, columns=x, values=metric)
        ax.imshow(g.to_numpy(float), cmap="viridis", vmin=0, vmax=vmax, aspect="auto")
        for (i, j), v in np.ndenumerate(g.to_numpy(float)):
            ax.text(j, i, fmt(v, 2), ha="center", va="center", fontsize=7,
                    color="white" if np.isfinite(v) and v < 0.6 * vmax else "black")
        ax.set_xticks(range(g.shape[1]), [fmt(c) if isinstance(c, float) else str(c) for c in g.columns], fontsize=7)
        ax.set_yticks(range(g.shape[0]), [fmt(c) if isinstance(c, float) else str(c) for c in g.index], fontsize=7)
        ax.set_title(detector_name(det), fontsize=9)
        ax.set_xlabel(names.get(x, field_name(x)), fontsize=8)
        ax.set_ylabel(names.get(y, field_name(y)), fontsize=8)
        ax.grid(False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig


def _short(value):
    if isinstance(value, float):
        return f"{value:g}"
    text = str(value).replace("_", " ")
    return text.replace("[", "").replace("]", "").replace(",", ", ") if text.startswith("[") else text


def verdict_conditions(summary, axes, names=None, every=False):
    """One label per case: the swept values in words, a field left out where it has its first case's value
    (unless ``every``: then every swept field is named).

    ``names`` maps a swept column to its display name (default: :func:`rzda_compare.style.field_name`).
    Returns ``{case: label}``.
    """
    names = names or {}
    cases = summary.drop_duplicates("case").sort_values("case")
    first = cases.iloc[0]
    out = {}
    for _, row in cases.iterrows():
        parts = [f"{names.get(a, field_name(a, unit=False))} {_short(row[a])}" for a in axes
                 if every or row[a] != first[a]]
        out[row["case"]] = ", ".join(parts) or "as designed"
    return out


#: the delay layer of :func:`fig_verdict`: every delay within the deadline, some later, none detected
DELAY_COLORS = {"within the deadline": "#4c9a5f", "some after the deadline": "#e0a030",
                "all after the deadline": "#c8453c", "not detected": "#9e9e9e"}


def _delay_cell(r):
    med, top = r.get("delay_median", np.nan), r.get("delay_max", np.nan)
    dl = r.get("deadline", np.nan)
    if r.get("status", "ok") != "ok":
        return VERDICT_COLORS["skipped" if r.get("status") == "skipped" else "failed"], ""
    if med is None or not np.isfinite(med):
        return DELAY_COLORS["not detected"], "-"
    late = top is not None and np.isfinite(top) and np.isfinite(dl) and top > dl + 1e-9
    late = late or float(r.get("late_rate", 0.0) or 0.0) > 0
    det = r.get("detected_rate", np.nan)
    key = ("all after the deadline" if late and det is not None and np.isfinite(det) and det == 0 else
           "some after the deadline" if late else "within the deadline")
    return (DELAY_COLORS[key],
            f"{med:.3g}\n{top:.3g}" if np.isfinite(top) else f"{med:.3g}")


def fig_verdict(summary, title, facets=(), names=None, ax=None, subtitle="", layer="verdict"):
    """The verdict map: per case (columns) and detector (rows), whether it holds, false-alarms or misses.

    ``facets`` are swept columns drawn as separate panels (e.g. the
    calibration policy); the other swept columns label the columns of each
    panel.  A cell is coloured by :func:`rzda_compare.verdict.verdict` and
    holds the missed-or-late rate over the held-out false-alarm rate, in
    percent; a corner mark counts the attacked runs that alarmed before the
    onset (``pre_onset_rate``, false alarms in their own category).  With
    ``ax`` (one panel only) it draws there.
    """
    from matplotlib.patches import Patch, Polygon, Rectangle

    from ..spec import swept_columns
    from ..verdict import verdict, verdict_rule

    names = names or {}
    sm = summary.copy()
    sm["verdict"] = verdict(sm)
    axes = [a for a in swept_columns(sm) if a not in facets]
    dets = list(dict.fromkeys(sm["detector"]))
    if "information" in sm:  # grouped by information set, in the tables' reading order (no set: last)
        order = {inf: i for i, inf in enumerate(set_order(sm))}
        sets = detector_sets(sm)["information"]
        dets.sort(key=lambda d: order.get(sets.get(d), len(order)))
    groups = list(sm.groupby(list(facets), sort=False)) if facets else [((), sm)]
    if len(facets) > 1:  # rows by the first facet, columns by the last, each in the table's order
        seen = {f: list(dict.fromkeys(sm[f])) for f in facets}
        groups.sort(key=lambda kg: tuple(seen[f].index(v) for f, v in zip(facets, kg[0], strict=True)))
    n = len(groups)
    across = sm[facets[-1]].nunique() if facets else 1  # the last facet's values run across the page
    cols = across if 2 <= across <= 3 and n % across == 0 else 2 if n > 1 else 1
    rows = int(np.ceil(n / cols))

    def first(col):
        return float(sm[col].dropna().iloc[0]) if col in sm and sm[col].notna().any() else None

    budget = first("far_budget") if first("far_budget") is not None else first("target_far")
    rule = (verdict_rule(budget, first("deadline"), first("miss_budget")) + " Cell text: missed or late % over "
            "false-alarm %; a black corner: some attacked runs alarmed before the onset (pre_onset_rate in the table); "
            "'-': every one did, so nothing can be said of misses.")
    if layer == "delay":
        rule = (f"Median delay of the first attributable alarm over the longest, in seconds after the onset; deadline "
                f"{first('deadline'):g} s." if first("deadline") is not None else "Median delay over the longest [s].")
    if ax is None:
        what = "detection delays" if layer == "delay" else "where each detector holds"
        fig, axs = new_page(rows, cols, title=f"{title}: {what}", subtitle="",
                            top=0.79, bottom=0.3, hspace=0.9, wspace=0.3 if cols < 3 else 0.08, left=0.175)
        fig.text(0.5, 0.885, textwrap.fill(subtitle or rule, 190), ha="center", va="top", fontsize=7.5)
        axs = axs.ravel()
    else:
        fig, axs = ax.figure, np.array([ax])
    for a, (key, g) in zip(axs, groups, strict=False):
        labels = verdict_conditions(g, axes, names, every=len(axes) == 1)
        cases = list(labels)
        fs = 6.5 if len(cases) <= 8 else 6 if len(cases) <= 12 else 5.5
        where = {}  # each (case, detector)'s first row, found once (not by a filter per cell)
        for pos, cd in enumerate(zip(g["case"], g["detector"], strict=True)):
            where.setdefault(cd, pos)
        # the cells go in as artists: the limits are set below, so no cell need update the data limits
        for j, case in enumerate(cases):
            for i, det in enumerate(dets):
                if (case, det) not in where:
                    continue
                r = g.iloc[where[case, det]]
                if layer == "delay":
                    colour, text = _delay_cell(r)
                    a.add_artist(Rectangle((j, i), 1, 1, color=colour, ec="white", lw=1))
                    a.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=fs - 1, color="white")
                    continue
                a.add_artist(Rectangle((j, i), 1, 1, color=VERDICT_COLORS[r["verdict"]], ec="white", lw=1))
                if r["verdict"] not in ("failed", "skipped"):
                    unmet = _missed_or_late(r)
                    a.text(j + 0.5, i + 0.5, f"{'-' if not np.isfinite(unmet) else f'{100 * unmet:.0f}'}\n"
                           f"{100 * r['far']:.0f}", ha="center", va="center", fontsize=fs, color="white")
                    pre = r.get("pre_onset_rate", 0.0)
                    if pre is not None and np.isfinite(pre) and pre > 0:
                        a.add_artist(Polygon([(j + 0.62, i), (j + 1, i), (j + 1, i + 0.38)], closed=True,
                                             color="black", lw=0))
        a.set_xlim(0, len(cases))
        a.set_ylim(len(dets), 0)
        a.set_xticks(np.arange(len(cases)) + 0.5)
        wide = len(cases) > 10  # many narrow columns: longer lines, fewer of them, so neighbours do not overlap
        a.set_xticklabels([textwrap.fill(labels[c], 32 if wide else 20) for c in cases], rotation=90,
                          fontsize=4.5 if wide else 6)
        a.set_yticks(np.arange(len(dets)) + 0.5)
        first_column = ax is not None or list(axs).index(a) % cols == 0
        a.set_yticklabels([detector_name(d) for d in dets] if first_column else [], fontsize=7)
        a.grid(False)
        for side in ("top", "right", "bottom", "left"):
            a.spines[side].set_visible(False)
        key = key if isinstance(key, tuple) else (key,)
        a.set_title(", ".join(f"{names.get(f, field_name(f, unit=False))} {_short(v)}"
                              for f, v in zip(facets, key, strict=True)), fontsize=9)
    for a in axs[n:]:
        a.set_visible(False)
    legend = DELAY_COLORS if layer == "delay" else VERDICT_COLORS
    fig.legend(handles=[Patch(color=c, label=v) for v, c in legend.items()], loc="lower center",
               bbox_to_anchor=(0.5, CAPTION_TOP + 0.005), ncol=len(legend), fontsize=8, frameon=False)
    return fig
