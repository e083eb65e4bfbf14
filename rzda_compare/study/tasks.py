"""Task running: simulate one block of a case's runs, reduce every detector, and turn a case's tasks into tables.

Because every run is judged on its own commissioning window, the blocks
are independent: the same spec and seeds give the same tables whatever the
blocks run on.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from ..detector import Information, measure_signals
from ..metrics import Evaluation, RunGroup, calibrate_threshold, evaluate_metrics, reduce_statistic
from ..stats import auc_interval, binomial_interval, calibration_note, median_interval, rank_auc
from ..verdict import Requirements, classify_runs, first_attributable, run_deadlines
from .cases import Case, Task
from .loop import build_loop, shared, shared_work, simulation_spec, trace_key
from .process import quick_exit
from .scenario import example_run, failure_times, scenario_traces, score_scenario

__all__ = ["run_task", "run_tasks", "group_tasks", "finalize_case", "summarize_detection", "detector_statistics"]

#: The run arrays a detection task reads (:func:`_reduce_detectors`); the state is always recorded
READ = ("y", "u_p", "u_m")


def _residuals(lp, det, trs, kinds):
    """A detector's residuals on traces of one setup, in one batch (the fixed per-sample cost paid once), and
    ``None``; or, when they were computed by another task of the group (:func:`run_tasks`), that task's residuals
    and the detector's :meth:`~rzda_compare.detector.Detector.describe` after them.

    The traces are stacked along the run axis and split again: every run's
    residual is the same whatever else is in its batch (the detector
    contract).  ``kinds`` name the traces (the calibration runs' reference
    under a fixed policy is the design point's, or campaign condition ``j``'s for ``calibration@j``).
    """
    reference = None
    condition = None  # the calibration runs' reference under a fixed policy: campaign condition j's
    if lp.fixed and kinds[0].startswith(("calibration", "baseline")):
        condition = int(kinds[0].partition("@")[2] or 0)
        reference = lp.calibration_reference(condition)
    work, key = shared(), None
    if work is not None and all(trace_key(tr) is not None for tr in trs):
        from ..compiled import _fingerprint

        # what the residuals are computed from: the detector (its class and parameters' values; an object
        # among them by its identity, so a detector built again shares nothing), the traces, the reference and
        # the commissioning record it is given (the design conditions' under a fixed policy, the case's otherwise)
        key = ("residuals", lp.Ts, lp.n_sub, type(det), _fingerprint(det.get_params(), work.setdefault("held", [])),
               tuple(trace_key(tr) for tr in trs), condition,
               lp.fixed if getattr(det, "needs_commissioning", False) else None, tuple(tr.n_runs for tr in trs))
        if key in work:
            return work[key]
    extra = det.extra_measurements(lp.nominal)
    ys = [_measured(lp, tr, extra, work) for tr in trs]
    record = lp.commissioning_record() if getattr(det, "needs_commissioning", False) else None
    sizes = [tr.n_runs for tr in trs]
    det.reset(lp.detector_setup(sum(sizes), reference=reference, measured=tuple(n for n, _ in extra),
                                commissioning=record), seed=lp.seed)
    r_all = det.run(_stacked([tr.measured_input for tr in trs]), _stacked(ys))
    out = {}
    for kind, tr, r in zip(kinds, trs, np.split(r_all, np.cumsum(sizes)[:-1]), strict=True):
        bad = np.zeros(0, dtype=bool) if np.isfinite(r).all() else ~np.isfinite(r).all(axis=(0, 2))
        if bad.any():
            k = int(np.argmax(bad))
            raise FloatingPointError(f"the residual is not finite from sample {k} (t = {tr.t[k]:g} s, {kind} runs) "
                                     "on")
        out[kind] = r
    if key is not None:
        for r in out.values():
            r.setflags(write=False)
        work[key] = (out, det.describe())
    return out, None


def _measured(lp, tr, extra, work):
    """What a detector measures of trace ``tr``: its outputs and the ``extra`` signals with their noise
    (:func:`~rzda_compare.detector.measure_signals`); computed once per group for detectors that ask alike."""
    if not extra:
        return tr.y
    key = ("measured", trace_key(tr), tuple((str(n), float(s)) for n, s in extra), lp.seed) if work is not None \
        else None
    if key is not None and key[1] is not None and key in work:
        return work[key]
    y = np.concatenate([tr.y, measure_signals(tr.signals, extra, lp.seed, tr.run_ids)], axis=-1)
    if key is not None and key[1] is not None:
        y.setflags(write=False)  # a detector reads a stacked copy
        work[key] = y
    return y


def _stacked(arrays):
    """``arrays`` ``(B_i, N, k)`` stacked along the runs, C-contiguous in one copy (a trace of the sample-by-sample
    loop holds views of time-major records; a detector's kernel reads run-major memory)."""
    out = np.empty((sum(a.shape[0] for a in arrays),) + arrays[0].shape[1:])
    return np.concatenate(arrays, out=out)


def _groups(lp, traces):
    """The traces of one setup, which go through a detector together: the attack-free and attacked runs of a
    block; the calibration runs and, under a fixed policy, the baseline runs (both at the design conditions);
    each campaign condition's calibration runs (their own reference)."""
    groups = {}
    for kind in traces:
        groups.setdefault(kind.partition("@")[2] or 0 if kind.startswith("calibration") else "run", []).append(kind)
    if lp.fixed:
        groups.setdefault(0 if "calibration" in traces else "0", []).insert(0, "baseline")
    return groups


def detector_statistics(lp, det, traces):
    """One detector's statistic ``(B, N)`` on each trace of ``traces`` (``{kind: Trace}``), judged as a study
    judges it: centred and scaled per run, or by the fixed baseline under a commissioned or campaign policy
    (:meth:`~rzda_compare.metrics.Evaluation.standardize`).

    Parameters
    ----------
    lp : Loop
        The case's loop.
    det : Detector
        A fresh detector (it is reset here, once per group of traces of one setup).
    traces : dict
        ``{kind: Trace}``: ``"normal"``, ``"attacked"`` (any kind that is not a calibration run is judged with
        the case's reference), ``"calibration"`` or ``"calibration@j"``.

    Returns
    -------
    dict
        ``{kind: numpy.ndarray}``, each ``(B, N)``.
    """
    return _statistics(lp, det, traces)[0]


def _statistics(lp, det, traces):
    """:func:`detector_statistics` and the detector's ``describe()`` as its last group of traces left it."""
    ev = lp.evaluation
    res = {}
    describe = None
    for kinds in _groups(lp, traces).values():
        trs = [lp.baseline_trace() if k == "baseline" else traces[k] for k in kinds]
        out, describe = _residuals(lp, det, trs, kinds)
        res.update(out)
    baseline = ev.baseline(lp.baseline_trace().t, res["baseline"]) if lp.fixed else None
    stats = {kind: ev.standardized_statistic(tr.t, res[kind], baseline) for kind, tr in traces.items()}
    return stats, (det.describe() if describe is None else describe)


def _reduce_detectors(lp, traces):
    """Per detector and trace kind: the per-run reductions of its statistic (or the detector's error)."""
    ev = lp.evaluation
    onset, end = lp.onset, lp.end
    early = min(onset + float(lp.spec.evaluation.early), end)
    out = {}
    for entry in lp.detector_entries:
        label = entry.label
        try:
            det = lp.detector(entry)
            reason = det.skip(lp.nominal)
            if reason:  # it cannot run on this plant: a row saying why (Hyperparameters.skip)
                out[label] = {"skipped": reason}
                continue
            info = det.information()
            red = {"reads": list(info.reads), "knows": list(info.knows)}
            stats, describe = _statistics(lp, det, traces)
            for kind, stat in stats.items():
                red[kind] = reduce_statistic(traces[kind].t, stat, ev.commissioning[1], onset, end, early)
                if kind.startswith("calibration"):  # finalize reads the statistic itself of the attacked runs
                    red[kind].pop("stat_window")
            _merge_campaign(red, traces)
            red["describe"] = describe
            out[label] = red
        except Exception as exc:  # a failing detector is a row, not a crash
            out[label] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def _merge_campaign(red, traces):
    """The campaign conditions' calibration reductions (``calibration@j``) as one ``calibration``, in run order."""
    parts = [k for k in traces if k.startswith("calibration@")]
    if not parts:
        return
    order = np.argsort(np.concatenate([np.asarray(traces[k].run_ids) for k in parts]), kind="stable")
    red["calibration"] = {key: np.concatenate([red[k][key] for k in parts])[order] for key in red[parts[0]]}
    for k in parts:
        del red[k]


def excursion(attacked, normal, onset, end):
    """How far the attack has moved the plant's zero dynamics, per run and sample of ``[onset, end)``: the
    distance ``|z(t) - z_0(t)|`` between the attacked run's zero coordinates and its attack-free twin's (the
    same run with the same noise; Euclidean, in the zero coordinates' units, :meth:`Plant.zero_coordinates`),
    ``(B, N_window)``.  The damage a zero-dynamics attack does while the output stays put; what the noise
    alone moves is not counted.

    Parameters
    ----------
    attacked, normal : Trace
        The attacked runs and their attack-free twins.
    onset, end : float
        The attack window [s].
    """
    t = np.asarray(attacked.t)
    win = (t >= onset - 1e-9) & (t < end - 1e-9)
    return np.linalg.norm(np.asarray(attacked.z, float)[:, win, :] - np.asarray(normal.z, float)[:, win, :], axis=2)


def run_tasks(tasks) -> list[dict]:
    """:func:`run_task` on each of ``tasks`` (a group of :func:`group_tasks`), in order; what they compute alike,
    they compute once (:class:`~rzda_compare.study.loop.shared_work`): the same results as one at a time."""
    tasks = list(tasks)
    _keep_kernels()
    quick_exit()  # a worker's exit
    try:
        if len(tasks) == 1:
            return [run_task(tasks[0])]
        with one_blas_thread(), shared_work():
            return [_run_task(t) for t in tasks]
    finally:
        _release_memory()


#: How much a joblib worker may grow after its first task before joblib restarts it (see :func:`_keep_kernels`)
WORKER_GROWTH = int(2e9)


def _keep_kernels():
    """Let a joblib worker keep what it has loaded.  A worker holds the compiled kernels and traces of every plant
    and detector it has run (per process, by design: loading them again costs seconds).  joblib's process pool
    takes a worker that grew by 300 MB after its first task for a leak and replaces it, kernels lost; a
    reproduction's workers grow by that much as they meet its studies.  Here the bound is
    :data:`WORKER_GROWTH` (the runner's resource check bounds a task's memory).  Outside a joblib worker, or
    with another joblib, nothing changes."""
    import sys

    pool = sys.modules.get("joblib.externals.loky.process_executor")
    if pool is not None and isinstance(getattr(pool, "_MAX_MEMORY_LEAK_SIZE", None), int):
        pool._MAX_MEMORY_LEAK_SIZE = max(pool._MAX_MEMORY_LEAK_SIZE, WORKER_GROWTH)


def _release_memory():
    """Give the memory a group's shared work held back to the system (glibc keeps freed blocks in its heap: a
    worker would look as if it leaked, and joblib restarts a worker that grows by 300 MB).  Elsewhere: nothing."""
    import ctypes
    import sys

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6").malloc_trim(0)
        except (OSError, AttributeError):  # not glibc (musl)
            pass


def group_tasks(tasks):
    """``tasks`` in groups that share simulations (:func:`run_tasks`): the tasks of one part and one block of runs
    whose cases simulate alike (:func:`~rzda_compare.study.loop.simulation_spec`), such as the cases of a sweep
    over calibration policies.  Order is kept within a group; groups come in the order of their first task."""
    groups = {}
    for t in tasks:
        key = json.dumps([simulation_spec(t.case.spec, t.part), t.part, list(t.run_ids)], sort_keys=True, default=str)
        groups.setdefault(key, []).append(t)
    return list(groups.values())


def run_task(task: Task) -> dict:
    """Simulate one block and reduce it; never raises (a failure is returned with its message).

    Returns ``{"key", "status", "error", "detectors", "scenario", "traces", "t_window", "failure", "excursion",
    "event", "run_ids"}``.
    """
    with one_blas_thread(), shared_work():  # within the task: detectors that measure alike
        return _run_task(task)


def one_blas_thread():
    """BLAS and OpenMP on one thread while a block runs (a context manager).

    A multi-threaded BLAS splits a product or a least-squares solve by thread count, which changes its
    rounding: the main process (all cores) and the workers (one thread each, as joblib and Dask start
    them) would give tables that differ in the last digits.  With one thread everywhere, ``--jobs 1``,
    ``--jobs N`` and Dask give the same bytes.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _run_task(task):
    spec = task.case.spec
    out = {"key": task.key, "status": "ok", "error": "", "run_ids": list(task.run_ids)}
    try:
        lp = build_loop(spec)
        run_ids = np.asarray(task.run_ids)
        out["event"] = getattr(lp.plant, "failure_event", None)
        # the detectors read u_p and y (and the plant's signals, derived from the state); a saved trace everything
        metrics = lp.metrics() if task.part == "evaluation" else []
        keep = None if (task.part == "evaluation" and task.block == 0 and spec.sim.save_traces) else tuple(
            dict.fromkeys(READ + tuple(n for _, m in metrics for n in m.reads)))
        if task.part == "calibration":
            traces = lp.calibration_traces(run_ids, record=READ)
        elif lp.mitigator_labels:
            traces = scenario_traces(lp, run_ids)
            table = score_scenario(lp, traces)
            out["scenario"] = table.to_dict("records")
            out["example_run"], out["example_rule"] = example_run(table)
        else:
            traces = {"normal": lp.simulate(run_ids, record=keep), "attacked": lp.simulate(run_ids, attack=True,
                                                                                           record=keep)}
        passive = {k: v for k, v in traces.items() if k in ("normal", "attacked") or k.startswith("calibration")}
        out["detectors"] = _reduce_detectors(lp, passive)
        if task.part == "evaluation":
            t = traces["normal"].t
            out["t_window"] = t[(t >= lp.onset - 1e-9) & (t < lp.end - 1e-9)]
            out["failure"] = failure_times(lp, traces["attacked"])
            out["excursion"] = excursion(traces["attacked"], traces["normal"], lp.onset, lp.end)
            if metrics:
                out["metrics"] = evaluate_metrics(metrics, RunGroup.from_traces(traces["attacked"], traces["normal"],
                                                                                lp.onset, lp.end))
            if task.block == 0 and spec.sim.save_traces:
                b = int(np.flatnonzero(run_ids == out.get("example_run", run_ids[0]))[0])
                out["traces"] = {k: tr.run(b) for k, tr in traces.items()}
    except Exception as exc:  # a failed block fails its case, with the message
        out.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    return out


# --- from task results to tables -----------------------------------------------------------------------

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
                    oracle=bool(info.oracle))

        def cat(res, kind, name, lab=lab):
            return np.concatenate([r["detectors"][lab][kind][name] for r in res])

        cal_max = cat(cal_res, "calibration", "max_monitored")
        h = max(calibrate_threshold(cal_max, target), Evaluation.threshold_floor)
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
        for kind in ("normal", "attacked"):
            mm, mw, me, mp = (cat(ev_res, kind, n) for n in ("max_monitored", "max_window", "max_early", "max_pre"))
            for i, rid in enumerate(run_ids):
                row = {**base, "status": "ok", "error": "", "kind": kind, "run": int(rid), "max_monitored": mm[i],
                       "max_pre": mp[i], "max_window": mw[i], "max_early": me[i], "threshold": h}
                if kind == "normal":
                    row["alarm"] = bool(mm[i] > h)
                else:
                    row.update(alarm=bool(first[i] >= 0 and not pre[i]), alarm_before_onset=bool(pre[i]),
                               outcome=str(outcome[i]), detection_delay=float(delay[i]), deadline=float(deadlines[i]),
                               twin_alarm_first=bool(coincident[i]), excursion_at_alarm=float(exc_alarm[i]),
                               excursion_max=float(exc_max[i]))
                    if event:
                        row[event] = float(failure[i])
                    row.update({label: float(v[i]) for label, v in per_run.items()})
                rows.append(row)
        tradeoff += [{**head, "detector": lab, **r} for r in _tradeoff(
            cal_max, cat(ev_res, "normal", "max_monitored"), stat_w, twin_w, cat(ev_res, "attacked", "max_pre"), t_w,
            deadlines, onset, target)]
        describe = ev_res[0]["detectors"][lab]["describe"]
        summary.append({**base, "status": "ok", "error": "", **_detection_scores(
            h, req, target, cal_max, cat(ev_res, "normal", "max_monitored"), outcome, delay, coincident, failure,
            event, (cat(ev_res, "normal", "max_window"), cat(ev_res, "attacked", "max_window")),
            (cat(ev_res, "normal", "max_early"), cat(ev_res, "attacked", "max_early")),
            _bootstrap_seeds(int(spec.sim.seed), case.index, position), t_alarm=t_alarm,
            excursion=(exc_alarm, exc_max)), **describe, **metric_cols})
    return {"results": pd.DataFrame(rows), "summary": pd.DataFrame(summary), "scenario": scenario,
            "tradeoff": pd.DataFrame(tradeoff)}


#: First entropy word after ``sim.seed`` of the metrics' bootstrap seeds (ASCII "metr").
_METRIC_TAG = 0x6D657472


def _metric_values(case, ev_res):
    """``[[metrics]]`` of a case from its evaluation blocks: ``({label: (n_runs,) values in run order},
    {summary column: value})``, the summary holding each metric's median over the attacked runs with its
    bootstrap interval (``<label>``, ``<label>_lo``, ``<label>_hi``; seeded by ``sim.seed``, the case and the
    metric's position, so every detector's row of the case shows the same numbers), its unit and meaning
    (``<label>_unit``, ``<label>_meaning``: the report reads them without importing the metric), or, for a
    metric that failed, ``<label>_error``."""
    from ..spec import build

    per_run, cols = {}, {}
    for j, entry in enumerate(case.spec.metrics):
        metric = build("metric", entry)
        cols[f"{entry.label}_unit"], cols[f"{entry.label}_meaning"] = str(metric.unit), metric.describe()
        got = [r.get("metrics", {}).get(entry.label) for r in ev_res]
        bad = next((g for g in got if isinstance(g, str)), None)
        if bad is not None or any(g is None for g in got):
            cols[entry.label], cols[f"{entry.label}_error"] = np.nan, bad or "not computed"
            continue
        v = np.concatenate(got)
        per_run[entry.label] = v
        seed = np.random.SeedSequence([int(case.spec.sim.seed), _METRIC_TAG], spawn_key=(case.index, j))
        finite = v[np.isfinite(v)]
        _with_interval(cols, entry.label, float(np.median(finite)) if finite.size else np.nan,
                       median_interval(v, seed=seed))
    return per_run, cols


#: The false-alarm targets of the trade-off table (those the calibration runs can resolve are kept).
TRADEOFF_TARGETS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)


def _tradeoff(cal_max, normal_max, stat_w, twin_w, max_pre, t_w, deadlines, onset, target):
    """Detection against false alarms from the same runs: one row per calibration target.

    For each target the threshold is calibrated on the calibration runs as the summary's is; the
    held-out false-alarm rate, the share of attacked runs detected by their deadline (attributable
    alarms, :mod:`rzda_compare.verdict`) and the median delay of the attributable alarms follow.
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
        out.append({"target_far": tgt, "threshold": h, "far": float(np.mean(normal_max > h)),
                    "detected_rate": float(np.mean(outcome == "detected")),
                    "pre_onset_rate": float(np.mean(outcome == "pre_onset")),
                    "delay_median": float(np.median(delay[seen])) if seen.any() else np.nan,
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


def _with_interval(out, name, value, interval):
    out[name] = value
    out[f"{name}_lo"], out[f"{name}_hi"] = interval


def _rate(out, name, k, n):
    """``k / n`` with its Clopper-Pearson interval (``nan`` without runs)."""
    _with_interval(out, name, *((k / n, binomial_interval(k, n)) if n else (np.nan, (np.nan, np.nan))))


def _detection_scores(h, req, target, cal_max, normal_max, outcome, delay, coincident, failure, event, window, early,
                      seeds, t_alarm=None, excursion=None):
    """The summary's scores of one detector, each rate and median with a 95 % interval.

    The attacked runs' outcomes (:data:`rzda_compare.verdict.OUTCOMES`) are counted over all attacked
    runs (``detected_rate + late_rate + missed_rate + pre_onset_rate = 1``); ``missed_or_late``, what
    the verdict reads, over the runs that had not alarmed before the onset.  Rates get the
    Clopper-Pearson interval of their count; ``delay_median`` (over the detected and the late runs:
    the first attributable alarm), ``auc`` and ``auc_early`` a percentile bootstrap interval, seeded
    by ``seeds``.  The AUCs compare attack-free and attacked runs of different twin pairs only
    (:func:`rzda_compare.stats.rank_auc` with ``paired=True``) and resample the pairs together.
    ``excursion = (at_alarm, max)``, per attacked run, gives ``excursion_at_alarm_median`` (over the runs
    with an attributable alarm: how far the zero dynamics had moved when the detector first saw the
    attack) and ``excursion_max_median`` (over all attacked runs: the largest excursion during the attack),
    each with its bootstrap interval.
    """
    n_cal, n_runs = int(cal_max.size), int(normal_max.size)
    n_att = int(outcome.size)
    out = {"threshold": h, "target_far": target, "far_budget": req.far_budget, "deadline": req.deadline,
           "miss_budget": req.miss_budget}
    _rate(out, "far", int(np.sum(normal_max > h)), n_runs)
    _rate(out, "far_calibration", int(np.sum(cal_max > h)), n_cal)
    counts = {k: int(np.sum(outcome == k)) for k in ("detected", "late", "missed", "pre_onset")}
    for k, c in counts.items():
        _rate(out, f"{k}_rate", c, n_att)
    _rate(out, "missed_or_late", counts["missed"] + counts["late"], n_att - counts["pre_onset"])
    _rate(out, "coincident_rate", int(np.sum(coincident)), n_att)
    seen = np.isfinite(delay)
    out["delay_mean"] = float(np.mean(delay[seen])) if seen.any() else np.nan
    _with_interval(out, "delay_median", float(np.median(delay[seen])) if seen.any() else np.nan,
                   median_interval(delay, seed=seeds["delay_median"]))
    out["delay_max"] = float(np.max(delay[seen])) if seen.any() else np.nan
    if event:
        out[f"{event}_median"] = float(np.nanmedian(failure)) if np.isfinite(failure).any() else np.nan
        if t_alarm is not None:
            out.update(_damage(failure, t_alarm, seeds.get("margin_median")))
    for name, (s0, s1) in (("auc", window), ("auc_early", early)):
        paired = s0.size == s1.size and s0.size >= 2
        value = rank_auc(s0, s1, paired=paired) if s0.size and s1.size else np.nan
        _with_interval(out, name, value, auc_interval(s0, s1, seed=seeds[name], paired=paired))
    if excursion is not None:
        for name, v in zip(("excursion_at_alarm", "excursion_max"), excursion, strict=True):
            v = np.asarray(v, float)
            seen = np.isfinite(v)
            _with_interval(out, f"{name}_median", float(np.median(v[seen])) if seen.any() else np.nan,
                           median_interval(v, seed=seeds[name]) if seen.any() else (np.nan, np.nan))
    out.update({"n_calibration": n_cal, "n_runs": n_runs, "calibration_note": calibration_note(n_cal, target)})
    return out


def _damage(failure, t_alarm, seed):
    """What the attack achieves against the detector, over the attacked runs whose plant fails (the failure
    event of the plant, e.g. an emptied tank).

    ``attack_success_rate``: the plant fails before the detector's first attributable alarm (or without
    one), over all attacked runs.  ``margin_median``: the median of failure time minus alarm time over the
    runs detected before the failure, the time a defender has to act.  Both with their 95 % intervals;
    ``nan`` where no run fails.
    """
    failure, t_alarm = np.asarray(failure, float), np.asarray(t_alarm, float)
    fails = np.isfinite(failure)
    caught = fails & np.isfinite(t_alarm) & (t_alarm <= failure)
    out = {}
    _rate(out, "attack_success_rate", int(np.sum(fails & ~caught)), int(failure.size))
    margin = np.where(caught, failure - t_alarm, np.nan)
    _with_interval(out, "margin_median", float(np.median(margin[caught])) if caught.any() else np.nan,
                   median_interval(margin, seed=seed) if caught.any() else (np.nan, np.nan))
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
        _rate(row, "far", int(np.sum(nrm.max_monitored.to_numpy() > h)), len(nrm))
        _rate(row, "window_alarm_rate", int(np.sum(att.max_window.to_numpy() > h)), len(att))
        paired = "run" in g and len(nrm) == len(att) >= 2 and (nrm.run.to_numpy() == att.run.to_numpy()).all()
        row["auc"] = rank_auc(nrm.max_window.to_numpy(), att.max_window.to_numpy(), paired=paired)
        row.update(n_calibration=int(cal.size), n_runs=len(nrm),
                   calibration_note=calibration_note(cal.size, target_far))
        rows.append(row)
    return pd.DataFrame(rows)
