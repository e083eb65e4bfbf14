"""Where each detector holds, by information set and legitimate change, written from the study tables."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..style import detector_name, field_name, fixed, fmt
from ..verdict import FAILS, HOLDS, verdict

__all__ = ["distinct_conditions", "holds_table", "detector_sets", "best_per_set", "set_order", "change_labels",
           "study_changes", "information_table", "change_sentences", "verdict_sentences"]



def _pct(v):
    return "-" if v is None or not np.isfinite(v) else f"{fixed(100 * v, 0)} %"


def _s(v, unit=" s"):
    return "-" if v is None or not np.isfinite(v) else f"{fmt(v, 3)}{unit}"


def distinct_conditions(summary):
    """The summary with each detector's distinct conditions once.

    A detector that does not use the design point (``uses_design_point`` False, as it declares and the contract
    suite checks) calibrated per case is the same detector, on the same runs, at every design point: of its rows
    that differ only in ``design.point`` the first is kept.  Under a fixed calibration policy the design point is
    where it was commissioned, so those rows stay; a ``design.point`` swept together with another field (zipped)
    gives no such pair.  A table without the column (written before it existed) is returned whole.
    """
    from ..spec import swept_columns

    if "uses_design_point" not in summary or "design.point" not in summary or not len(summary):
        return summary
    policy = summary["calibration_policy"] if "calibration_policy" in summary else summary.get("calibration.policy")
    per_case = policy.eq("per_case") if policy is not None else pd.Series(True, index=summary.index)
    same = summary["uses_design_point"].astype(str).str.lower().eq("false") & per_case
    others = [c for c in swept_columns(summary) if c != "design.point"] + ["detector"]
    key = summary[others].astype(str).agg("\x1f".join, axis=1)
    repeat = same & key.duplicated(keep="first")
    return summary[~repeat]


def holds_table(summary, by=None):
    """Per detector (and ``by`` group): conditions passed, failed and undecided, and the rates where it passes.

    Each distinct condition counts once (:func:`distinct_conditions`).

    Columns: ``detector``, ``group``, ``cases``, ``holds`` (passed), ``fails``, ``undecided``,
    ``delay_median`` (the median over the passed cases of their median delays), ``far_max`` (the largest
    held-out false-alarm rate where it passes), ``misses`` and ``false_alarms`` (cases failed by each).
    """
    sm = distinct_conditions(summary).copy()
    sm["verdict"] = verdict(sm)
    groups = list(sm.groupby(by, sort=False)) if by and by in sm else [("all", sm)]
    rows = []
    for key, g in groups:
        for det in dict.fromkeys(g["detector"]):
            d = g[g["detector"] == det]
            held = d[d["verdict"].isin(HOLDS)]
            rows.append({"detector": det, "group": key, "cases": len(d), "holds": len(held),
                         "fails": int(d["verdict"].isin(FAILS).sum()),
                         "undecided": int((d["verdict"] == "undecided").sum()),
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
    knows), the detector that passes in the most conditions, ties broken by fewer failed cases and then the
    median delay.  Columns: ``group``, ``information``, ``detector``, ``detectors`` (how many share the
    set), ``cases``, ``holds``, ``fails``, ``undecided``, ``delay_median``, ``far_max``.  Empty without the
    column.
    """
    if "information" not in summary:
        return pd.DataFrame()
    t = holds_table(summary, by)
    t["information"] = t["detector"].map(detector_sets(summary)["information"])
    rows = []
    for (group, inf), g in t.groupby(["group", "information"], sort=False):
        best = g.sort_values(["holds", "fails", "delay_median"], ascending=[False, True, True]).iloc[0]
        rows.append({"group": group, "information": inf, "detector": best["detector"], "detectors": len(g),
                     **{k: best[k] for k in ("cases", "holds", "fails", "undecided", "delay_median", "far_max")}})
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
    sm = distinct_conditions(summary.assign(verdict=verdict(summary), change=changes.values))
    sm = sm[sm["status"] != "skipped"] if "status" in sm else sm
    groups = list(sm.groupby(by, sort=False)) if by in sm else [("all", sm)]
    rates = ("missed_rate", "late_rate", "far", "delay_median")
    rows = []
    for key, g in groups:
        for (inf, change), h in g.groupby(["information", "change"], sort=False):
            score = h.assign(held=h["verdict"].isin(HOLDS), failed=h["verdict"].isin(FAILS)).groupby(
                "detector", sort=False).agg(holds=("held", "sum"), fails=("failed", "sum"),
                                            delay=("delay_median", "median"), cases=("held", "size"))
            best = score.sort_values(["holds", "fails", "delay"], ascending=[False, True, True]).index[0]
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
    sm = distinct_conditions(summary.assign(held=verdict(summary).isin(HOLDS), change=changes.values))
    sm = sm[sm["status"] != "skipped"] if "status" in sm else sm
    words = {"per_case": "per case", "commissioned": "commissioned", "campaign": "campaign",
             "rebaselined": "re-baselined"}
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
             "rebaselined": "commissioned once, re-baselined after each set-point step the operator makes",
             "campaign": "commissioned on a campaign with legitimate changes",
             "all": ""}

    def name(det):
        return detector_name(det) + (" (with the controller)" if det in oracles else "")

    def held(row, n):
        fa = ("no false alarm where it passes" if row["far_max"] == 0 else
              f"false alarms at most {_pct(row['far_max'])} where it passes")
        n = int(row["cases"])  # its own distinct conditions (fewer where the design point changes nothing for it)
        return (f"{name(row['detector'])} passes in {row['holds']} of {n} conditions ({row['fails']} failed, "
                f"{row['undecided']} undecided), "
                f"median delay {_s(row['delay_median'])}, {fa}")

    for key, g in t.groupby("group", sort=False):
        n = int(g["cases"].max())
        how = words.get(str(key), f"{by} {key}")
        head = f"{plant + ', ' if plant else ''}{how}".strip(", ")
        head = head[:1].upper() + head[1:]
        g = g.assign(share=g["holds"] / g["cases"].clip(lower=1), fail_share=g["fails"] / g["cases"].clip(lower=1))
        order = g.sort_values(["share", "fail_share", "delay_median"], ascending=[False, True, True])
        real, oracle = order[~order["detector"].isin(oracles)], order[order["detector"].isin(oracles)]
        best = real.iloc[0] if len(real) else order.iloc[0]
        oracle_holds = bool(len(real) and len(oracle) and oracle.iloc[0]["holds"])
        if best["holds"] == 0:
            pool = real if len(real) else order
            und = int(pool["undecided"].sum())
            out.append(f"{head}: no detector {'at the plant ' if len(oracle) else ''}passes in "
                       f"any of the {n} conditions; of their {int(pool['cases'].sum())} (detector, condition) pairs "
                       f"{int(pool['fails'].sum())} fail" + (f" and {und} are undecided (too few runs to decide)."
                                                            if und else "."))
        else:
            out.append(f"{head}: {held(best, n)}.")
        if oracle_holds:
            out.append(f"Placed with the controller, knowing the set-point: {held(oracle.iloc[0], n)}.")
        if best["holds"] == 0 and not oracle_holds:
            continue
        paper = g[g["detector"] == reference] if reference is not None else g.iloc[:0]
        if len(paper):
            p = paper.iloc[0]
            breaks = ", ".join(x for x in (f"misses in {p['misses']}" if p["misses"] else "",
                                           f"false alarms in {p['false_alarms']}" if p["false_alarms"] else "") if x)
            und = f"undecided in {p['undecided']}" if p["undecided"] else ""
            breaks = ", ".join(x for x in (breaks, und) if x)
            out.append(f"The paper's detector passes in {p['holds']} of {int(p['cases'])}"
                       + (f" ({breaks})." if breaks else "."))
            better = g[g["share"] > p["share"]]
            if len(better):
                out.append("Passes in a larger share of its conditions than the paper's detector: " + "; ".join(
                    f"{name(r['detector'])} ({r['holds']} of {int(r['cases'])})" for _, r in better.iterrows()) + ".")
            else:
                out.append("No detector passes in a larger share of its conditions than the paper's.")
    return out
