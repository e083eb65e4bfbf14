"""The study runner: spec -> cases -> tasks -> tables, resumable, on any back end."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..registry import modules_beside
from ..verdict import verdict
from .backends import Progress
from .cases import check_resources, expand_cases, plan_tasks, stage_tasks
from .combine import combine
from .integrity import forget_in_manifest, remove_temporaries, verify_case
from .lock import FolderLock
from .store import (
    StudyError,
    StudyInterrupted,
    check_out,
    drop_tasks,
    prepare_out,
    read_task,
    task_path,
    write_case,
    write_task,
)
from .tables import finalize_case
from .tasks import one_blas_thread
from .workers import check_dask_workers, check_jobs

__all__ = ["StudyResult", "run_study", "run_studies"]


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
    return run_studies([(spec, out)], jobs=jobs, scheduler=scheduler, dask_workers=dask_workers, progress=progress,
                       retry_failed=retry_failed, force=force, allow_imports=allow_imports)[0]


def run_studies(studies, *, jobs=1, scheduler=None, dask_workers=None, progress="auto", retry_failed=False,
                force=False, allow_imports=False) -> list[StudyResult]:
    """Run several studies at once, their tasks through one pool of workers: :func:`run_study` for each
    ``(spec, out)`` of ``studies``, with the same tables and folders, but no worker waits for a study's last
    task while another study has work (a reproduction's small studies run side by side).

    Every spec is checked before anything runs; the folders are locked together.

    Parameters
    ----------
    studies : list of tuple
        ``(spec, out)`` per study: a TOML path or raw dictionary, and its own output folder.
    jobs, scheduler, dask_workers, progress, retry_failed, force, allow_imports
        As for :func:`run_study`, for every study.

    Returns
    -------
    list of StudyResult
        One per study, in order (``wall_time``: the time until that study's tables were written).

    Raises
    ------
    SpecError
        For an invalid spec of any study (nothing is written).
    StudyError
        For a folder that cannot be used (the folders before it in ``studies`` may have been prepared).
    StudyInterrupted
        On Ctrl-C: every finished task is saved; the same call resumes.
    """
    import contextlib

    t0 = time.perf_counter()
    expanded = []
    for spec, out in studies:
        with _imports(allow_imports):
            expanded.append((*expand_cases(spec), Path(out)))
    try:
        check_jobs(jobs)
        if dask_workers is not None and not hasattr(dask_workers, "scheduler_address"):  # a cluster object: tests
            check_dask_workers(dask_workers)
    except ValueError as exc:
        raise StudyError(str(exc)) from None
    given = [name for name, v in (("--jobs", jobs > 1), ("--dask-workers", dask_workers is not None),
                                  ("--scheduler", scheduler is not None)) if v]
    if len(given) > 1:
        raise StudyError(f"{' and '.join(given)}: give one way to run the tasks, not {len(given)}")
    if scheduler is not None:
        from .backends import check_scheduler

        check_scheduler(scheduler)  # before anything is written
    for _, cases, out in expanded:
        if jobs > 1:  # expand_cases checked one task at a time
            with _imports(allow_imports), modules_beside(cases[0].folder if cases else None):
                check_resources(cases, jobs=jobs)
        check_out(out)
    outs = [o.resolve() for *_, o in expanded]
    if len(set(outs)) < len(outs):
        raise StudyError("run_studies: two studies cannot share an output folder")
    with contextlib.ExitStack() as stack:
        stack.enter_context(_imports(allow_imports))  # the provenance and the tables name the user's classes again
        for _, cases, _ in expanded:  # ... from beside their spec files too
            stack.enter_context(modules_beside(cases[0].folder if cases else None))
        runs = []
        for i, (raw, cases, out) in enumerate(expanded):
            out.mkdir(parents=True, exist_ok=True)
            stack.enter_context(FolderLock(out))
            prepare_out(out, raw, cases, force=force)
            workers = (dask_workers if isinstance(dask_workers, int) else
                       "the Dask scheduler's" if scheduler is not None else
                       "a Dask cluster's" if dask_workers is not None else jobs)
            runs.append(_StudyRun(out, raw, cases, workers, progress, retry_failed, t0,
                                  position=i if len(expanded) > 1 else None))
        try:
            return _execute(runs, jobs, scheduler, dask_workers)
        finally:  # no temporary file outlives the run, however it ends
            for run in runs:
                remove_temporaries(run.out)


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


def _execute(runs, jobs, scheduler, dask_workers):
    """Every study's remaining tasks through one pool (results go to their study as they finish)."""
    from .backends import execute

    try:
        # the tasks that run here (--jobs 1, the threads of an in-process cluster) and the statistics
        with one_blas_thread():
            for run in runs:
                run.finish_ready()  # cases whose tasks all finished before an interruption
            results = {}  # a study's tables are combined as soon as its last case is written, while others run
            while True:  # one round per stage of a sequential design (a fixed design has one round)
                owner, todo = {}, []
                for run in runs:
                    for t in run.todo:
                        owner[t.key] = (run, t)
                        todo.append(t)
                    run.todo = []
                if not todo:
                    break
                for res in execute(todo, jobs=jobs, scheduler=scheduler, dask_workers=dask_workers):
                    run, task = owner[res["key"]]
                    run.accept(task, res)  # a case left undecided at its stage puts its next stage in run.todo
                    if len(run.done_cases) == len(run.cases) and id(run) not in results:
                        results[id(run)] = run.result()
            return [results[id(run)] if id(run) in results else run.result() for run in runs]
    except KeyboardInterrupt:
        for run in runs:
            run.bar.close()
            combine(run.out, run.cases)
        run = next((r for r in runs if len(r.done_cases) < len(r.cases)), runs[-1])
        raise StudyInterrupted(run.out, len(run.done_cases), len(run.cases), run.saved()) from None


def _undo(out, case):
    """Mark a finished case as to be computed again: its record goes, and the manifest's checksum of it."""
    forget_in_manifest(out, [f"cases/{case.case_id}/done"])
    (out / "cases" / case.case_id / "done").unlink()


class _StudyRun:
    """One study's state while its tasks run: what is done, what is left, its progress; a case's tables are
    written when its last task is in."""

    def __init__(self, out, raw, cases, jobs, progress, retry_failed, t0, position=None):
        self.out, self.raw, self.cases, self.t0 = out, raw, cases, t0
        tasks = plan_tasks(cases)
        self.tasks = tasks
        self.by_case = {c.case_id: [t for t in tasks if t.case.case_id == c.case_id] for c in cases}
        done_cases = {c.case_id for c in cases if (out / "cases" / c.case_id / "done").exists()}
        for c in cases:  # a finished case whose files no longer match its record is computed again
            damaged = verify_case(out, c.case_id) if c.case_id in done_cases else None
            if damaged is not None:
                print(f"rzda: warning: {damaged}; computing case {c.index} again", file=sys.stderr)
                _undo(out, c)
                done_cases.discard(c.case_id)
        self.kept_failed = 0
        for c in cases:
            if c.case_id in done_cases and _case_failed(out, c):
                if retry_failed:
                    done_cases.discard(c.case_id)
                    _undo(out, c)
                    drop_tasks(out, c)
                else:
                    self.kept_failed += 1
        for c in cases:  # task files of finished cases are not read again
            if c.case_id in done_cases:
                drop_tasks(out, c)
        self.done_cases = done_cases
        self.results = {}
        self.todo = []
        for t in tasks:
            if t.case.case_id in done_cases:
                continue
            res = read_task(out, t)
            if res is not None:
                self.results[t.key] = res
            else:
                self.todo.append(t)
        self.bar = Progress(total=len(tasks), done=len(tasks) - len(self.todo), mode=progress,
                            name=raw.get("name", ""), n_cases=len(cases), cases_done=len(done_cases), jobs=jobs,
                            position=position)
        self.combined = time.perf_counter()  # when the top-level tables were last written
        self.computed = 0  # tasks computed by this run

    def accept(self, task, res):
        self.computed += 1
        write_task(self.out, task, res)
        self.results[res["key"]] = res
        self.bar.task_done(task)
        self.finish_ready()

    def finish_ready(self):
        out = self.out
        more = True
        while more:  # a next stage found on disk (a resumed sequential study) may finish its case at once
            more = False
            for c in self.cases:
                if c.case_id not in self.done_cases:
                    more |= self._finish(c, out)

    def _next_stage(self, case, tables):
        """Plan the next stage of a sequential case whose tables leave a detector undecided; ``True`` where one is
        planned (its tasks read from disk where a run before saved them)."""
        if not case.sequential or tables["summary"].empty:
            return False
        done = sum(len(t.run_ids) for t in self.by_case[case.case_id] if t.part == "evaluation")
        stages = case.stages()
        stage = next((i for i, (lo, _) in enumerate(stages) if lo == done), None)
        sm = tables["summary"]
        if stage is None or not (verdict(sm) == "undecided").any():
            return False
        new = stage_tasks(case, stage)
        self.tasks += new
        self.by_case[case.case_id] += new
        self.bar.total += len(new)
        for t in new:
            res = read_task(self.out, t)
            if res is not None:
                self.results[t.key] = res
                self.bar.done += 1
            else:
                self.todo.append(t)
        return True

    def _finish(self, c, out):
        """Write case ``c`` when all its tasks are in (or plan its next stage); ``True`` where tasks were added."""
        keys = [t.key for t in self.by_case[c.case_id]]
        if not all(k in self.results for k in keys):
            return False
        res = [self.results[k] for k in keys]
        tables = finalize_case(c, res)
        if self._next_stage(c, tables):
            return True
        failed = any(r["status"] != "ok" for r in res) or (
            not tables["summary"].empty and (tables["summary"]["status"] != "ok").any())
        traces = next((r.get("traces") for r in res if r.get("traces")), None)
        write_case(out, c, tables, traces)
        self.done_cases.add(c.case_id)
        drop_tasks(out, c)
        for k in keys:
            self.results.pop(k)
        # the top-level summary and scenario tables follow the finished cases at most every COMBINE_EVERY
        # seconds (writing them reads every case: after each case, a study of many cases would spend its
        # time there); every table is written at the end and at an interruption
        if time.perf_counter() - self.combined >= COMBINE_EVERY:
            combine(out, self.cases, partial=True)
            self.combined = time.perf_counter()
        self.bar.case_done(c, failed)
        return False

    def saved(self):
        return sum(1 for t in self.tasks if t.case.case_id not in self.done_cases and task_path(self.out, t).exists())

    def result(self):
        self.bar.close()
        tables = combine(self.out, self.cases)
        n_failed = sum(_case_failed(self.out, c) for c in self.cases)  # from the case files: earlier runs' count too
        return StudyResult(out=self.out, results=tables["results"], summary=tables["summary"],
                           scenario=tables["scenario"], n_cases=len(self.cases), n_failed=n_failed,
                           n_computed=self.computed, wall_time=time.perf_counter() - self.t0, spec=self.raw,
                           n_failed_kept=self.kept_failed)
