"""The terminal tables of ``rzda run`` and ``rzda reproduce``: scenario indices and detector scores."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd


def _fmt(v, nd=4):
    from ..style import fmt

    return "-" if v is None else fmt(v, nd)


def _print_scenario(name, table, out=None, claim=None):
    out = sys.stdout if out is None else out
    from ..study import summarize

    s = summarize(table)
    claim = claim or {}
    events = [c for c in s.columns if c.endswith("_time") and c != "detection_time"]
    print(f"\n== {name}", file=out)
    print(f"{'run kind':<22}{'detection [s]':>14}{'gamma':>10}{'gamma(window)':>15}{'max|x-r|':>15}"
          + "".join(f"{e.replace('_time', ' at [s]'):>16}" for e in events) + f"{'false alarms':>14}", file=out)
    for kind, row in s.iterrows():
        print(f"{kind:<22}{_fmt(row.detection_time):>14}{_fmt(row.gamma):>10}"
              f"{_fmt(row.gamma_attack_window):>15}{_fmt(row.max_track_err_attack):>15}"
              + "".join(f"{_fmt(row[e]):>16}" for e in events) + f"{int(row.false_alarms):>14}", file=out)
    if claim:
        print("paper claims: " + ", ".join(f"{k.replace('_', ' ')} {v:g}" for k, v in claim.items()), file=out)


def _ci(row, name, fmt):
    """``value [lo,hi]`` of a summary score, each formatted by ``fmt`` (the value alone without an interval)."""
    v = row.get(name, np.nan)
    if v is None or not np.isfinite(v):
        return "-"
    lo, hi = row.get(f"{name}_lo", np.nan), row.get(f"{name}_hi", np.nan)
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return fmt(v)
    return f"{fmt(v)} [{fmt(lo)},{fmt(hi)}]"


def _f2(v):
    from ..style import fixed

    return fixed(v, 2)


def _f1(v):
    from ..style import fixed

    return fixed(v, 1)


def _print_detection(name, summary, out=None):
    out = sys.stdout if out is None else out
    target = summary["target_far"].dropna()
    print(f"\n== {name}" + (f": thresholds at a false-alarm probability of {target.iloc[0]:g} per run"
                            if len(target) else ""), file=out)
    from ..spec import swept_columns

    swept = swept_columns(summary)
    ok = summary[summary["status"] == "ok"]
    from ..verdict import verdict

    said = verdict(ok) if len(ok) else []
    # missed or late by the deadline (what the verdict reads): "missed" alone read 0.00 where every run was late
    unmet = "missed_or_late" if "missed_or_late" in ok else "missed_rate"
    cells = [(_ci(row, "far", _f2), _ci(row, unmet, _f2), _ci(row, "delay_median", _f1),
              _ci(row, "auc", _f2), _ci(row, "auc_early", _f2), v) for (_, row), v in zip(ok.iterrows(), said,
                                                                                             strict=True)]
    heads = ("FAR", "missed or late" if unmet == "missed_or_late" else "missed", "delay [s]", "AUC", "AUC early",
             "verdict")
    widths = [max([len(h)] + [len(c[j]) for c in cells]) + 2 for j, h in enumerate(heads)]
    w_det = max([len("detector")] + [len(str(d)) for d in summary["detector"]]) + 2
    lead = "".join(f"{c:>18}  " for c in swept)
    print(f"{lead}{'detector':<{w_det}}{'threshold':>9}" + "".join(f"{h:>{w}}" for h, w in zip(heads, widths,
                                                                                               strict=True))
          + "  information", file=out)
    it = iter(cells)
    for _, row in summary.iterrows():
        lead = "".join(f"{str(row[c]):>18}  " for c in swept)
        if row["status"] != "ok":
            word = "SKIPPED" if row["status"] == "skipped" else "FAILED"
            print(f"{lead}{str(row['detector']):<{w_det}} {word}: {row['error']}", file=out)
            continue
        print(f"{lead}{row['detector']:<{w_det}}{_fmt(row['threshold']):>9}"
              + "".join(f"{c:>{w}}" for c, w in zip(next(it), widths, strict=True)) + f"  {row['information']}"
              + (" (oracle)" if str(row.get("oracle", "")).lower() == "true" else ""),
              file=out)
    if "far_lo" in ok:
        from ..stats import INTERVALS

        print(f"[lo,hi]: {INTERVALS}", file=out)
        if "decision_level" in ok and ok["decision_level"].notna().any():
            level, most = float(ok["decision_level"].max()), int(ok["max_runs"].max())
            print(f"         the rates' at {100 * level:.4g} % instead: a sequential design's runs (up to {most}), the "
                  "verdict's error spent over its stages", file=out)
    notes = ok["calibration_note"].dropna() if "calibration_note" in ok else pd.Series(dtype=str)
    for note in dict.fromkeys(n for n in notes.astype(str) if n):
        print(f"note: {note}", file=out)


def _print_study(name, res):
    claim = (res.spec or {}).get("claims") or {}
    if not res.summary.empty and "target_far" in res.summary:
        _print_detection(name, res.summary)
    elif not res.summary.empty:
        for _, row in res.summary.iterrows():
            print(f"case {row['case']}: FAILED: {row['error']}")
    if not res.scenario.empty and "kind" in res.scenario:
        from ..spec import swept_columns

        for case, g in res.scenario.groupby("case", sort=True):
            ok = g[g["status"] == "ok"]
            if len(ok):
                label = ", ".join(f"{c}={g[c].iloc[0]}" for c in swept_columns(g))
                title = name if res.n_cases == 1 else f"{name} case {case}" + (f" ({label})" if label else "")
                _print_scenario(title, ok, claim=claim)


def _progress_mode(args):
    return "none" if args.quiet else "auto"
