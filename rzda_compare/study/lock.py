"""The run lock of a study folder: one run writes to a folder at a time, and a reader can tell it is being written."""

from __future__ import annotations

import os
from pathlib import Path

from .store import StudyError

__all__ = ["FolderLock", "writer_of"]


class FolderLock:
    """An exclusive lock on a study folder (``<out>/.lock``), held while a run writes to it."""

    def __init__(self, out: Path):
        self.path = Path(out) / ".lock"
        self._fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        self._fh = open(self.path, "a+")  # noqa: SIM115 - held until __exit__
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or "another process"
            self._fh.close()
            self._fh = None
            raise StudyError(f"--out {self.path.parent}: another rzda run is writing to this folder "
                             f"({holder}); wait for it to finish or choose another folder") from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(f"pid {os.getpid()}")
        self._fh.flush()
        return self

    def __exit__(self, *exc):
        if self._fh is not None:
            import fcntl

            self._fh.seek(0)
            self._fh.truncate()
            fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None
        return False


def writer_of(out) -> str | None:
    """Who holds ``out``'s run lock (``"pid N"``) while a run writes to the folder, or ``None``."""
    path = Path(out) / ".lock"
    if not path.is_file():
        return None
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        return None
    with open(path) as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return fh.read().strip() or "another process"
        fcntl.flock(fh, fcntl.LOCK_UN)
    return None
