"""The study runner: spec -> cases -> tasks -> tables, resumable, on any back end."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .cases import check_resources, expand_cases, plan_tasks
from .store import (
    FolderLock,
    StudyError,
    StudyInterrupted,
    check_out,
    combine,
    drop_tasks,
    prepare_out,
    read_task,
    task_path,
    write_case,
    write_task,
)
from .tasks import finalize_case, one_blas_thread

__all__ = ["StudyResult", "run_study"]


@dataclass
class StudyResult:
    """What :func:`run_study` produced: the three tables and the counts."""

    out: Path
    results: pd.DataFrame
    summary: pd.DataFrame
    scenario: pd.DataFrame
    n_cases: int
    n_failed: int
    n_computed: int
    wall_time: float
    spec: dict = None
    #: Cases that failed in an earlier run and were kept (not computed again without ``retry_failed``).
    n_failed_kept: int = 0

    @property
    def failed(self):
        return self.n_failed > 0


def run_study(spec, out, *, jobs=1, scheduler=None, dask_workers=None, progress="auto",
              retry_failed=False, force=False, allow_imports=False) -> StudyResult:
    """Run a study; resumable: finished tasks and cases in ``out`` are not computed again.

    Parameters
    ----------
    spec : path or dict
        The study spec (TOML path or raw dictionary).
    out : path
        Output folder (created; refused if it holds another spec's results, was
        written by other code, or another run is writing to it).
    jobs : int
        Local worker processes (joblib) when > 1.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``).
    dask_workers : int, optional
        Start a local Dask cluster with this many worker processes.
    progress : {"auto", "bar", "lines", "none"}
        Progress report on standard error.
    retry_failed : bool
        Compute cases that failed in an earlier run again.
    force : bool
        Resume a folder written by another version of the code (with a warning).
    allow_imports : bool
        Let the spec name components as ``module:Class``, which imports that
        module (see :mod:`rzda_compare.registry`); otherwise only registered
        names are accepted (or ``RZDA_ALLOW_IMPORTS=1`` is set).

    Returns
    -------
    StudyResult
        The study's tables (``summary``, ``results``, ``scenario``), its folder and counts of the cases
        computed and failed.

    Raises
    ------
    SpecError
        For an invalid spec (nothing is written).
    StudyError
        For an output folder that cannot be used (nothing is written).
    StudyInterrupted
        On Ctrl-C: every finished task is saved; the same call resumes.
    """
    t0 = time.perf_counter()
    out = Path(out)
    with _imports(allow_imports):
        raw, cases = expand_cases(spec)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise StudyError(f"--jobs must be an integer >= 1 (got {jobs!r})")
    given = [name for name, v in (("--jobs", jobs > 1), ("--dask-workers", dask_workers is not None),
                                  ("--scheduler", scheduler is not None)) if v]
    if len(given) > 1:
        raise StudyError(f"{' and '.join(given)}: give one way to run the tasks, not {len(given)}")
    if scheduler is not None:
        from .backends import check_scheduler

        check_scheduler(scheduler)  # before anything is written
    if jobs > 1:  # expand_cases checked one task at a time
        check_resources(cases, jobs=jobs)
    check_out(out)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):
        prepare_out(out, raw, cases, force=force)
        return _run(out, raw, cases, jobs, scheduler, dask_workers, progress, retry_failed, t0)


def _imports(allowed):
    import contextlib

    from ..registry import allow_imports

    return allow_imports() if allowed else contextlib.nullcontext()


def _case_failed(out, case):
    p = out / "cases" / case.case_id / "summary.csv"
    if not (p.exists() and p.stat().st_size > 1):
        return False
    try:
        return bool((pd.read_csv(p).get("status", pd.Series(["ok"])) != "ok").any())
    except (pd.errors.EmptyDataError, pd.errors.ParserError):
        return True


#: seconds between two writes of a running study's top-level tables (results.csv, summary.csv, ...)
COMBINE_EVERY = 10.0


def _run(out, raw, cases, jobs, scheduler, dask_workers, progress, retry_failed, t0):
    from .backends import Progress, execute

    tasks = plan_tasks(cases)
    by_case = {c.case_id: [t for t in tasks if t.case.case_id == c.case_id] for c in cases}
    done_cases = {c.case_id for c in cases if (out / "cases" / c.case_id / "done").exists()}
    kept_failed = 0
    for c in cases:
        if c.case_id in done_cases and _case_failed(out, c):
            if retry_failed:
                done_cases.discard(c.case_id)
                (out / "cases" / c.case_id / "done").unlink()
                drop_tasks(out, c)
            else:
                kept_failed += 1
    for c in cases:  # task files of finished cases are not read again
        if c.case_id in done_cases:
            drop_tasks(out, c)
    results = {}
    todo = []
    for t in tasks:
        if t.case.case_id in done_cases:
            continue
        res = read_task(out, t)
        if res is not None:
            results[t.key] = res
        else:
            todo.append(t)
    bar = Progress(total=len(tasks), done=len(tasks) - len(todo), mode=progress, name=raw.get("name", ""),
                   n_cases=len(cases), cases_done=len(done_cases), jobs=jobs)

    combined = [time.perf_counter()]  # when the top-level tables were last written

    def finish_ready():
        for c in cases:
            if c.case_id in done_cases:
                continue
            keys = [t.key for t in by_case[c.case_id]]
            if all(k in results for k in keys):
                res = [results[k] for k in keys]
                tables = finalize_case(c, res)
                failed = any(r["status"] != "ok" for r in res) or (
                    not tables["summary"].empty and (tables["summary"]["status"] != "ok").any())
                traces = next((r.get("traces") for r in res if r.get("traces")), None)
                write_case(out, c, tables, traces)
                done_cases.add(c.case_id)
                drop_tasks(out, c)
                for k in keys:
                    results.pop(k)
                # the top-level tables follow the finished cases at most every COMBINE_EVERY seconds (writing them
                # reads every case: after each case, a study of many cases would spend its time there); they are
                # written at the end and at an interruption
                if time.perf_counter() - combined[0] >= COMBINE_EVERY:
                    combine(out, cases)
                    combined[0] = time.perf_counter()
                bar.case_done(c, failed)

    try:
        # the tasks that run here (--jobs 1, the threads of an in-process cluster) and the statistics
        with one_blas_thread():
            finish_ready()  # cases whose tasks all finished before an interruption
            for res in execute(todo, jobs=jobs, scheduler=scheduler, dask_workers=dask_workers):
                task = next(t for t in todo if t.key == res["key"])
                write_task(out, task, res)
                results[res["key"]] = res
                bar.task_done(task)
                finish_ready()
        bar.close()
        tables = combine(out, cases)
        n_failed = sum(_case_failed(out, c) for c in cases)  # from the case files: earlier runs' cases count too
    except KeyboardInterrupt:
        bar.close()
        combine(out, cases)
        saved = sum(1 for t in tasks if t.case.case_id not in done_cases and task_path(out, t).exists())
        raise StudyInterrupted(out, len(done_cases), len(cases), saved) from None
    return StudyResult(out=out, results=tables["results"], summary=tables["summary"], scenario=tables["scenario"],
                       n_cases=len(cases), n_failed=n_failed, n_computed=len(todo),
                       wall_time=time.perf_counter() - t0, spec=raw, n_failed_kept=kept_failed)
