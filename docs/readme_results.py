"""The result blocks of the README and of ``docs/results.md``, generated from study tables.

Each block of those pages between ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->`` is written
by this script from the tables in ``docs/results/`` (copied there from study folders by
``--collect``), through the same functions the report's summary calls
(:mod:`rzda_compare.conclusions`, :func:`rzda_compare.verdict.verdict`).  ``tests/test_readme.py``
regenerates every block from ``docs/results/`` and fails when a page says something else.

    python docs/readme_results.py --collect reports/reproduction --vdv results/wlf_vdv --sweeps results/sweeps \
        --matrices results/matrices --worst results/worst --park results/park
    python docs/readme_results.py                                                         # rewrite the blocks
    python docs/readme_results.py --check                                                 # exit 1 if stale
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from rzda_compare.conclusions import (
    DEFINITION,
    attack_matrix_rows,
    attack_sentences,
    attack_table,
    best_per_set,
    change_sentences,
    claim_rows,
    detector_sets,
    holds_table,
    information_table,
    minute_lines,
    plant_table,
    set_order,
    study_changes,
    verdict_sentences,
    worst_case_sentences,
    worst_case_table,
)
from rzda_compare.four_tank.paper import BEHNIA2025
from rzda_compare.style import detector_name, fixed, fmt
from rzda_compare.verdict import HOLDS, verdict

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"
#: the pages whose result blocks are generated: the README (the verdict) and the results page (everything)
PAGES = (README, ROOT / "docs" / "results.md")
#: study folder name -> the tables the README reads from it
STUDIES = {"paper_a": ("scenario",), "paper_b": ("scenario",), "paper_c": ("scenario",), "paper_d": ("scenario",),
           "paper_a_printed": ("scenario",),
           "detectors_at_design_point": ("summary",), "where_linear_fails": ("summary",),
           "where_linear_fails_vdv": ("summary",), "attack_matrix": ("summary",), "attack_matrix_vdv": ("summary",),
           "worst_case": ("summary", "worst_case"), "worst_case_vdv": ("summary", "worst_case"),
           "operating_points": ("summary",), "references": ("summary",),
           "noise": ("summary",), "mismatch": ("summary",),
           "park2019": ("summary",), "park2019_tau": ("summary",), "park2019_noisy": ("summary",),
           "delay_vs_false_alarms": ("tradeoff",), "attack_search": ("attack_search",)}
#: the detectors of each plant's table in the README, the others named under it
README_ROWS = 5
#: the paper's scenarios, and the printed attack (erratum E4) beside scenario A
SCENARIOS = ("paper_a", "paper_a_printed", "paper_b", "paper_c", "paper_d")
#: their names in the tables
_SCENARIO_NAMES = {"paper_a_printed": "A, printed attack"}
#: Park et al.'s reproduction (``--park``): its studies, and the comparison with the published figures
PARK = ("park2019", "park2019_tau", "park2019_noisy")


def collect(reproduction, vdv=None, sweeps=None, matrices=None, worst=None, park=None, delays=None, search=None):
    """Copy the tables and specs the README reads into ``docs/results/<study>/``.

    ``reproduction`` is an ``rzda reproduce`` folder; ``vdv`` the van de Vusse fair test's folder;
    ``sweeps`` a folder holding one sub-folder per shipped sweep run as shipped (the reproduction's
    sweeps are the moderate versions, not these); ``matrices`` a folder holding ``attack_matrix`` and
    ``attack_matrix_vdv``; ``worst`` a folder holding ``worst_case`` and ``worst_case_vdv``, each the folder
    of ``rzda run`` and then ``rzda worst-case`` of its spec; ``park`` a folder holding Park et al.'s studies
    (:data:`PARK`), whose comparison with the published figures is computed from their traces here; ``delays``
    the folder of ``studies/delay_vs_false_alarms.toml``; ``search`` that of ``rzda attack-search`` on
    ``studies/attack_search.toml``.
    """
    outside = SWEEPS + tuple(name for name, _ in MATRICES) + tuple(name for name, _ in WORST) + PARK + (
        "delay_vs_false_alarms", "attack_search")
    sources = {name: Path(reproduction) / name for name in STUDIES if name not in outside}
    if vdv is not None:
        sources["where_linear_fails_vdv"] = Path(vdv)
    if sweeps is not None:
        sources.update({name: Path(sweeps) / name for name in SWEEPS})
    if matrices is not None:
        sources.update({name: Path(matrices) / name for name, _ in MATRICES})
    if worst is not None:
        sources.update({name: Path(worst) / name for name, _ in WORST})
    if delays is not None:
        sources["delay_vs_false_alarms"] = Path(delays)
    if search is not None:
        sources["attack_search"] = Path(search)
    if park is not None:
        sources.update({name: Path(park) / name for name in PARK})
        _collect_park(Path(park))
    for name, src in sources.items():
        if not src.exists():
            print(f"skipped {name}: {src} does not exist", file=sys.stderr)
            continue
        dst = RESULTS / name
        dst.mkdir(parents=True, exist_ok=True)
        for table in STUDIES[name]:
            shutil.copyfile(src / f"{table}.csv", dst / f"{table}.csv")
        shutil.copyfile(src / "spec.json", dst / "spec.json")


def _collect_park(folder):
    """``docs/results/park2019/comparison.csv``: the published figures' numbers beside the measured ones."""
    from rzda_compare.hydro_turbine.park import comparison_rows
    from rzda_compare.report.folders import load_study_folder

    studies = {name: load_study_folder(folder / name) for name in PARK if (folder / name).exists()}
    dst = RESULTS / "park2019"
    dst.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(comparison_rows(studies), columns=["what", "case", "published", "measured"]).to_csv(
        dst / "comparison.csv", index=False)


def _load(name, table):
    p = RESULTS / name / f"{table}.csv"
    return pd.read_csv(p) if p.exists() else None


def _spec(name):
    p = RESULTS / name / "spec.json"
    return json.loads(p.read_text()) if p.exists() else {}


def _md(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _ci(row, name, scale=1.0, unit="", nd=3):
    v = row.get(name, np.nan)
    if v is None or not np.isfinite(v):
        return "–"
    lo, hi = row.get(f"{name}_lo", np.nan), row.get(f"{name}_hi", np.nan)
    def f(x):
        x = scale * x
        return fmt(x, nd) if abs(x) >= 1 or x == 0 else fmt(x, 2)

    text = f"{f(v)}{unit}"
    if lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi):
        text += f" [{f(lo)}, {f(hi)}]"
    return text


FAIR = (("where_linear_fails", "four-tank"), ("where_linear_fails_vdv", "van de Vusse reactor"))
POLICIES = (("per_case", "per case"), ("commissioned", "commissioned"), ("campaign", "campaign"))


def _fair():
    """``(name, plant words, summary, raw spec)`` of each fair test in ``docs/results/``."""
    for name, plant in FAIR:
        sm = _load(name, "summary")
        if sm is not None:
            yield name, plant, sm, _spec(name)


def block_verdict():
    """Per plant: the verdict sentences, what each piece of information buys, and where a detector holds or
    fails under a legitimate change compared with the paper's detector."""
    parts = []
    for name, plant, sm, spec in _fair():
        n = sm["case"].nunique()
        parts.append(f"**{plant}** (`{name}`, {n} conditions):\n")
        parts += [f"- {s}" for s in verdict_sentences(sm, plant="", reference=BEHNIA2025.detector)]
        changes = study_changes(sm, spec)
        info = information_table(sm, changes)
        if len(info):
            order = list(dict.fromkeys(info["change"]))
            parts.append("")
            parts.append("What each piece of information buys: per information set (what it reads; what it knows) "
                         "and legitimate change, the conditions in which the set's best detector holds, "
                         "calibrated per case / commissioned once / commissioned on the campaign (the rates, with "
                         "intervals, are in docs/results.md, \"What each piece of information buys\"):\n")
            rows = []
            for inf in set_order(info):
                placed = info.loc[info["information"] == inf, "oracle"].any()
                line = [f"`{inf}`" + (" (with the controller)" if placed else "")]
                for change in order:
                    cell = []
                    for pol, _ in POLICIES:
                        r = info[(info["information"] == inf) & (info["change"] == change) & (info["group"] == pol)]
                        cell.append(r.iloc[0] if len(r) else None)
                    counts = " / ".join(f"{r['holds']}" if r is not None else "–" for r in cell)
                    dets = list(dict.fromkeys(detector_name(r["detector"]) for r in cell if r is not None))
                    line.append(f"{counts} of {cell[0]['cases'] if cell[0] is not None else '–'}: {' / '.join(dets)}")
                rows.append(line)
            parts.append(_md(["information set"] + [c if c != "none" else "no change" for c in order], rows))
        sentences = change_sentences(sm, changes, BEHNIA2025.detector)
        if sentences:
            parts.append("")
            parts.append("Against the paper's detector, change by change (conditions held under each calibration "
                         "policy):\n")
            parts += [f"- {s}" for s in sentences]
        parts.append("")
    return "\n".join(parts).rstrip()


def block_summary():
    """The verdict in a minute: at most five lines, then one table per plant (the fair tests)."""
    fair = list(_fair())
    lines = minute_lines([(plant, sm, spec) for _, plant, sm, spec in fair], searched=_searched())
    parts = [DEFINITION + "\n"] + [f"{i + 1}. {x}" for i, x in enumerate(lines)] + [""]
    for name, plant, sm, spec in fair:
        header, rows, never, caption = plant_table(sm, spec, top=README_ROWS)
        parts.append(f"**{plant}** (`{name}`, {caption}):\n")
        parts.append(_md(header, rows))
        if never:
            parts.append(f"\nPasses nowhere: {', '.join(never)}.")
        parts.append("")
    return "\n".join(parts).rstrip()


def block_holds():
    """Per plant: where each detector holds, grouped by information set, and the best detector per set."""
    parts = []
    for name, plant, sm, _ in _fair():
        parts.append(f"**{plant}** (`{name}`, {sm['case'].nunique()} conditions):\n")
        t = holds_table(sm, "calibration.policy")
        info = detector_sets(sm)
        rows = []
        for inf in set_order(info.reset_index()):
            for det in [d for d in dict.fromkeys(t["detector"]) if info.loc[d, "information"] == inf]:
                line = [f"`{inf}`", detector_name(det)]
                for pol, _ in POLICIES:
                    r = t[(t["detector"] == det) & (t["group"] == pol)]
                    if r.empty:
                        line += ["–", "–"]
                        continue
                    r = r.iloc[0]
                    line.append(f"{r['holds']} of {r['cases']}" + (f" ({r['undecided']} undecided)"
                                                                   if r["undecided"] else ""))
                    line.append(f"{r['misses']} / {r['false_alarms']} / {r['pre_onset_cases']}")
                rows.append(line)
        parts.append(_md(["information set", "detector"] + [h for _, words in POLICIES for h in (
            f"{words}: passes in", f"{words}: fails by misses / false alarms; pre-onset alarms")], rows))
        parts.append("")
        best = best_per_set(sm)
        if len(best):
            parts.append("The best detector per information set:\n")
            parts.append(_md(["calibration", "information set", "best detector", "holds in",
                              "median delay where it holds"],
                             [[str(r["group"]).replace("_", " "), f"`{r['information']}`", detector_name(r["detector"])
                               + (f" (best of {r['detectors']})" if r["detectors"] > 1 else ""),
                               f"{r['holds']} of {r['cases']}",
                               f"{fmt(r['delay_median'], 3)} s" if r["holds"] and np.isfinite(r["delay_median"])
                               else "–"]
                              for _, r in best.iterrows()]))
            parts.append("")
    return "\n".join(parts).rstrip()


def block_information():
    """Per plant, calibration, information set and legitimate change: the set's best detector and its rates,
    with intervals, in the worst of the conditions under that change."""
    parts = []
    for name, plant, sm, spec in _fair():
        info = information_table(sm, study_changes(sm, spec))
        if not len(info):
            continue
        parts.append(f"**{plant}** (`{name}`; rates in the best detector's worst condition under the change):\n")
        rows = []
        for pol, words in POLICIES:
            for inf in set_order(info):
                for _, r in info[(info["group"] == pol) & (info["information"] == inf)].iterrows():
                    rows.append([words, f"`{inf}`" + (" (with the controller)" if r["oracle"] else ""),
                                 "no change" if r["change"] == "none" else r["change"], detector_name(r["detector"]),
                                 f"{r['holds']} of {r['cases']}", _ci(r, "missed_rate", 100, " %"),
                                 _ci(r, "late_rate", 100, " %"), _ci(r, "far", 100, " %"),
                                 _ci(r, "delay_median", unit=" s")])
        parts.append(_md(["calibration", "information set", "change", "best detector", "holds in", "missed",
                          "late", "false alarms", "median delay"], rows))
        parts.append("")
    return "\n".join(parts).rstrip()


def block_design_point():
    """The detectors at the design point: one row per detector, every rate with its interval."""
    sm = _load("detectors_at_design_point", "summary")
    if sm is None:
        return ""
    sm = sm.assign(verdict=verdict(sm))
    rows = []
    for _, r in sm.iterrows():
        rows.append([detector_name(r["detector"]), _ci(r, "far", 100, " %"), _ci(r, "detected_rate", 100, " %"),
                     f"{fixed(100 * r['late_rate'], 0)} % / {fixed(100 * r['missed_rate'], 0)} %",
                     f"{fixed(100 * r['pre_onset_rate'], 0)} %", _ci(r, "delay_median", unit=" s"), _ci(r, "auc_early"),
                     r["verdict"]])
    first = sm.iloc[0]
    head = (f"Budget: false alarms in at most {fmt(100 * first['far_budget'], 3)} % of attack-free runs; deadline "
            f"{first['deadline']:g} s after the onset (or before the plant fails); {int(first['n_runs'])} attacked "
            f"and {int(first['n_runs'])} attack-free runs, thresholds from {int(first['n_calibration'])} calibration "
            "runs.\n\n")
    return head + _md(["detector", "false alarms", "detected by the deadline", "late / missed", "alarmed before onset",
                       "median delay", "AUC, first 60 s", "verdict"], rows)


def _scenarios():
    """``(name, first case's scenario rows, spec)`` of each paper scenario in ``docs/results/``."""
    for name in SCENARIOS:
        sc, spec = _load(name, "scenario"), _spec(name)
        if sc is not None:
            yield name, sc[(sc["status"] == "ok") & (sc["case"] == sc["case"].min())], spec


def _scenario_name(name):
    return _SCENARIO_NAMES.get(name, name.removeprefix("paper_").upper())


def _failure_event(spec):
    from rzda_compare.registry import resolve

    return resolve("plant", spec["plant"]["kind"]).failure_event


def _run_names(spec):
    """``{run kind: display name}`` of a stored raw spec's mitigators (their labels and kinds)."""
    from rzda_compare.style import run_kind_name

    kinds = {m.get("label", m["kind"]): m["kind"] for m in spec.get("mitigators", [])}
    out = {k: run_kind_name(k) for k in ("normal", "attacked")}
    out.update({f"recovery_{label}": run_kind_name(f"recovery_{label}", kinds) for label in kinds})
    return out


def _noise_free_floor(spec):
    """The in-loop alarm's floor of a stored raw spec without measurement noise (``None`` otherwise)."""
    noise = spec.get("noise") or {}
    quiet = not noise.get("noise_std") and not noise.get("noise_power")
    return (spec.get("alarm") or {}).get("floor") if quiet else None


def block_claims():
    """The paper's claims, each scored with a figure measured on the scenarios' runs."""
    rows = []
    for name, sc, spec in _scenarios():
        for i, (claim, measured, met) in enumerate(claim_rows(sc, _run_names(spec), spec.get("claims"),
                                                              _failure_event(spec), _noise_free_floor(spec))):
            rows.append([_scenario_name(name) if i == 0 else "", claim, measured, met])
    return _md(["scenario", "claim", "measured", "met"], rows) if rows else ""


def block_scenarios():
    """Per scenario and run kind: detection, gamma, false alarms, the emptied tank."""
    rows = []
    for name, sc, spec in _scenarios():
        names = _run_names(spec)
        claims = spec.get("claims") or {}
        for i, (kind, g) in enumerate(sc.groupby("kind", sort=False)):
            det = g["detection_time"].to_numpy(float)
            seen = np.isfinite(det)
            fa = int(g["false_alarm"].astype(bool).sum())
            event = _failure_event(spec)
            empt = g[event].to_numpy(float) if event in g else np.array([np.nan])
            gam = g["gamma"].to_numpy(float)
            rows.append([_scenario_name(name) if i == 0 else "", names.get(kind, kind), len(g),
                         "–" if kind == "normal" else (f"{fmt(np.median(det[seen]), 3)} s ({seen.sum()} of {len(det)})"
                                                       if seen.any() else "not detected"),
                         f"{fmt(np.nanmean(gam), 3)}" if np.isfinite(gam).any() else "–",
                         f"{fa} of {len(g)}",
                         f"{fmt(np.nanmedian(empt), 4)} s ({np.isfinite(empt).sum()} runs)" if np.isfinite(empt).any()
                         else "never"])
        if claims:
            rows.append(["", "paper", "", f"{claims['detection_time']:g} s" if "detection_time" in claims else "–",
                         " / ".join(f"{v:g}" for k,
                                    v in claims.items() if k == "gamma" or k.startswith("gamma_")) or "–",
                         "", ""])
    return _md(["scenario", "run kind", "runs", "detection after onset (median, detected)", "gamma (mean)",
                "false alarms before onset or without attack", "plant failed (median time)"], rows) if rows else ""


#: The shipped sweeps whose per-detector lines the README shows (run as shipped, ``rzda run studies/<name>.toml``).
SWEEPS = ("operating_points", "references", "noise", "mismatch")


def _range(x, unit=" s"):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return "–"
    lo, hi = x.min(), x.max()
    return f"{fmt(lo, 3)}{unit}" if np.isclose(lo, hi) else f"{fmt(lo, 3)}–{fmt(hi, 3)}{unit}"


def block_sweeps():
    """Per shipped sweep and detector: where it holds, its median delays and its late and missed rates."""
    from rzda_compare.spec import swept_columns

    rows = []
    for name in SWEEPS:
        sm = _load(name, "summary")
        if sm is None:
            continue
        sm = sm.assign(verdict=verdict(sm))
        axis = ", ".join(swept_columns(sm))
        for i, det in enumerate(dict.fromkeys(sm["detector"])):
            d = sm[sm["detector"] == det]
            held = int(d["verdict"].isin(HOLDS).sum())
            rows.append([f"`{name}` ({axis}, {len(d)} cases)" if i == 0 else "", detector_name(det),
                         f"{held} of {len(d)}", _range(d["delay_median"]), _range(100 * d["late_rate"], " %"),
                         _range(100 * d["missed_rate"], " %"), _range(100 * d["far"], " %")])
    return _md(["study", "detector", "passes in", "median delay", "late", "missed", "false alarms"], rows) \
        if rows else ""


def block_delays():
    """Per detector: the mean time between false alarms and Lorden's worst-case delay over the onsets, at two
    calibration targets (:func:`rzda_compare.conclusions.lorden_table`)."""
    from rzda_compare.conclusions import lorden_table

    tr = _load("delay_vs_false_alarms", "tradeoff")
    t = lorden_table(tr) if tr is not None else pd.DataFrame()
    if not len(t):
        return ""

    def mtbfa(r):
        return f"> {fmt(r['mtbfa_hours_lo'], 2)} h (none seen)" if not np.isfinite(r["mtbfa_hours"]) else \
            f"{fmt(r['mtbfa_hours'], 2)} h"

    def delay(r):
        return ("≥ " if r["censored"] else "") + f"{fmt(r['lorden_delay'], 3)} s (at {r['worst_onset']:g} s)"

    rows = []
    targets = [v for v in (0.01, 0.05) if v in set(t["target_far"])]
    by = {tg: t[t["target_far"] == tg].set_index("detector") for tg in targets}
    order = by[targets[0]].sort_values("lorden_delay").index if targets else []
    for det in order:
        line = [detector_name(det)]
        for tg in targets:
            r = by[tg].loc[det]
            line += [mtbfa(r), delay(r)]
        rows.append(line)
    n = int(tr["attack.onset"].nunique())
    head = (f"{n} onsets, {int(tr['n_free'].max())} attack-free runs each; thresholds at a false-alarm "
            "probability per run of " + " and ".join(f"{v:g}" for v in targets) + ".\n\n")
    cols = ["detector"] + [c for v in targets for c in (f"mean time between false alarms ({v:g})",
                                                          f"worst mean delay ({v:g})")]
    return head + _md(cols, rows)


#: the detectors of the information-set comparison, scored beside the paper's under every change
NEW_DETECTORS = ("controller_law", "nominal_reference", "zero_dynamics_growth", "disturbance_observer",
                 "augmented_observer (u_p)", "augmented_observer (command)", "controller_replica")


def block_new_detectors():
    """Per plant and calibration: each detector of the information-set comparison beside the paper's, under
    each legitimate change: conditions held, and the rates of its worst condition there, with intervals."""
    parts = []
    ref = BEHNIA2025.detector
    for name, plant, sm, spec in _fair():
        sm = sm.assign(change=study_changes(sm, spec).values, held=verdict(sm).isin(HOLDS))
        dets = [ref] + [d for d in NEW_DETECTORS if d in set(sm["detector"])]
        for pol, words in POLICIES:
            g = sm[(sm["calibration.policy"] == pol) & sm["detector"].isin(dets)]
            if g.empty:
                continue
            rows = []
            for change in dict.fromkeys(g["change"]):
                for det in dets:
                    d = g[(g["change"] == change) & (g["detector"] == det)]
                    if d.empty:
                        continue
                    w = d.assign(_m=d["missed_or_late"].fillna(1.0), _f=d["far"].fillna(1.0)).sort_values(
                        ["_m", "_f"], ascending=False).iloc[0]
                    rows.append(["no change" if change == "none" else change,
                                 detector_name(det) + (" (the paper's)" if det == ref else ""),
                                 f"{int(d['held'].sum())} of {len(d)}", _ci(w, "missed_rate", 100, " %"),
                                 _ci(w, "late_rate", 100, " %"), _ci(w, "far", 100, " %"),
                                 _ci(w, "delay_median", unit=" s")])
            parts.append(f"**{plant}**, {words} (`{name}`; rates in the detector's worst condition under the "
                         "change):\n")
            parts.append(_md(["change", "detector", "holds in", "missed", "late", "false alarms (held out)",
                              "median delay"], rows))
            parts.append("")
    return "\n".join(parts).rstrip()


MATRICES = (("attack_matrix", "four-tank"), ("attack_matrix_vdv", "van de Vusse reactor"))
WORST = (("worst_case", "four-tank"), ("worst_case_vdv", "van de Vusse reactor"))


def block_attacks():
    """Per plant: one sentence per attack on the detectors that hold against it (the attack matrix)."""
    parts = []
    for name, plant in MATRICES:
        sm = _load(name, "summary")
        if sm is None:
            continue
        n = sm["case"].nunique() // max(1, sm["attack"].nunique())
        parts.append(f"**{plant}** (`{name}`: each attack under the {n} legitimate changes of the fair test, "
                     "calibrated per case):\n")
        parts += [f"- {x}" for x in attack_sentences(sm)]
        parts.append("")
    return "\n".join(parts).rstrip()


def block_attack_matrix(damage=True):
    """Per plant: the conditions each detector holds in against each attack, and its median delay there (and,
    with ``damage``, the damage table)."""
    parts = []
    for name, plant in MATRICES:
        sm = _load(name, "summary")
        if sm is None:
            continue
        attacks, matrix = attack_matrix_rows(sm)
        sets = detector_sets(sm)
        rows = []
        for row in matrix:
            line = [detector_name(row["detector"]), f"`{row['information']}`"]
            for cell in row["cells"]:
                if cell is None:
                    line.append("–")
                    continue
                held, cases, delay = cell
                line.append(f"{held} of {cases}" + (f", {fmt(delay, 3)} s" if held and np.isfinite(delay) else ""))
            rows.append(line)
        parts.append(f"**{plant}** (`{name}`; conditions held of the legitimate changes, and the median delay "
                     "where it holds):\n")
        parts.append(_md(["detector", "information set"] + attacks, rows))
        parts.append("")
        if damage and "attack_success_rate" in sm:
            parts.append(_damage_table(sm, attacks, sets, plant, name))
            parts.append("")
    return "\n".join(parts).rstrip()


def _damage_table(sm, attacks, sets, plant, name):
    """Per detector and attack, in the worst legitimate change: the attack's success (the plant fails before the
    first attributable alarm) with its interval, and the median margin from the alarm to the failure."""
    rows = []
    for inf in set_order(sets.reset_index()):
        for det in [d for d in dict.fromkeys(sm["detector"]) if sets["information"].get(d) == inf]:
            line = [detector_name(det)]
            for att in attacks:
                d = sm[(sm["attack"] == att) & (sm["detector"] == det) & sm["attack_success_rate"].notna()]
                if d.empty:
                    line.append("–")
                    continue
                w = d.sort_values("attack_success_rate", ascending=False).iloc[0]
                margin = d["margin_median"].min()
                if w["attack_success_rate"] == 0 and not np.isfinite(margin):
                    line.append("no run fails")  # neither caught before a failure nor failed first: none failed
                    continue
                line.append(_ci(w, "attack_success_rate", 100, " %")
                            + (f"; margin ≥ {fmt(margin, 3)} s" if np.isfinite(margin) else ""))
            rows.append(line)
    head = (f"The damage on the {plant} (`{name}`): in the worst legitimate change, the share of attacked runs "
            "whose plant fails before the detector's first attributable alarm (with its interval), and the "
            "smallest median margin from the alarm to the failure over the changes (\"no run fails\": the attack "
            "does not make the plant fail before the horizon):\n")
    return head + "\n" + _md(["detector"] + attacks, rows)


def block_matrix_full():
    """Per plant and attack: every detector's conditions held, and in its worst condition (the most missed or
    late runs) the missed-or-late rate, the median delay, the attack's success and the zero dynamics'
    excursion at the first alarm, each with its interval."""
    parts = []
    for name, plant in MATRICES:
        sm = _load(name, "summary")
        if sm is None:
            continue
        sm = sm[sm["status"] == "ok"]
        t = attack_table(sm)
        sets = detector_sets(sm)
        event = "attack_success_rate" in sm and sm["attack_success_rate"].notna().any()
        exc = "excursion_at_alarm_median" in sm
        unit = _zero_unit(_spec(name))
        parts.append(f"**{plant}** (`{name}`; each detector in its worst legitimate change: the one with the most "
                     "missed or late runs):\n")
        for att in dict.fromkeys(t["attack"]):
            rows = []
            for inf in set_order(sets.reset_index()):
                for det in [d for d in dict.fromkeys(t["detector"]) if sets["information"].get(d) == inf]:
                    g = sm[(sm["attack"] == att) & (sm["detector"] == det)]
                    held = t[(t["attack"] == att) & (t["detector"] == det)]
                    if g.empty or held.empty:
                        continue
                    w = g.sort_values(["missed_or_late", "delay_median"], ascending=False, na_position="first").iloc[0]
                    line = [detector_name(det), f"{int(held.iloc[0]['holds'])} of {int(held.iloc[0]['cases'])}",
                            _ci(w, "missed_or_late", 100, " %"), _ci(w, "delay_median", unit=" s")]
                    if event:
                        line.append(_ci(w, "attack_success_rate", 100, " %"))
                    if exc:
                        line.append(_ci(w, "excursion_at_alarm_median", unit=unit))
                    rows.append(line)
            head = ["detector", "holds in", "missed or late", "median delay"] + (["plant fails first"] if event else [])
            head += ["excursion at the alarm"] if exc else []
            parts.append(f"*{att}*\n")
            parts.append(_md(head, rows))
            parts.append("")
    return "\n".join(parts).rstrip()


def _zero_unit(spec):
    """The unit of a stored study's plant's zero coordinates when they share one (``" cm"``), or ``""``."""
    from rzda_compare.registry import resolve

    cls = resolve("plant", spec["plant"]["kind"])
    idx = cls.output_index or ()
    units = {st.unit for i, st in enumerate(cls.states) if i not in idx} if cls.output_index is not None else set()
    return f" {units.pop()}" if len(units) == 1 else ""


SEARCHED = (("attack_search", "four-tank"),)


def _searched():
    """``(plant words, resource table, unit)`` of each study searched by resource class."""
    from rzda_compare.conclusions.resources import resource_table

    out = []
    for name, plant in SEARCHED:
        t = _load(name, "attack_search")
        if t is not None:
            spec = _spec(name)
            out.append((plant, resource_table(t, spec), _zero_unit(spec)))
    return out


def block_attack_search():
    """Per plant: the worst stealthy damage per detector and resource class, with the linearised bound."""
    from rzda_compare.conclusions.resources import RESOURCE_WORDS, cell, resource_sentences

    parts = []
    for (name, _), (plant, t, unit) in zip(SEARCHED, _searched(), strict=False):
        raw = _load(name, "attack_search")
        spec = _spec(name)
        cfg = spec.get("attack_search", {})
        ok = raw[raw["status"] == "ok"]
        evals, secs = ok["evaluations"], ok["seconds"]
        searched = ok[ok["evaluations"] > 0].drop_duplicates(["case", "resources", "knows", "start", "seconds"])
        parts.append(
            f"**{plant}** (`{name}`: {raw['case'].nunique()} legitimate changes, calibrated per case; per search a "
            f"budget of {cfg.get('budget', 300)} candidate evaluations of {cfg.get('n_train', 20)} runs, "
            f"{int(evals.max())} used at most; {len(searched)} searches, {fmt(secs[secs > 0].median(), 2)} s CPU "
            f"median, {fmt(secs.max(), 2)} s at most, {fmt(searched['seconds'].sum() / 3600, 2)} h in all).  A cell: "
            f"the most damaging attack found, median over the {int(ok['n_runs'].max())} scored runs of the zero "
            "dynamics' excursion while no alarm is attributable to it, in the worst condition (stealthy in at least "
            "half the runs, else 0); *plant fails* where it fails unseen in most runs; then the bound of the "
            "linearised loop over the searched family (`≤`; far above the plant's range it bounds nothing in "
            "practice: the linearised detector nearly misses a direction), or the channels the detector is blind to "
            "there in some condition:\n")
        parts += [f"- {x}" for x in resource_sentences(t, unit)]
        parts.append("")
        known = t[t["knows"] == "detector"]
        none = t[t["knows"] == "none"]
        classes = [c for c in RESOURCE_WORDS if c in set(known["resources"]) and c != "readback"]
        rows = []
        for det in dict.fromkeys(known["detector"]):
            line = [detector_name(det)]
            for c in classes:
                r = known[(known["detector"] == det) & (known["resources"] == c)]
                line.append(cell(r.iloc[0], unit) if len(r) else "–")
            n = none[none["detector"] == det]
            line.append(f"{fmt(n['damage'].max(), 2)}{unit}" if len(n) else "–")
            rows.append(line)
        parts.append(_md(["detector"] + [f"{RESOURCE_WORDS[c]}, knowing the detector" for c in classes]
                         + ["knowing nothing (worst class)"], rows))
        if "readback" in set(t["resources"]):
            parts.append("\nThe readback alone reaches nothing the plant receives: 0 under every detector.")
        parts.append("")
    return "\n".join(parts).rstrip()


def block_worst_case():
    """Per plant: the detector-aware attack's damage under each detector, and which detector limits it most."""
    parts = []
    for name, plant in WORST:
        wc, sm = _load(name, "worst_case"), _load(name, "summary")
        if wc is None:
            continue
        spec = _spec(name)
        t = worst_case_table(wc, sm, spec)
        unit = _zero_unit(spec)
        n = int(wc["case"].nunique())
        parts.append(f"**{plant}** (`{name}`: {n} legitimate changes, calibrated per case; the damage is how far the "
                     "attack moves the zero dynamics from their attack-free course while no alarm is attributable "
                     f"to it, median over the {int(wc['n_runs'].max())} scored runs, in the worst condition):\n")
        parts += [f"- {x}" for x in worst_case_sentences(t, unit)]
        parts.append("")
        event = t["success_rate"].notna().any()
        rows = []
        for _, r in t.iterrows():
            found = (f"{fmt(r['delta0'], 2)}, {fmt(r['gain'], 2)}" if r["found"] else "none stealthy")
            line = [detector_name(r["detector"]) + (" (with the controller)" if r["oracle"] else ""),
                    f"`{r['information']}`" if isinstance(r["information"], str) else "–",
                    _ci(r, "damage_median", unit=unit), str(r["condition"]), _ci(r, "stealthy_rate", 100, " %")]
            if event:
                line.append(_ci(r, "success_rate", 100, " %"))
            rows.append(line + [found])
        head = ["detector", "information set", "damage under stealth", "worst condition", "stealthy runs"]
        head += ["plant fails unseen"] if event else []
        parts.append(_md(head + ["delta0, gain"], rows))
        parts.append("")
    return "\n".join(parts).rstrip()


def block_park():
    """Park et al.'s published figures' numbers beside the measured ones, and the detectors on their plant."""
    cmp = _load("park2019", "comparison")
    if cmp is None:
        return ""
    rows = [[r["what"], r["case"], r["published"], r["measured"]] for _, r in cmp.iterrows()]
    parts = [_md(["what the figure shows", "plant", "published (read off the PDF)", "measured here"], rows), ""]
    for name, words in (("park2019", "no noise, one run per case"),
                        ("park2019_noisy", "the robust attack, noisy frequency, 40 runs per case")):
        sm = _load(name, "summary")
        if sm is None:
            continue
        sm = sm.assign(verdict=verdict(sm))
        keys = [k for k in ("plant.true", "attack") if k in sm]
        short = {"zero-dynamics attack": "ZDA", "robust zero-dynamics attack": "RZDA"}
        cases = list(dict.fromkeys(tuple(r[k] for k in keys) for _, r in sm.iterrows()))
        dets = list(dict.fromkeys(sm["detector"]))
        out = []
        for d in dets:
            row = [detector_name(d)]
            for case in cases:
                match = np.logical_and.reduce([sm[k] == v for k, v in zip(keys, case, strict=True)])
                r = sm[(sm["detector"] == d) & match].iloc[0]
                cell = f"{r['verdict']}, {fixed(r['delay_median'], 1)} s" if np.isfinite(r["delay_median"]) else \
                    f"{r['verdict']}"
                if int(r["n_runs"]) > 1:
                    cell += f"; detected {_ci(r, 'detected_rate', 100, ' %')}, false alarms {_ci(r, 'far', 100, ' %')}"
                row.append(cell)
            out.append(row)
        first = sm.iloc[0]
        parts.append(f"Every detector on Park et al.'s plant ({words}; deadline {first['deadline']:g} s, false-alarm "
                     f"budget {fmt(100 * first['far_budget'], 3)} %; verdict and median delay):\n")
        parts.append(_md(["detector"] + [" ".join(short.get(str(v), str(v)) for v in c) for c in cases], out))
        parts.append("")
    return "\n".join(parts).rstrip()


BLOCKS = {"delays": block_delays, "summary": block_summary, "scenarios": block_scenarios, "claims": block_claims,
          "design_point": block_design_point,
          "sweeps": block_sweeps, "verdict": block_verdict, "holds": block_holds, "information": block_information,
          "new_detectors": block_new_detectors, "attacks": block_attacks, "attack_matrix": block_attack_matrix,
          "matrix_full": block_matrix_full,
          "worst_case": block_worst_case, "attack_search": block_attack_search, "park2019": block_park}
#: blocks generated only on the pages that hold their markers
OPTIONAL = {}


def render(text):
    """``text`` with every results block replaced by what the tables give."""
    for name, make in {**BLOCKS, **OPTIONAL}.items():
        pat = re.compile(rf"(<!-- results:{name} -->\n)(.*?)(<!-- /results:{name} -->)", re.S)
        if not pat.search(text):
            continue
        body = make()
        text = pat.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(3), text)
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--collect", metavar="REPRODUCTION", help="copy the tables from an `rzda reproduce` folder first")
    ap.add_argument("--vdv", help="the van de Vusse fair test's folder (studies/where_linear_fails_vdv.toml)")
    ap.add_argument("--sweeps", help="a folder with one sub-folder per shipped sweep, run as shipped")
    ap.add_argument("--matrices", help="a folder with attack_matrix and attack_matrix_vdv, run as shipped")
    ap.add_argument("--worst", help="a folder with worst_case and worst_case_vdv (rzda run, then rzda worst-case)")
    ap.add_argument("--park", help="a folder with park2019, park2019_tau and park2019_noisy (rzda run)")
    ap.add_argument("--delays", help="the folder of studies/delay_vs_false_alarms.toml (rzda run)")
    ap.add_argument("--search", help="the folder of studies/attack_search.toml (rzda attack-search)")
    ap.add_argument("--check", action="store_true", help="exit 1 if the README differs from the tables")
    args = ap.parse_args(argv)
    if args.collect:
        collect(args.collect, args.vdv, args.sweeps, args.matrices, args.worst, args.park, args.delays,
                args.search)
    stale = []
    for page in PAGES:
        text = page.read_text()
        new = render(text)
        if new != text:
            stale.append(page)
            if not args.check:
                page.write_text(new)
    if args.check and stale:
        print(f"{', '.join(p.name for p in stale)}: the results blocks differ from docs/results/; run python "
              "docs/readme_results.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
