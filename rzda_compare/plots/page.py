"""A report page: its size and margins, captions, tables that fit their box, and the ``plot_*``
primitives the figures are drawn from (each draws on the axes it is given)."""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .. import style
from ..style import run_kind_style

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
    "auc_early": "AUC, early attack window [-]",
    "threshold": "threshold [scaled residual]",
}

#: verdict -> cell colour of the verdict map
VERDICT_COLORS = {"passes": "#2f7d45", "fault first": "#4a78b0", "undecided": "#c9c27a", "false alarms": "#e0a030",
                  "misses": "#c8453c", "false alarms, misses": "#7a2a6e", "failed": "#9e9e9e", "skipped": "#e6e6e6"}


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

    #: widths already measured, by text and everything the measure depends on (a report measures the same
    #: cells many times while it fits its tables)
    _widths: dict = {}
    #: cells already wrapped, by text, width and the measure's key
    _wrapped: dict = {}
    #: how far [em] a sum of word widths may be from the width of the line they make before the line is measured
    #: whole (the report's font adds exactly; a font kerning across spaces by less than this wraps the same)
    JOIN_TOLERANCE = 0.25

    def __init__(self, fig, fontsize, weight="normal"):
        import matplotlib as mpl
        from matplotlib.font_manager import FontProperties

        self.fig, self.r = fig, fig.canvas.get_renderer()
        self.prop = FontProperties(size=fontsize, weight=weight)
        self._h = {}
        rc = mpl.rcParams
        self._key = (float(fontsize), weight, float(fig.dpi), rc["text.hinting"], rc["text.hinting_factor"],
                     rc["text.kerning_factor"], str(rc["text.language"]), tuple(rc["font.family"]),
                     tuple(rc["font.sans-serif"]), tuple(rc["font.serif"]), tuple(rc["font.monospace"]),
                     rc["font.size"], rc["font.style"], rc["font.variant"], rc["font.stretch"])

    def width(self, s):  # call inside _unhinted(): as wide as the PDF draws it (style.RC)
        key = (s,) + self._key
        w = self._widths.get(key)
        if w is None:
            if len(self._widths) > 200_000:
                self._widths.clear()
            w = self._widths[key] = self.r.get_text_width_height_descent(s, self.prop, ismath=False)[0] / self.fig.dpi
        return w

    def height(self, n):
        if n not in self._h:
            t = self.fig.text(0, 0, "\n".join(["Ág()[]|"] * n), fontproperties=self.prop)
            self._h[n] = t.get_window_extent(self.r).height / self.fig.dpi
            t.remove()
        return self._h[n]

    def wrap(self, text, avail):
        """``text`` with its words wrapped into lines at most ``avail`` [in] wide (a word wider than that is cut);
        remembered by text, width and everything the measure depends on (a report wraps the same cells many times
        while it fits its tables)."""
        key = (str(text), float(avail), self.JOIN_TOLERANCE) + self._key
        out = self._wrapped.get(key)
        if out is None:
            if len(self._wrapped) > 50_000:
                self._wrapped.clear()
            out = self._wrapped[key] = self._wrap(str(text), float(avail))
        return out

    def _wrap(self, text, avail):
        # A line's width is the sum of its words' and spaces' (the font's advances: no kerning across a space);
        # where that sum is within JOIN_TOLERANCE per word of ``avail`` the line is measured whole, so every
        # decision is the one measuring each candidate line would take, with a word measured once
        tol = self.JOIN_TOLERANCE * self.prop.get_size_in_points() / 72
        space = self.width(" ")
        lines = []
        for para in text.split("\n"):
            cur, cur_w, joins = "", 0.0, 0
            for word in para.split(" "):
                if cur:
                    cand, w, joins_c = f"{cur} {word}", cur_w + space + self.width(word), joins + 1
                    if abs(w - avail) <= tol * joins_c:  # too close to call from the sum
                        w, joins_c = self.width(cand), 0
                else:
                    cand, w, joins_c = word, self.width(word), 0
                if w <= avail:
                    cur, cur_w, joins = cand, w, joins_c
                    continue
                if cur:
                    lines.append(cur)
                while self.width(word) > avail and len(word) > 1:  # a word longer than the cell: break it
                    k = max(1, int(len(word) * avail / self.width(word)))
                    lines.append(word[:k])
                    word = word[k:]
                cur, cur_w, joins = word, self.width(word), 0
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
