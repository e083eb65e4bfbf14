"""The four-tank's events: a tank emptied or overflowed (the failure event of a run)."""

from __future__ import annotations

import numpy as np

from .params import TRUE


def levels(trace):
    """The four levels ``(B, N, 4)`` (h1..h4) [cm] recorded in a four-tank :class:`~rzda_compare.engine.Trace`."""
    return np.stack([trace.signals[f"h{i}"] for i in range(1, 5)], axis=-1)


def emptied_time(t, levels, tol=1e-3):
    """First time an upper tank (h3 or h4) is empty (``<= tol`` cm), per run; ``nan`` if never.

    ``levels`` is ``(B, N, 4)`` (h1..h4).  Returns ``(time (B,), tank (B,))``
    where ``tank`` is 3, 4 or 0 for none.
    """
    h = np.asarray(levels)
    return _emptied(t, h[:, :, 2], h[:, :, 3], tol)


def _emptied(t, h3, h4, tol=1e-3):
    """:func:`emptied_time` from the upper levels ``(B, N)`` alone."""
    t = np.asarray(t)
    e3, e4 = np.asarray(h3) <= tol, np.asarray(h4) <= tol
    anyk = e3 | e4
    first = np.argmax(anyk, axis=1)
    has = anyk.any(axis=1)
    times = np.where(has, t[first], np.nan)
    tank = np.zeros(anyk.shape[0], dtype=int)
    for b in np.flatnonzero(has):
        tank[b] = 3 if e3[b, first[b]] else 4
    return times, tank


def overflow_time(t, levels, height=TRUE.height):
    """First time a level (h1..h4) is above ``height`` [cm], per run; ``nan`` if never.

    ``levels`` is ``(B, N, 4)`` (h1..h4).  Returns ``(time (B,), tank (B,))``
    where ``tank`` is 1-4 (the lowest if several overflow at that sample) or 0 for none.
    """
    h = np.asarray(levels)
    return _overflow(t, [h[:, :, i] for i in range(h.shape[2])], height)


def _overflow(t, hs, height):
    """:func:`overflow_time` from the levels ``[(B, N), ...]`` of tanks 1, 2, ..."""
    t = np.asarray(t)
    over = np.stack([np.asarray(h) > height for h in hs], axis=-1)  # a nan level is not above
    anyk = over.any(axis=2)
    first = np.argmax(anyk, axis=1)
    has = anyk.any(axis=1)
    times = np.where(has, t[first], np.nan)
    tank = np.where(has, np.argmax(over[np.arange(over.shape[0]), first], axis=1) + 1, 0)
    return times, tank


#: ``failure_cause`` of :meth:`FourTank.events` -> what failed first
FAILURE_CAUSES = {0: "", 1: "emptied", 2: "overflow"}
