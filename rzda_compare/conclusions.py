"""The conclusions, written from the tables: sentences on where each detector holds, the paper's claims scored.

Everything here is a pure function of stored study tables (a study's ``summary`` and ``scenario``
DataFrames and its spec); the report's first page and the README's generated blocks
(``docs/readme_results.py``) both call it, so the two cannot say different things.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .style import detector_name, field_name, fixed, fmt
from .verdict import HOLDS, verdict

__all__ = ["holds_table", "detector_sets", "best_per_set", "set_order", "change_labels", "study_changes",
           "information_table", "change_sentences", "attack_table", "attack_matrix_rows", "attack_sentences",
           "worst_case_table",
           "worst_case_sentences",
           "verdict_sentences", "claim_rows", "CLAIM_TOLERANCE"]

#: Columns of a scenario table that end in ``_time`` but are not the plant's failure events.
_NOT_EVENTS = ("detection_time", "recovery_time", "twin_alarm_time")

#: A claim that a signal converges to the attack (or the output to the reference) is scored as met when
#: the measured gap is below this fraction of the attack's size (of the recovery band for the output).
CLAIM_TOLERANCE = 0.1


def _pct(v):
    return "-" if v is None or not np.isfinite(v) else f"{fixed(100 * v, 0)} %"


def _s(v, unit=" s"):
    return "-" if v is None or not np.isfinite(v) else f"{fmt(v, 3)}{unit}"


def holds_table(summary, by=None):
    """Per detector (and ``by`` group): conditions held, certified, and the rates where it holds.

    Columns: ``detector``, ``group``, ``cases``, ``holds``, ``certified``, ``delay_median`` (the median
    over the held cases of their median delays), ``far_max`` (the largest held-out false-alarm rate
    where it holds), ``misses`` and ``false_alarms`` (cases failed by each).
    """
    sm = summary.copy()
    sm["verdict"] = verdict(sm)
    groups = list(sm.groupby(by, sort=False)) if by and by in sm else [("all", sm)]
    rows = []
    for key, g in groups:
        for det in dict.fromkeys(g["detector"]):
            d = g[g["detector"] == det]
            held = d[d["verdict"].isin(HOLDS)]
            rows.append({"detector": det, "group": key, "cases": len(d), "holds": len(held),
                         "certified": int((d["verdict"] == "certified").sum()),
                         "delay_median": float(np.median(held["delay_median"])) if len(held) else np.nan,
                         "far_max": float(held["far"].max()) if len(held) else np.nan,
                         "misses": int(d["verdict"].str.contains("misses").sum()),
                         "false_alarms": int(d["verdict"].str.startswith("false alarms").sum()),
                         "pre_onset_cases": int((d.get("pre_onset_rate", pd.Series(0.0, index=d.index)) > 0).sum())})
    return pd.DataFrame(rows)


def detector_sets(summary):
    """Per detector, its information set and whether it is an oracle, from the rows that carry them (a failed
    row has neither): a DataFrame indexed by detector with columns ``information`` and ``oracle``."""
    cols = [c for c in ("information", "oracle") if c in summary]
    if not cols:
        return pd.DataFrame(columns=["information", "oracle"])
    rows = summary[summary[cols].notna().all(axis=1)].drop_duplicates("detector").set_index("detector")
    info = rows["information"] if "information" in rows else pd.Series(np.nan, index=rows.index)
    oracle = rows["oracle"].eq(True) if "oracle" in rows else pd.Series(False, index=rows.index)
    return pd.DataFrame({"information": info, "oracle": oracle})


def best_per_set(summary, by="calibration.policy"):
    """Per ``by`` group and information set (the summary's ``information`` column: what a detector reads and
    knows), the detector that holds in the most conditions, ties broken by certified cases and then the
    median delay.  Columns: ``group``, ``information``, ``detector``, ``detectors`` (how many share the
    set), ``cases``, ``holds``, ``certified``, ``delay_median``, ``far_max``.  Empty without the column.
    """
    if "information" not in summary:
        return pd.DataFrame()
    t = holds_table(summary, by)
    t["information"] = t["detector"].map(detector_sets(summary)["information"])
    rows = []
    for (group, inf), g in t.groupby(["group", "information"], sort=False):
        best = g.sort_values(["holds", "certified", "delay_median"], ascending=[False, False, True]).iloc[0]
        rows.append({"group": group, "information": inf, "detector": best["detector"], "detectors": len(g),
                     **{k: best[k] for k in ("cases", "holds", "certified", "delay_median", "far_max")}})
    return pd.DataFrame(rows)


def change_labels(summary, columns, names=None):
    """The legitimate change of each row: the swept fields that move together (a ``sweep.zip`` group).

    The first combination of values in the table is the condition without change (``"none"``); any other
    is named by the fields that differ from it: the reference by its name and value (``"reference step
    to 11 cm"``), any other field by its name (``names``: column -> words, e.g. ``"inflow"``).

    Parameters
    ----------
    summary : pandas.DataFrame
    columns : sequence of str
        The zipped columns (those present in the table are used).
    names : dict, optional

    Returns
    -------
    pandas.Series
        One label per row, in the table's index.
    """
    cols = [c for c in columns if c in summary]
    if not cols:
        return pd.Series("none", index=summary.index)
    names = names or {}
    key = summary[cols].astype(str).agg(" | ".join, axis=1)
    first = summary[cols].astype(str).iloc[0]

    def label(row):
        parts = [(f"{names.get(c, c)} {row[c]}" if c == "reference" else names.get(c, c)) for c in cols
                 if str(row[c]) != first[c]]
        return " + ".join(parts) or "none"

    labels = {}
    for i, k in key.drop_duplicates().items():
        labels[k] = label(summary.loc[i, cols].astype(str))
    return key.map(labels)


def set_order(table):
    """The information sets of ``table`` (its ``information`` and ``oracle`` columns) in reading order: the
    oracles last, otherwise the fewest signals read and things known first."""
    sets = table[table["information"].notna()].drop_duplicates("information")

    def size(inf):
        reads, _, knows = str(inf).partition(";")
        return len(reads.split(",")) + len([k for k in knows.split(",") if k.strip() not in ("", "-")])

    oracle = sets["oracle"].eq(True) if "oracle" in sets else pd.Series(False, index=sets.index)
    key = {r["information"]: (bool(oracle[i]), size(r["information"]), str(r["information"]))
           for i, r in sets.iterrows()}
    return sorted(key, key=key.get)


def study_changes(summary, spec):
    """:func:`change_labels` of a study: its first ``sweep.zip`` group is the legitimate change (``spec`` the
    raw spec as stored, a mapping); every row is ``"none"`` when the study zips nothing."""
    groups = (spec.get("sweep") or {}).get("zip") or [[]]
    cols = [c for c in groups[0] if c in summary]
    names = {c: field_name(c, "", spec, unit=False).removesuffix(" size") for c in cols}
    return change_labels(summary, cols, names)


def information_table(summary, changes, by="calibration.policy"):
    """What each piece of information buys: per ``by`` group, information set and legitimate change, the
    detector of that set that holds in the most conditions, and its rates in the worst of them.

    Parameters
    ----------
    summary : pandas.DataFrame
        A detector study's ``summary`` (``information`` and ``oracle`` columns).
    changes : pandas.Series
        The legitimate change of each row (:func:`change_labels`).
    by : str

    Returns
    -------
    pandas.DataFrame
        Columns ``group``, ``information``, ``oracle``, ``change``, ``detector``, ``detectors`` (how many
        share the set), ``cases``, ``holds``, and from the detector's worst condition under that change
        (largest missed-or-late rate, then false-alarm rate): ``missed_rate``, ``late_rate``, ``far`` and
        ``delay_median``, each with ``_lo``/``_hi``.  Empty without the ``information`` column.
    """
    if "information" not in summary or not len(summary):
        return pd.DataFrame()
    sm = summary.assign(verdict=verdict(summary), change=changes.values)
    sm = sm[sm["status"] != "skipped"] if "status" in sm else sm
    groups = list(sm.groupby(by, sort=False)) if by in sm else [("all", sm)]
    rates = ("missed_rate", "late_rate", "far", "delay_median")
    rows = []
    for key, g in groups:
        for (inf, change), h in g.groupby(["information", "change"], sort=False):
            score = h.assign(held=h["verdict"].isin(HOLDS), cert=h["verdict"] == "certified").groupby(
                "detector", sort=False).agg(holds=("held", "sum"), certified=("cert", "sum"),
                                            delay=("delay_median", "median"), cases=("held", "size"))
            best = score.sort_values(["holds", "certified", "delay"], ascending=[False, False, True]).index[0]
            d = h[h["detector"] == best]
            worst = d.assign(_m=d["missed_or_late"].fillna(1.0), _f=d["far"].fillna(1.0)).sort_values(
                ["_m", "_f"], ascending=False).iloc[0]
            oracle = bool(d["oracle"].eq(True).any()) if "oracle" in d else False
            row = {"group": key, "information": inf, "oracle": oracle,
                   "change": change, "detector": best, "detectors": len(score), "cases": int(score.loc[best, "cases"]),
                   "holds": int(score.loc[best, "holds"])}
            for r in rates:
                for suffix in ("", "_lo", "_hi"):
                    row[r + suffix] = float(worst.get(r + suffix, np.nan))
            rows.append(row)
    return pd.DataFrame(rows)


def _under(change):
    return "with no change" if change == "none" else f"under {change}"


def change_sentences(summary, changes, reference, by="calibration.policy"):
    """One sentence per detector on the legitimate changes under which it holds in more conditions than the
    paper's detector (``reference``), and those under which it holds in fewer, per ``by`` group.

    Returns
    -------
    list of str
        Empty when ``reference`` is not in the table.  Conditions are counted, not matched: a detector that
        holds in as many conditions of every change as the reference gets no sentence, even where the
        conditions differ.
    """
    if reference is None or reference not in set(summary["detector"]):
        return []
    sm = summary.assign(held=verdict(summary).isin(HOLDS), change=changes.values)
    sm = sm[sm["status"] != "skipped"] if "status" in sm else sm
    words = {"per_case": "per case", "commissioned": "commissioned", "campaign": "campaign"}
    n = sm.groupby([by, "detector", "change"], sort=False)["held"].agg(["sum", "size"]) if by in sm else \
        sm.assign(_g="all").groupby(["_g", "detector", "change"], sort=False)["held"].agg(["sum", "size"])
    out = []
    for det in dict.fromkeys(sm["detector"]):
        if det == reference:
            continue
        better, worse = {}, {}
        for (group, d, change), (k, size) in n.iterrows():
            if d != det or (group, reference, change) not in n.index:
                continue
            j = int(n.loc[(group, reference, change), "sum"])
            if k != j:
                (better if k > j else worse).setdefault(change, []).append(
                    f"{words.get(str(group), str(group))} {int(k)} of {int(size)} against {j}")
        if not better and not worse:
            continue
        def listed(found):
            return "; ".join(f"{_under(c)} ({', '.join(v)})" for c, v in found.items())

        bits = ([f"holds where the paper's detector does not {listed(better)}"] if better else []) + (
            [f"fails where it holds {listed(worse)}"] if worse else [])
        name = detector_name(det)
        out.append(f"{name[:1].upper() + name[1:]} " + "; it ".join(bits) + ".")
    return out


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
        every = [detector_name(d) + (" (oracle)" if d in oracles else "") for d in g.loc[g["holds"] == g["cases"],
                                                                                            "detector"]]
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
        out.append(f"Knowing the reference: {detector_name(o['detector'])} (oracle) "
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


def verdict_sentences(summary, plant="", by="calibration.policy", reference=None):
    """Sentences on a swept detector study's verdict: who holds most, with what delay and false alarms, and
    what holds where the paper's detector does not.

    Parameters
    ----------
    summary : pandas.DataFrame
        A detector study's ``summary`` table.
    plant : str
        Words naming the plant and study, at the head of each sentence.
    by : str
        The column the conditions are grouped by (each group gets its sentences).
    reference : str, optional
        The paper's detector (a reproduction's :attr:`~rzda_compare.reproduction.Reproduction.detector`): where
        it holds and which detectors hold in more conditions.

    Returns
    -------
    list of str
        The sentences, in reading order.
    """
    t = holds_table(summary, by)
    oracles = set(detector_sets(summary).query("oracle").index)
    out = []
    words = {"per_case": "calibrated per case", "commissioned": "commissioned once at the design conditions",
             "campaign": "commissioned on a campaign with legitimate changes",
             "all": ""}

    def name(det):
        return ("the oracle " if det in oracles else "") + detector_name(det)

    def held(row, n):
        fa = ("no false alarm where it holds" if row["far_max"] == 0 else
              f"false alarms at most {_pct(row['far_max'])} where it holds")
        return (f"{name(row['detector'])} holds in {row['holds']} of {n} conditions ({row['certified']} certified), "
                f"median delay {_s(row['delay_median'])}, {fa}")

    for key, g in t.groupby("group", sort=False):
        n = int(g["cases"].max())
        how = words.get(str(key), f"{by} {key}")
        head = f"{plant + ', ' if plant else ''}{how}".strip(", ")
        head = head[:1].upper() + head[1:]
        order = g.sort_values(["holds", "certified", "delay_median"], ascending=[False, False, True])
        real, oracle = order[~order["detector"].isin(oracles)], order[order["detector"].isin(oracles)]
        best = real.iloc[0] if len(real) else order.iloc[0]
        oracle_holds = bool(len(real) and len(oracle) and oracle.iloc[0]["holds"])
        if best["holds"] == 0:
            out.append(f"{head}: no detector {'that does not know the reference ' if len(oracle) else ''}holds in "
                       f"any of the {n} conditions (each misses an attack by the deadline or exceeds the false-alarm "
                       "budget).")
        else:
            out.append(f"{head}: {held(best, n)}.")
        if oracle_holds:
            out.append(f"Knowing the reference: {held(oracle.iloc[0], n)}.")
        if best["holds"] == 0 and not oracle_holds:
            continue
        paper = g[g["detector"] == reference] if reference is not None else g.iloc[:0]
        if len(paper):
            p = paper.iloc[0]
            breaks = ", ".join(x for x in (f"misses in {p['misses']}" if p["misses"] else "",
                                           f"false alarms in {p['false_alarms']}" if p["false_alarms"] else "") if x)
            out.append(f"The paper's detector holds in {p['holds']} of {n}" + (f" ({breaks})." if breaks else "."))
            better = g[g["holds"] > p["holds"]]
            if len(better):
                out.append("Holds in more conditions than the paper's detector: " + "; ".join(
                    f"{name(r['detector'])} ({r['holds']} of {n})" for _, r in better.iterrows()) + ".")
            else:
                out.append("No detector holds in more conditions than the paper's.")
    return out


def _mean(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else np.nan


def claim_rows(scenario, run_names=None, claims=None, failure_event=None):
    """The paper's qualitative claims, each scored with a figure measured on a scenario study's runs.

    Returns rows ``[claim, measured, met]`` (``met`` is ``"yes"``, ``"no"`` or ``"-"`` where the runs
    cannot say).  The claims: the in-loop alarm's detection time (against the paper's
    ``claims.detection_time``); that the residual converges to the attack (Theorem 1: the gap
    ``RMS(r - bias - alpha) / RMS(alpha)`` over the last tenth of the attack, met below
    :data:`CLAIM_TOLERANCE`); that each recovery's NN output converges to the attack (``RMS(z_r -
    alpha) / RMS(alpha)``); that the output follows the reference under recovery (``max |y - r|`` from
    the onset); and that the detector does not interfere with the closed
    loop (no in-loop alarm, which would switch a recovery on, in an attack-free run).  The tracking
    claim is met when the recovery's error is within the band of the attack-free runs' own.  A run fails
    where the plant's ``failure_event`` column is set (without it: any event column); the other event
    columns say how.  The gaps are taken over the last tenth of the attack before the plant failed.
    """
    from .study.scenario import RECOVERY_BAND

    names = run_names or {}
    claims = claims or {}
    failure_event = failure_event if failure_event is not None else ""
    ok = scenario[scenario["status"] == "ok"] if "status" in scenario else scenario
    rows = []
    att = ok[ok["kind"] == "attacked"]
    nrm = ok[ok["kind"] == "normal"]
    if len(att):
        det = att["detection_time"].to_numpy(float)
        seen = np.isfinite(det)
        p = claims.get("detection_time")
        med = float(np.median(det[seen])) if seen.any() else np.nan
        out = att["outcome"].astype(str).to_numpy() if "outcome" in att else np.where(seen, "detected", "missed")
        counts = {k: int(np.sum(out == k)) for k in ("detected", "late", "missed", "pre_onset")}
        how = ", ".join(f"{w} {counts[k]}" for k, w in (("late", "late"), ("missed", "missed"),
                                                       ("pre_onset", "alarmed before the onset")) if counts[k])
        text = (f"median {fmt(med, 3)} s after the onset; {counts['detected']} of {len(det)} runs detected by the "
                "deadline" + (f" ({how})" if how else "") if seen.any() else f"not detected in {len(det)} runs")
        rows.append(["detection time" + (f" (paper: {p:g} s)" if p is not None else ""), text,
                     "-" if p is None else ("yes" if counts["detected"] == len(det) and abs(med - p) <= 1.0
                                            else "no")])
        gap = _mean(att.get("residual_attack_gap", pd.Series(dtype=float)))
        rows.append(["the residual converges to the attack (Theorem 1)",
                     f"gap {fmt(gap, 2)} of the attack's size over its last tenth (bias removed)" if np.isfinite(gap)
                     else "not measured", "-" if not np.isfinite(gap) else ("yes" if gap < CLAIM_TOLERANCE else "no")])
    for kind, g in ok[ok["kind"].astype(str).str.startswith("recovery")].groupby("kind", sort=False):
        label = names.get(kind, str(kind))
        gap = _mean(g.get("nn_attack_gap", pd.Series(dtype=float)))
        rows.append([f"the recovery's output converges to the attack ({label})",
                     f"gap {fmt(gap, 2)} of the attack's size" if np.isfinite(gap) else "not measured",
                     "-" if not np.isfinite(gap) else ("yes" if gap < CLAIM_TOLERANCE else "no")])
        events = [c for c in g.columns if c.endswith("_time") and c not in _NOT_EVENTS]
        if events:
            failed = np.zeros(len(g), bool)
            words = []
            for c in events:
                hit = np.isfinite(g[c].to_numpy(float))
                if failure_event in g and c == failure_event:
                    continue
                failed |= hit
                if hit.any():
                    words.append(f"{c.removesuffix('_time').replace('_', ' ')} in {int(hit.sum())}")
            if failure_event in g:
                failed = np.isfinite(g[failure_event].to_numpy(float))
            rows.append([f"the plant stays within its limits under recovery ({label})",
                         f"{int(failed.sum())} of {len(g)} runs fail" + (f" ({', '.join(words)})" if words else ""),
                         "yes" if not failed.any() else "no"])
        err = _mean(g["max_track_err_attack"]) if "max_track_err_attack" in g else np.nan
        base = _mean(nrm["max_track_err_attack"]) if "max_track_err_attack" in nrm and len(nrm) else 0.0
        base = base if np.isfinite(base) else 0.0
        rows.append([f"the output follows the reference ({label})",
                     f"max |y - r| {fmt(err, 2)} from the onset, {fmt(base, 2)} without attack (band {RECOVERY_BAND:g})"
                     if np.isfinite(err) else "not measured",
                     "-" if not np.isfinite(err) else ("yes" if err <= base + RECOVERY_BAND else "no")])
    if len(nrm):
        k = int(nrm["false_alarm"].astype(bool).sum())
        rows.append(["without interfering with the closed loop (no alarm without attack)",
                     f"the in-loop alarm fires in {k} of {len(nrm)} attack-free runs", "yes" if k == 0 else "no"])
    return rows
