"""How many processes a run may start: ``--jobs`` at most the cores this process may use; a Dask cluster's
workers may be remote, so more than the local cores is a warning, not an error."""

from __future__ import annotations

import os
import warnings

__all__ = ["usable_cores", "check_jobs", "check_dask_workers"]


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system says, else the machine's)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # pragma: no cover - no affinity on this system
        return max(os.cpu_count() or 1, 1)


def check_jobs(jobs, flag="--jobs"):
    """``jobs`` as an int in ``[1, usable_cores()]``; ``ValueError`` naming ``flag`` otherwise.

    More worker processes than cores only share the same cores, each holding its own traces in memory,
    so the rule is: at most one process per usable core.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"{flag} must be an integer >= 1 (got {jobs!r})")
    cores = usable_cores()
    if jobs > cores:
        raise ValueError(f"{flag} {jobs}: this machine gives this process {cores} core(s); give at most {cores} "
                         "(more processes share the same cores and each holds its own traces in memory)")
    return jobs


def check_dask_workers(n, flag="--dask-workers"):
    """``n`` as an int >= 1; a warning above :func:`usable_cores` (a local cluster's workers share them)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{flag} must be an integer >= 1 (got {n!r})")
    cores = usable_cores()
    if n > cores:
        warnings.warn(f"{flag} {n}: more local worker processes than the {cores} core(s) this machine gives this "
                      "process; they share those cores", RuntimeWarning, stacklevel=2)
    return n
