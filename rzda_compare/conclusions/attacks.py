"""What the attacks did, written from the tables: the attack x detector matrix and its sentences, the
detector-aware attack's worst case under each detector (pure functions of stored study tables)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..style import detector_name, fmt
from ..verdict import HOLDS, verdict
from .sets import _pct, detector_sets, set_order, study_changes

__all__ = ["attack_table", "attack_matrix_rows", "attack_sentences", "worst_case_table", "worst_case_sentences"]


def attack_table(summary, attack="attack"):
    """Per attack and detector: the conditions (legitimate changes) in which the detector holds against it.

    Returns
    -------
    pandas.DataFrame
        Columns ``attack``, ``detector``, ``cases``, ``holds``, ``delay_median`` (the median over the held
        conditions of their median delays).  Empty without the ``attack`` column.
    """
    if attack not in summary:
        return pd.DataFrame(columns=["attack", "detector", "cases", "holds", "delay_median"])
    sm = summary[summary["status"] != "skipped"] if "status" in summary else summary
    sm = sm.assign(held=verdict(sm).isin(HOLDS))
    rows = []
    for (att, det), g in sm.groupby([attack, "detector"], sort=False):
        held = g[g["held"]]
        rows.append({"attack": att, "detector": det, "cases": len(g), "holds": int(g["held"].sum()),
                     "delay_median": float(np.median(held["delay_median"])) if len(held) else np.nan})
    return pd.DataFrame(rows)


def attack_matrix_rows(summary, attack="attack"):
    """The attack x detector matrix's rows, in information-set order: what the report's page and the README draw.

    Returns
    -------
    tuple
        ``(attacks, rows)``: the attacks in the study's order, and per detector ``{"information", "detector",
        "oracle", "cells"}`` with one cell per attack, ``None`` where the detector did not run against it,
        else ``(holds, cases, delay)``, ``delay`` the median delay where it holds (``nan`` where it holds in none).
    """
    t = attack_table(summary, attack)
    attacks = list(dict.fromkeys(t["attack"]))
    sets = detector_sets(summary)
    rows = []
    for inf in set_order(sets.reset_index()):
        for det in [d for d in dict.fromkeys(t["detector"]) if sets["information"].get(d) == inf]:
            cells = []
            for att in attacks:
                r = t[(t["attack"] == att) & (t["detector"] == det)]
                if r.empty:
                    cells.append(None)
                    continue
                r = r.iloc[0]
                held = int(r["holds"])
                cells.append((held, int(r["cases"]), float(r["delay_median"]) if held else float("nan")))
            rows.append({"information": inf, "detector": det, "oracle": bool(sets["oracle"].get(det, False)),
                         "cells": cells})
    return attacks, rows


def attack_sentences(summary, attack="attack"):
    """One sentence per attack: the detectors that hold against it in every condition, those that hold in
    none, and how many hold in some.

    Returns
    -------
    list of str
    """
    t = attack_table(summary, attack)
    oracles = set(detector_sets(summary).query("oracle").index)
    out = []
    for att, g in t.groupby("attack", sort=False):
        n = int(g["cases"].max())
        every = [detector_name(d) + (" (with the controller)" if d in oracles else "")
                 for d in g.loc[g["holds"] == g["cases"], "detector"]]
        never = [detector_name(d) for d in g.loc[g["holds"] == 0, "detector"]]
        some = int(((g["holds"] > 0) & (g["holds"] < g["cases"])).sum())
        parts = [f"held in all {n} conditions by {', '.join(every)}" if every else f"no detector holds in all {n} "
                 "conditions",
                 f"in none by {', '.join(never)}" if never else "every detector holds in at least one"]
        if some:
            parts.append(f"{some} detector{'s' if some > 1 else ''} in some")
        out.append(f"{str(att)[:1].upper() + str(att)[1:]}: " + "; ".join(parts) + ".")
    return out


def worst_case_table(worst, summary=None, spec=None):
    """Per detector, the damage of the detector-aware attack in the condition where it does the most
    (:mod:`rzda_compare.detector_aware`; ``worst`` a ``worst_case.csv`` table).

    ``summary`` (the same study's ``summary``) gives the detectors' information sets and ``spec`` (its raw spec)
    the names of the conditions.  Columns: ``detector``, ``information``, ``oracle``, ``cases``, ``condition``
    (the worst one), ``damage_median`` with ``_lo`` and ``_hi``, ``stealthy_rate`` (the share of scored runs with
    no attributable alarm there) with its interval, ``success_rate`` (the plant fails with no alarm before;
    ``nan`` on a plant without a failure event) with its interval, ``delta0``, ``gain``, ``found`` (a stealthy
    member of the family exists), ``stealthy_min`` (the smallest stealthy rate over the conditions) and
    ``stealthy_everywhere`` (it is 1).  Rows in :func:`set_order` of their information sets, then by damage.
    """
    ok = worst[worst["status"] == "ok"] if "status" in worst else worst
    if ok.empty:
        return pd.DataFrame()
    changes = pd.Series("none", index=ok.index)
    if summary is not None and spec is not None:
        firsts = summary.drop_duplicates("case").set_index("case")
        lab = study_changes(firsts.reset_index(), spec)
        lab.index = firsts.index
        changes = ok["case"].map(lab).fillna("none")
    sets = detector_sets(summary) if summary is not None else pd.DataFrame(columns=["information", "oracle"])
    rows = []
    for det, g in ok.groupby("detector", sort=False):
        w = g.loc[g["damage_median"].idxmax()]
        row = {"detector": det, "information": sets["information"].get(det, np.nan),
               "oracle": bool(sets["oracle"].get(det, False)), "cases": len(g), "condition": changes[w.name],
               "stealthy_everywhere": bool(g["stealthy_rate"].min() >= 1.0),
               "stealthy_min": float(g["stealthy_rate"].min()),
               "found": bool(w.get("found", True))}
        for k in ("damage_median", "stealthy_rate", "success_rate"):
            for suffix in ("", "_lo", "_hi"):
                row[k + suffix] = float(w[k + suffix]) if k + suffix in w and pd.notna(w[k + suffix]) else np.nan
        row.update(delta0=float(w["delta0"]), gain=float(w["gain"]) if pd.notna(w.get("gain")) else np.nan)
        rows.append(row)
    t = pd.DataFrame(rows)
    if t["information"].notna().any():
        order = {inf: i for i, inf in enumerate(set_order(t))}
        t["_o"] = t["information"].map(order).fillna(len(order))
        t = t.sort_values(["_o", "damage_median"], kind="stable").drop(columns="_o")
    return t.reset_index(drop=True)


def worst_case_sentences(table, unit=""):
    """Sentences on :func:`worst_case_table`: the detector that limits the detector-aware attack's damage most,
    the one that limits it least, and where the attack makes the plant fail unseen.

    Parameters
    ----------
    table : pandas.DataFrame
        :func:`worst_case_table`.
    unit : str
        The zero coordinates' unit (``" cm"``).

    Returns
    -------
    list of str
    """
    if table is None or table.empty:
        return []
    fair = table[~table["oracle"]] if table["oracle"].any() and (~table["oracle"]).any() else table
    best = fair.loc[fair["damage_median"].idxmin()]
    worst = fair.loc[fair["damage_median"].idxmax()]

    def dmg(r):
        return f"{fmt(r['damage_median'], 2)}{unit}"

    out = [f"Against the most damaging stealthy attack of the family, searched for each detector in each condition, "
           f"{detector_name(best['detector'])} limits the damage most: the zero dynamics move by at most "
           f"{dmg(best)} from their attack-free course (worst condition: {best['condition']}); "
           f"{detector_name(worst['detector'])} limits it least ({dmg(worst)}, under {worst['condition']})."]
    oracles = table[table["oracle"]]
    if len(oracles) and len(fair) < len(table):
        o = oracles.loc[oracles["damage_median"].idxmin()]
        out.append(f"Placed with the controller, knowing the set-point: {detector_name(o['detector'])} "
                   + (f"limits it to {dmg(o)}." if o["found"] or o["damage_median"] > 0
                      else "leaves no stealthy attack in the family."))
    if "success_rate" in table and table["success_rate"].notna().any():
        unseen = fair[fair["success_rate"] > 0]
        if len(unseen):
            names = ", ".join(f"{detector_name(r['detector'])} ({_pct(r['success_rate'])} of the runs)"
                              for _, r in unseen.sort_values("success_rate", ascending=False).iterrows())
            out.append(f"The plant fails with no alarm under {names}.")
        else:
            out.append("Under no detector does the plant fail before an alarm.")
    short = table[~table["stealthy_everywhere"]]
    if len(short):
        out.append(f"Scored on the evaluation runs, the attack found stays stealthy in every run under "
                   f"{len(table) - len(short)} of {len(table)} detectors; under the others some runs, whose noise "
                   f"the attacker did not know, raise an alarm (lowest: {_pct(short['stealthy_min'].min())} of the "
                   "runs stealthy, in some condition).")
    else:
        out.append("Scored on the evaluation runs, the attack found stays stealthy in every run under every detector.")
    return out
