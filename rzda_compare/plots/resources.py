"""The worst case by resource class: per detector and attacker's channels, the damage of the most damaging attack
found that the detector does not see, beside the linearised bound."""

from __future__ import annotations

import numpy as np

from ..style import detector_name
from .page import draw_table, new_page


def _shade(damage, top):
    """White for no damage, to red at the largest (log scale over three decades below it)."""
    if not np.isfinite(damage) or damage <= 0 or not top > 0:
        return "white"
    x = float(np.clip((np.log10(damage) - np.log10(top) + 3.0) / 3.0, 0.0, 1.0))
    return (1.0, 1.0 - 0.55 * x, 1.0 - 0.6 * x)


def fig_attack_search(table, title, unit="", subtitle=""):
    """One table: a row per detector, a column per resource class with knowledge of the detector, and the worst
    class of an attacker knowing nothing; each cell the damage (and the bound), shaded by the damage.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`~rzda_compare.conclusions.resources.resource_table`.
    title, unit, subtitle : str
    """
    from ..conclusions.resources import RESOURCE_WORDS, cell

    known = table[table["knows"] == "detector"]
    none = table[table["knows"] == "none"]
    classes = [c for c in RESOURCE_WORDS if c in set(known["resources"]) and c != "readback"]
    top = float(np.nanmax(table["damage"])) if len(table) else 0.0
    rows, colors = [], {}
    for i, det in enumerate(dict.fromkeys(known["detector"])):
        line = [detector_name(det)]
        for j, c in enumerate(classes):
            r = known[(known["detector"] == det) & (known["resources"] == c)]
            line.append(cell(r.iloc[0], unit) if len(r) else "–")
            colors[(i, j + 1)] = _shade(r["damage"].iloc[0] if len(r) else np.nan, top)
        n = none[none["detector"] == det]
        worst = float(n["damage"].max()) if len(n) else np.nan
        line.append("–" if not len(n) else cell(n.loc[n["damage"].idxmax()], unit).split(";")[0])
        colors[(i, len(classes) + 1)] = _shade(worst, top)
        rows.append(line)
    fig, axes = new_page(1, 1, title=f"{title}: the worst attack each detector does not see, by the attacker's "
                         "channels", subtitle=subtitle, top=0.88, bottom=0.12, left=0.05, right=0.97)
    widths = [0.2] + [0.64 / max(1, len(classes))] * len(classes) + [0.16]
    header = ["detector"] + [f"{RESOURCE_WORDS[c]} (knowing the detector)" for c in classes] + \
        ["knowing nothing (worst channels)"]
    draw_table(axes[0, 0], rows, widths, header=header, top=1.0, fontsize=7, colors=colors)
    return fig
