"""How a process that runs a study's work ends (the command's, a joblib worker's): :func:`quick_exit`."""

from __future__ import annotations

__all__ = ["quick_exit"]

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
