"""The verdict in a minute: a few lines on the detector that passes most on each plant and one table per plant,
from the fair tests' summaries (the README's results and the report's first page both call it)."""

from __future__ import annotations

import numpy as np

from ..style import detector_name, fixed, fmt
from ..verdict import FAILS, HOLDS, verdict
from .sets import detector_sets, distinct_conditions, study_changes

__all__ = ["DEFINITION", "needs_words", "minute_lines", "plant_table"]

#: What pass, fail and undecided mean, in one paragraph (``**`` marks the defined words).
DEFINITION = ("A detector **passes** a condition when the 95 % intervals of its false-alarm rate and of its "
              "missed-or-late rate lie within the budgets, **fails** when one lies above, else is **undecided** (a "
              "wrong call at most 2.5 % likely); runs are added until decided. An alarm under a **fault** (the "
              "pump wear) is no false alarm: *fault alarms*, how often the fault alone raises it (no shipped detector "
              "tells fault from attack by its alarm); *fault first*, it did in every run before the attack. "
              "*Needs*: what it reads; what it knows (*record*: a quiet commissioning record).")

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
    """``"passes/fails/undecided"`` counts of a set of verdicts, and how many saw a fault first."""
    out = f"{int((v == 'passes').sum())}/{int(v.isin(FAILS).sum())}/{int((v == 'undecided').sum())}"
    first = int((v == "fault first").sum())
    return out + (f"; {first} fault first" if first else "")


def _judged(summary, spec):
    sm = summary.assign(verdict=verdict(summary), change=study_changes(summary, spec).values)
    sm = sm[sm["status"] == "ok"]
    policy = sm["calibration.policy"] if "calibration.policy" in sm else None
    per = distinct_conditions(sm[policy == "per_case"] if policy is not None else sm)
    score = per.groupby("detector", sort=False)["verdict"].agg(lambda v: int(v.isin(HOLDS).sum()))
    return sm, per, score, detector_sets(sm)


def _share(per, score, det):
    """``(passed share, passed, distinct conditions)`` of a detector: detectors that do not use the design point
    have fewer distinct conditions, so they are ranked by the share they pass."""
    n = int((per["detector"] == det).sum())
    return (score[det] / n if n else 0.0), int(score[det]), n


def minute_lines(fair, bold=True, searched=()):
    """At most five lines: per plant the detector that passes most against the robust ZDA (not knowing the
    set-point, calibrated per condition), with what it needs, its delay and false alarms per hour and
    where it does not pass; what a detector knowing the set-point reaches; what commissioning once costs; what
    the attacker of the resource classes does on the plants searched (each sentence names its plant), or that no
    attack outside the robust-ZDA family was searched.  ``fair``: ``(plant words, summary, raw spec)`` per plant;
    ``searched``: ``(plant words, resource_table, zero unit)`` per plant searched by resource class
    (:func:`~rzda_compare.conclusions.resources.resource_table`)."""
    lines, oracle_words, commissioned = [], [], []
    for plant, summary, spec in fair:
        sm, per, score, sets = _judged(summary, spec)
        if score.empty:
            continue
        real = [d for d in score.index if not sets.loc[d, "oracle"]] or list(score.index)
        oracles = [d for d in score.index if sets.loc[d, "oracle"]]
        best = max(real, key=lambda d: (_share(per, score, d), -per.loc[per.detector == d, "delay_median"].median()))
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
        best_fixed = {}
        for pol in ("commissioned", "rebaselined"):
            if "calibration.policy" in sm and (sm["calibration.policy"] == pol).any():
                com = sm[sm["calibration.policy"] == pol]
                cs = com.groupby("detector", sort=False)["verdict"].agg(lambda v: int(v.isin(HOLDS).sum()))
                cb = max((d for d in cs.index if not sets.loc[d, "oracle"]), key=lambda d: cs[d], default=None)
                if cb is not None:
                    best_fixed[pol] = (cs[cb], int((com.detector == cb).sum()), detector_name(cb))
        if "commissioned" in best_fixed:
            k, m, who = best_fixed["commissioned"]
            again = best_fixed.get("rebaselined")
            commissioned.append(f"{k} of {m} ({who}" + (f"; {again[0]} re-baselined after the operator's step"
                                                        if again else "") + ")")
        if oracles:
            o = max(oracles, key=lambda d: _share(per, score, d))
            _, k, m = _share(per, score, o)
            oracle_words.append((detector_name(o), f"{k} of {m} on the {plant}"))
    if not lines:  # no detector study judged: nothing to say in a minute
        return []
    if oracle_words:
        names = list(dict.fromkeys(n for n, _ in oracle_words))
        where = " and ".join(w if len(names) == 1 else f"{w} ({n})" for n, w in oracle_words)
        lines.append(f"Placed with the controller, knowing the set-point: {names[0] if len(names) == 1 else 'the best'}"
                     f" passes in {where}.")
    if commissioned:
        lines.append("Commissioned once at the design conditions instead, the best passes in "
                     + " and ".join(commissioned) + ": a change after commissioning looks like an attack.")
    searched = [s for s in searched if s[1] is not None and not s[1].empty]
    if searched:
        from .resources import minute_sentence

        lines.append(" ".join(minute_sentence(t, plant, unit) for plant, t, unit in searched))
    else:
        lines.append("Not searched, so not shown resisted: attacks outside the robust-ZDA family (on the sensors, "
                     "through the controller).")
    return lines[:5]


def plant_table(summary, spec, top=None):
    """One plant's table: ``(header, rows, never, caption)``.  Rows are the detectors that pass somewhere (the
    largest share of their distinct conditions first; at most ``top``, the others named in the caption): name,
    what it needs, passed/failed/undecided per change calibrated per condition (a fault's column also how often
    the fault alone raised the alarm), median delay and the largest false alarms per hour where it passes;
    ``never`` the names of those that pass nowhere; ``caption`` the runs and the counts' base."""
    sm, per, score, sets = _judged(summary, spec)
    cols = list(dict.fromkeys(per["change"]))
    faults = set(per.loc[per["fault_alarm_rate"].notna(), "change"]) if "fault_alarm_rate" in per else set()
    rows, never = [], []
    for det in sorted(score.index, key=lambda d: (-_share(per, score, d)[0], d)):
        if not sm.loc[sm.detector == det, "verdict"].isin(HOLDS).any():
            never.append(detector_name(det))
            continue
        dp = per[per.detector == det]
        row = [detector_name(det), needs_words(sets.loc[det, "information"])]
        row += [_pfu(dp.loc[dp.change == c, "verdict"]) for c in cols]
        if faults:  # how often the fault alone raised the alarm: the attack's alarm, so no isolation
            rate = dp.loc[dp.change.isin(faults), "fault_alarm_rate"]
            row.append(_span(rate))
        ok = dp[dp["verdict"].isin(HOLDS)]
        row.append(f"{fmt(ok['delay_median'].median(), 3)} s" if len(ok) else "–")
        row.append(fmt(ok["far_per_hour"].max(), 2) if len(ok) and "far_per_hour" in ok else "–")
        rows.append(row)
    more = [r[0] for r in rows[top:]] if top is not None else []
    rows = rows[:top] if top is not None else rows
    runs = sorted(set(sm["n_runs"])) if "n_runs" in sm and len(sm) else [0]
    bases = sorted({int(n) for n in per.groupby(["detector", "change"]).size()}, reverse=True) if len(per) else [0]
    header = ["detector", "needs", *[("no change" if c == "none" else f"{c} (fault)" if c in faults else c)
                                     for c in cols]]
    header += (["fault alarms"] if faults else []) + ["median delay", "false alarms / h"]
    span = f"{runs[0]}–{runs[-1]}" if runs[0] != runs[-1] else f"{runs[0]}"
    of = f"of {bases[0]}" + (f" ({' or '.join(map(str, bases[1:]))} where the design point changes nothing for the "
                             "detector)" if len(bases) > 1 else "")
    caption = f"{span} runs per condition, calibrated per condition: conditions passed/failed/undecided {of}"
    if more:
        caption += f"; also passing somewhere: {', '.join(more)}"
    return header, rows, never, caption


def _span(rates):
    """``"100 %"`` or ``"35–100 %"``: the range of a set of rates."""
    r = np.asarray(rates, float)
    r = r[np.isfinite(r)]
    if not r.size:
        return "–"
    lo, hi = (fixed(100 * v, 0) for v in (r.min(), r.max()))
    return f"{hi} %" if lo == hi else f"{lo}–{hi} %"
