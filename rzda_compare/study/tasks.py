"""Task running: simulate one block of a case's runs, reduce every detector, and turn a case's tasks into tables.

Because every run is judged on its own commissioning window, the blocks
are independent: the same spec and seeds give the same tables whatever the
blocks run on.
"""

from __future__ import annotations

import json

import numpy as np

from ..detector import measure_signals
from ..engine.records import RECORDABLE
from ..metrics import RunGroup, evaluate_metrics, reduce_statistic
from ..registry import allow_imports, modules_beside
from .cases import Task
from .loop import build_loop
from .process import end_with, quick_exit
from .scenario import example_run, failure_times, scenario_traces, score_scenario
from .shared import shared, shared_work, simulation_spec, trace_key

__all__ = ["run_task", "run_tasks", "group_tasks", "detector_statistics", "excursion", "READ"]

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
        from ..compiled.cache import _fingerprint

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
    changes, pause = lp.set_point_changes(), float(lp.spec.calibration.pause)
    stats = {}
    for kind, tr in traces.items():  # the rebaselined policy: the baseline re-estimated after each set-point step
        r = res[kind] if not changes or kind.startswith("calibration") else ev.rebaselined(tr.t, res[kind],
                                                                                            baseline, changes, pause)
        stats[kind] = ev.standardized_statistic(tr.t, r, baseline)
    return stats, (det.describe() if describe is None else describe)


def _reduce_detectors(lp, traces):
    """Per detector and trace kind: the per-run reductions of its statistic (or the detector's error)."""
    ev = lp.evaluation
    onset, end = lp.onset, lp.end
    early = min(onset + float(lp.spec.evaluation.early), end)
    fault = lp.fault_start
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
            red = {"reads": list(info.reads), "knows": list(info.knows),
                   "uses_design_point": bool(det.uses_design_point)}
            stats, describe = _statistics(lp, det, traces)
            for kind, stat in stats.items():
                calibration = kind.startswith("calibration")  # healthy runs: a fault is never in them
                red[kind] = reduce_statistic(traces[kind].t, stat, ev.commissioning[1], onset, end, early,
                                             None if calibration else fault)
                if calibration:  # finalize reads the statistic itself of the attacked runs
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


def run_tasks(tasks, main_pid=None) -> list[dict]:
    """:func:`run_task` on each of ``tasks`` (a group of :func:`group_tasks`), in order; what they compute alike,
    they compute once (:class:`~rzda_compare.study.shared.shared_work`): the same results as one at a time.
    ``main_pid``: the study's process, which a local worker ends with (:func:`~rzda_compare.study.process.end_with`)."""
    tasks = list(tasks)
    _keep_kernels()
    quick_exit()  # a worker's exit
    end_with(main_pid)
    try:
        if len(tasks) == 1:
            return [run_task(tasks[0])]
        with one_blas_thread(), shared_work():
            out = []
            for t in tasks:  # a group may hold the tasks of several studies: each with its own opt-in and folder
                with allow_imports(t.case.imports), modules_beside(t.case.folder):
                    out.append(_run_task(t))
            return out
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
    whose cases simulate alike (:func:`~rzda_compare.study.shared.simulation_spec`), such as the cases of a sweep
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
    # within the task: detectors that measure alike share; module:Class only if the study was run with the opt-in
    with one_blas_thread(), shared_work(), allow_imports(task.case.imports), modules_beside(task.case.folder):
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
            dict.fromkeys(READ + tuple(n for _, m in metrics for n in m.reads if n in RECORDABLE)))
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
