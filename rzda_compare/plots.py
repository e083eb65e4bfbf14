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

import textwrap

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import style
from .metrics import auc, roc_from_maxima
from .stats import INTERVALS
from .style import detector_colors, detector_name, field_name, fmt, run_kind_name, run_kind_style

__all__ = ["PAGE", "METRICS", "VERDICT_COLORS", "new_page", "caption", "draw_table", "table_height",
           "plot_attack_window", "plot_run_kinds", "plot_residual_band", "plot_limits", "mark_event", "page_legend",
           "fig_text", "fig_scenario_outputs", "fig_residuals", "fig_upper_tanks", "fig_recovery_signal",
           "fig_mitigation", "fig_cases", "fig_roc", "fig_detection_table", "fig_detector_metrics", "fig_axis",
           "fig_heatmap", "fig_verdict", "verdict_conditions", "detector_colors", "fig_tradeoff"]

#: A4 landscape [in]
PAGE = (11.69, 8.27)
#: page regions (figure fraction): the axes live between BOTTOM and TOP; the caption below CAPTION_TOP
TOP, BOTTOM, LEFT, RIGHT, CAPTION_TOP = 0.86, 0.19, 0.07, 0.97, 0.105

#: summary column -> axis label (with unit)
METRICS = {
    "delay_median": "detection delay, median [s]",
    "far": "false-alarm rate per run [-]",
    "missed_rate": "missed-detection rate [-]",
    "auc": "AUC, attack window [-]",
    "auc_early": "AUC, first 60 s of the attack [-]",
    "threshold": "threshold [scaled residual]",
}

#: verdict -> cell colour of the verdict map
VERDICT_COLORS = {"certified": "#2f7d45", "consistent": "#8cc29a", "false alarms": "#e0a030", "misses": "#c8453c",
                  "false alarms, misses": "#7a2a6e", "failed": "#9e9e9e"}


# --- pages -------------------------------------------------------------------------------------
def new_page(nrows=1, ncols=1, *, title="", subtitle="", top=TOP, bottom=BOTTOM, left=LEFT, right=RIGHT,
             hspace=0.35, wspace=0.25, sharex=False, axes=True, **kw):
    """A new A4-landscape page with a grid of axes (or none) under a left-aligned title.

    Returns ``(fig, axes)`` with ``axes`` a 2-D array (``None`` when ``axes=False``).
    """
    fig = Figure(figsize=PAGE)
    FigureCanvasAgg(fig)
    if title:
        fig.text(LEFT - 0.03, 0.965, title, fontsize=13, weight="bold", va="top")
    if subtitle:
        fig.text(LEFT - 0.03, 0.925, "\n".join(textwrap.wrap(subtitle, 165)), fontsize=8.5, va="top", color="0.25")
    if not axes:
        return fig, None
    ax = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex, **kw)
    fig.subplots_adjust(left=left, right=right, top=top, bottom=bottom, hspace=hspace, wspace=wspace)
    return fig, ax


def caption(fig, text, width=160):
    """A short caption under the figure (what to see); returns the text artist."""
    lines = []
    for para in str(text).split("\n"):
        lines.extend(textwrap.wrap(para, width) or [""])
    return fig.text(LEFT - 0.03, CAPTION_TOP, "\n".join(lines[:5]), fontsize=8.5, va="top", color="0.15")


def _char_in(fontsize):
    """A generous average character width [in] of the report's font (digits are 0.64 em wide)."""
    return 0.6 * fontsize / 72


class _Measure:
    """Text widths and line heights [in] measured with the figure's renderer, for wrapping table cells."""

    def __init__(self, fig, fontsize, weight="normal"):
        from matplotlib.font_manager import FontProperties

        self.fig, self.r = fig, fig.canvas.get_renderer()
        self.prop = FontProperties(size=fontsize, weight=weight)
        self._h = {}

    def width(self, s):  # call inside _unhinted(): as wide as the PDF draws it (style.RC)
        return self.r.get_text_width_height_descent(s, self.prop, ismath=False)[0] / self.fig.dpi

    def height(self, n):
        if n not in self._h:
            t = self.fig.text(0, 0, "\n".join(["Ág()[]|"] * n), fontproperties=self.prop)
            self._h[n] = t.get_window_extent(self.r).height / self.fig.dpi
            t.remove()
        return self._h[n]

    def wrap(self, text, avail):
        lines = []
        for para in str(text).split("\n"):
            cur = ""
            for word in para.split(" "):
                cand = f"{cur} {word}" if cur else word
                if self.width(cand) <= avail:
                    cur = cand
                    continue
                if cur:
                    lines.append(cur)
                while self.width(word) > avail and len(word) > 1:  # a word longer than the cell: break it
                    k = max(1, int(len(word) * avail / self.width(word)))
                    lines.append(word[:k])
                    word = word[k:]
                cur = word
            lines.append(cur)
        return "\n".join(lines)


def table_height(fig, ax, rows, widths, fontsize=8, header=None):
    """Height (axes fraction) that :func:`draw_table` would use for ``rows``."""
    return sum(_layout(fig, ax, rows, widths, fontsize, header)[1])


def _layout(fig, ax, rows, widths, fontsize, header):
    import matplotlib as mpl

    with mpl.rc_context({"text.hinting": "no_hinting"}):  # measured as wide as the PDF draws text
        return _measured_layout(fig, ax, rows, widths, fontsize, header)


def _measured_layout(fig, ax, rows, widths, fontsize, header):
    box = ax.get_position()
    w_in, h_in = box.width * fig.get_figwidth(), box.height * fig.get_figheight()
    pad = 0.5 * fontsize / 72
    body, bold = _Measure(fig, fontsize), _Measure(fig, fontsize, "bold")
    lines = ([(header, bold)] if header is not None else []) + [(r, body) for r in rows]
    wrapped, heights = [], []
    for row, m in lines:
        cells = [m.wrap(c, w * w_in - 2 * pad) for c, w in zip(row, widths, strict=True)]
        wrapped.append(cells)
        heights.append((m.height(max(c.count("\n") + 1 for c in cells)) + 0.7 * fontsize / 72) / h_in)
    return wrapped, heights, pad / w_in


def draw_table(ax, rows, widths, *, header=None, top=1.0, fontsize=8, colors=None, weights=None):
    """A table whose cells wrap their text (measured) to fit: ``widths`` are axes fractions per column.

    ``colors`` is ``{(row, col): facecolor}`` over the body rows; ``weights`` ``{row: "bold"}``.
    Returns the axes y of the table's bottom edge (so tables can be stacked).
    """
    from matplotlib.table import Table

    fig = ax.figure
    ax.set_axis_off()
    wrapped, heights, pad = _layout(fig, ax, rows, widths, fontsize, header)
    total = sum(heights)
    tab = Table(ax, bbox=(0, top - total, sum(widths), total))
    tab.auto_set_font_size(False)
    off = 1 if header is not None else 0
    for i, (row, h) in enumerate(zip(wrapped, heights, strict=True)):
        head = i < off
        for j, (text, w) in enumerate(zip(row, widths, strict=True)):
            face = "#e8edf3" if head else (colors or {}).get((i - off, j), "white")
            cell = tab.add_cell(i, j, w, h, text=text, loc="left", facecolor=face, edgecolor="0.75")
            cell.PAD = pad / w
            cell.set_text_props(fontsize=fontsize, va="center", parse_math=False,
                                weight="bold" if head else (weights or {}).get(i - off, "normal"))
    ax.add_table(tab)
    return top - total


def fig_text(title, body, fontsize=9):
    """A page of wrapped text."""
    fig, _ = new_page(title=title, axes=False)
    width = int((PAGE[0] * (RIGHT - LEFT + 0.03)) / _char_in(fontsize))
    lines = []
    for para in body.split("\n"):
        lines.extend(textwrap.wrap(para, width) or [""])
    fig.text(LEFT - 0.03, 0.89, "\n".join(lines[:int(0.78 * PAGE[1] * 72 / (fontsize * 1.25))]), fontsize=fontsize,
             va="top")
    return fig


# --- trace primitives ----------------------------------------------------------------------------
def plot_attack_window(ax, onset, end, label=True):
    """The attack window shaded (``label``: add it to the legend)."""
    if onset is not None:
        ax.axvspan(onset, end, color=style.EVENT_COLORS["attack"], zorder=0, lw=0,
                   label="attack window" if label else None)
    return ax


def plot_run_kinds(ax, t, series, *, names=None, clip=(), lw=1.1):
    """One line per run kind (``{kind: y}``) in its colour and style; the kinds in ``clip`` never set the
    y-limits: where they leave the axes a triangle marks the exit and the legend says "off scale"."""
    names = names or {}
    kept = [np.asarray(y, float) for k, y in series.items() if k not in clip]
    for kind, y in series.items():
        s = run_kind_style(kind)
        ax.plot(t, y, color=s["color"], ls=s["ls"], lw=lw, label=names.get(kind, s["name"]))
    if clip and kept:
        _clip_to(ax, t, kept, {k: y for k, y in series.items() if k in clip})
    return ax


def _clip_to(ax, t, kept, clipped):
    vals = np.concatenate([k[np.isfinite(k)] for k in kept]) if kept else np.array([0.0])
    lo, hi = float(vals.min()), float(vals.max())
    pad = 0.08 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    lo, hi = lo - pad, hi + pad
    ax.set_ylim(lo, hi)
    for kind, y in clipped.items():
        y = np.asarray(y, float)
        for out, edge, marker in ((np.flatnonzero(y > hi), hi, "^"), (np.flatnonzero(y < lo), lo, "v")):
            if out.size:  # the first exit through each edge
                ax.plot([t[out[0]]], [edge], marker=marker, ms=8, color=run_kind_style(kind)["color"],
                        clip_on=False, zorder=5, ls="none", label="triangle: a run leaves the axes (off scale)")


def plot_residual_band(ax, t0, t1, mean, thr, label="alarm threshold"):
    """The alarm's band ``mean +- thr`` from ``t0`` (start of the commissioning window) to ``t1``."""
    ax.fill_between([t0, t1], [mean - thr] * 2, [mean + thr] * 2, color=style.EVENT_COLORS["threshold"], alpha=0.12,
                    lw=0, label=label)
    for v in (mean - thr, mean + thr):
        ax.plot([t0, t1], [v, v], color=style.EVENT_COLORS["threshold"], lw=0.7, ls="--")
    return ax


def mark_event(ax, t, label, color=None, ls="-."):
    """A vertical line at an event (an alarm, a failure) with its label in the legend."""
    ax.axvline(t, color=color or style.EVENT_COLORS["alarm"], lw=1.0, ls=ls, label=label)
    return ax


def plot_limits(ax, lo, hi, label="saturation limit"):
    """Dashed lines at an input's limits."""
    for k, v in enumerate((lo, hi)):
        if np.isfinite(v):
            ax.axhline(v, color=style.EVENT_COLORS["saturation"], lw=0.8, ls=(0, (4, 3)),
                       label=label if k == 0 or not np.isfinite(lo) else None)
    return ax


def _unit(tr, name):
    return tr.units.get(name, "")


def page_legend(fig, axes, ncol=4, y=0.905):
    """One legend for a whole page: the distinct entries of ``axes``, in a row under the title."""
    seen = {}
    for ax in np.ravel(axes):
        if ax.get_visible():
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                seen.setdefault(lab, h)
    if not seen:
        return None
    r = fig.canvas.get_renderer()
    for n in range(ncol, 0, -1):  # as many columns as fit the page's width
        leg = fig.legend(seen.values(), seen.keys(), loc="upper left", bbox_to_anchor=(LEFT - 0.01, y), ncol=n,
                         fontsize=7.5, frameon=False, borderaxespad=0.0)
        if (LEFT - 0.01) * fig.bbox.width + leg.get_window_extent(r).width <= 0.99 * fig.bbox.width or n == 1:
            return leg
        leg.remove()
    return None


def fig_scenario_outputs(traces, title, onset, end, *, names=None, clip=(), u_limits=None, subtitle=""):
    """Measured outputs against the reference (left) and the plant inputs with their limits (right).

    ``clip``: run kinds that must not set the axes (a failed recovery); ``u_limits = (lo, hi)`` per input.
    """
    first = next(iter(traces.values()))
    p, m = first.y.shape[2], first.u_p.shape[2]
    rows = max(p, m)
    fig, axes = new_page(rows, 2, title=f"{title}: outputs and plant inputs", subtitle=subtitle, sharex=True,
                         top=0.8)
    outs, ins = first.names.get("outputs", []), first.names.get("inputs", [])
    for j in range(p):
        ax = axes[j, 0]
        ax.plot(first.t, first.r[:, j], color=style.EVENT_COLORS["reference"], ls=(0, (6, 3)), lw=1.0,
                label="reference")
        att = traces.get("attacked")
        noisy = att is not None and not np.allclose(att.y[0, :, j], att.x[0, :, j])
        if noisy:  # the sensors' noise would hide the runs: draw the true outputs, one measured run behind them
            ax.plot(att.t, att.y[0, :, j], color="0.75", lw=0.5, zorder=1, label="measured, attacked run")
        plot_run_kinds(ax, first.t, {k: (tr.x if noisy else tr.y)[0, :, j] for k, tr in traces.items()},
                       names=names, clip=clip)
        y_mc = att.extra.get("y_model") if att is not None else None
        if y_mc is not None and np.isfinite(y_mc).any():
            ax.plot(att.t, y_mc[0, :, j], color=style.EVENT_COLORS["model"], ls=":", lw=1.2,
                    label="nominal model in the detector, attacked run")
        n = outs[j] if j < len(outs) else f"y{j + 1}"
        ax.set_ylabel(style.signal_label(n, _unit(first, n), "true output" if noisy else "measured"))
        plot_attack_window(ax, onset, end)
    for j in range(m):
        ax = axes[j, 1]
        plot_run_kinds(ax, first.t, {k: tr.u_p[0, :, j] for k, tr in traces.items()}, names=names)
        if u_limits is not None:
            plot_limits(ax, u_limits[0][j], u_limits[1][j])
        n = ins[j] if j < len(ins) else f"u{j + 1}"
        ax.set_ylabel(style.signal_label(n, _unit(first, n), "plant input"))
        plot_attack_window(ax, onset, end)
    for i in range(rows):
        for k in range(2):
            if (k == 0 and i >= p) or (k == 1 and i >= m):
                axes[i, k].set_visible(False)
        axes[-1, 0].set_xlabel("time [s]")
        axes[-1, 1].set_xlabel("time [s]")
    page_legend(fig, axes)
    return fig


def fig_residuals(traces, title, onset, end, *, band=None, alarm=None, twin_alarm=None, subtitle=""):
    """The in-loop residual with its alarm band and the alarm instant (top), the residual minus the attack
    and the attack (bottom), per channel.

    ``band = (t0, mean, thr)`` with ``mean``/``thr`` per channel; ``alarm``: time of the alarm [s] or ``None``;
    ``twin_alarm``: time of the attack-free twin run's first alarm [s] (``None`` or ``nan``: it does not alarm).
    """
    tr = traces["attacked"]
    n = tr.residual.shape[2]
    fig, axes = new_page(2, n, title=f"{title}: residuals of the paper's detector", subtitle=subtitle, sharex=True,
                         top=0.8)
    ins = tr.names.get("inputs", [])
    for j in range(n):
        unit = _unit(tr, ins[j]) if j < len(ins) else ""
        ax = axes[0, j]
        if "normal" in traces:
            s = run_kind_style("normal")
            ax.plot(traces["normal"].t, traces["normal"].residual[0, :, j], color=s["color"], lw=1.0, label=s["name"])
        s = run_kind_style("attacked")
        ax.plot(tr.t, tr.residual[0, :, j], color=s["color"], lw=1.0, label="attacked")
        if band is not None:
            plot_residual_band(ax, band[0], tr.t[-1], band[1][j], band[2][j])
        if alarm is not None and np.isfinite(alarm):
            mark_event(ax, alarm, f"alarm at {alarm:.1f} s ({alarm - onset:.1f} s after onset)")
        if twin_alarm is not None and np.isfinite(twin_alarm):
            mark_event(ax, twin_alarm, f"attack-free twin's alarm at {twin_alarm:.1f} s", color="0.35", ls=":")
        if band is not None and alarm is not None and np.isfinite(alarm):
            _zoom(ax, tr, traces.get("normal"), j, band, alarm, onset)
        ax.set_ylabel(f"residual r{j + 1} = u_p{j + 1} - u_mc{j + 1} [{unit}]")
        plot_attack_window(ax, onset, end)
        ax = axes[1, j]
        ax.plot(tr.t, tr.alpha[0, :, j], color=style.EVENT_COLORS["alpha"], lw=1.0, label="attack alpha")
        ax.plot(tr.t, tr.residual[0, :, j] - tr.alpha[0, :, j], color="#2a6fb0", lw=1.0,
                label="residual minus attack, r - alpha")
        ax.set_ylabel(f"channel {j + 1} [{unit}]")
        ax.set_xlabel("time [s]")
        plot_attack_window(ax, onset, end, label=False)
    page_legend(fig, axes)
    return fig


def _zoom(ax, tr, normal, j, band, alarm, onset):
    """An inset around the alarm where the band is too thin to see on the panel's scale."""
    lo, hi = ax.get_ylim()
    if 2 * band[2][j] > 0.08 * (hi - lo):
        return
    t0, t1 = onset - 0.5 * max(alarm - onset, 10.0), alarm + 0.6 * max(alarm - onset, 10.0)
    sel = (tr.t >= t0) & (tr.t <= t1)
    # the left corner (upper or lower, its title included) that the panel's own traces cross least
    xf = (tr.t - ax.get_xlim()[0]) / np.ptp(ax.get_xlim())
    crossing = []
    for y0, y1 in ((0.58, 0.98), (0.06, 0.46)):
        n = 0
        for r in [tr.residual[0, :, j]] + ([normal.residual[0, :, j]] if normal is not None else []):
            yf = (r - lo) / (hi - lo)
            n += int(np.sum((xf > 0.1) & (xf < 0.48) & (yf > y0) & (yf < y1)))
        crossing.append(n)
    box = (0.12, 0.6, 0.34, 0.32) if crossing[0] <= crossing[1] else (0.12, 0.08, 0.34, 0.32)
    ins = ax.inset_axes(box)
    if normal is not None:
        ins.plot(normal.t[sel], normal.residual[0, sel, j], color=run_kind_style("normal")["color"], lw=0.9)
    ins.plot(tr.t[sel], tr.residual[0, sel, j], color=run_kind_style("attacked")["color"], lw=1.0)
    m, w = band[1][j], band[2][j]
    ins.fill_between([t0, t1], [m - w] * 2, [m + w] * 2, color=style.EVENT_COLORS["threshold"], alpha=0.15, lw=0)
    for v in (m - w, m + w):
        ins.axhline(v, color=style.EVENT_COLORS["threshold"], lw=0.7, ls="--")
    ins.axvline(alarm, color=style.EVENT_COLORS["alarm"], lw=1.0, ls="-.")
    ins.axvline(onset, color="0.4", lw=0.8, ls=":")
    r = tr.residual[0, sel, j]
    span = max(3 * w, float(np.nanmax(np.abs(r - m))) if np.isfinite(r).any() else w)
    ins.set_ylim(m - min(span, 4 * w), m + min(span, 4 * w))
    ins.set_xlim(t0, t1)
    ins.tick_params(labelsize=6)
    ins.set_title("zoom: the alarm", fontsize=7, pad=2)


def fig_upper_tanks(traces, title, onset, end, *, names=None, clip=(), failure=None, subtitle="", upper=None,
                    upper_label="upper limit"):
    """Zero coordinates (top) and the plant's unmeasured signals (bottom), one line per run kind.

    ``failure = (event, {kind: time})``: where a run left the plant's operating region (four-tank: a tank
    emptied or overflowed), marked on the unmeasured signal that reached its lower limit there, or
    crossed ``upper`` there.  ``upper``: a number, or ``{signal: number}``, the signals' upper limit
    (four-tank: the tank height); on a panel where a run goes above it, a thin dashed line labelled
    ``upper_label`` (not drawn where only an off-scale run, see ``clip``, goes above it).  The trace
    does not carry the plant's parameters, so the caller passes it.
    """
    first = next(iter(traces.values()))
    outs = set(first.names.get("outputs", []))
    hidden = [s for s in first.signals if s not in outs]
    nz = first.z.shape[2]
    n = max(nz, len(hidden), 1)
    fig, axes = new_page(2, n, title=f"{title}: zero dynamics and unmeasured states", subtitle=subtitle,
                         sharex=True, top=0.8)
    zn = first.names.get("zero", [])
    for j in range(nz):
        ax = axes[0, j]
        plot_run_kinds(ax, first.t, {k: tr.z[0, :, j] for k, tr in traces.items()}, names=names, clip=clip)
        name = zn[j] if j < len(zn) else f"z{j + 1}"
        ax.set_ylabel(style.signal_label(name, _unit(first, name), "zero dynamics"))
        plot_attack_window(ax, onset, end)
    for j, name in enumerate(hidden):
        ax = axes[1, j]
        plot_run_kinds(ax, first.t, {k: tr.signals[name][0] for k, tr in traces.items()}, names=names, clip=clip)
        ax.set_ylabel(style.signal_label(name, _unit(first, name), "not measured"))
        plot_attack_window(ax, onset, end, label=False)
        top = upper.get(name) if isinstance(upper, dict) else upper
        top = float(top) if top is not None and np.isfinite(top) else None
        if top is not None:
            lo, hi = ax.get_ylim()
            if lo < top < hi and any(np.nanmax(tr.signals[name][0]) > top for tr in traces.values()):
                ax.axhline(top, color=style.EVENT_COLORS["saturation"], lw=0.7, ls=(0, (4, 3)), label=upper_label)
                ax.set_ylim(lo, hi)
        if failure is not None:
            event, times = failure
            for kind, te in times.items():
                if not np.isfinite(te) or kind not in traces:
                    continue
                tr = traces[kind]
                i = int(np.clip(np.searchsorted(tr.t, te), 0, tr.t.size - 1))
                y = tr.signals[name][0]
                crossed = top is not None and y[i] > top and (i == 0 or not y[i - 1] > top)
                if crossed or y[i] <= np.nanmin(y) + 1e-2 * max(1e-9, np.nanmax(y) - np.nanmin(y)):
                    lo, hi = ax.get_ylim()  # an off-scale run's failure is marked at the edge it left by
                    ax.plot([te], [min(max(y[i], lo), hi)], marker="X", ms=9, color=style.EVENT_COLORS["empty"],
                            ls="none",
                            clip_on=False, zorder=6,
                            label=f"cross: {event} (times in the caption)")
    for j in range(n):
        axes[1, j].set_xlabel("time [s]")
        for i, count in ((0, nz), (1, len(hidden))):
            if j >= count:
                axes[i, j].set_visible(False)
    page_legend(fig, axes)
    return fig


def fig_recovery_signal(traces, title, onset, end, *, names=None, subtitle=""):
    """Each mitigator's output (its correction) against the attack ``alpha``, one row per mitigator, each
    row on its own scale (a recovery that fails cannot squeeze the others)."""
    rec = {k: tr for k, tr in traces.items() if k.startswith("recovery")}
    n = next(iter(traces.values())).alpha.shape[2]
    fig, axes = new_page(max(len(rec), 1), n, title=f"{title}: recovery signal against the attack",
                         subtitle=subtitle, sharex=True, hspace=0.45, top=0.83)
    names = names or {}
    for i, (kind, tr) in enumerate(rec.items()):
        s = run_kind_style(kind)
        ins = tr.names.get("inputs", [])
        for j in range(n):
            ax = axes[i, j]
            unit = _unit(tr, ins[j]) if j < len(ins) else ""
            ax.plot(tr.t, tr.alpha[0, :, j], color=style.EVENT_COLORS["alpha"], lw=1.0, label="attack alpha")
            ax.plot(tr.t, tr.z_r[0, :, j], color=s["color"], ls=s["ls"], lw=1.2,
                    label=f"{names.get(kind, s['name'])}: its output")
            a, z = np.abs(tr.alpha[0, :, j]), np.abs(tr.z_r[0, :, j])
            if np.isfinite(z).any() and np.nanmax(z) > 3 * max(np.nanmax(a), 1e-9):  # it would squeeze alpha
                _clip_to(ax, tr.t, [tr.alpha[0, :, j]], {kind: tr.z_r[0, :, j]})
            ax.set_ylabel(f"channel {j + 1} [{unit}]")
            ax.set_title(names.get(kind, s["name"]), fontsize=9, loc="left")
            plot_attack_window(ax, onset, end, label=i == 0 and j == 0)
    for j in range(n):
        axes[-1, j].set_xlabel("time [s]")
    page_legend(fig, axes, y=0.9)
    return fig


def fig_cases(traces_by_case, labels, title, onset, end, *, names=None, subtitle=""):
    """Every case of a swept scenario on one page: zero coordinates (top) and unmeasured signals (bottom).

    A run kind whose trace is the same in every case is drawn once; one that differs is drawn per case in
    its colour with a line style per case, labelled by ``labels[case]``.
    """
    names = names or {}
    cases = sorted(traces_by_case)
    first = traces_by_case[cases[0]]
    any_tr = next(iter(first.values()))
    outs = set(any_tr.names.get("outputs", []))
    hidden = [s for s in any_tr.signals if s not in outs]
    nz = any_tr.z.shape[2]
    n = max(nz, len(hidden), 1)
    fig, axes = new_page(2, n, title=f"{title}: all {len(cases)} cases", subtitle=subtitle, sharex=True, top=0.8)
    dashes = ("-", "--", ":", "-.", (0, (1, 1)), (0, (5, 1)))

    def same(kind):
        ref = first[kind].z[0]
        return all(kind in traces_by_case[c] and traces_by_case[c][kind].z[0].shape == ref.shape
                   and np.allclose(traces_by_case[c][kind].z[0], ref, equal_nan=True) for c in cases)

    for kind in first:
        s = run_kind_style(kind)
        each = [cases[0]] if same(kind) else cases
        for k, c in enumerate(each):
            tr = traces_by_case[c].get(kind)
            if tr is None:
                continue
            others = [d for d in dashes if d != s["ls"]]
            ls = s["ls"] if k == 0 else others[(k - 1) % len(others)]
            lab = names.get(kind, s["name"]) + ("" if len(each) == 1 else f", {labels.get(c, c)}")
            for j in range(nz):
                axes[0, j].plot(tr.t, tr.z[0, :, j], color=s["color"], ls=ls, lw=1.1, label=lab)
            for j, name in enumerate(hidden):
                axes[1, j].plot(tr.t, tr.signals[name][0], color=s["color"], ls=ls, lw=1.1, label=lab)
    zn = any_tr.names.get("zero", [])
    for j in range(n):
        for i, count in ((0, nz), (1, len(hidden))):
            ax = axes[i, j]
            if j >= count:
                ax.set_visible(False)
                continue
            plot_attack_window(ax, onset, end, label=i == 0 and j == 0)
            name = (zn[j] if j < len(zn) else f"z{j + 1}") if i == 0 else hidden[j]
            ax.set_ylabel(style.signal_label(name, _unit(any_tr, name), "zero dynamics" if i == 0 else "not measured"))
        axes[1, j].set_xlabel("time [s]")
    page_legend(fig, axes, ncol=3)
    return fig


def fig_mitigation(scenario, title, claims=None, *, names=None, case_labels=None, subtitle="", xmax=None):
    """Attack success rate gamma per recovery (and case), on linear axes with the paper's values.

    One row per case and recovery; a filled dot for the whole run, a hollow one for the attack window,
    each with its 95 % bootstrap interval over runs when there are several runs.  The right panel spans
    0 to past 1 (a value beyond it is drawn at its edge with a triangle and its number); where some values
    are small, the left panel zooms on them.  The paper's values are vertical black lines on both.
    """
    from .stats import mean_interval

    names = names or {}
    rec = scenario[scenario["kind"].astype(str).str.startswith("recovery")]
    claims = claims or {}
    paper = [v for k, v in claims.items() if k.startswith("gamma")]
    cases = list(dict.fromkeys(rec["case"])) if "case" in rec else [None]
    rows = []
    for case in cases:
        g = rec if case is None else rec[rec["case"] == case]
        for kind, h in g.groupby("kind", sort=False):
            label = names.get(kind, run_kind_name(kind))
            if case_labels and case in case_labels and len(cases) > 1:
                label = f"{label}\n{case_labels[case]}"
            vals = {}
            for col in ("gamma", "gamma_attack_window"):
                x = h[col].to_numpy(float)
                x = x[np.isfinite(x)]
                vals[col] = (x.mean() if x.size else np.nan, *mean_interval(x), x.size)
            rows.append((kind, label, vals))
    top = xmax or max([1.2] + [1.15 * p for p in paper])
    finite = [v[0] for _, _, vals in rows for v in vals.values() if np.isfinite(v[0])]
    small = [v for v in finite if v < 0.1 * top]
    zoom = max(small) * 1.35 if small and max(small) > 0 else None
    fig, axes = new_page(1, 2 if zoom else 1, title=f"{title}: attack success rate gamma per recovery",
                         subtitle=subtitle, left=0.24, bottom=0.26, wspace=0.08, sharey=True,
                         width_ratios=[1, 2] if zoom else None)
    panels = [(axes[0, 0], zoom), (axes[0, 1], top)] if zoom else [(axes[0, 0], top)]
    for ax, edge in panels:
        for i, (kind, _, vals) in enumerate(rows):
            s = run_kind_style(kind)
            for col, dy, face in (("gamma", -0.12, s["color"]), ("gamma_attack_window", 0.12, "white")):
                v, lo, hi, n = vals[col]
                if not np.isfinite(v):
                    continue
                y = i + dy
                if v > edge:
                    ax.plot([edge], [y], marker=">", ms=8, mfc=face, mec=s["color"], mew=1.5, clip_on=False,
                            ls="none")
                    if edge == top:
                        ax.text(edge * 0.985, y, f"{v:.3g} (off scale)", ha="right", va="center", fontsize=7.5)
                    continue
                if np.isfinite(lo):
                    ax.plot([lo, min(hi, edge)], [y, y], color=s["color"], lw=1.6)
                ax.plot([v], [y], marker="o", ms=7, mfc=face, mec=s["color"], mew=1.5, ls="none")
                ax.text(v + 0.012 * edge, y, f"{v:.3g}", ha="left", va="center", fontsize=7.5)
        if "gamma" in claims:
            ax.axvline(claims["gamma"], color=style.EVENT_COLORS["paper"], ls=(0, (5, 3)), lw=1.2,
                       label=f"paper, its recovery: {claims['gamma']:g}")
        if "gamma_comparison" in claims:
            ax.axvline(claims["gamma_comparison"], color=style.EVENT_COLORS["paper"], ls=":", lw=1.6,
                       label=f"paper, comparison method: {claims['gamma_comparison']:g}")
        if edge >= 1.0 and 1.0 not in paper:
            ax.axvline(1.0, color="0.5", lw=0.8, label="1 = as bad as no recovery")
        ax.set_xlim(-0.02 * edge, edge)
        ax.grid(axis="y", visible=False)
    ax0 = axes[0, 0]
    ax0.plot([], [], marker="o", color="0.3", ls="none", label="gamma over the whole run")
    ax0.plot([], [], marker="o", mfc="white", mec="0.3", ls="none", label="gamma over the attack window")
    ax0.set_yticks(range(len(rows)), [r[1] for r in rows])
    ax0.set_ylim(len(rows) - 0.5, -0.6)
    if zoom:
        ax0.set_title(f"zoom: 0 to {zoom:.2g}", fontsize=9)
        axes[0, 1].set_title("full range", fontsize=9)
    fig.supxlabel("attack success rate gamma = ||z_r - z_n|| / ||z_a - z_n|| [-] (0: the attack undone; "
                  "1: no better than no recovery)", y=0.2, fontsize=9)
    page_legend(fig, [a for a, _ in panels], ncol=5, y=0.16)
    return fig


# --- detector statistics ------------------------------------------------------------------------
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
               ("auc", "AUC", 0.08), ("auc_early", "AUC, first 60 s", 0.08))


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
                 "delay_median": "detection delay, median [s]", "auc_early": "AUC, first 60 s [-]"}[m]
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

    Without ``cases`` (one case): two panels, the whole attack window and its first 60 s.  With
    ``cases``: one panel per case (first 60 s of the attack), titled by ``labels[case]``.
    """
    ok = results[(results["status"] == "ok") & results["kind"].isin(["normal", "attacked"])]
    colors = detector_colors(ok["detector"].unique())
    if cases is None:
        panels = [(ok, "max_window", "whole attack window"), (ok, "max_early", "first 60 s of the attack")]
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
    fig, axes = new_page(1, len(panels), title=f"{title}: detection against false alarms", subtitle=subtitle,
                         wspace=0.25, top=0.84, bottom=0.4)
    for ax, (d, col, ylabel, name) in zip(axes[0], panels, strict=True):
        shared = {}
        for det, g in d.groupby("detector", sort=False):
            g = g.sort_values("far")
            k = shared[colors[det]] = shared.get(colors[det], -1) + 1  # a colour already used here: another dash
            ax.plot(g["far"], g[col], lw=1.4, marker="o", ms=3, mfc="white", color=colors[det],
                    ls=("-", "--", ":", "-.")[k % 4], label=detector_name(det), clip_on=False)
            own = g[g["calibrated"].astype(bool)] if "calibrated" in g else g.iloc[:0]
            ax.plot(own["far"], own[col], ls="none", marker="o", ms=5, color=colors[det], clip_on=False)
        ax.set_xscale("symlog", linthresh=0.01)
        ax.set_xlim(0, 1)
        ax.set_xlabel("false-alarm rate, held-out attack-free runs [-]")
        ax.set_ylabel(ylabel)
        if col == "detected_rate":
            ax.set_ylim(0, 1.04)
        ax.set_title("\n".join(textwrap.wrap(str(name), 50)), fontsize=9)
        ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2 if len(panels) < 3 else 1,
                  frameon=False)
    return fig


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


def _missed_or_late(r):
    """The verdict's missed-or-late rate of a summary row (older tables: missed plus late)."""
    if "missed_or_late" in r:  # nan: every attacked run alarmed before the onset, nothing to say of misses
        v = r["missed_or_late"]
        return float(v) if v is not None else np.nan
    late = r.get("late_rate", 0.0)
    return float(r.get("missed_rate", np.nan)) + (float(late) if late is not None and np.isfinite(late) else 0.0)


#: the delay layer of :func:`fig_verdict`: every delay within the deadline, some later, none detected
DELAY_COLORS = {"within the deadline": "#4c9a5f", "some after the deadline": "#e0a030",
                "all after the deadline": "#c8453c", "not detected": "#9e9e9e"}


def _delay_cell(r):
    med, top = r.get("delay_median", np.nan), r.get("delay_max", np.nan)
    dl = r.get("deadline", np.nan)
    if r.get("status", "ok") != "ok":
        return VERDICT_COLORS["failed"], ""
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

    from .spec import swept_columns
    from .verdict import verdict, verdict_rule

    names = names or {}
    sm = summary.copy()
    sm["verdict"] = verdict(sm)
    axes = [a for a in swept_columns(sm) if a not in facets]
    dets = list(dict.fromkeys(sm["detector"]))
    groups = list(sm.groupby(list(facets), sort=False)) if facets else [((), sm)]
    n = len(groups)
    cols = 2 if n > 1 else 1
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
                            top=0.79, bottom=0.3, hspace=0.9, wspace=0.3, left=0.16)
        fig.text(0.5, 0.885, textwrap.fill(subtitle or rule, 190), ha="center", va="top", fontsize=7.5)
        axs = axs.ravel()
    else:
        fig, axs = ax.figure, np.array([ax])
    for a, (key, g) in zip(axs, groups, strict=False):
        labels = verdict_conditions(g, axes, names, every=len(axes) == 1)
        cases = list(labels)
        fs = 6.5 if len(cases) <= 8 else 6 if len(cases) <= 12 else 5.5
        for j, case in enumerate(cases):
            for i, det in enumerate(dets):
                row = g[(g["case"] == case) & (g["detector"] == det)]
                if row.empty:
                    continue
                r = row.iloc[0]
                if layer == "delay":
                    colour, text = _delay_cell(r)
                    a.add_patch(Rectangle((j, i), 1, 1, color=colour, ec="white", lw=1))
                    a.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=fs - 1, color="white")
                    continue
                a.add_patch(Rectangle((j, i), 1, 1, color=VERDICT_COLORS[r["verdict"]], ec="white", lw=1))
                if r["verdict"] != "failed":
                    unmet = _missed_or_late(r)
                    a.text(j + 0.5, i + 0.5, f"{'-' if not np.isfinite(unmet) else f'{100 * unmet:.0f}'}\n"
                           f"{100 * r['far']:.0f}", ha="center", va="center", fontsize=fs, color="white")
                    pre = r.get("pre_onset_rate", 0.0)
                    if pre is not None and np.isfinite(pre) and pre > 0:
                        a.add_patch(Polygon([(j + 0.62, i), (j + 1, i), (j + 1, i + 0.38)], closed=True, color="black",
                                            lw=0))
        a.set_xlim(0, len(cases))
        a.set_ylim(len(dets), 0)
        a.set_xticks(np.arange(len(cases)) + 0.5)
        a.set_xticklabels([textwrap.fill(labels[c], 20) for c in cases], rotation=90, fontsize=6)
        a.set_yticks(np.arange(len(dets)) + 0.5)
        a.set_yticklabels([detector_name(d) for d in dets], fontsize=7)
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
