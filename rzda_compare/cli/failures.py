"""Failures from outside a spec, each with its exit status and one line saying what happened and what to do.

=====  =========================================================================================
0      success
1      some case or detector failed (its rows say why; ``--retry-failed`` runs them again)
2      invalid input: a spec, a folder or a command line (nothing simulated or written)
3      a worker process or the Dask scheduler was lost (finished tasks are saved; run again to resume)
4      no space left on the device (finished tasks are saved; free space and run again)
5      out of memory (finished tasks are saved; lower ``sim.block_runs`` or ``--jobs`` and run again)
130    interrupted by Ctrl-C (resumable)
143    terminated by SIGTERM (resumable)
=====  =========================================================================================
"""

from __future__ import annotations

import errno
import signal

__all__ = ["EXIT_STATUS", "outside_failure", "Terminated", "terminate_as_interrupt"]

#: The exit status of each kind of end (the table above; ``rzda --help`` prints it).
EXIT_STATUS = {"ok": 0, "failed": 1, "invalid": 2, "lost": 3, "no space": 4, "out of memory": 5,
               "interrupted": 130, "terminated": 143}


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be: the study saves what is finished and says how to resume."""


def terminate_as_interrupt():
    """Let SIGTERM end a command as Ctrl-C does (what is finished is saved), with its own exit status."""

    def handler(signum, frame):
        raise Terminated()

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # pragma: no cover - not the main thread
        pass


def _chain(exc):
    seen = []
    while exc is not None and exc not in seen:
        seen.append(exc)
        exc = exc.__cause__ or exc.__context__
    return seen


def _lost(exc):
    name = type(exc).__name__
    if name in ("TerminatedWorkerError", "BrokenProcessPool", "KilledWorker", "CommClosedError", "StreamClosedError",
                "WorkersGone"):
        return True
    return name == "FutureCancelledError" or (isinstance(exc, OSError) and "scheduler" in str(exc).lower())


def outside_failure(exc):
    """``(status, what happened)`` of an exception from outside the spec, or ``None`` for any other."""
    for e in _chain(exc):
        if isinstance(e, MemoryError):
            return EXIT_STATUS["out of memory"], ("out of memory; finished tasks are saved: lower sim.block_runs "
                                                  "(or --jobs) and run the same command again to resume")
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
            where = f" writing {e.filename}" if getattr(e, "filename", None) else ""
            return EXIT_STATUS["no space"], (f"no space left on the device{where}; finished tasks are saved: free "
                                             "some space and run the same command again to resume")
        if _lost(e):
            return EXIT_STATUS["lost"], (f"a worker process or the Dask scheduler was lost ({type(e).__name__}: "
                                         f"{' '.join(str(e).split())[:160]}); finished tasks are saved: run the same "
                                         "command again to resume")
    return None
