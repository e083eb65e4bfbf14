"""Where a study's tasks run: in this process, on joblib workers, or on a Dask cluster.

:func:`execute` yields task results as they finish, in any order; the
runner writes each one to disk before asking for the next, so an
interrupted study loses at most the tasks that were running.  The results
do not depend on the back end: every task is a pure function of its case
spec and run ids.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
import time

__all__ = ["execute", "Progress", "check_scheduler", "shutdown_workers"]


def execute(tasks, *, jobs=1, scheduler=None, dask_workers=None):
    """Run ``rzda_compare.study.run_task`` on every task; yield the results as they finish.

    The tasks go out in groups that share their simulations (:func:`~rzda_compare.study.tasks.group_tasks`),
    each group to one worker; a group's results come together.  ``scheduler`` (a Dask scheduler address) or
    ``dask_workers`` (a local Dask cluster of that many processes) select Dask; otherwise ``jobs > 1`` selects
    joblib's process pool, and ``jobs == 1`` runs in this process.
    """
    from .tasks import group_tasks, run_tasks

    groups = group_tasks(tasks)
    if not groups:
        return
    main = os.getpid()  # local workers end with this process, however it ends
    if scheduler is not None or dask_workers is not None:
        fn = run_tasks if scheduler is not None else functools.partial(run_tasks, main_pid=main)
        for res in _dask(groups, fn, scheduler, dask_workers):
            yield from res
    elif jobs > 1:
        from joblib import Parallel, delayed
        from joblib._parallel_backends import LokyBackend

        from .._worker import bind_worker_to_parent

        # each worker binds itself to this process as it starts, before it waits for a task (Linux: it ends with
        # it even when killed before its first task, which would import the package and bind it then)
        par = Parallel(n_jobs=jobs, return_as="generator_unordered",
                       backend=LokyBackend(initializer=bind_worker_to_parent))
        for res in par(delayed(run_tasks)(g, main) for g in groups):
            yield from res
    else:
        for g in groups:
            yield from run_tasks(g)


def shutdown_workers():
    """Stop joblib's reusable worker processes (kept between studies; ``rzda`` stops them before it exits,
    so a late Ctrl-C does not meet loky's exit handler).  They exit on their own: a killed worker could leave
    a resource registered with loky's resource tracker, which then warns when the command ends."""
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:  # pragma: no cover
        return
    # the pool joblib made, if any: get_reusable_executor() with other arguments than joblib's would first stop
    # it, then start a new pool of workers only to stop it again (1-2 s at the end of every command)
    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True)


def check_scheduler(address):
    """Connect to a Dask scheduler once and close; :class:`StudyError` naming it when that fails."""
    from .store import StudyError

    try:
        from distributed import Client
    except ImportError:
        raise StudyError("--scheduler: the Dask back end needs the optional dependencies: "
                         "pip install 'rzda-compare[dask]'") from None
    try:
        Client(address, timeout="10s").close()
    except (OSError, TimeoutError, ValueError) as exc:
        raise StudyError(f"--scheduler {address}: cannot connect to a Dask scheduler ({exc})") from None


def _dask(tasks, fn, scheduler, dask_workers):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise RuntimeError("the Dask back end needs the optional dependencies: pip install 'rzda-compare[dask]'") \
            from None
    cluster = None
    if scheduler is not None:
        from .store import StudyError

        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
    elif isinstance(dask_workers, LocalCluster):  # an existing in-process cluster (tests)
        client = Client(dask_workers)
    else:
        cluster = LocalCluster(n_workers=int(dask_workers), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=WORKERS_GRACE)
            except (TimeoutError, OSError):
                from .store import StudyError

                raise StudyError(f"--scheduler {scheduler}: no Dask worker joined it within {WORKERS_GRACE:g} s; "
                                 f"start one (dask worker {scheduler}) or run with --jobs") from None
        futures = client.map(fn, tasks, pure=False)
        stop, gone = threading.Event(), []
        watch = threading.Thread(target=_watch_workers, args=(client, futures, stop, gone), daemon=True)
        watch.start()
        try:
            for fut in as_completed(futures):
                if gone:
                    raise WorkersGone(gone[0])
                yield fut.result()
        except Exception:
            if gone:
                raise WorkersGone(gone[0]) from None
            raise
        finally:
            stop.set()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


#: Seconds a Dask scheduler may go without a worker before the run stops (and waits for the first one);
#: ``RZDA_DASK_WORKERS_GRACE`` sets it (a batch queue may take minutes to start the workers).
def _grace(default=30.0):
    try:
        value = float(os.environ.get("RZDA_DASK_WORKERS_GRACE", default))
    except ValueError:  # not a number: the default (the variable is a tuning knob, not an input to refuse)
        return default
    return value if value > 0 and value == value else default


WORKERS_GRACE = _grace()


class WorkersGone(RuntimeError):
    """Every Dask worker left and none came back within :data:`WORKERS_GRACE` seconds."""


def _watch_workers(client, futures, stop, gone, every=2.0):
    """Cancel the study's futures once the scheduler has had no worker for :data:`WORKERS_GRACE` seconds (it
    would wait without a word), saying so in ``gone``."""
    empty_since = None
    while not stop.wait(every):
        try:
            n = len(client.scheduler_info().get("workers", {}))
        except Exception:  # the scheduler itself is gone: the futures say so
            return
        if n:
            empty_since = None
            continue
        empty_since = time.monotonic() if empty_since is None else empty_since
        if time.monotonic() - empty_since >= WORKERS_GRACE:
            gone.append(f"every Dask worker left and none came back within {WORKERS_GRACE:g} s")
            client.cancel(futures)
            return


class Progress:
    """Tasks done, cases finished, failures and ETA: a tqdm bar on a terminal, plain lines otherwise, or nothing.

    Parameters
    ----------
    total, done : int
        Tasks in the study and tasks already finished (resumed).
    mode : {"auto", "bar", "lines", "none"}
        ``"auto"`` is a bar when standard error is a terminal, lines otherwise.
    name : str
        The study's name (the bar's title, the head of every line).
    n_cases, cases_done : int
        Cases in the study and cases already finished.
    jobs : int or str
        Worker processes (stated in the first line), or who gives them (``"the Dask scheduler's"``).
    every : float
        Lines mode: seconds between two task lines (a finished case always prints one).
    position : int, optional
        Bar mode: the bar's line when several studies run at once (:func:`~rzda_compare.study.run_studies`).
    """

    def __init__(self, total, done=0, mode="auto", name="", stream=None, *, n_cases=None, cases_done=0, jobs=1,
                 every=10.0, position=None):
        self.stream = sys.stderr if stream is None else stream
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "lines"
        if mode not in ("bar", "lines", "none"):
            raise ValueError(f"progress must be 'auto', 'bar', 'lines' or 'none' (got {mode!r})")
        self.mode, self.total, self.done = mode, total, done
        self.n_cases = total if n_cases is None else n_cases
        self.cases_done, self.failed = cases_done, 0
        self._start_done = done
        self._t0 = self._last = time.perf_counter()
        self.every = every
        self.name = name or "study"
        self._bar = None
        if mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(total=total, initial=done, desc=self.name, unit="task", file=self.stream,
                             dynamic_ncols=True, position=position)
            self._bar.set_postfix_str(self._postfix())
        elif mode == "lines":
            resumed = f", {done} already done" if done else ""
            print(f"{self.name}: {self.n_cases} case(s), {total} task(s){resumed}; {jobs} worker(s)",
                  file=self.stream, flush=True)

    def _postfix(self):
        return f"cases {self.cases_done}/{self.n_cases}, failed {self.failed}"

    def _eta(self):
        el = time.perf_counter() - self._t0
        new = self.done - self._start_done
        return el, (el / new * (self.total - self.done) if new else float("nan"))

    def task_done(self, task):
        self.done += 1
        if self._bar is not None:
            self._bar.update(1)
        elif self.mode == "lines" and time.perf_counter() - self._last >= self.every:
            el, eta = self._eta()
            self._line(f"[task {self.done}/{self.total}] case {task.case.index} {task.part} block {task.block} done; "
                       f"elapsed {el:.0f} s, eta {eta:.0f} s")

    def case_done(self, case, failed):
        self.cases_done += 1
        self.failed += bool(failed)
        if self._bar is not None:
            self._bar.set_postfix_str(self._postfix())
        elif self.mode == "lines":
            el, eta = self._eta()
            params = ", ".join(f"{k}={v}" for k, v in case.params) or "no sweep"
            self._line(f"[{self.cases_done}/{self.n_cases}] case {case.index} ({params}) "
                       f"{'FAILED' if failed else 'done'}; failures {self.failed}; elapsed {el:.0f} s, eta {eta:.0f} s")

    def _line(self, text):
        self._last = time.perf_counter()
        print(f"{self.name}: {text}", file=self.stream, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.close()
            self._bar = None
