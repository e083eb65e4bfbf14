"""How a process that runs a study's work ends (the command's, a joblib worker's): :func:`quick_exit`, and a
worker with the study's main process: :func:`end_with`."""

from __future__ import annotations

__all__ = ["quick_exit", "end_with"]

_QUICK_EXIT = []


def quick_exit():
    """Let this process exit without the garbage collector's last passes over what it holds: the compiled kernels,
    traces and figures of a worker take it a second or more to sweep at exit, which the command that stops its
    workers waits for.  At exit the objects are frozen (:func:`gc.freeze`); the operating system reclaims them.
    Registered once per process; files are closed where they are written, so nothing waits for that sweep."""
    if not _QUICK_EXIT:
        import atexit
        import gc

        atexit.register(gc.freeze)
        _QUICK_EXIT.append(True)


_WATCHED = []
#: Seconds between two looks of a worker at the study's main process.
WATCH_EVERY = 0.5


def end_with(main_pid):
    """Make this worker process end within :data:`WATCH_EVERY` seconds of the study's main process ``main_pid``,
    however that ends (``kill -9`` too, which runs no handler of its own): a daemon thread looks whether the main
    process is still there and ends this one at once when it is not.  Nothing in the main process itself, or when
    ``main_pid`` is ``None`` (a remote Dask worker outlives any one study).  Once per process; on any system with
    ``os.kill(pid, 0)`` (POSIX; on Windows the call would end the process, so nothing is watched there)."""
    import os
    import sys
    import threading
    import time

    from .._worker import die_with_parent

    if main_pid is None or main_pid == os.getpid() or _WATCHED or sys.platform.startswith("win"):
        return

    child = os.getppid() == main_pid  # a joblib worker: the study's process is its parent
    if child and die_with_parent() and os.getppid() != main_pid:  # Linux: the kernel ends it with its parent
        os._exit(70)  # the parent went before the signal was asked for
    born = _start_time(main_pid)  # a local Dask worker is the nanny's child: the pid alone could be reused

    def watch():
        while True:
            time.sleep(WATCH_EVERY)
            if child and os.getppid() != main_pid:  # adopted: the parent is gone, even if its pid is reused
                os._exit(70)
            try:
                os.kill(main_pid, 0)
            except ProcessLookupError:
                os._exit(70)  # the study's process is gone: nothing here is worth finishing
            except PermissionError:  # another user's process took the pid: ours is gone
                os._exit(70)
            if born is not None and _start_time(main_pid) != born:  # another process of ours took the pid
                os._exit(70)

    threading.Thread(target=watch, name="rzda-end-with-main", daemon=True).start()
    _WATCHED.append(main_pid)


def _start_time(pid):
    """When process ``pid`` started, in clock ticks since boot (Linux ``/proc``), or ``None`` where unknown: with
    the pid, it names one process (a pid is reused, a pid and its start time are not)."""
    try:
        with open(f"/proc/{int(pid)}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return None
    # the command name (2nd field) is in parentheses and may hold spaces: the fields after its last ")" are fixed
    fields = stat[stat.rfind(b")") + 2:].split()
    return int(fields[19]) if len(fields) > 19 else None

    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return False
