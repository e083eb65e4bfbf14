"""The verdict in a minute: a few lines on the detector that passes most on each plant and one table per plant,
from the fair tests' summaries (the README's results and the report's first page both call it)."""

from __future__ import annotations

import numpy as np

from ..style import detector_name, fmt
from ..verdict import FAILS, HOLDS, verdict
from .sets import detector_sets, study_changes

__all__ = ["DEFINITION", "needs_words", "minute_lines", "plant_table"]

#: What pass, fail and undecided mean, in one paragraph (``**`` marks the defined words).
DEFINITION = ("A detector **passes** a condition when the 95 % intervals of its false-alarm rate and of its "
              "missed-or-late rate lie within the budgets, **fails** when one lies above, else is **undecided** (a "
              "wrong call at most 2.5 % likely); runs are added until decided. *Needs*: what it reads; what it "
              "knows (*record*: a quiet commissioning record).")

#: Plain words for what a detector reads and knows (its information set).
_NEEDS = {"u_p": "input", "y": "output", "controller": "controller", "model": "model",
          "reference": "set-point", "commissioning": "record", "-": "nothing more"}


def needs_words(information):
    """``"u_p, y; controller, model"`` in plain words: ``"input, output; controller, model"``."""
    reads, _, knows = str(information).partition("; ")

    def words(part):
        return ", ".join(_NEEDS.get(w, w) for w in part.split(", ") if w)

    return words(reads) + ("; " + words(knows) if knows and knows != "-" else "")


def _pfu(v):
    """``"passes/fails/undecided"`` counts of a set of verdicts."""
    return f"{int((v == 'passes').sum())}/{int(v.isin(FAILS).sum())}/{int((v == 'undecided').sum())}"


def _judged(summary, spec):
    sm = summary.assign(verdict=verdict(summary), change=study_changes(summary, spec).values)
    sm = sm[sm["status"] == "ok"]
    policy = sm["calibration.policy"] if "calibration.policy" in sm else None
    per = sm[policy == "per_case"] if policy is not None else sm
    score = per.groupby("detector", sort=False)["verdict"].agg(lambda v: int(v.isin(HOLDS).sum()))
    return sm, per, score, detector_sets(sm)


def minute_lines(fair, bold=True):
    """At most five lines: per plant the detector that passes most against the robust ZDA (not knowing the
    set-point, calibrated per condition), with what it needs, its delay and false alarms per hour and
    where it does not pass; what a detector knowing the set-point reaches; what commissioning once costs; what
    is not searched.  ``fair``: ``(plant words, summary, raw spec)`` per plant."""
    lines, oracle_words, commissioned = [], [], []
    for plant, summary, spec in fair:
        sm, per, score, sets = _judged(summary, spec)
        if score.empty:
            continue
        real = [d for d in score.index if not sets.loc[d, "oracle"]] or list(score.index)
        oracles = [d for d in score.index if sets.loc[d, "oracle"]]
        best = max(real, key=lambda d: (score[d], -per.loc[per.detector == d, "delay_median"].median()))
        b = per[per.detector == best]
        held = b[b["verdict"].isin(HOLDS)]
        broke = [c for c, g in b.groupby("change", sort=False) if not g["verdict"].isin(HOLDS).any()]
        n = len(b)
        name = f"**{plant}**" if bold else plant
        line = (f"{name}: against the robust ZDA, {detector_name(best)} passes most (it needs "
                f"{needs_words(sets.loc[best, 'information'])}); calibrated per condition, in {len(held)} of {n} "
                "conditions")
        if len(held):
            top = float(held["far_per_hour"].max()) if "far_per_hour" in held else np.nan
            line += f", median delay {fmt(held['delay_median'].median(), 3)} s" + (
                "" if not np.isfinite(top) else ", no false alarm seen" if top == 0 else
                f", at most {fmt(top, 2)} false alarms per hour")
        line += (f"; it does not pass under {', '.join(broke)}." if broke and len(broke) < b['change'].nunique()
                 else ".")
        lines.append(line)
        if "calibration.policy" in sm and (sm["calibration.policy"] == "commissioned").any():
            com = sm[sm["calibration.policy"] == "commissioned"]
            cs = com.groupby("detector", sort=False)["verdict"].agg(lambda v: int(v.isin(HOLDS).sum()))
            cb = max((d for d in cs.index if not sets.loc[d, "oracle"]), key=lambda d: cs[d], default=None)
            if cb is not None:
                commissioned.append(f"{cs[cb]} of {n} ({detector_name(cb)})")
        if oracles:
            o = max(oracles, key=lambda d: score[d])
            oracle_words.append((detector_name(o), f"{score[o]} of {n} on the {plant}"))
    if not lines:  # no detector study judged: nothing to say in a minute
        return []
    if oracle_words:
        names = list(dict.fromkeys(n for n, _ in oracle_words))
        where = " and ".join(w if len(names) == 1 else f"{w} ({n})" for n, w in oracle_words)
        lines.append(f"Placed with the controller, knowing the set-point: {names[0] if len(names) == 1 else 'the best'}"
                     f" passes in {where}.")
    if commissioned:
        lines.append("Commissioned once at the design conditions instead, the best passes in "
                     + " and ".join(commissioned) + ": a legitimate change after commissioning looks like an attack.")
    lines.append("Not searched, so not shown resisted: attacks outside the robust-ZDA family (on the sensors, "
                 "through the controller).")
    return lines[:5]


def plant_table(summary, spec):
    """One plant's table: ``(header, rows, never, caption)``.  Rows are the detectors that pass somewhere (the
    most passes first): name, what it needs, passed/failed/undecided per legitimate change calibrated per
    condition, median delay and the largest false alarms per hour where it passes; ``never`` the names of those
    that pass nowhere; ``caption`` the runs and the counts' base."""
    sm, per, score, sets = _judged(summary, spec)
    cols = list(dict.fromkeys(per["change"]))
    rows, never = [], []
    for det in sorted(score.index, key=lambda d: (-score[d], d)):
        if not sm.loc[sm.detector == det, "verdict"].isin(HOLDS).any():
            never.append(detector_name(det))
            continue
        dp = per[per.detector == det]
        row = [detector_name(det), needs_words(sets.loc[det, "information"])]
        row += [_pfu(dp.loc[dp.change == c, "verdict"]) for c in cols]
        ok = dp[dp["verdict"].isin(HOLDS)]
        row.append(f"{fmt(ok['delay_median'].median(), 3)} s" if len(ok) else "–")
        row.append(fmt(ok["far_per_hour"].max(), 2) if len(ok) and "far_per_hour" in ok else "–")
        rows.append(row)
    runs = sorted(set(sm["n_runs"])) if "n_runs" in sm and len(sm) else [0]
    per_change = int(per.groupby("detector").size().max() // max(len(cols), 1)) if len(per) else 0
    header = ["detector", "needs", *[("no change" if c == "none" else c) for c in cols], "median delay",
              "false alarms / h"]
    span = f"{runs[0]}–{runs[-1]}" if runs[0] != runs[-1] else f"{runs[0]}"
    caption = f"{span} runs per condition, calibrated per condition: conditions passed/failed/undecided of {per_change}"
    return header, rows, never, caption
