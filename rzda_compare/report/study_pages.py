"""The pages of one study: the scenario's figure types, the detectors compared, the sweep pages."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import plots
from ..conclusions import distinct_conditions
from ..metrics import AlarmRule, alarm_index, commissioning_baseline
from ..plots import draw_table, new_page, verdict_conditions
from ..spec import swept_columns
from ..stats import INTERVALS
from ..study import summarize
from ..study.scenario import example_run
from ..style import detector_name, field_name, fmt
from ..verdict import HOLDS, verdict
from .common import (
    _attack_window,
    _event_words,
    _name,
    _output_unit,
    _Page,
    _run_names,
    _u_limits,
    _y_limit,
)
from .extra_pages import _attack_pages, _information_pages, _lorden_pages


def _scenario_pages(st, enums=None):
    """The paper's figure types for one scenario study (case 0), a cases page when it sweeps."""

    name, spec, sc = _name(st), st["case0"], st["scenario"]
    onset, end = _attack_window(spec)
    ok = sc[sc.status == "ok"] if "status" in sc else sc
    names = _run_names(spec)
    lo, hi, failure_event = _u_limits(spec)
    claims = spec.claims or None
    swept = sc["case"].nunique() > 1
    labels = _case_labels(st)
    sub = (f"the first of {sc['case'].nunique()} cases: {labels[0]} (all cases: the last page of this section)"
           if swept else spec.description)
    tr = _ordered(st["traces"][0], spec)
    c0 = ok[ok["case"] == 0]
    shown_id, shown_rule = example_run(c0) if len(c0) and "outcome" in c0 else (0, "the first run")
    att_tr = tr.get("attacked")
    if att_tr is not None and att_tr.run_ids is not None and len(att_tr.run_ids):
        shown_id = int(att_tr.run_ids[0])  # the run the traces hold
    c0_run = c0[c0["run"] == shown_id] if "run" in c0 else c0
    gamma = c0.groupby("kind")["gamma"].mean() if "gamma" in c0 else pd.Series(dtype=float)
    clip = tuple(k for k, v in gamma.items() if str(k).startswith("recovery") and np.isfinite(v) and v > 1.0)
    pages = [_Page(f"{name}/indices", f"{name}: measured indices per run kind",
                   lambda: _indices_page(name, sc, claims, names, labels, _output_unit(spec)),
                   "Means over the runs of each kind; detection and event times in seconds; gamma 0 means the "
                   "recovery undid the attack, 1 that it did nothing."
                   + (" The paper's values are in the last line." if claims else ""))]
    u_lim = (lo, hi) if lo is not None else None
    att0 = c0_run[c0_run.kind == "attacked"]
    err = float(att0["max_track_err_attack"].iloc[0]) if "max_track_err_attack" in att0 and len(att0) else np.nan
    fail = float(att0[failure_event].iloc[0]) if failure_event and failure_event in att0 and len(att0) else np.nan
    unit = _output_unit(spec)
    runs = int(c0.groupby("kind").size().max()) if len(c0) else 1
    shown = f"Run {shown_id} of {runs} is shown, {shown_rule}. " if runs > 1 else ""
    until = (f"until the plant fails ({_event_words(failure_event)} at {fail:.1f} s)" if np.isfinite(fail)
             else "until the attack ends")
    noisy = any(float(v or 0) > 0 for v in (spec.noise.noise_std, spec.noise.noise_power))
    cap = (shown + ("Lines: the true outputs; light grey: the measured attacked run, with its sensor noise. "
                    if noisy else "")
           + "Dashed black: the reference; dotted grey: the nominal model inside the detector (attacked run). "
           + (f"Without recovery the measured outputs stay within {err:.2g} {unit} of the reference from the onset "
              f"{until}, while the attack works on the zero dynamics (next pages). " if np.isfinite(err) else "")
           + ("Right: the plant inputs with their saturation limits. " if u_lim else "")
           + (f"{', '.join(names.get(k, k) for k in clip)}: gamma > 1 (worse than no recovery); drawn but not "
              "allowed to set the axes, a triangle marks where it leaves them." if clip else ""))
    pages.append(_Page(f"{name}/outputs", f"{name}: outputs and plant inputs",
                       lambda: plots.fig_scenario_outputs(tr, name, onset, end, names=names, clip=clip,
                                                          u_limits=u_lim, subtitle=sub), cap))
    a = spec.alarm
    n_sigma = a.n_sigma
    if "alarm_n_sigma" in c0 and c0["alarm_n_sigma"].notna().any():
        n_sigma = float(c0["alarm_n_sigma"].dropna().iloc[0])
    calibrated = a.n_sigma == "budget"
    rule = AlarmRule(window=tuple(a.window), n_sigma=float(n_sigma) if not isinstance(n_sigma, str) else 5.0,
                     floor=float(a.floor))
    att = tr.get("attacked")
    band = alarm = None
    row_att = att0.iloc[0] if len(att0) else None
    if att is not None and np.isfinite(att.residual).any():
        mean, _, thr = commissioning_baseline(att.t, att.residual[:1], rule)
        band = (rule.window[0], mean[0], thr[0])
        i = int(alarm_index(att.t, att.residual[:1], rule)[0])
        alarm = float(att.t[i]) if i >= 0 else None
    twin = float(row_att["twin_alarm_time"]) if row_att is not None and "twin_alarm_time" in row_att else np.nan
    det = float(row_att["detection_time"]) if row_att is not None else np.nan
    nrm = ok[(ok["case"] == 0) & (ok["kind"] == "normal")] if "kind" in ok else ok.iloc[:0]
    n_fa = int(nrm["false_alarm"].astype(bool).sum()) if "false_alarm" in nrm else 0
    budget = (f"{rule.n_sigma:.3g} std (calibrated to the false-alarm budget), " if calibrated
              else f"{rule.n_sigma:g} std (fixed by the spec), ")
    if alarm is None:
        said = "No alarm is raised. "
    elif alarm < onset - 1e-9:
        said = f"The alarm is raised at {alarm:.2f} s, before the onset at {onset:g} s: a false alarm. "
    elif np.isfinite(det):
        said = (f"Alarm at {alarm:.2f} s, {alarm - onset:.2f} s after the onset"
                + (f"; the attack-free twin (the same noise) alarms at {twin:.2f} s" if np.isfinite(twin) else
                   "; the attack-free twin (the same noise) does not") + ". ")
    else:
        said = (f"The alarm is raised at {alarm:.2f} s, but the attack-free twin run (the same noise) alarms at the "
                f"same sample: not a detection. ")
    gap = float(row_att["residual_attack_gap"]) if row_att is not None and "residual_attack_gap" in row_att else np.nan
    bias_words = (f" Bottom: r - alpha; RMS(r - bias - alpha) over the attack's last tenth before any failure is "
                  f"{gap:.2g} of RMS(alpha) (Theorem 1: 0)." if np.isfinite(gap) else "")
    if np.isfinite(fail) and alarm is not None and alarm > fail + 1e-9:
        said += f"The plant had already failed, at {fail:.1f} s. "
    cap = (shown + f"Blue: the alarm band, baseline +- max({budget}{rule.floor:g}) from "
           f"[{rule.window[0]:g}, {rule.window[1]:g}) s of the run. " + said
           + (f"It fires in {n_fa} of the {len(nrm)} attack-free runs. " if len(nrm) > 1 else
              f"The attack-free run {'raises an alarm' if n_fa else 'raises no alarm'}. ")
           + "Under the model mismatch the attack-free residual settles at a bias, not at zero"
           + (f" ({(enums or {})['theorem1']})" if "theorem1" in (enums or {}) else "")
           + "." + bias_words)
    if att is not None:
        pages.append(_Page(f"{name}/residuals", f"{name}: residuals, threshold band and alarm",
                           lambda: plots.fig_residuals(tr, name, onset, end, band=band, alarm=alarm,
                                                      twin_alarm=twin, subtitle=sub),
                           cap))
    times = {}
    if failure_event and failure_event in c0_run:
        times = {k: float(g[failure_event].iloc[0]) for k, g in c0_run.groupby("kind") if k in tr}
    failed = {k: v for k, v in times.items() if np.isfinite(v)}
    which = {}
    prefix = (failure_event or "").removesuffix("_time")
    for col in [c for c in c0.columns if prefix and c.startswith(prefix + "_") and c != failure_event]:
        for k, g in c0_run.groupby("kind"):  # a companion of the event (four-tank: emptied_tank = 3)
            which[k] = f" ({col.removeprefix(prefix + '_')} {g[col].iloc[0]:g})"
    cap = (shown + "Top: the zero coordinates; bottom: the signals no sensor measures. "
           + ("; ".join(f"{names.get(k, k)}: {_event_words(failure_event)}{which.get(k, '')} at {v:.1f} s (cross)"
                        for k, v in failed.items()) + ". " if failed else
              (f"No run {_event_words(failure_event)}. " if failure_event else ""))
           + "A recovery that holds keeps its lines on the attack-free ones.")
    pages.append(_Page(f"{name}/zero", f"{name}: zero dynamics and unmeasured states",
                       lambda: plots.fig_zero_and_unmeasured(tr, name, onset, end, names=names, clip=clip,
                                                     upper=_y_limit(spec), upper_label="top of the plant's range",
                                                     failure=(_event_words(failure_event), times)
                                                     if failure_event else None, subtitle=sub), cap))
    if any(k.startswith("recovery") for k in tr):
        pages.append(_Page(f"{name}/recovery", f"{name}: recovery signal against the attack",
                           lambda: plots.fig_recovery_signal(tr, name, onset, end, names=names, subtitle=sub),
                           "Each mitigator's output (the correction it subtracts from the plant input) against the "
                           "attack alpha, each on its own scale. A working recovery follows alpha from its alarm on "
                           "and returns to zero when the attack stops."))
    rec = ok[ok["kind"].astype(str).str.startswith("recovery")]
    if len(rec):
        runs = int(rec.groupby(["case", "kind"]).size().max())
        cap = ("Filled: gamma over the whole run; hollow: over the attack window only; "
               + (f"bars: 95 % bootstrap intervals over {runs} runs. " if runs > 1 else
                  "one noise-free run per point, so no interval. ")
               + ("The paper's values are the vertical black lines; " if any(str(k).startswith("gamma")
                                                                              for k in (claims or {})) else "")
               + "gamma = 1 (grey) is no better than no recovery. A value beyond the axis is printed at its edge.")
        pages.append(_Page(f"{name}/gamma", f"{name}: attack success rate gamma with intervals",
                           lambda: plots.fig_mitigation(ok, name, claims, names=names, case_labels=labels,
                                                        subtitle=spec.description), cap))
    if swept:
        pages.append(_Page(f"{name}/cases", f"{name}: all {sc['case'].nunique()} cases",
                           lambda: plots.fig_cases({c: _ordered(t, spec) for c, t in st["traces"].items()}, labels,
                                                   name, onset, end, names=names,
                                                   subtitle=spec.description, upper=_y_limit(spec),
                                                   upper_label="top of the plant's range"),
                           "Every case of the sweep on one page: the run kinds that differ between cases are drawn "
                           "once per case (line style per case); the others once."))
    return pages


def _ordered(traces, spec):
    """Run kinds in one order on every page: attack-free, attacked, then the mitigators in spec order."""
    order = ["normal", "attacked"] + [f"recovery_{m.label}" for m in spec.mitigators]
    return {k: traces[k] for k in sorted(traces, key=lambda k: (order.index(k) if k in order else len(order), k))}


def _case_labels(st):
    """``{case: label}`` naming every swept value (a scenario's case 0 is a case like the others)."""

    for t in (st["summary"], st["scenario"]):
        if len(t) and "case" in t:
            axes = swept_columns(t)
            if axes:
                names = {a: field_name(a, "", st["spec"], unit=False) for a in axes}
                return verdict_conditions(t, axes, names, every=True)
    return {0: "as designed"}


def _separating_cases(summary, n=3):
    """The cases where the detectors' early AUCs differ most (ROC there says something), at most ``n``."""
    ok = summary[summary["status"] == "ok"]
    if "auc_early" not in ok or ok["case"].nunique() < 2:
        return []
    spread = ok.groupby("case")["auc_early"].agg(lambda a: np.nanmax(a) - np.nanmin(a) if a.notna().any() else 0)
    spread = spread[spread > 0].sort_values(ascending=False, kind="stable")
    return sorted(spread.index[:n].tolist())


def _detector_pages(st):

    name, spec, sm = _name(st), st["case0"], st["summary"]
    pages = []
    axes = swept_columns(sm)
    unit = _output_unit(spec)
    names = display_names(st["spec"], axes, unit)  # the swept fields, as the raw spec names them
    desc = spec.description
    early = f"{spec.evaluation.early:g} s"  # the early window: the first evaluation.early seconds of the attack
    if not axes:
        pages.append(_Page(f"{name}/table", f"{name}: detectors compared (table)",
                           lambda: plots.fig_detection_table(sm, name), ""))
        pages.append(_Page(f"{name}/metrics", f"{name}: detector scores with intervals",
                           lambda: plots.fig_detector_metrics(sm, name, subtitle=desc),
                           f"Dots: the estimate; bars: {INTERVALS}. A detector that misses every attack has no "
                           "delay ('not detected'); the dashed line in the false-alarm panel is the target; a hollow "
                           "dot adds the runs detected after the deadline (the verdict counts them with the "
                           "missed)."))
        if len(st.get("tradeoff", ())):
            pages.append(_Page(f"{name}/tradeoff", f"{name}: detection against false alarms",
                               lambda: plots.fig_tradeoff(st["tradeoff"], name, subtitle=desc), _TRADEOFF_CAPTION))
        else:
            pages.append(_Page(f"{name}/roc", f"{name}: ROC curves",
                               lambda: plots.fig_roc(st["results"], name, subtitle=desc),
                               "ROC from the per-run maxima of the residual: attack-free runs against attacked runs, "
                               f"over the whole attack window (left) and its first {early} (right). The diagonal is "
                               "a coin."))
        return pages + _attack_pages(st) + _metric_pages(st)
    # past two swept fields a mean over the others says little: the verdict map shows every case instead
    for ax in axes if len(axes) <= 2 else []:
        pages.append(_Page(f"{name}/axis:{ax}", f"{name}: against {names[ax]}",
                           lambda ax=ax: plots.fig_axis(sm, ax, name, name=names[ax], subtitle=desc), ""))
    if len(axes) == 2:
        pages.append(_Page(f"{name}/heatmap", f"{name}: early AUC over both swept fields",
                           lambda: plots.fig_heatmap(sm, axes[0], axes[1], name, names=names, subtitle=desc),
                           f"Early AUC (first {early} of the attack) per detector over both swept fields; 1 "
                           "separates every attacked run from every attack-free one, 0.5 is a coin."))
    # panels: the calibration policy and the mismatch (two or three values each), at most four panels (else the
    # one with more values alone); the last runs across the page
    facets = sorted((a for a in ("calibration.policy", "plant.mismatch") if a in axes and 2 <= sm[a].nunique() <= 4),
                    key=lambda a: (sm[a].nunique(), a == "plant.mismatch"))
    while len(facets) > 1 and np.prod([sm[a].nunique() for a in facets]) > 4:
        facets = facets[1:]
    # a map of more conditions than a page shows readably: one page per calibration policy, the mismatch as its
    # panels (the first page keeps the key the summary cites)
    split = ("calibration.policy" in axes and sm["case"].nunique() > MAP_CASES
             and 2 <= sm["calibration.policy"].nunique() <= 4)
    inner = [a for a in ("plant.mismatch",) if a in axes and 2 <= sm[a].nunique() <= 3] if split else facets
    words = {a: field_name(a, unit, st["spec"], unit=False) for a in axes}  # labels of values: no bracketed unit
    d = distinct_conditions(sm)
    v = d.assign(verdict=verdict(d))
    held = v.groupby("detector", sort=False)["verdict"].agg(lambda x: f"{int(x.isin(HOLDS).sum())} of {len(x)}")
    cap = "Holds in: " + "; ".join(f"{detector_name(d)} {k}" for d, k in held.items()) + " conditions."
    rest = [a for a in axes if a not in facets]
    if len(rest) > 1:
        first = plots.verdict_conditions(sm, rest, words, every=True)[sm["case"].min()]
        cap += f" 'as designed' is the first case: {first}; other columns name what differs from it."
    parts = list(sm.groupby("calibration.policy", sort=False)) if split else [(None, sm)]

    def maps(key, what, layer, text):
        for i, (policy, g) in enumerate(parts):
            how = "" if policy is None else f", calibration {str(policy).replace('_', ' ')}"
            pages.append(_Page(f"{name}/{key}" if i == 0 else f"{name}/{key}:{policy}", f"{name}: {what}{how}",
                               lambda g=g, how=how: plots.fig_verdict(g, f"{name}{how}", facets=inner, names=words,
                                                                      layer=layer), text))

    maps("verdict", "verdict map (where each detector holds)", "verdict", cap)
    if "delay_median" in sm:
        dl = sm["deadline"].dropna() if "deadline" in sm else pd.Series(dtype=float)
        maps("delays", "detection delays against the deadline", "delay",
                           "Per case and detector: the median delay of the first attributable alarm (an alarm the "
                           "attack-free twin does not raise) over the detected and late runs, and below it the "
                           "longest, in seconds after the onset"
                           + (f"; the deadline is {float(dl.iloc[0]):g} s (or the plant's failure, if earlier)"
                              if len(dl) else "") + ". Green: every delay within the deadline; orange: some "
                           "later; grey: no run detected. The verdict map has the missed and false-alarm rates.")
    pages += _information_pages(st)
    pages += _attack_pages(st)
    pages += _metric_pages(st)
    pages += _lorden_pages(st)
    sep = _separating_cases(sm)
    if sep and len(st.get("tradeoff", ())):
        labels = plots.verdict_conditions(sm, axes, words)
        pages.append(_Page(f"{name}/tradeoff", f"{name}: detection against false alarms where the detectors differ",
                           lambda: plots.fig_tradeoff(st["tradeoff"], name, cases=sep, labels=labels, subtitle=desc),
                           _TRADEOFF_CAPTION + " The conditions are those where the detectors' early AUCs differ most "
                           "(chosen from the table, not by hand)."))
    elif sep and len(st["results"]):
        labels = plots.verdict_conditions(sm, axes, words)
        pages.append(_Page(f"{name}/roc", f"{name}: ROC where the detectors differ most",
                           lambda: plots.fig_roc(st["results"], name, cases=sep, labels=labels, subtitle=desc),
                           f"ROC over the first {early} of the attack at the conditions where the detectors' early "
                           "AUCs differ most (chosen from the table, not by hand). An AUC below 0.5 means the "
                           f"attack-free runs reach higher residual maxima in those {early} than the attacked ones; "
                           "the verdict uses the alarm times, not this ranking."))
    return pages


#: The most conditions one verdict map shows on a page; a study with more gets one map per calibration policy.
MAP_CASES = 24


def _metric_pages(st):
    """The study's own metrics (``[[metrics]]``) when it declares any: the scores of the runs, one row per case;
    the scores of a detector, one row per case and detector."""
    sm, name, case0 = st["summary"], _name(st), st["case0"]
    metrics = [(m.label, m.kind, _first(sm, f"metric_{m.label}_meaning", m.kind)) for m in
               getattr(case0, "metrics", []) if f"metric_{m.label}" in sm]
    pages = []
    for scope, what in (("runs", "the study's metrics"), ("detector", "the detectors' metrics")):
        these = [m for m in metrics if _first(sm, f"metric_{m[0]}_scope", "runs") == scope]
        if these:
            pages.append(_Page(f"{name}/study_metrics" + ("" if scope == "runs" else "_detectors"), f"{name}: {what}",
                               lambda these=these, scope=scope: plots.fig_metric_table(
                                   sm, these, _case_labels(st), name, subtitle=case0.description,
                                   per_detector=scope == "detector"), ""))
    return pages


def _first(table, column, default):
    """The first non-empty value of ``column`` in ``table``, or ``default``."""
    if column not in table:
        return default
    v = table[column].dropna()
    return str(v.iloc[0]) if len(v) else default


_TRADEOFF_CAPTION = ("From the same runs: for each false-alarm target the threshold is set on the calibration runs; "
                     "x is the false-alarm rate it gives on the held-out attack-free runs, y the share of attacked "
                     "runs detected by their deadline (an alarm the attack-free twin does not raise; alarms before "
                     "the onset are not detections) or the median delay. A filled dot is the study's own target.")


def display_names(spec, axes, output_unit=""):
    """``{swept column: display name with unit}``: a disturbance's parameter by its label (``inflow size``)."""

    return {a: field_name(a, output_unit, spec) for a in axes}


def _indices_page(name, sc, claims, names, labels, unit=""):

    ok = sc[sc.status == "ok"] if "status" in sc else sc
    fig, axes = new_page(1, 1, title=f"{name}: measured indices", subtitle="per run kind, means over runs")
    ax = axes[0, 0]
    events = [c for c in ok.columns if c.endswith("_time")
              and c not in ("detection_time", "recovery_time", "twin_alarm_time")]
    one = ok["case"].nunique() == 1
    header = (["case", "run kind", "runs", "detection [s after onset]", "gamma", "gamma, attack window",
               f"max |y - r|, onset to failure [{unit or '-'}]"]
              + [f"{_event_words(e)} at [s]" for e in events] + ["false alarms"])
    rows = []
    for case, g in ok.groupby("case", sort=True):
        s = summarize(g)
        for kind, row in s.iterrows():
            rows.append([labels.get(case, str(case)), names.get(kind, kind), str(int(row.runs)),
                         fmt(row.detection_time, 4), fmt(row.gamma), fmt(row.gamma_attack_window),
                         fmt(row.max_track_err_attack)] + [fmt(row[e], 4) for e in events]
                        + [f"{int(row.false_alarms)} of {int(row.runs)}"])
    widths = np.array([0.16, 0.2, 0.05, 0.09, 0.07, 0.09, 0.1] + [0.09] * len(events) + [0.08])
    if one:  # one case: no case column
        header, rows, widths = header[1:], [r[1:] for r in rows], widths[1:]
    y = draw_table(ax, rows, list(widths / widths.sum()), header=header, fontsize=8)
    if claims:
        text = "paper: " + ", ".join(f"{k.replace('_', ' ')} {v:g}" for k, v in claims.items())
        ax.text(0, y - 0.03, text, transform=ax.transAxes, va="top", fontsize=9)
    return fig
