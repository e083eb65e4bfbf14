"""Conclusions of the worst-case search by resource class (``attack_search.csv``, :mod:`rzda_compare.search_study`):
per detector and attacker's channels, the most damaging stealthy attack found over the conditions, beside the
linearised bound, and the sentences that say under which resources a detector stays bounded."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..style import detector_name, fmt
from .sets import study_changes

__all__ = ["resource_table", "resource_sentences", "minute_sentence", "RESOURCE_WORDS", "STEALTHY_SHARE"]

#: The resource classes in words, in the order of the table's columns.
RESOURCE_WORDS = {"actuators": "actuators", "sensors": "sensors", "readback": "readback",
                  "actuators+sensors": "actuators + sensors", "actuators+readback": "actuators + readback"}
#: A found attack counts when at least this share of the scored runs is stealthy (else the detector sees it in
#: most runs whose noise the attacker did not know).
STEALTHY_SHARE = 0.5


def resource_table(table, spec=None):
    """Per detector, resource class and knowledge: the worst condition's stealthy damage.

    Parameters
    ----------
    table : pandas.DataFrame
        ``attack_search.csv``.
    spec : mapping, optional
        The study's raw spec (names the conditions).

    Returns
    -------
    pandas.DataFrame
        Columns ``detector``, ``resources``, ``knows``, ``damage`` (the largest median damage over the conditions
        among attacks stealthy in at least :data:`STEALTHY_SHARE` of the scored runs; 0 when none is), ``condition``,
        ``stealthy_rate``, ``failed_unseen``, ``start``, ``bound`` (the largest over the conditions; ``inf`` when
        blind somewhere), ``blind``, ``evaluations`` (the most a search used), ``budget``, ``seconds`` (the longest
        search) and ``cases``.
    """
    ok = table[table["status"] == "ok"].copy() if "status" in table else table.copy()
    if ok.empty:
        return pd.DataFrame()
    changes = study_changes(ok.drop_duplicates("case"), spec or {}) if spec else None
    label = dict(zip(ok.drop_duplicates("case")["case"], changes, strict=True)) if changes is not None else {}
    ok["condition"] = ok["case"].map(label).fillna("none") if label else "none"
    rows = []
    for (det, res, knows), g in ok.groupby(["detector", "resources", "knows"], sort=False):
        counted = g[g["stealthy_rate"] >= STEALTHY_SHARE]
        w = counted.loc[counted["damage_median"].idxmax()] if len(counted) else None
        bound = g["bound"].astype(float) if "bound" in g else pd.Series(np.nan, index=g.index)
        blind = sorted({ch for b in g.get("blind", pd.Series(dtype=str)).fillna("") if b for ch in b.split(", ")})
        rows.append({"detector": det, "resources": res, "knows": knows,
                     "damage": 0.0 if w is None else float(w["damage_median"]),
                     "condition": "" if w is None else w["condition"],
                     "stealthy_rate": np.nan if w is None else float(w["stealthy_rate"]),
                     "failed_unseen": np.nan if w is None else float(w.get("failed_unseen", np.nan)),
                     "start": "" if w is None else str(w.get("start") or ""),
                     "bound": float(bound.max()) if bound.notna().any() else np.nan,
                     "blind": ", ".join(blind), "evaluations": int(g["evaluations"].max()),
                     "budget": int(g["budget"].max()), "seconds": float(g["seconds"].max()), "cases": len(g)})
    return pd.DataFrame(rows)


def cell(row, unit=""):
    """``"14.6 cm (100 %; ≤ 3.5e+05)"``: the damage, its stealthy share and the bound, for a table's cell."""
    if row is None:
        return "–"
    if row["damage"] == 0 and not row["start"]:
        text = "0"
    else:
        text = f"{fmt(row['damage'], 2)}{unit}" + (" (plant fails)" if row.get("failed_unseen", 0) >= 0.5 else "")
    if np.isinf(row["bound"]):
        text += f"; blind: {row['blind']}"
    elif np.isfinite(row["bound"]):
        text += f"; ≤ {fmt(row['bound'], 2)}"
    return text


def resource_sentences(t, unit=""):
    """Sentences on :func:`resource_table` (with detector knowledge): the channels with which every detector is
    beaten, the detectors that bound each channel's attacker, and what an attacker knowing nothing does.

    Returns
    -------
    list of str
    """
    if t is None or t.empty:
        return []
    out = []
    known = t[t["knows"] == "detector"]
    for res in ("sensors", "actuators", "actuators+sensors", "actuators+readback"):
        g = known[known["resources"] == res]
        if g.empty:
            continue
        lo, hi = g["damage"].min(), g["damage"].max()
        best = g.loc[g["damage"].idxmin()]
        words = RESOURCE_WORDS[res]
        if lo > 0:
            out.append(f"Writing the {words}, a detector-aware attacker moves the zero dynamics by "
                       f"{fmt(lo, 2)}–{fmt(hi, 2)}{unit} unseen under every detector (least: "
                       f"{detector_name(best['detector'])}).")
        else:
            zero = ", ".join(detector_name(d) for d in g[g["damage"] == 0]["detector"])
            out.append(f"Writing the {words}: no stealthy attack found against {zero}; up to {fmt(hi, 2)}{unit} "
                       "against the others.")
    none = t[t["knows"] == "none"]
    if not none.empty:
        top = none.loc[none["damage"].idxmax()]
        out.append(f"Knowing nothing of the defence (readings kept within the noise), the worst found is "
                   f"{fmt(top['damage'], 2)}{unit} ({RESOURCE_WORDS[top['resources']]}, unseen by "
                   f"{detector_name(top['detector'])}).")
    return out


def minute_sentence(t, plant, unit=""):
    """One sentence for the verdict in a minute: on ``plant``, the least damage a detector-aware attacker writing the
    sensors alone does under any detector, and the detectors that leave no stealthy attack to one writing the
    actuators alone."""
    known = t[t["knows"] == "detector"]
    sens = known[known["resources"] == "sensors"]
    act = known[known["resources"] == "actuators"]
    parts = []
    if len(sens):
        lo = sens.loc[sens["damage"].idxmin()]
        parts.append(f"sensors alone, with the PI's gains, move the zero dynamics ≥ {fmt(lo['damage'], 2)}{unit} "
                     "unseen under every detector" if lo["damage"] > 0 else
                     f"sensors alone, none stealthy against {detector_name(lo['detector'])}")
    if len(act):
        tight = act[act["damage"] == 0]["detector"].tolist()
        parts.append("actuators alone, none stealthy against " + ", ".join(detector_name(d) for d in tight) if tight
                     else f"actuators alone, ≥ {fmt(act['damage'].min(), 2)}{unit} under every detector")
    return f"Searched by the attacker's channels ({plant}, knowing the detector): " + "; ".join(parts) + "."
