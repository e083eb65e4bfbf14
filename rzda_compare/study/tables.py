"""From a case's task results to its tables: thresholds calibrated on the calibration runs, every attacked run's
outcome, the summary's scores with their intervals, the trade-off table and the study's own metrics."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from ..detector import Information
from ..metrics import Evaluation, calibrate_threshold
from ..metrics.detection import (
    DetectionMetric,
    DetectionRecord,
    detection_scores,
    interval_columns,
    rate_columns,
)
from ..spec import build
from ..spec.components import fault_start
from ..stats import calibration_note, median_interval, rank_auc
from ..verdict import Requirements, classify_runs, first_attributable, run_deadlines
from .cases import Case

__all__ = ["finalize_case", "summarize_detection", "metric_column", "TRADEOFF_TARGETS"]


def _case_columns(case):
    cols = {"case": case.index, "case_id": case.case_id}
    cols.update({k: v for k, v in case.params})
    return cols


def finalize_case(case: Case, results: list[dict]) -> dict:
    """The case's tables from its task results: ``{"results", "summary", "scenario"}`` DataFrames.

    Thresholds are calibrated here, on the calibration runs of all blocks.
    A failed task gives the case rows with ``status="failed"``.
    """
    spec = case.spec
    head = _case_columns(case)
    failed = [r for r in results if r["status"] != "ok"]
    labels = [d.label for d in spec.detectors]
    entries = {d.label: d for d in spec.detectors}
    event = results[0].get("event") if results else None
    if failed:
        msg = failed[0]["error"]
        rows = [{**head, "detector": lab, "status": "failed", "error": msg} for lab in labels] or [
            {**head, "detector": "", "status": "failed", "error": msg}]
        return {"results": pd.DataFrame(rows), "summary": pd.DataFrame(rows),
                "scenario": pd.DataFrame([{**head, "status": "failed", "error": msg}]), "tradeoff": pd.DataFrame()}
    ev_res = sorted((r for r in results if r["key"].split("/")[1].startswith("evaluation")), key=lambda r: r["key"])
    cal_res = sorted((r for r in results if r["key"].split("/")[1].startswith("calibration")), key=lambda r: r["key"])
    scenario = pd.DataFrame([{**head, "status": "ok", "error": "", **row} for r in ev_res
                             for row in r.get("scenario", [])])
    target = float(spec.calibration.target_far)
    req = Requirements.from_spec(spec)
    onset = float(spec.attack.onset)
    fault = fault_start(spec)
    t1 = float(spec.evaluation.commissioning[1])
    rows, summary, tradeoff = [], [], []
    per_run, metric_cols = _metric_values(case, ev_res)
    for position, lab in enumerate(labels):
        entry = entries[lab]
        base = {**head, "detector": lab, "registry_name": entry.kind,
                "params": json.dumps(entry.params, sort_keys=True),
                "calibration_policy": spec.calibration.policy}
        skips = [r["detectors"][lab]["skipped"] for r in ev_res + cal_res if "skipped" in r["detectors"][lab]]
        if skips:
            rows.append({**base, "status": "skipped", "error": skips[0]})
            summary.append({**base, "status": "skipped", "error": skips[0]})
            continue
        errs = [r["detectors"][lab]["error"] for r in ev_res + cal_res if "error" in r["detectors"][lab]]
        if errs:
            rows.append({**base, "status": "failed", "error": errs[0]})
            summary.append({**base, "status": "failed", "error": errs[0]})
            continue
        got = ev_res[0]["detectors"][lab]
        info = Information(reads=tuple(got["reads"]), knows=tuple(got["knows"]))
        base.update(information=info.short(), reads=", ".join(info.reads), knows=", ".join(info.knows),
                    oracle=bool(info.oracle), placement=info.placement,
                    uses_design_point=bool(got.get("uses_design_point", True)))

        def cat(res, kind, name, lab=lab):
            return np.concatenate([r["detectors"][lab][kind][name] for r in res])

        cal_max = cat(cal_res, "calibration", "max_monitored")
        h = max(calibrate_threshold(cal_max, target), Evaluation.threshold_floor)
        # the attack-free twins' false alarms: over the whole run, or until a fault begins (after it, an alarm
        # detects the fault)
        healthy = cat(ev_res, "normal", "max_healthy" if fault is not None else "max_monitored")
        fault_alarm = cat(ev_res, "normal", "max_fault") > h if fault is not None else None
        t_w = ev_res[0]["t_window"]
        run_ids = np.concatenate([r["run_ids"] for r in ev_res])
        failure = np.concatenate([r["failure"] for r in ev_res])
        exc = np.concatenate([r["excursion"] for r in ev_res])
        stat_w = np.concatenate([r["detectors"][lab]["attacked"]["stat_window"] for r in ev_res])
        twin_w = np.concatenate([r["detectors"][lab]["normal"]["stat_window"] for r in ev_res])
        first = first_attributable(stat_w, twin_w, h)
        pre = cat(ev_res, "attacked", "max_pre") > h
        t_alarm = np.where(first >= 0, t_w[np.clip(first, 0, None)], np.nan)
        deadlines = run_deadlines(onset, req, failure if event else None, n_runs=first.size)
        outcome, delay = classify_runs(t_alarm, pre, deadlines, onset)
        # the zero dynamics' excursion at the first attributable alarm, and the largest over the attack
        exc_alarm = np.where(first >= 0, exc[np.arange(first.size), np.clip(first, 0, None)], np.nan)
        exc_max = exc.max(axis=1)
        # the first alarm at or after the onset whatever its cause (a twin's alarm too): what the old scoring counted
        any_first = np.argmax(stat_w > h, axis=1)
        coincident = (stat_w > h).any(axis=1) & ~pre & ((first < 0) | (any_first < first))
        cal_ids = np.concatenate([r["run_ids"] for r in cal_res])
        for i, rid in enumerate(cal_ids):
            rows.append({**base, "status": "ok", "error": "", "kind": "calibration", "run": int(rid),
                         "max_monitored": cal_max[i], "threshold": h, "alarm": bool(cal_max[i] > h)})
        windows = _windows_until_failure(ev_res, lab, stat_w, twin_w, t_w, failure, spec) if event else {}
        for kind in ("normal", "attacked"):
            mm, mw, me, mp = (cat(ev_res, kind, n) for n in ("max_monitored", "max_window", "max_early", "max_pre"))
            mw, me = windows.get(kind, (mw, me))
            for i, rid in enumerate(run_ids):
                row = {**base, "status": "ok", "error": "", "kind": kind, "run": int(rid), "max_monitored": mm[i],
                       "max_pre": mp[i], "max_window": mw[i], "max_early": me[i], "threshold": h}
                if kind == "normal":
                    row["alarm"] = bool(healthy[i] > h)
                    if fault is not None:
                        row.update(max_healthy=healthy[i], fault_alarm=bool(fault_alarm[i]))
                else:
                    row.update(alarm=bool(first[i] >= 0 and not pre[i]), alarm_before_onset=bool(pre[i]),
                               outcome=str(outcome[i]), detection_delay=float(delay[i]), deadline=float(deadlines[i]),
                               twin_alarm_first=bool(coincident[i]), excursion_at_alarm=float(exc_alarm[i]),
                               excursion_max=float(exc_max[i]))
                    if event:
                        row[event] = float(failure[i])
                    row.update({label: float(v[i]) for label, v in per_run.items()})
                rows.append(row)
        monitored = (fault if fault is not None else float(spec.sim.horizon)) - t1
        tradeoff += [{**head, "detector": lab, "monitored": monitored, **r} for r in _tradeoff(
            cal_max, healthy, stat_w, twin_w, cat(ev_res, "attacked", "max_pre"), t_w,
            deadlines, onset, target, float(spec.attack.end) - onset)]
        describe = ev_res[0]["detectors"][lab]["describe"]
        record = DetectionRecord(
            threshold=h, calibration=cal_max, normal=healthy, outcome=outcome,
            delay=delay, t_alarm=t_alarm, coincident=coincident, failure=failure, event=event,
            window=windows.get("window", (cat(ev_res, "normal", "max_window"), cat(ev_res, "attacked", "max_window"))),
            early=windows.get("early", (cat(ev_res, "normal", "max_early"), cat(ev_res, "attacked", "max_early"))),
            excursion=(exc_alarm, exc_max), seeds=_bootstrap_seeds(int(spec.sim.seed), case.index, position),
            level=case.decision_level,
            monitored=monitored, fault=fault_alarm)
        stages = {"decision_level": case.decision_level, "max_runs": case.n_eval_max} if case.sequential else {}
        if _runs_alike(record):  # noise-free: every run the same, so the observed rates are the true ones
            stages["runs_alike"] = True
        summary.append({**base, "status": "ok", "error": "", **_detection_scores(record, req, target), **stages,
                        **describe, **metric_cols, **_detector_metrics(case, record)})
    return {"results": pd.DataFrame(rows), "summary": pd.DataFrame(summary), "scenario": scenario,
            "tradeoff": pd.DataFrame(tradeoff)}


def _windows_until_failure(ev_res, lab, stat_w, twin_w, t_w, failure, spec):
    """The attack windows' maxima (whole and early) of a plant with a failure event, each run's ending where the
    attacked run fails, for it and its attack-free twin alike: after the failure a statistic sees the failed plant,
    not the attack, and an AUC over it credits a blind detector with the failure (``{kind: (max_window,
    max_early)}`` and ``{"window"/"early": (attack-free, attacked)}``)."""
    onset, end = float(spec.attack.onset), float(spec.attack.end)
    early_end = min(onset + float(spec.evaluation.early), end)
    stop = np.where(np.isfinite(failure), failure, np.inf)[:, None]

    def upto(stat, until):
        keep = t_w[None, :] < np.minimum(stop, until) - 1e-9
        keep[:, 0] = True  # the onset's sample at least
        return np.where(keep, stat, -np.inf).max(axis=1)

    out = {"normal": (upto(twin_w, end), upto(twin_w, early_end)),
           "attacked": (upto(stat_w, end), upto(stat_w, early_end))}
    out["window"] = (out["normal"][0], out["attacked"][0])
    out["early"] = (out["normal"][1], out["attacked"][1])
    return out


def _runs_alike(record):
    """Every attack-free run (calibration and twins) gives the same statistic and every attacked run the same
    outcome and delay: the runs are copies of one (a noise-free case), so a rate is 0 or 1 exactly."""
    free = np.concatenate([record.calibration, record.normal])
    delay = record.delay[np.isfinite(record.delay)]
    return bool(free.size and np.ptp(free) == 0 and np.unique(record.outcome).size == 1
                and (delay.size in (0, record.delay.size)) and (delay.size == 0 or np.ptp(delay) == 0))


#: First entropy word after ``sim.seed`` of the metrics' bootstrap seeds (ASCII "metr").
_METRIC_TAG = 0x6D657472


def metric_column(label):
    """The column of the metric labelled ``label`` in ``results.csv`` and ``summary.csv``: ``metric_<label>``
    (a prefix of its own, so that no label can take a score's column)."""
    return f"metric_{label}"


def _metric_values(case, ev_res):
    """``[[metrics]]`` of a case from its evaluation blocks: ``({column: (n_runs,) values in run order},
    {summary column: value})``, the summary holding each metric's median over the attacked runs with its
    bootstrap interval (``metric_<label>``, ``..._lo``, ``..._hi``; seeded by ``sim.seed``, the case and the
    metric's position, so every detector's row of the case shows the same numbers), its unit and meaning
    (``..._unit``, ``..._meaning``: the report reads them without importing the metric; ``..._scope`` is
    ``"runs"``, where a detector's own metric says ``"detector"``), or, for a metric that failed, ``..._error``."""
    per_run, cols = {}, {}
    for j, entry in enumerate(case.spec.metrics):
        col = metric_column(entry.label)
        metric = build("metric", entry)
        if isinstance(metric, DetectionMetric):  # a detector's score: in that detector's row
            continue
        cols[f"{col}_unit"], cols[f"{col}_meaning"] = str(metric.unit), metric.describe()
        cols[f"{col}_scope"] = "runs"
        got = [r.get("metrics", {}).get(entry.label) for r in ev_res]
        bad = next((g for g in got if isinstance(g, str)), None)
        if bad is not None or any(g is None for g in got):
            cols[col], cols[f"{col}_error"] = np.nan, bad or "not computed"
            continue
        v = np.concatenate(got)
        per_run[col] = v
        seed = np.random.SeedSequence([int(case.spec.sim.seed), _METRIC_TAG], spawn_key=(case.index, j))
        finite = v[np.isfinite(v)]
        interval_columns(cols, col, float(np.median(finite)) if finite.size else np.nan, median_interval(v, seed=seed))
    return per_run, cols


#: The false-alarm targets of the trade-off table (those the calibration runs can resolve are kept).
TRADEOFF_TARGETS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)


def _tradeoff(cal_max, normal_max, stat_w, twin_w, max_pre, t_w, deadlines, onset, target, window=np.nan):
    """Detection against false alarms from the same runs: one row per calibration target.

    For each target the threshold is calibrated on the calibration runs as the summary's is; the
    held-out false-alarm rate, the share of attacked runs detected by their deadline (attributable
    alarms, :mod:`rzda_compare.verdict`) and the median delay of the attributable alarms follow, and the
    mean delay over the runs that had not alarmed before the onset with a miss counted as the attack's
    ``window`` [s] (``delay_mean_censored``, a lower bound where ``censored_rate`` > 0): the conditional
    mean delay of Lorden's worst case (:func:`rzda_compare.conclusions.lorden_table`).
    """
    out = []
    for tgt in sorted({*TRADEOFF_TARGETS, float(target)}):
        if cal_max.size * tgt < 1 - 1e-12:
            continue
        h = max(calibrate_threshold(cal_max, tgt), Evaluation.threshold_floor)
        first = first_attributable(stat_w, twin_w, h)
        t_alarm = np.where(first >= 0, t_w[np.clip(first, 0, None)], np.nan)
        outcome, delay = classify_runs(t_alarm, max_pre > h, deadlines, onset)
        seen = np.isfinite(delay)
        judged = outcome != "pre_onset"
        capped = np.where(seen, np.minimum(delay, window), window)[judged]
        out.append({"target_far": tgt, "threshold": h, "far": float(np.mean(normal_max > h)),
                    "n_free": int(normal_max.size),
                    "detected_rate": float(np.mean(outcome == "detected")),
                    "pre_onset_rate": float(np.mean(outcome == "pre_onset")),
                    "delay_median": float(np.median(delay[seen])) if seen.any() else np.nan,
                    "delay_mean_censored": float(np.mean(capped)) if capped.size else np.nan,
                    "censored_rate": float(np.mean(~seen[judged])) if capped.size else np.nan,
                    "calibrated": bool(abs(tgt - float(target)) < 1e-12)})
    return out


#: First entropy word after ``sim.seed`` of the bootstrap's seeds (ASCII "boot"): keeps them apart from
#: the runs' noise streams, ``SeedSequence(sim.seed, spawn_key=(run,))``.
_BOOTSTRAP_TAG = 0x626F6F74


def _bootstrap_seeds(seed, case_index, position):
    """Seeds of the bootstrap intervals of one detector of one case: ``{score: SeedSequence}``.

    Derived from ``sim.seed``, the case's index and the detector's position in ``detectors``, one per
    score (``delay_median``, ``auc``, ``auc_early``), so the same spec gives the same bytes and no two
    intervals of a study share their draws.
    """
    return {name: np.random.SeedSequence([seed, _BOOTSTRAP_TAG], spawn_key=(case_index, position, i))
            for i, name in enumerate(("delay_median", "auc", "auc_early", "margin_median", "excursion_at_alarm",
                                      "excursion_max"))}


def _detection_scores(record, req, target):
    """The summary's scores of one detector: the requirements it is judged by, then every score of
    :data:`~rzda_compare.metrics.detection.DETECTION_METRICS` (each rate and median with its 95 % interval),
    then the run counts and the calibration's note."""
    n_cal, n_runs = int(record.calibration.size), int(record.normal.size)
    out = {"threshold": record.threshold, "target_far": target, "far_budget": req.far_budget,
           "deadline": req.deadline, "miss_budget": req.miss_budget}
    out.update(detection_scores(record))
    out.update({"n_calibration": n_cal, "n_runs": n_runs, "calibration_note": calibration_note(n_cal, target)})
    return out


def _detector_metrics(case, record):
    """The ``[[metrics]]`` that score a detector (:class:`~rzda_compare.metrics.detection.DetectionMetric`):
    ``metric_<label>`` with its interval where it gives one, its unit and meaning, or ``..._error``."""
    out = {}
    for entry in case.spec.metrics:
        metric = build("metric", entry)
        if not isinstance(metric, DetectionMetric):
            continue
        col = metric_column(entry.label)
        out[f"{col}_unit"], out[f"{col}_meaning"] = str(metric.unit), metric.describe()
        out[f"{col}_scope"] = "detector"
        try:
            got = metric.evaluate(record)
            value, interval = got if isinstance(got, tuple) else (got, (np.nan, np.nan))
            interval_columns(out, col, float(value), tuple(float(x) for x in interval))
        except Exception as exc:  # a failing metric is a message in its column, not a failed case
            out[col], out[f"{col}_error"] = np.nan, f"{type(metric).__name__}: {type(exc).__name__}: {exc}"
    return out


def summarize_detection(results: pd.DataFrame, target_far: float) -> pd.DataFrame:
    """Recalibrate a stored ``results.csv`` at another false-alarm target, without simulating.

    Uses the per-run maxima only: threshold, false-alarm rate and ``window_alarm_rate``, the fraction
    of attacked runs whose statistic exceeds the threshold anywhere in the attack window, each with
    its 95 % Clopper-Pearson interval (``_lo``, ``_hi``), and the AUC (twin pairs left out, as in the
    summary), with the run counts and the :func:`rzda_compare.stats.calibration_note` of the new
    target.  The window alarm rate is not a detection rate: the per-sample statistics are not stored,
    so an alarm cannot be checked against its attack-free twin's (:mod:`rzda_compare.verdict`); it is
    an upper bound on the attributable detections.
    """
    need = {"case", "detector", "kind", "max_monitored", "max_window"}
    missing = sorted(need - set(results.columns))
    if missing:
        raise ValueError(f"results table is missing column(s) {missing}")
    ok = results[results.get("status", "ok") == "ok"]
    rows = []
    for (case, det), g in ok.groupby(["case", "detector"], sort=True):
        cal = g[g.kind == "calibration"].max_monitored.to_numpy()
        nrm, att = g[g.kind == "normal"], g[g.kind == "attacked"]
        if "run" in g:
            nrm, att = nrm.sort_values("run"), att.sort_values("run")
        h = max(calibrate_threshold(cal, target_far), Evaluation.threshold_floor)
        row = {"case": case, "detector": det, "threshold": h, "target_far": target_far}
        rate_columns(row, "far", int(np.sum(nrm.max_monitored.to_numpy() > h)), len(nrm))
        rate_columns(row, "window_alarm_rate", int(np.sum(att.max_window.to_numpy() > h)), len(att))
        paired = "run" in g and len(nrm) == len(att) >= 2 and (nrm.run.to_numpy() == att.run.to_numpy()).all()
        row["auc"] = rank_auc(nrm.max_window.to_numpy(), att.max_window.to_numpy(), paired=paired)
        row.update(n_calibration=int(cal.size), n_runs=len(nrm),
                   calibration_note=calibration_note(cal.size, target_far))
        rows.append(row)
    return pd.DataFrame(rows)
