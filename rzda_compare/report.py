"""Multi-page PDF reports built from stored study folders only (never re-simulating).

``build_report(folders, pdf)`` reads each folder's ``manifest.json``,
``spec.json``, ``summary.csv``, ``results.csv``, ``scenario.csv`` and
``traces/<case>/<kind>.npz`` and writes one PDF.  The PDF carries no
timestamp of its own, so the same inputs give the same bytes; the date it
shows is the study's, from its manifest.

Order: a one-page summary (the paper's indices beside the measured ones with
intervals, why they differ, where each detector holds), the contents with a
map from each of the paper's figures to its page, the errata, one section per
study, and an appendix (provenance, every spec as key/value tables).  Pages
are planned first and made afterwards, so the front matter can cite them.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["ReportError", "build_report", "report_figures", "errata_rows", "load_study_folder", "display_names"]


class ReportError(ValueError):
    """A folder that cannot be reported on; the message says what is missing."""


_TABLES = {
    "summary": {"case", "detector", "status"},
    "results": {"case", "detector", "kind", "status", "max_window", "max_early"},
    "scenario": {"case", "kind", "gamma", "gamma_attack_window", "detection_time"},
}


def _csv(p):
    """A table written by the study runner, or :class:`ReportError` naming the file when it is damaged."""
    data = p.read_bytes()
    rerun = "run the study's `rzda run SPEC --out FOLDER` again to rewrite it"
    if not data:
        raise ReportError(f"{p}: is empty (0 bytes; the runner writes at least a line); {rerun}")
    if not data.endswith(b"\n"):
        raise ReportError(f"{p}: is cut short (its last line is incomplete); {rerun}")
    try:
        return pd.read_csv(p)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise ReportError(f"{p}: cannot be read as a table ({' '.join(str(exc).split())}); {rerun}") from None


def _case_rows(folder, name):
    """Rows the finished cases wrote for table ``name`` (``None`` when the folder has no case tables)."""
    cases = folder / "cases"
    if not cases.is_dir():
        return None
    n = 0
    for d in sorted(cases.iterdir()):
        p = d / f"{name}.csv"
        if (d / "done").exists() and p.exists() and p.stat().st_size > 1:
            n += len(_csv(p))
    return n


def _read_table(folder, name):
    p = folder / f"{name}.csv"
    if not p.exists():
        raise ReportError(f"{p}: is missing (run `rzda run SPEC --out {folder}` first)")
    t = _csv(p)
    expected = _case_rows(folder, name)
    if expected is not None and len(t) != expected:
        raise ReportError(f"{p}: has {len(t)} row(s) but the finished cases wrote {expected}; the file is damaged "
                          f"or was edited; run the study's `rzda run SPEC --out {folder}` again to rewrite it")
    if len(t):
        ok = t[t["status"] == "ok"] if "status" in t else t
        need = _TABLES[name] if len(ok) else {"case", "status"}
        missing = sorted(need - set(t.columns))
        if missing:
            raise ReportError(f"{p}: is missing column(s) {missing}")
    return t


def load_study_folder(folder) -> dict:
    """Everything a report needs from one study folder, checked.

    Raises
    ------
    ReportError
        If the folder, its manifest, a table or a needed column is missing.
    """
    from .engine import Trace

    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder")
    man = folder / "manifest.json"
    if not man.exists():
        raise ReportError(f"{folder}: no study results here (manifest.json is missing)")
    manifest = _json(man)
    spec = _json(folder / "spec.json") if (folder / "spec.json").exists() else {}
    tables = {name: _read_table(folder, name) for name in _TABLES}
    # written since the trade-off pages exist; older folders have none
    tables["tradeoff"] = _csv(folder / "tradeoff.csv") if (folder / "tradeoff.csv").exists() else pd.DataFrame()
    if all(t.empty for t in tables.values()):
        raise ReportError(f"{folder}: the study has no finished case yet (all tables are empty)")
    traces = {}
    for case in manifest.get("cases", []):
        tdir = folder / "traces" / case["case_id"]
        if tdir.is_dir():
            traces[case["case"]] = {p.stem: _trace(Trace, p) for p in sorted(tdir.glob("*.npz"))}
    return {"folder": folder, "manifest": manifest, "spec": spec, "case0": _first_case(folder, spec), "traces": traces,
            **tables}


def _first_case(folder, spec):
    """The raw spec of the study's first case: every swept field at its first value (what case 0 ran)."""
    from .spec import SpecError, _with_plant_defaults, expand_spec

    try:
        return _with_plant_defaults(expand_spec(spec)[0]["data"]) if spec else {}
    except SpecError as exc:
        raise ReportError(f"{folder}/spec.json: {exc}") from None


def _incomplete(st):
    """One line per reason the folder's results are not final (unfinished cases, a run still writing)."""
    from .study.store import FolderLock, StudyError

    folder, cases = st["folder"], st["manifest"].get("cases", [])
    done = sum((folder / "cases" / c["case_id"] / "done").exists() for c in cases)
    out = []
    if done < len(cases):
        out.append(f"{folder}: {done} of {len(cases)} case(s) finished; the report shows those only")
    if (folder / ".lock").exists():
        try:
            with FolderLock(folder):
                pass
        except StudyError:
            out.append(f"{folder}: an rzda run is still writing to it")
    return out


def _json(p):
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ReportError(f"{p}: cannot be read ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise ReportError(f"{p}: is not a JSON object (got {type(data).__name__})")
    if p.name == "manifest.json":
        cases = data.get("cases", [])
        if not isinstance(cases, list) or not all(isinstance(c, dict) and isinstance(c.get("case_id"), str)
                                                  and isinstance(c.get("case"), int) for c in cases):
            raise ReportError(f"{p}: 'cases' is not a list of {{case, case_id}} entries; the manifest is damaged")
    return data


def _trace(Trace, p):
    try:
        return Trace.load(p)
    except Exception as exc:  # noqa: BLE001 - a damaged npz raises zipfile, OSError, ValueError or KeyError
        raise ReportError(f"{p}: cannot be read as a trace ({type(exc).__name__}: {exc})") from None


def _plant_kinds(studies):
    return [(st["spec"].get("plant") or {}).get("kind", "four_tank") if isinstance(st["spec"].get("plant"), dict)
            else "four_tank" for st in studies]


def errata_rows(plant_kinds=("four_tank",)):
    """Notes with evidence from the plants' plugins (``Plant.report_notes``): the errata of the paper.

    Each row is ``(printed, what goes wrong, implemented, key)``; ``key`` is ``None`` where a plugin gives none.
    """
    from .registry import resolve

    rows = []
    for kind in dict.fromkeys(plant_kinds):
        for row in resolve("plant", kind, spec=True).report_notes():
            rows.append(tuple(row) if len(row) == 4 else (*row, None))
    return rows


def _plugin(kinds, name):
    """What the plants' plugins give for hook ``name`` (``report_reasons`` or ``report_figures``), merged."""
    from .registry import resolve

    out = {} if name == "report_reasons" else []
    for kind in dict.fromkeys(kinds):
        got = getattr(resolve("plant", kind, spec=True), name)()
        if isinstance(out, dict):
            out.update(got)
        else:
            out.extend(got)
    return out


@dataclass
class _Page:
    """One planned page: made only when its number is known (the front matter refers to later pages)."""

    key: str
    contents: str
    make: object
    caption: str = ""
    section: str = ""


def _name(st):
    return st["manifest"].get("spec_name") or st["folder"].name


def _attack_window(spec):
    attack = spec.get("attack", {}) if isinstance(spec.get("attack", {}), dict) else {}
    return float(attack["onset"]), float(attack["end"])  # given, or filled from the plant (_first_case)


def _run_names(spec):
    """``{run kind: display name}`` for the spec's mitigators (their labels and kinds)."""
    from .style import run_kind_name

    kinds = {m.get("label") or m.get("kind"): m.get("kind") for m in spec.get("mitigators") or []
             if isinstance(m, dict)}
    out = {k: run_kind_name(k) for k in ("normal", "attacked")}
    out.update({f"recovery_{label}": run_kind_name(f"recovery_{label}", kinds) for label in kinds})
    return out


def _output_unit(spec):
    try:
        from .registry import resolve

        cls = resolve("plant", (spec.get("plant") or {}).get("kind", "four_tank"), spec=True)
        return cls.outputs[0].unit if cls.outputs else ""
    except Exception:  # noqa: BLE001 - a spec from an older version: no unit, still a report
        return ""


def _u_limits(spec):
    try:
        from .registry import resolve
        from .spec import _validate_plant

        pl = _validate_plant(dict(spec.get("plant") or {}))
        true = resolve("plant", pl["kind"], spec=True).from_spec(pl["true"]["preset"], **pl["true"]["params"])
        return np.asarray(true.u_min, float), np.asarray(true.u_max, float), type(true).failure_event
    except Exception:  # noqa: BLE001 - limits are a decoration: a report without them is still a report
        return None, None, None


def _y_limit(spec):
    """The top of the true plant's output range (four-tank: the tank height), or ``None``."""
    try:
        from .registry import resolve
        from .spec import _validate_plant

        pl = _validate_plant(dict(spec.get("plant") or {}))
        true = resolve("plant", pl["kind"], spec=True).from_spec(pl["true"]["preset"], **pl["true"]["params"])
        top = float(np.max(np.asarray(getattr(true, "y_max", np.inf), float)))
        return top if np.isfinite(top) else None
    except Exception:  # noqa: BLE001 - a decoration, as the input limits
        return None


def _event_words(event):
    return (event or "").removesuffix("_time").replace("_", " ")


def _scenario_pages(st, enums=None):
    """The paper's figure types for one scenario study (case 0), a cases page when it sweeps."""
    from . import plots
    from .metrics import AlarmRule, alarm_index, commissioning_baseline
    from .study.scenario import example_run

    name, spec, sc = _name(st), st["case0"], st["scenario"]
    onset, end = _attack_window(spec)
    ok = sc[sc.status == "ok"] if "status" in sc else sc
    names = _run_names(spec)
    lo, hi, failure_event = _u_limits(spec)
    claims = spec.get("claims") or None
    swept = sc["case"].nunique() > 1
    labels = _case_labels(st)
    sub = (f"the first of {sc['case'].nunique()} cases: {labels[0]} (all cases: the last page of this section)"
           if swept else spec.get("description", ""))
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
                   "recovery undid the attack, 1 that it did nothing. The paper's values are in the last line.")]
    u_lim = (lo, hi) if lo is not None else None
    att0 = c0_run[c0_run.kind == "attacked"]
    err = float(att0["max_track_err_attack"].iloc[0]) if "max_track_err_attack" in att0 and len(att0) else np.nan
    fail = float(att0[failure_event].iloc[0]) if failure_event and failure_event in att0 and len(att0) else np.nan
    unit = _output_unit(spec)
    runs = int(c0.groupby("kind").size().max()) if len(c0) else 1
    shown = f"Run {shown_id} of {runs} is shown, {shown_rule}. " if runs > 1 else ""
    until = (f"until the plant fails ({_event_words(failure_event)} at {fail:.1f} s)" if np.isfinite(fail)
             else "until the attack ends")
    noise = spec.get("noise") or {}
    noisy = any(float(noise.get(k) or 0) > 0 for k in ("noise_std", "noise_power") if not isinstance(noise.get(k),
                                                                                                        list))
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
    a = spec.get("alarm") or {}
    n_sigma = a.get("n_sigma", "budget")
    if "alarm_n_sigma" in c0 and c0["alarm_n_sigma"].notna().any():
        n_sigma = float(c0["alarm_n_sigma"].dropna().iloc[0])
    calibrated = a.get("n_sigma", "budget") == "budget"
    rule = AlarmRule(window=tuple(a["window"]), n_sigma=float(n_sigma) if not isinstance(n_sigma, str) else 5.0,
                     floor=float(a["floor"]))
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
                       lambda: plots.fig_upper_tanks(tr, name, onset, end, names=names, clip=clip,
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
               + "The paper's values are the vertical black lines; gamma = 1 (grey) is no better than no recovery. "
                 "A value beyond the axis is printed at its edge.")
        pages.append(_Page(f"{name}/gamma", f"{name}: attack success rate gamma with intervals",
                           lambda: plots.fig_mitigation(ok, name, claims, names=names, case_labels=labels,
                                                        subtitle=spec.get("description", "")), cap))
    if swept:
        pages.append(_Page(f"{name}/cases", f"{name}: all {sc['case'].nunique()} cases",
                           lambda: plots.fig_cases({c: _ordered(t, spec) for c, t in st["traces"].items()}, labels,
                                                   name, onset, end, names=names,
                                                   subtitle=spec.get("description", "")),
                           "Every case of the sweep on one page: the run kinds that differ between cases are drawn "
                           "once per case (line style per case); the others once."))
    return pages


def _ordered(traces, spec):
    """Run kinds in one order on every page: attack-free, attacked, then the mitigators in spec order."""
    order = ["normal", "attacked"] + [f"recovery_{m.get('label') or m.get('kind')}" for m in spec.get("mitigators")
                                      or [] if isinstance(m, dict)]
    return {k: traces[k] for k in sorted(traces, key=lambda k: (order.index(k) if k in order else len(order), k))}


def _case_labels(st):
    """``{case: label}`` naming every swept value (a scenario's case 0 is a case like the others)."""
    from .plots import verdict_conditions
    from .spec import swept_columns
    from .style import field_name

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
    from . import plots
    from .spec import swept_columns
    from .stats import INTERVALS
    from .style import detector_name, field_name
    from .verdict import HOLDS, verdict

    name, spec, sm = _name(st), st["spec"], st["summary"]
    pages = []
    axes = swept_columns(sm)
    unit = _output_unit(spec)
    names = display_names(spec, axes, unit)
    desc = spec.get("description", "")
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
                               "over the whole attack window (left) and its first 60 s (right). The diagonal is a "
                               "coin."))
        return pages
    # past two swept fields a mean over the others says little: the verdict map shows every case instead
    for ax in axes if len(axes) <= 2 else []:
        pages.append(_Page(f"{name}/axis:{ax}", f"{name}: against {names[ax]}",
                           lambda ax=ax: plots.fig_axis(sm, ax, name, name=names[ax], subtitle=desc), ""))
    if len(axes) == 2:
        pages.append(_Page(f"{name}/heatmap", f"{name}: early AUC over both swept fields",
                           lambda: plots.fig_heatmap(sm, axes[0], axes[1], name, names=names, subtitle=desc),
                           "Early AUC (first 60 s of the attack) per detector over both swept fields; 1 separates "
                           "every attacked run from every attack-free one, 0.5 is a coin."))
    facets = [a for a in ("calibration.policy", "plant.mismatch") if a in axes and sm[a].nunique() == 2]
    words = {a: field_name(a, unit, spec, unit=False) for a in axes}  # labels of values: no bracketed unit
    v = sm.assign(verdict=verdict(sm))
    held = v.groupby("detector", sort=False)["verdict"].agg(lambda x: f"{int(x.isin(HOLDS).sum())} of {len(x)}")
    cap = "Holds in: " + "; ".join(f"{detector_name(d)} {k}" for d, k in held.items()) + " conditions."
    rest = [a for a in axes if a not in facets]
    if len(rest) > 1:
        first = plots.verdict_conditions(sm, rest, words, every=True)[sm["case"].min()]
        cap += f" 'as designed' is the first case: {first}; other columns name what differs from it."
    pages.append(_Page(f"{name}/verdict", f"{name}: verdict map (where each detector holds)",
                       lambda: plots.fig_verdict(sm, name, facets=facets, names=words), cap))
    if "delay_median" in sm:
        dl = sm["deadline"].dropna() if "deadline" in sm else pd.Series(dtype=float)
        pages.append(_Page(f"{name}/delays", f"{name}: detection delays against the deadline",
                           lambda: plots.fig_verdict(sm, name, facets=facets, names=words, layer="delay"),
                           "Per case and detector: the median delay of the first attributable alarm (an alarm the "
                           "attack-free twin does not raise) over the detected and late runs, and below it the "
                           "longest, in seconds after the onset"
                           + (f"; the deadline is {float(dl.iloc[0]):g} s (or the plant's failure, if earlier)"
                              if len(dl) else "") + ". Green: every delay within the deadline; orange: some "
                           "later; grey: no run detected. The verdict map has the missed and false-alarm rates."))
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
                           "ROC over the first 60 s of the attack at the conditions where the detectors' early AUCs "
                           "differ most (chosen from the table, not by hand). An AUC below 0.5 means the attack-free "
                           "runs reach higher residual maxima in those 60 s than the attacked ones; the verdict uses "
                           "the alarm times, not this ranking."))
    return pages


_TRADEOFF_CAPTION = ("From the same runs: for each false-alarm target the threshold is set on the calibration runs; "
                     "x is the false-alarm rate it gives on the held-out attack-free runs, y the share of attacked "
                     "runs detected by their deadline (an alarm the attack-free twin does not raise; alarms before "
                     "the onset are not detections) or the median delay. A filled dot is the study's own target.")


def display_names(spec, axes, output_unit=""):
    """``{swept column: display name with unit}``: a disturbance's parameter by its label (``inflow size``)."""
    from .style import field_name

    return {a: field_name(a, output_unit, spec) for a in axes}


def _indices_page(name, sc, claims, names, labels, unit=""):
    from .plots import draw_table, new_page
    from .study import summarize
    from .style import fmt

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


# --- front matter ------------------------------------------------------------------------------
def _mean_ci(x):
    from .stats import mean_interval

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return np.nan, np.nan, np.nan, 0
    return (float(x.mean()), *mean_interval(x), int(x.size))


def _median_ci(x):
    from .stats import median_interval

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return np.nan, np.nan, np.nan, 0
    if np.unique(x).size == 1:  # noise-free runs (or cases) that agree: one value, no interval
        return float(x[0]), np.nan, np.nan, 1
    lo, hi = median_interval(x) if x.size >= 2 else (np.nan, np.nan)
    return float(np.median(x)), lo, hi, int(x.size)


def _with_ci(v, lo, hi, n, unit=""):
    from .style import fmt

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


def _paper_rows(studies, reasons, enums):
    """Rows ``[scenario, index, paper, measured, why]`` for every study that states the paper's claims."""
    rows, colors = [], {}
    for st in studies:
        claims, sc = st["spec"].get("claims") or {}, st["scenario"]
        if not claims or sc.empty or "kind" not in sc:
            continue
        name = _name(st)
        ok = sc[sc.status == "ok"] if "status" in sc else sc
        names = _run_names(st["spec"])
        labels = _case_labels(st)
        Ts = float((st["case0"].get("sim") or {}).get("Ts", 0.25))
        scen = name.removeprefix("paper_").upper() if name.startswith("paper_") else name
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
            mk = next((m.get("kind") for m in st["spec"].get("mitigators") or []
                       if isinstance(m, dict) and (m.get("label") or m.get("kind")) == label), "")
            p = claims.get("gamma_comparison" if mk != "nn_recovery" and "gamma_comparison" in claims else "gamma")
            v, lo, hi, n = _mean_ci(g["gamma"])
            w = g["gamma_attack_window"].mean()
            what = f"gamma, {names.get(kind, kind)}" + (f" ({labels[case]})" if case is not None else "")
            agree = np.isfinite(v) and p is not None and (lo <= p <= hi if np.isfinite(lo) else abs(v - p) <= 0.01)
            meas = _with_ci(v, lo, hi, n) + (f"; window {w:.3g}" if np.isfinite(w) else "")
            rows.append(["", what, "-" if p is None else f"{p:g}", meas,
                         "agrees" if agree else _reason(reasons, name, f"gamma:{label}", enums)])
            colors[(len(rows) - 1, 3)] = "#e3f1e5" if agree else "#fbeede"
    return rows, colors


#: How a verdict that does not hold reads in the "breaks by" column.
_BREAKS = {"false alarms, misses": "both", "false alarms": "false alarms only", "misses": "misses only"}


def _verdict_rows(st):
    """Per detector of a swept detector study: in how many conditions it holds, and how it breaks in the others,
    per calibration policy (one line per detector; the verdict map has the conditions)."""
    from .spec import swept_columns
    from .style import detector_name
    from .verdict import HOLDS, verdict

    sm = st["summary"].copy()
    sm["verdict"] = verdict(sm)
    axes = swept_columns(sm)
    facet = "calibration.policy" if "calibration.policy" in axes else None
    groups = list(sm.groupby(facet, sort=False)) if facet else [("all", sm)]
    header = ["detector"]
    for k, _ in groups:
        where = f"calibration {str(k).replace('_', ' ')}" if facet else "all conditions"
        header += [f"{where}: holds in", f"{where}: breaks by"]
    rows = []
    for det in dict.fromkeys(sm["detector"]):
        line = [detector_name(det)]
        for _, g in groups:
            d = g[g.detector == det]
            counts = d["verdict"].value_counts()
            held = int(counts.get("certified", 0)) + int(counts.get("consistent", 0))
            line.append(f"{held} of {len(d)}" + (f" ({int(counts['certified'])} certified)"
                                                 if counts.get("certified", 0) else ""))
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
    from .spec import swept_columns

    swept = [st for st in studies if not st["summary"].empty and "threshold" in st["summary"]
             and swept_columns(st["summary"])]
    fair = [st for st in swept if "calibration.policy" in st["summary"]]
    return fair or ([max(swept, key=lambda st: st["summary"]["case"].nunique())] if swept else [])


def _plant_words(st):
    kind = ((st["spec"].get("plant") or {}).get("kind")) or "four_tank"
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


def _summary_pages(studies, where, reasons, enums, title, header):
    """The summary: the verdict in sentences, the paper's claims scored, the paper's indices, where each detector
    holds; blocks flow onto further pages when they do not fit."""
    from .conclusions import best_per_set, claim_rows, verdict_sentences
    from .plots import caption, draw_table, new_page, table_height
    from .style import detector_name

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
            state["ax"].text(0, state["y"], heading + (" (continued)" if start else ""),
                             transform=state["ax"].transAxes, fontsize=9, weight="bold", va="top")
            state["y"] = draw_table(state["ax"], part, widths, header=head, top=state["y"] - 0.035,
                                    fontsize=fontsize, colors=sub) - 0.03
            start += n

    page()
    fair = _fair_studies(studies)
    lines = []
    for st in fair:
        per = "per calibration policy" if "calibration.policy" in st["summary"] else "in all"
        lines += verdict_sentences(st["summary"], plant=f"{_plant_words(st)} ({_name(st)}, "
                                   f"{st['summary']['case'].nunique()} cases, the conditions counted {per})")
    req = _requirements_sentence(fair or studies)
    if lines:
        block("The verdict, written from the tables", [[x] for x in lines + ([req] if req else [])], [1.0], None,
              fontsize=7.5)
    claims = []
    for st in studies:
        sc = st["scenario"]
        if not (st["spec"].get("claims") and not sc.empty and "kind" in sc):
            continue
        scen = _name(st).removeprefix("paper_").upper() if _name(st).startswith("paper_") else _name(st)
        ok = sc[sc["case"] == sc["case"].min()] if "case" in sc else sc
        event = _u_limits(st["spec"])[2]
        for i, (claim, measured, met) in enumerate(claim_rows(ok, _run_names(st["spec"]), st["spec"].get("claims"),
                                                              event)):
            claims.append([scen if i == 0 else "", claim, measured, met])
    if claims:
        colors = {(i, 3): {"yes": "#e3f1e5", "no": "#fbeede"}.get(r[3], "#ffffff") for i, r in enumerate(claims)}
        block("The paper's claims, each scored with a measured figure", claims, [0.07, 0.38, 0.47, 0.08],
              ["scenario", "claim", "measured", "met"], colors=colors)
    rows, colors = _paper_rows(studies, reasons, enums)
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
        block(f"Where each detector holds ({_name(st)}, {st['summary']['case'].nunique()} cases; map on page "
              f"{where.get(f'{_name(st)}/verdict', '?')})", vrows, w, head)
    for fig in pages:
        caption(fig, _SUMMARY_CAPTION)
    return pages


def _contents_page(pages, where, figures):
    from .plots import draw_table, new_page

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
    draw_table(axes[0, 1], lines, [0.3, 0.7], header=["section", "pages"], fontsize=7.5)
    return fig


def _errata_pages(rows, enums):
    from .plots import draw_table, new_page, table_height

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


def _provenance(studies, notes):
    first = studies[0]["manifest"]
    rows = [["studies", ", ".join(_name(s) for s in studies)], ["run on", str(first.get("created", "?"))],
            ["git revision", str(first.get("git_revision"))]]
    rows += [[k, str(v)] for k, v in (first.get("versions") or {}).items()]
    rows += [["INCOMPLETE", n] for n in notes]
    return rows


def build_report(folders, pdf=None, title=None) -> Path:
    """Write one PDF for one or more study folders; returns its path.

    ``pdf`` defaults to ``<first folder>/report.pdf``.  Raises
    :class:`ReportError` (nothing written) when a folder has no results or
    a table lacks columns.
    """
    from matplotlib.backends.backend_pdf import PdfPages

    from . import style

    folders = [Path(folders)] if isinstance(folders, (str, Path)) else [Path(f) for f in folders]
    if not folders:
        raise ReportError("no study folder given")
    for f in folders:
        if not f.is_dir():
            raise ReportError(f"{f}: no such folder")
    pdf = Path(pdf) if pdf is not None else folders[0] / "report.pdf"
    if pdf.is_dir():
        raise ReportError(f"--pdf {pdf}: is a folder; give a file name, e.g. {pdf / 'report.pdf'}")
    if not pdf.parent.is_dir():
        raise ReportError(f"--pdf {pdf}: its folder {pdf.parent} does not exist")
    if pdf.suffix.lower() != ".pdf":
        raise ReportError(f"--pdf {pdf}: must end in .pdf (a report never overwrites another kind of file)")
    if pdf.exists() and pdf.read_bytes()[:5] != b"%PDF-":
        raise ReportError(f"--pdf {pdf}: exists and is not a PDF; choose another name")
    studies = [load_study_folder(f) for f in folders]  # all checked before anything is written
    notes = [n for st in studies for n in _incomplete(st)]
    for n in notes:
        print(f"rzda: warning: {n}", file=sys.stderr)
    tmp = pdf.with_name(f".{pdf.name}.tmp")
    with style.context(), PdfPages(tmp, metadata={"Creator": "rzda-compare", "CreationDate": None}) as out:
        for fig, footer in _pages(studies, title, notes):
            fig.text(0.03, 0.012, footer[0], fontsize=7, color="0.4")
            fig.text(0.97, 0.012, footer[1], fontsize=7, color="0.4", ha="right")
            out.savefig(fig)
    tmp.replace(pdf)
    return pdf


def report_figures(folders, title=None, keys=False):
    """The report's pages as figures with their footers, in order (for tests and the README's figures).

    With ``keys``: ``[(page key, figure)]``; a key names a page independently of its number
    (``summary``, ``paper_a/zero``, ``where_linear_fails/verdict``, ...).
    """
    from . import style

    studies = [load_study_folder(f) for f in ([folders] if isinstance(folders, (str, Path)) else folders)]
    with style.context():
        out = []
        for key, fig, footer in _pages(studies, title, [], keys=True):
            fig.text(0.03, 0.012, footer[0], fontsize=7, color="0.4")
            fig.text(0.97, 0.012, footer[1], fontsize=7, color="0.4", ha="right")
            out.append((key, fig) if keys else fig)
        return out


def _spec_pages(name, spec):
    """A spec as key/value tables; a slightly smaller type when that saves a page (no orphan rows)."""
    from .layout import fig_key_value_pages, key_value_rows

    rows = key_value_rows(spec)
    pages = fig_key_value_pages(f"Appendix: spec of {name}", rows)
    for size in (7.5, 7.0):
        if len(pages) == 1:
            break
        smaller = fig_key_value_pages(f"Appendix: spec of {name}", rows, fontsize=size)
        if len(smaller) < len(pages):
            return smaller
    return pages


def _pages(studies, title, notes, keys=False):
    """Plan every page, number them, then make each (front matter first: it cites later page numbers)."""
    from .plots import caption

    kinds = _plant_kinds(studies)
    rows = errata_rows(kinds)
    enums = {key: f"E{i + 1}" for i, (*_, key) in enumerate(rows) if key}
    reasons, figures = _plugin(kinds, "report_reasons"), _plugin(kinds, "report_figures")
    body = []
    for st in studies:
        section = _name(st)
        sc = st["scenario"]
        if not sc.empty and "kind" in sc and 0 in st["traces"] and "attacked" in st["traces"][0]:
            body += [replace(p, section=section) for p in _scenario_pages(st, enums)]
        sm = st["summary"]
        if not sm.empty and "threshold" in sm:
            body += [replace(p, section=section) for p in _detector_pages(st)]
    errata = _errata_pages(rows, enums) if rows else []
    spec_pages = {_name(st): _spec_pages(_name(st), st["spec"]) for st in studies}
    first = studies[0]["manifest"]
    header = (f"studies: {', '.join(_name(s) for s in studies)}; run on {first.get('created', '?')}, "
              f"revision {str(first.get('git_revision'))[:12]}" + ("; INCOMPLETE, see the appendix" if notes else ""))
    n_summary = len(_summary_pages(studies, {}, reasons, enums, title, header))  # its page numbers come later
    front = [_Page("summary" if i == 0 else f"summary/{i}", "summary: the verdict", None, section="summary")
             for i in range(n_summary)]
    front += [_Page("contents", "contents and the paper's figures", None, section="contents")]
    front += [_Page(f"errata/{i}", "errata of the paper", None, section="errata") for i in range(len(errata))]
    back = [_Page("appendix/provenance", "appendix: provenance and versions", None, section="appendix")]
    for name, figs in spec_pages.items():
        back += [_Page(f"appendix/spec/{name}/{i}", f"appendix: spec of {name}", None, section="appendix")
                 for i in range(len(figs))]
    plan = front + body + back
    where = {}
    for i, p in enumerate(plan):
        where.setdefault(p.key, i + 1)
    n = len(plan)
    made = iter(errata)
    summary = iter(_summary_pages(studies, where, reasons, enums, title, header))
    specs = iter(f for figs in spec_pages.values() for f in figs)
    for i, p in enumerate(plan):
        if p.section == "summary":
            fig = next(summary)
        elif p.key == "contents":
            fig = _contents_page(plan, where, figures)
        elif p.key.startswith("errata/"):
            fig = next(made)
        elif p.key == "appendix/provenance":
            from .plots import draw_table, new_page

            fig, axes = new_page(1, 1, title="Appendix: provenance and versions", top=0.88, bottom=0.08)
            draw_table(axes[0, 0], _provenance(studies, notes), [0.25, 0.75], header=["", "value"], fontsize=8)
        elif p.key.startswith("appendix/spec/"):
            fig = next(specs)
        else:
            fig = p.make()
            if p.caption:
                caption(fig, p.caption)
        footer = (f"rzda-compare report  ·  {p.section}", f"page {i + 1} of {n}")
        yield (p.key, fig, footer) if keys else (fig, footer)
