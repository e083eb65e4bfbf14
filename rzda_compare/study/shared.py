"""What the tasks of a study share: the key of what a trace was simulated from, and the work of one group.

Tasks whose cases simulate alike (:func:`simulation_spec`) are grouped; inside :class:`shared_work` they
compute traces and residuals once, by the key of what they were computed from, with the numbers of each
task alone.
"""

from __future__ import annotations

import threading
import weakref

from ..spec.schema import FIXED_POLICIES

__all__ = ["simulation_spec", "shared_work", "shared", "trace_key", "remember_key"]

#: The work that the tasks of one group share (:func:`shared_work`), per thread: ``None`` outside a group.
_SHARED = threading.local()
#: The key of what each trace a loop simulated
#: (:meth:`~rzda_compare.study.loop.Loop.simulation_key`), while it lives:
#: ``{id(trace): (weak reference, key)}`` (a trace is not hashable).
_KEYS: dict = {}
#: Spec sections that no simulation of a detection task reads (the calibration's, part by part, in
#: :func:`simulation_spec`)
_NOT_SIMULATED = ("name", "description", "claims", "evaluation", "calibration", "requirements", "sweep", "worst_case",
                  "attack_search", "detectors")


def simulation_spec(spec, part, condition=0):
    """What the runs of a case's ``part`` are simulated from: its spec without the sections no simulation reads
    (detectors, evaluation, requirements...) and, for the calibration runs, what the policy makes of them: under
    a fixed policy (commissioned, campaign, rebaselined) the design conditions, not the case's reference and
    disturbances, and campaign ``condition`` (0: the quiet design conditions).  Two cases with equal values
    simulate the same runs (the cases of a sweep over calibration policies, or over the variations a fixed
    policy does not see).

    Returns
    -------
    dict
    """
    d = {k: v for k, v in spec.model_dump().items() if k not in _NOT_SIMULATED}
    if part == "calibration":
        cal = spec.calibration
        fixed = cal.policy in FIXED_POLICIES
        d["calibration"] = {"fixed": fixed, "condition": cal.model_dump()["campaign"][condition - 1]
                            if fixed and condition else None}
        if fixed:
            d.pop("reference")
            d.pop("disturbances")
    return d


class shared_work:
    """A context in which the tasks run in this thread share what they compute alike: simulated traces and
    detectors' residuals, by the key of what they were computed from
    (:meth:`~rzda_compare.study.loop.Loop.simulation_key`).  Outside one
    nothing is shared; inside, the residuals are read-only (the traces are read by the detectors' kernels, which
    a read-only array would compile again; no detector writes to its inputs, a contract check).  The numbers are
    those of each task alone."""

    def __enter__(self):
        self._outer = shared()  # inside another: its work is this one's
        if self._outer is None:
            _SHARED.work = {}
        return _SHARED.work

    def __exit__(self, *exc):
        _SHARED.work = self._outer
        return False


def shared():
    """The shared work of the current group (a dict), or ``None`` outside :class:`shared_work`."""
    return getattr(_SHARED, "work", None)


def trace_key(trace):
    """The key of what ``trace`` was simulated from (:meth:`~rzda_compare.study.loop.Loop.simulation_key`), or
    ``None``."""
    ref, key = _KEYS.get(id(trace), (None, None))
    return key if ref is not None and ref() is trace else None


def remember_key(trace, key):
    """Remember that ``trace`` was simulated from ``key`` (while the trace lives)."""
    i = id(trace)
    def forget(ref, i=i):
        if _KEYS.get(i, (None,))[0] is ref:
            del _KEYS[i]

    _KEYS[i] = (weakref.ref(trace, forget), key)
