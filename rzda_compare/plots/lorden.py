"""Detection delay against the mean time between false alarms (Lorden's worst case over the onsets)."""

from __future__ import annotations

import numpy as np

from ..style import detector_colors, detector_name
from .page import new_page


def fig_delay_mtbfa(table, title, subtitle=""):
    """Per detector, the worst mean delay over the onsets against the mean time between false alarms.

    ``table`` is :func:`rzda_compare.conclusions.lorden_table` of a study's trade-off table: one point per
    calibration target.  A target with no false alarm seen is drawn at the lower end of its mean time between
    false alarms (the upper end of the rate's 95 % interval) with an arrow-head marker pointing right; a delay
    that counts missed runs as the whole attack window (a lower bound) with an open marker.
    """
    fig, axes = new_page(1, 1, title=f"{title}: delay against the mean time between false alarms",
                         subtitle=subtitle, top=0.86, bottom=0.3, left=0.1, right=0.7)
    ax = axes[0, 0]
    colors = detector_colors(table["detector"].unique())
    styles = {}
    for det, g in table.groupby("detector", sort=False):
        g = g.sort_values("target_far")
        seen = np.isfinite(g["mtbfa_hours"].astype(float))
        x = np.where(seen, g["mtbfa_hours"].astype(float), g["mtbfa_hours_lo"].astype(float))
        y = g["lorden_delay"].astype(float).to_numpy()
        k = styles[colors[det]] = styles.get(colors[det], -1) + 1
        ax.plot(x, y, color=colors[det], lw=1.3, ls=("-", "--", ":", "-.")[k % 4], label=detector_name(det))
        for xi, yi, s, c in zip(x, y, seen, g["censored"].astype(bool), strict=True):
            ax.plot([xi], [yi], ls="none", marker="o" if s else ">", ms=4, color=colors[det],
                    mfc="white" if c else colors[det])
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1.0)
    top = float(np.nanmax(table["lorden_delay"].astype(float))) if len(table) else 1.0
    ax.set_ylim(0, max(top, 1.0) * 1.6)
    ax.set_xlabel("mean time between false alarms [h] (arrow: no false alarm seen, at its lower 95 % end)")
    ax.set_ylabel("worst mean delay over the onsets [s]")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    return fig
