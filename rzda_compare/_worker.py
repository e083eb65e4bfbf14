"""The first thing a joblib (loky) worker process does when it imports the package: ask the kernel to end it
with its parent (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``).

A worker imports the package to unpickle its first task, seconds before it runs one (and before
:func:`rzda_compare.study.process.end_with` watches the study's process); a ``kill -9`` of the study in those
seconds would leave it importing, then idle, with nobody to end it.  Importing this module does it (the package
imports it first); it imports nothing of the package.
"""

from __future__ import annotations

import os
import sys

__all__ = ["die_with_parent"]


def die_with_parent() -> bool:
    """Ask the kernel to kill this process (SIGKILL) when its parent ends: immediate, even inside compiled code
    that holds the interpreter's lock.  Linux only; ``True`` where it was set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return False


def bind_worker_to_parent():
    """In a loky worker process (named ``LokyProcess-N``), :func:`die_with_parent`; a worker whose parent has
    already gone (it was adopted: its parent is no longer the process that started it) exits at once.  Run
    when the package is imported and, as the pool's initializer, when the worker starts."""
    import multiprocessing

    if not multiprocessing.current_process().name.startswith("LokyProcess"):
        return
    parent = multiprocessing.parent_process()
    started_by = parent.pid if parent is not None else None
    if die_with_parent() and (os.getppid() == 1 or (started_by is not None and os.getppid() != started_by)):
        os._exit(70)


bind_worker_to_parent()
