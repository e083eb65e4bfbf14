"""The front matter: the summary (the verdict in sentences, the paper's claims and indices scored), the
contents with the paper's figures, the errata."""

from __future__ import annotations

import numpy as np

from ..conclusions import (
    DEFINITION,
    attack_sentences,
    best_per_set,
    claim_rows,
    distinct_conditions,
    minute_lines,
    plant_table,
    verdict_sentences,
    worst_case_sentences,
    worst_case_table,
)
from ..plots import caption, draw_table, new_page, table_height
from ..spec import swept_columns
from ..stats import mean_interval, median_interval
from ..style import detector_name, fmt
from ..verdict import HOLDS, verdict
from .common import (
    _name,
    _run_names,
    _u_limits,
)
from .extra_pages import _zero_unit
from .study_pages import _case_labels


# --- front matter ------------------------------------------------------------------------------
def _mean_ci(x):

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return np.nan, np.nan, np.nan, 0
    return (float(x.mean()), *mean_interval(x), int(x.size))


def _median_ci(x):

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return np.nan, np.nan, np.nan, 0
    if np.unique(x).size == 1:  # noise-free runs (or cases) that agree: one value, no interval
        return float(x[0]), np.nan, np.nan, 1
    lo, hi = median_interval(x) if x.size >= 2 else (np.nan, np.nan)
    return float(np.median(x)), lo, hi, int(x.size)


def _with_ci(v, lo, hi, n, unit=""):

    if not np.isfinite(v):
        return "not detected" if unit == " s" else "-"
    text = f"{fmt(v)}{unit}"
    return text + (f" [{fmt(lo)}, {fmt(hi)}]" if np.isfinite(lo) else "") + (f", {n} runs" if n > 1 else "")


def _reason(reasons, study, index, enums):
    label = index.partition(":")[2]
    for key in ((study, index), ("*", index), (study, "gamma:*") if label else None, ("*", "gamma:*") if label
                else None):
        if key and key in reasons:
            text, keys = reasons[key]
            refs = ", ".join(enums[k] for k in keys if k in enums)
            return f"{text} ({refs})" if refs else text
    return ""


def _paper_rows(studies, rep, enums):
    """Rows ``[scenario, index, paper, measured, why]`` for every study that states the paper's claims."""
    rows, colors = [], {}
    reasons = rep.reasons() if rep is not None else {}
    for st in studies:
        claims, sc = st["case0"].claims, st["scenario"]
        if not claims or sc.empty or "kind" not in sc:
            continue
        name = _name(st)
        ok = sc[sc.status == "ok"] if "status" in sc else sc
        names = _run_names(st["case0"])
        labels = _case_labels(st)
        Ts = float(st["case0"].sim.Ts)
        scen = rep.label(name) if rep is not None else name
        att = ok[ok.kind == "attacked"]
        v, lo, hi, n = _median_ci(att["detection_time"])
        p = claims.get("detection_time")
        if p is not None:
            agree = np.isfinite(v) and (lo <= p <= hi if np.isfinite(lo) else abs(v - p) <= Ts)
            rows.append([scen, "detection time, median", f"{p:g} s", _with_ci(v, lo, hi, n, " s"),
                         "agrees" if agree else _reason(reasons, name, "detection_time", enums)])
            colors[(len(rows) - 1, 3)] = "#e3f1e5" if agree else "#fbeede"
        nrm = ok[ok.kind == "normal"]
        k = int(nrm["false_alarm"].astype(bool).sum()) if "false_alarm" in nrm else 0
        if k:
            rows.append(["", "false alarms, attack-free runs", "-", f"{k} of {len(nrm)}",
                         _reason(reasons, name, "false_alarms", enums)])
        rec = ok[ok["kind"].astype(str).str.startswith("recovery")]
        groups = []
        for kind, gk in rec.groupby("kind", sort=False):  # a kind the same in every case: one row
            per = [(case, g) for case, g in gk.groupby("case", sort=True)]
            ref = per[0][1]["gamma"].to_numpy(float)
            same = all(len(g) == ref.size and np.allclose(g["gamma"].to_numpy(float), ref, equal_nan=True)
                       for _, g in per)
            groups += [(None, kind, gk[gk["case"] == per[0][0]])] if same else [(c, kind, g) for c, g in per]
        for case, kind, g in groups:
            label = str(kind).removeprefix("recovery_")
            p = claims.get(f"gamma_{label}", claims.get("gamma"))  # per recovery label, else for every recovery
            v, lo, hi, n = _mean_ci(g["gamma"])
            w = g["gamma_attack_window"].mean()
            what = f"gamma, {names.get(kind, kind)}" + (f" ({labels[case]})" if case is not None else "")
            agree = np.isfinite(v) and p is not None and (lo <= p <= hi if np.isfinite(lo) else abs(v - p) <= 0.01)
            meas = _with_ci(v, lo, hi, n) + (f"; window {w:.3g}" if np.isfinite(w) else "")
            rows.append(["", what, "-" if p is None else f"{p:g}", meas,
                         "agrees" if agree else _reason(reasons, name, f"gamma:{label}", enums)])
            colors[(len(rows) - 1, 3)] = "#e3f1e5" if agree else "#fbeede"
    return rows, colors


#: How a verdict that does not pass reads in the "fails by" column.
_BREAKS = {"false alarms, misses": "both", "false alarms": "false alarms only", "misses": "misses only"}


def _verdict_rows(st):
    """Per detector of a swept detector study: in how many conditions it passes, and how it fails or stays
    undecided in the others, per calibration policy (one line per detector; the verdict map has the conditions)."""

    axes = swept_columns(st["summary"])
    sm = distinct_conditions(st["summary"]).copy()
    sm["verdict"] = verdict(sm)
    facet = "calibration.policy" if "calibration.policy" in axes else None
    groups = list(sm.groupby(facet, sort=False)) if facet else [("all", sm)]
    header = ["detector"]
    for k, _ in groups:
        where = f"calibration {str(k).replace('_', ' ')}" if facet else "all conditions"
        header += [f"{where}: passes in", f"{where}: fails by, or undecided"]
    rows = []
    for det in dict.fromkeys(sm["detector"]):
        line = [detector_name(det)]
        for _, g in groups:
            d = g[g.detector == det]
            counts = d["verdict"].value_counts()
            line.append(f"{int(counts.get('passes', 0))} of {len(d)}")
            line.append(", ".join(f"{_BREAKS.get(v, v)} in {c}" for v, c in counts.items() if v not in HOLDS) or "-")
        rows.append(line)
    return header, rows


_SUMMARY_CAPTION = ("Every sentence and number on this page is generated from the study tables when the report is "
                    "built (rzda_compare.conclusions, rzda_compare.verdict). Green: the paper's value lies in the "
                    "measured 95 % interval (or, for one noise-free run, within one sample time of a time and 0.01 of "
                    "a gamma), or the claim is met; orange: it is not, for the reason given. A claim that a signal "
                    "converges to the attack is met when the gap is below 0.1 of the attack's size.")


def _fair_studies(studies):
    """The swept detector studies whose verdict the summary states: those sweeping the calibration policy, or
    else the one with the most cases."""

    swept = [st for st in studies if not st["summary"].empty and "threshold" in st["summary"]
             and swept_columns(st["summary"])]
    fair = [st for st in swept if "calibration.policy" in st["summary"]]
    return fair or ([max(swept, key=lambda st: st["summary"]["case"].nunique())] if swept else [])


def _searched(studies):
    """``(plant words, resource table, zero unit)`` of each study searched by resource class (``rzda
    attack-search`` into its folder)."""
    from ..conclusions.resources import resource_table
    from .extra_pages import _zero_unit

    out = []
    for st in studies:
        t = st.get("attack_search")
        if t is not None and not t.empty:
            out.append((_plant_words(st), resource_table(t, st["spec"]), _zero_unit(st["case0"])))
    return out


def _plant_words(st):
    kind = st["case0"].plant.kind
    return str(kind).replace("_", " ")


def _requirements_sentence(studies):
    seen = []
    for st in studies:
        sm = st["summary"]
        if sm.empty or "far_budget" not in sm:
            continue
        r = sm.dropna(subset=["far_budget"])
        if r.empty:
            continue
        row = r.iloc[0]
        seen.append(f"{_name(st)}: false alarms in at most {100 * float(row['far_budget']):.3g} % of attack-free runs, "
                    f"detection within {float(row['deadline']):g} s of the onset (or before the plant fails)")
    if not seen:
        return ""
    return ("Operating requirements (the spec's [requirements]; the verdict is judged against them): " + "; ".join(
        dict.fromkeys(seen)) + ".")


def _summary_pages(studies, where, rep, enums, title, header, renumber=None):
    """The summary: the verdict in sentences, the paper's claims scored, the paper's indices, where each detector
    holds; blocks flow onto further pages when they do not fit.

    ``where`` gives the page numbers the headings cite.  A heading is one line, so the pages' layout does not
    depend on them: with ``renumber`` (a list), the pages can be made before the numbers are known and the
    citing headings set again with :func:`_renumber` (the pages are then the ones made with the numbers).
    """

    pages = []
    state = {}

    def page():
        fig, axes = new_page(1, 1, title=(title or "rzda-compare report") + (": summary (continued)" if pages else ""),
                             subtitle=header if not pages else "", top=0.88, bottom=0.115)
        pages.append(fig)
        state.update(fig=fig, ax=axes[0, 0], y=1.0)

    def fits(rows, widths, head, fontsize):
        return table_height(state["fig"], state["ax"], rows, widths, fontsize=fontsize, header=head) + 0.05 \
            <= state["y"]

    def block(heading, rows, widths, head, fontsize=6.5, colors=None):
        colors = dict(colors or {})
        start = 0
        while start < len(rows):
            n = len(rows) - start
            while n > 0 and not fits(rows[start:start + n], widths, head, fontsize):
                n -= 1
            if n < min(3, len(rows) - start):  # not even a few rows fit here: continue on a new page
                if state["y"] >= 0.999:
                    n = max(n, 1)
                else:
                    page()
                    continue
            part = rows[start:start + n]
            sub = {(i - start, j): c for (i, j), c in colors.items() if start <= i < start + n}
            suffix = " (continued)" if start else ""
            text = state["ax"].text(0, state["y"], (heading(where) if callable(heading) else heading) + suffix,
                                    transform=state["ax"].transAxes, fontsize=9, weight="bold", va="top")
            if callable(heading) and renumber is not None:
                renumber.append((text, heading, suffix))
            state["y"] = draw_table(state["ax"], part, widths, header=head, top=state["y"] - 0.035,
                                    fontsize=fontsize, colors=sub) - 0.03
            start += n

    page()
    fair = _fair_studies(studies)
    lines = []
    for st in fair:
        per = "per calibration policy" if "calibration.policy" in st["summary"] else "in all"
        lines += verdict_sentences(st["summary"], plant=f"{_plant_words(st)} ({_name(st)}, "
                                   f"{st['summary']['case'].nunique()} cases, the conditions counted {per})",
                                   reference=rep.detector if rep is not None else None)
    req = _requirements_sentence(fair or studies)
    minute = minute_lines([(_plant_words(st), st["summary"], st["spec"]) for st in fair], bold=False,
                          searched=_searched(studies))
    if minute:  # the verdict in a minute: what to deploy, then one table per plant
        block("The verdict in a minute", [[DEFINITION.replace("**", "").replace("*", "")]]
              + [[f"{i + 1}. {x}"] for i, x in enumerate(minute)], [1.0], None, fontsize=7.5)
        for st in fair:
            header, rows, never, cap = plant_table(st["summary"], st["spec"])
            if rows:  # the heading one line; what the cells count under the table
                n = len(header) - 4
                block(f"{_plant_words(st)} ({_name(st)})", rows, [0.17, 0.25] + [0.4 / n] * n + [0.09, 0.09],
                      header)
            notes = [f"{cap[:1].upper()}{cap[1:]}."] + ([f"Passes nowhere: {', '.join(never)}."] if never else [])
            block(f"{_plant_words(st)}: how to read it", [[x] for x in notes], [1.0], None, fontsize=7.5)
    if lines:
        block("The verdict in sentences, written from the tables", [[x] for x in lines + ([req] if req else [])],
              [1.0], None, fontsize=7.5)
    for st in studies:  # the attack matrix: one sentence per attack; the detector-aware attack: who limits it
        sm = st["summary"]
        if "attack" in sm and sm["attack"].nunique() > 1:
            block(lambda at, st=st: f"Who sees each attack ({_plant_words(st)}, {_name(st)}; matrix on page "
                  f"{at.get(f'{_name(st)}/attack_matrix', '?')})", [[x] for x in attack_sentences(sm)], [1.0],
                  None, fontsize=7.5)
        wc = st.get("worst_case")
        if wc is not None and len(wc):
            t = worst_case_table(wc, sm, st["spec"])
            unit = _zero_unit(st["case0"])
            block(lambda at, st=st: f"The detector-aware attack ({_plant_words(st)}, {_name(st)}; page "
                  f"{at.get(f'{_name(st)}/worst_case', '?')})", [[x] for x in worst_case_sentences(t, unit)],
                  [1.0], None, fontsize=7.5)
    claims = []
    for st in studies:
        sc = st["scenario"]
        if not (st["case0"].claims and not sc.empty and "kind" in sc):
            continue
        scen = rep.label(_name(st)) if rep is not None else _name(st)
        ok = sc[sc["case"] == sc["case"].min()] if "case" in sc else sc
        event = _u_limits(st["case0"])[2]
        c0 = st["case0"]
        quiet = not c0.noise.noise_std and not c0.noise.noise_power
        for i, (claim, measured, met) in enumerate(claim_rows(ok, _run_names(c0), c0.claims, event,
                                                              c0.alarm.floor if quiet else None)):
            claims.append([scen if i == 0 else "", claim, measured, met])
    if claims:
        colors = {(i, 3): {"yes": "#e3f1e5", "no": "#fbeede"}.get(r[3], "#ffffff") for i, r in enumerate(claims)}
        block("The paper's claims, each scored with a measured figure", claims, [0.07, 0.38, 0.47, 0.08],
              ["scenario", "claim", "measured", "met"], colors=colors)
    rows, colors = _paper_rows(studies, rep, enums)
    if rows:
        block("The paper's indices beside the measured ones", rows, [0.06, 0.31, 0.05, 0.21, 0.37],
              ["scenario", "index", "paper", "measured [95 % interval]", "why it differs (errata on the next pages)"],
              colors=colors)
    for st in fair:
        best = best_per_set(st["summary"])
        if len(best):
            rows = [[str(r["group"]).replace("_", " "), r["information"], detector_name(r["detector"])
                     + (f" (best of {r['detectors']})" if r["detectors"] > 1 else ""),
                     f"{r['holds']} of {r['cases']}", "-" if not np.isfinite(r["delay_median"]) or not r["holds"]
                     else f"{r['delay_median']:.3g} s"] for _, r in best.iterrows()]
            block(f"The best detector per information set ({_name(st)}; reads; knows)", rows,
                  [0.14, 0.34, 0.28, 0.12, 0.12], ["calibration", "information set", "best detector", "holds in",
                                                   "median delay where it holds"])
    for st in fair:
        head, vrows = _verdict_rows(st)
        k = (len(head) - 1) // 2
        w = [0.2] + [0.1, 0.3] * k if k == 2 else [0.2] + [0.8 / (len(head) - 1)] * (len(head) - 1)
        block(lambda at, st=st: f"Where each detector holds ({_name(st)}, {st['summary']['case'].nunique()} "
              f"cases; map on page {at.get(f'{_name(st)}/verdict', '?')})", vrows, w, head)
    for fig in pages:
        caption(fig, _SUMMARY_CAPTION)
    return pages


def _renumber(renumber, where):
    """Set the headings :func:`_summary_pages` recorded in ``renumber`` with the page numbers ``where``."""
    for text, heading, suffix in renumber:
        text.set_text(heading(where) + suffix)


def _contents_page(pages, where, figures):

    fig, axes = new_page(1, 2, title="Contents, and the paper's figures here", top=0.88, bottom=0.115, wspace=0.06)
    def pages_of(study, key):
        if key is None:
            return "not a plot of data"
        hits = [str(n) for k, n in where.items() if k == f"{study}/{key}" or (study == "*" and k.endswith(f"/{key}"))]
        return ", ".join(hits) or "not in this report"

    fmap = [[f, what, pages_of(study, key)] for f, what, study, key in figures]
    if fmap:
        draw_table(axes[0, 0], fmap, [0.14, 0.66, 0.2], header=["paper", "shows", "page here"], fontsize=7.5)
    else:
        axes[0, 0].set_axis_off()
    sections = {}
    for p in pages:
        what = p.contents.split(": ", 1)[-1] if ": " in p.contents else p.contents
        sections.setdefault(p.section, [])
        if not sections[p.section] or sections[p.section][-1][1] != what:
            sections[p.section].append((where[p.key], what))
    lines = [[sec, "; ".join(f"{what} {n}" for n, what in items)] for sec, items in sections.items()]
    size = 7.5  # as large as fits the page
    while size > 5.0 and table_height(fig, axes[0, 1], lines, [0.3, 0.7], fontsize=size, header=["", ""]) > 1.0:
        size -= 0.5
    draw_table(axes[0, 1], lines, [0.3, 0.7], header=["section", "pages"], fontsize=size)
    return fig


def _errata_pages(rows, enums):

    body = [[enums.get(key, f"E{i + 1}"), printed, wrong, done] for i, (printed, wrong, done, key) in enumerate(rows)]
    widths = [0.05, 0.28, 0.33, 0.34]
    pages = []
    while body:
        fig, axes = new_page(1, 1, title="Errata: what is implemented instead of the printed equations"
                             + (" (continued)" if pages else ""),
                             subtitle="Each row was found by computing; the evidence is computed when the report "
                                      "is built.", top=0.88, bottom=0.08)
        n = len(body)
        while n > 1 and table_height(fig, axes[0, 0], body[:n], widths, fontsize=8, header=[""] * 4) > 1.0:
            n -= 1
        draw_table(axes[0, 0], body[:n], widths, header=["", "printed", "what goes wrong", "implemented"], fontsize=8)
        pages.append(fig)
        body = body[n:]
    return pages
