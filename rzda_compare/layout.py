"""Layout checks and typeset key/value tables for report pages (matplotlib object API only, no pyplot/rcParams).

:func:`text_outside` lists drawn texts sticking out of the figure or of their table cell;
:func:`key_value_rows` flattens a study spec into rows that :func:`fig_key_value_pages` typesets over pages.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.axes import Axes
from matplotlib.axis import Axis, Tick
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from matplotlib.table import Table
from matplotlib.text import Annotation, Text

__all__ = ["text_outside", "key_value_rows", "fig_key_value_pages"]


def _tick_drawn(axis, tick):
    """Whether *axis* draws *tick*: its location lies in the view interval (the test matplotlib applies)."""
    lo, hi = sorted(axis.get_transform().transform(np.sort(axis.get_view_interval())))
    loc = float(np.squeeze(axis.get_transform().transform(tick.get_loc())))
    return bool(np.isfinite(loc)) and lo - 1e-10 * (hi - lo) <= loc <= hi + 1e-10 * (hi - lo)


def _collect(artist, texts, tables):
    """Append the texts and tables below *artist* that get drawn: visible, with visible ancestors."""
    for child in artist.get_children():
        if (not child.get_visible() or (isinstance(child, Axis) and isinstance(artist, Axes) and not artist.axison)
                or (isinstance(child, Tick) and isinstance(artist, Axis) and not _tick_drawn(artist, child))):
            continue
        if isinstance(child, (Text, Table)):
            (texts if isinstance(child, Text) else tables).append(child)
        _collect(child, texts, tables)


def _extent(text, renderer):
    """Window extent of the text itself (an annotation's arrow excluded); None if not drawn or empty."""
    if not text.get_visible() or not text.get_text().strip():
        return None
    if isinstance(text, Annotation):
        if not text._check_xy(renderer):  # annotation_clip: the annotation is not drawn
            return None
        text.update_positions(renderer)
    bb = Text.get_window_extent(text, renderer)
    return bb if bb.width > 0 and bb.height > 0 and np.all(np.isfinite(bb.get_points())) else None


def text_outside(fig, tol=1.0) -> list[str]:
    """Lay *fig* out and list every drawn text that sticks out of the figure or of its table cell.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; given an Agg canvas if its canvas cannot render.
    tol : float
        Pixels a text may stick out before it counts.

    Returns
    -------
    list of str
        One line per offending text and container, e.g.
        ``"'threshold [scaled res' sticks out of its table cell by 12.3 px on the right"``; empty if clean.
        Table cells are also checked to lie inside the figure.

    Notes
    -----
    Text is measured unhinted, as the PDF backend draws it (hinted Agg text is about 7 % narrower, so a
    check with hinting would pass cells whose text overflows in the PDF).
    """
    import matplotlib as mpl

    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)
    with mpl.rc_context({"text.hinting": "no_hinting"}):
        return _text_outside(fig, tol)


def _text_outside(fig, tol):
    fig.draw_without_rendering()  # the layout and every extent, without rasterising (half the time of a draw)
    renderer, texts, tables, problems = fig.canvas.get_renderer(), [], [], []

    def check(label, inner, outer, where):
        excess = (outer.x0 - inner.x0, outer.y0 - inner.y0, inner.x1 - outer.x1, inner.y1 - outer.y1)
        sides = [f"{d:.1f} px on the {s}" for s, d in zip(("left", "bottom", "right", "top"), excess, strict=True)
                 if d > tol]
        if sides:
            name = label.get_text().strip().replace("\n", " / ")[:50]
            problems.append(f"{where[0]}'{name}' sticks out of {where[1]} by {' and '.join(sides)}")

    _collect(fig, texts, tables)
    for text in texts:
        if (bb := _extent(text, renderer)) is not None:
            check(text, bb, fig.bbox, ("", "the figure"))
    for table in tables:
        for (r, c), cell in sorted(table.get_celld().items()):
            if cell.get_visible():
                cell_bb = cell.get_window_extent(renderer)
                check(cell.get_text(), cell_bb, fig.bbox, (f"table cell ({r}, {c}) ", "the figure"))
                if (bb := _extent(cell.get_text(), renderer)) is not None:
                    check(cell.get_text(), bb, cell_bb, ("", "its table cell"))
    return problems


def _fmt(v):
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_fmt(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return ", ".join(f"[{_fmt(x)}]" if isinstance(x, (list, tuple)) else _fmt(x) for x in v) or "[]"
    return str(v)


def _is_tables(v):
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _pairs(d, prefix=""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            yield from _pairs(v, key + ".")
        elif _is_tables(v):
            for i, item in enumerate(v, 1):
                yield from _pairs(item, f"{key}[{i}].") if item else [(f"{key}[{i}]", "{}")]
        else:
            yield key, _fmt(v)


def key_value_rows(spec: dict) -> list[tuple[str, str, str]]:
    """Flatten a nested (TOML/JSON-like) spec into ``(section, key, value)`` rows.

    Top-level scalars (and scalar lists) come first, with section ``""``; a top-level
    table ``[attack]`` gives section ``"attack"``; a list of tables ``[[mitigators]]``
    gives sections ``"mitigators 1"``, ``"mitigators 2"``, ...  Nested tables give dotted
    keys (``"params.variant"``), nested lists of tables indexed ones (``"runs[2].seed"``).
    Values: strings unquoted, floats as ``repr``, booleans ``true``/``false``, scalar
    lists ``"10, 5, 2"``, empty lists ``"[]"``, empty tables ``"{}"``.

    Parameters
    ----------
    spec : dict
        The spec, e.g. from ``tomllib.load``.

    Returns
    -------
    list of (str, str, str)
        ``(section, key, value)`` rows in spec order (top-level scalars first).
    """
    rows = [("", str(k), _fmt(v)) for k, v in spec.items() if not isinstance(v, dict) and not _is_tables(v)]
    for k, v in spec.items():
        if isinstance(v, dict) or _is_tables(v):
            for sec, item in ([(str(k), v)] if isinstance(v, dict) else [(f"{k} {i}", x) for i, x in enumerate(v, 1)]):
                rows += [(sec, kk, vv) for kk, vv in _pairs(item)] or [(sec, "", "{}")]
    return rows


def _page(size):
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


def fig_key_value_pages(title: str, rows, *, page=(11.69, 8.27), rows_per_page=None, fontsize=8,
                        count=False) -> list[Figure]:
    """Typeset ``(section, field, value)`` rows as a table continued over as many pages as needed.

    Parameters
    ----------
    title : str
        Page title; continuation pages get ``f"{title} (continued)"``.
    rows : iterable of (str, str, str)
        E.g. from :func:`key_value_rows`.  A section is printed on its first row and at the top of a page.
    page : (float, float)
        Page size in inches (default A4 landscape).  The bottom 8 % is left free for a caption.
    rows_per_page : int, optional
        Upper bound on data rows per page; by default as many as fit.
    fontsize : float
        Table font size in points (the title is 4 pt larger).
    count : bool
        Return only the number of pages (measured and paginated as for the pages, none drawn).

    Returns
    -------
    list of matplotlib.figure.Figure, or int with ``count``
        Pages with an Agg canvas.  Text is wrapped (measured with the Agg renderer) and rows grow
        to fit it; a cell too tall for a whole page is cut with a "[... truncated ...]" line.
    """
    rows = [tuple(str(x) for x in r) for r in rows]
    (W, H), margin, top, gap = page, 0.5, 0.35, 0.15
    probe = _page(page)
    renderer, dpi = probe.canvas.get_renderer(), probe.dpi
    prop, bold = FontProperties(size=fontsize), FontProperties(size=fontsize, weight="bold")
    title_prop, heights = FontProperties(size=fontsize + 4, weight="bold"), {}

    measured = {}

    def width(s, p=prop):  # inches; each text measured once (a spec repeats its section and field names)
        key = (s, p is bold, p is title_prop)
        if key not in measured:
            measured[key] = renderer.get_text_width_height_descent(s, p, ismath=False)[0] / dpi
        return measured[key]

    def wrap(s, avail, p=prop):  # lines of s, each at most avail inches wide
        lines = []
        for para in s.split("\n"):
            cand = [para]
            while (w := max(width(x, p) for x in cand)) > avail and (n := max(len(x) for x in cand)) > 1:
                cand = textwrap.wrap(para, max(1, min(n - 1, int(n * avail / w)))) or [""]
            lines += cand
        return lines

    def block(n, p=prop):  # height in inches of an n-line text
        if (n, p) not in heights:
            t = probe.text(0, 0, "\n".join(["Ág()[]|"] * n), fontproperties=p)
            heights[n, p] = t.get_window_extent(renderer).height / dpi
            t.remove()
        return heights[n, p]

    pad, vpad, table_w, header = 0.6 * fontsize / 72, 0.5 * fontsize / 72, W - 2 * margin, ("section", "field", "value")
    widths = [min(max([width(r[c]) for r in rows] + [width(header[c], bold)]) + 2 * pad, f * table_w)
              for c, f in ((0, 0.2), (1, 0.3))]
    widths.append(table_w - sum(widths))
    cells = [[wrap(r[c], widths[c] - 2 * pad) for c in range(3)] for r in rows]
    titles = [wrap(t, table_w, title_prop) for t in (title, f"{title} (continued)")]
    table_top = H - top - max(block(len(t), title_prop) for t in titles) - gap
    avail, header_h, max_lines = table_top - 0.08 * H, block(1, bold) + vpad, 1
    while header_h + block(max_lines + 1) + vpad <= avail:
        max_lines += 1
    for cell in (c for row in cells for c in row if len(c) > max_lines):
        cell[max_lines - 1:] = ["[... truncated to fit the page]"]

    def row_h(i, show):
        return block(max(len(cells[i][1]), len(cells[i][2]), len(cells[i][0]) if show else 1)) + vpad

    pages, cur, used = [], [], header_h  # pages: lists of (row index, print section?, height)
    for i in range(len(rows)):
        show = not cur or rows[i][0] != rows[i - 1][0]
        if cur and (used + row_h(i, show) > avail or (rows_per_page and len(cur) >= rows_per_page)):
            pages.append(cur)
            cur, used, show = [], header_h, True
        cur.append((i, show, row_h(i, show)))
        used += cur[-1][2]
    pages.append(cur)
    if count:
        return len(pages)

    figs = []
    for k, content in enumerate(pages):
        fig = _page(page)
        fig.text(0.5, 1 - top / H, "\n".join(titles[k > 0]), ha="center", va="top", fontproperties=title_prop,
                 parse_math=False)
        total = header_h + sum(h for _, _, h in content)
        ax = fig.add_axes((margin / W, (table_top - total) / H, table_w / W, total / H))
        ax.set_axis_off()
        table = Table(ax, bbox=(0, 0, 1, 1))
        table.auto_set_font_size(False)  # else matplotlib shrinks every cell's font at draw time
        lines = [(header, header_h, bold, "0.88")]
        lines += [(["\n".join(x) for x in ([cells[i][0] if show else []] + cells[i][1:])], h, prop, "w")
                  for i, show, h in content]
        for r, (texts, h, p, face) in enumerate(lines):
            for c, text in enumerate(texts):
                cell = table.add_cell(r, c, widths[c] / table_w, h / total, text=text, loc="left",
                                      fontproperties=p, facecolor=face, edgecolor="0.6")
                cell.PAD = pad / widths[c]  # Cell.PAD is a fraction of the cell width: make it absolute
                cell.get_text().set_parse_math(False)
        ax.add_table(table)
        figs.append(fig)
    return figs
