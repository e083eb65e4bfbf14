"""Pure functions that judge runs: alarms, detection time, attack success rate, tracking.

Every detector is judged by the same rules.  Only functions here may use
the attack's onset time; no detector or mitigator sees it.

The alarm rule (paper scenarios): during an attack-free *commissioning
window* ``[t0, t1)`` declared by the spec, the residual's per-channel mean
``b`` and standard deviation ``s`` are learned.  From ``t1`` on, an alarm is
raised at the first sample where any channel satisfies
``|r_j - b_j| > max(n_sigma * s_j, floor_j)``.  The residual's raw size is
not used: under model mismatch the nominal-model residual settles at a bias
of volts without any attack (DESIGN.md, last erratum).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section V (indices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "AlarmRule", "CommissionedAlarm", "commissioning_baseline", "alarm_index", "detection_time",
    "attack_success_rate", "max_tracking_error", "emptied_time",
]


@dataclass(frozen=True)
class AlarmRule:
    """Threshold on the residual's deviation from a commissioning baseline.

    Parameters
    ----------
    window : (float, float)
        Attack-free commissioning window ``[t0, t1)`` [s].
    n_sigma : float
        Threshold in standard deviations of the commissioning residual.
    floor : float
        Smallest threshold [V] (needed when the commissioning residual is
        noise-free and its standard deviation is 0).
    """

    window: tuple = (400.0, 700.0)
    n_sigma: float = 5.0
    floor: float = 0.05

    def __post_init__(self):
        t0, t1 = self.window
        if not (0 <= t0 < t1):
            raise ValueError(f"alarm.window must satisfy 0 <= t0 < t1 (got {list(self.window)})")
        if not self.n_sigma > 0:
            raise ValueError(f"alarm.n_sigma must be > 0 (got {self.n_sigma!r})")
        if not self.floor >= 0:
            raise ValueError(f"alarm.floor must be >= 0 (got {self.floor!r})")


def commissioning_baseline(t, r, rule: AlarmRule):
    """Baseline mean ``(B, n_r)``, std ``(B, n_r)`` and threshold from the commissioning window.

    ``t`` is ``(N,)``, ``r`` is ``(B, N, n_r)``.
    """
    t = np.asarray(t)
    sel = (t >= rule.window[0] - 1e-9) & (t < rule.window[1] - 1e-9)
    if not np.any(sel):
        raise ValueError(f"alarm.window {list(rule.window)} contains no sample of the run")
    seg = np.asarray(r)[:, sel, :]
    mean = seg.mean(axis=1)
    std = seg.std(axis=1)
    thr = np.maximum(rule.n_sigma * std, rule.floor)
    return mean, std, thr


def alarm_index(t, r, rule: AlarmRule):
    """Index of the first alarm per run (``-1`` when none), shape ``(B,)``."""
    t = np.asarray(t)
    mean, _, thr = commissioning_baseline(t, r, rule)
    after = t >= rule.window[1] - 1e-9
    exceed = np.any(np.abs(np.asarray(r) - mean[:, None, :]) > thr[:, None, :], axis=2) & after[None, :]
    first = np.argmax(exceed, axis=1)
    return np.where(exceed.any(axis=1), first, -1)


class CommissionedAlarm:
    """Causal, batched form of :func:`alarm_index` for detectors that act in the loop.

    Feed it one sample at a time with :meth:`update`; it returns the alarm
    state ``(B,)`` (latched: once raised it stays raised).  It agrees with
    :func:`alarm_index` sample for sample.
    """

    def __init__(self, rule: AlarmRule, n_runs: int, n_r: int = 2):
        self.rule = rule
        self._n = 0
        self._s1 = np.zeros((n_runs, n_r))
        self._s2 = np.zeros((n_runs, n_r))
        self.mean = None
        self.thr = None
        self.alarm = np.zeros(n_runs, dtype=bool)

    def update(self, t, r):
        w0, w1 = self.rule.window
        if w0 - 1e-9 <= t < w1 - 1e-9:
            self._n += 1
            self._s1 += r
            self._s2 += r * r
        elif t >= w1 - 1e-9:
            if self.mean is None:
                if self._n == 0:
                    raise ValueError(f"alarm.window {list(self.rule.window)} contains no sample of the run")
                self.mean = self._s1 / self._n
                var = np.maximum(self._s2 / self._n - self.mean ** 2, 0.0)
                self.thr = np.maximum(self.rule.n_sigma * np.sqrt(var), self.rule.floor)
            self.alarm |= np.any(np.abs(r - self.mean) > self.thr, axis=1)
        return self.alarm


def detection_time(t, alarm_idx, onset):
    """First alarm minus onset [s] per run; ``nan`` when there is no alarm at or after onset.

    Alarms before onset are false alarms: they are counted by
    :func:`false_alarm` and give ``nan`` here.
    """
    t = np.asarray(t)
    idx = np.asarray(alarm_idx)
    out = np.full(idx.shape, np.nan)
    ok = idx >= 0
    ta = np.where(ok, t[np.clip(idx, 0, len(t) - 1)], np.nan)
    good = ok & (ta >= onset - 1e-9)
    out[good] = ta[good] - onset
    return out


def false_alarm(t, alarm_idx, onset):
    """True where the first alarm came before the attack's onset."""
    t = np.asarray(t)
    idx = np.asarray(alarm_idx)
    return (idx >= 0) & (t[np.clip(idx, 0, len(t) - 1)] < onset - 1e-9)


def attack_success_rate(z_recovered, z_attacked, z_normal):
    """Attack success rate ``gamma = ||z_r - z_n||_inf / ||z_a - z_n||_inf`` (paper §V).

    Each argument is a zero-dynamics trajectory ``(B, N, 2)`` (or ``(N, 2)``)
    on the same time grid: with attack and recovery, with attack and no
    recovery, without attack.  ``||.||_inf`` is the maximum over time and
    both components of the absolute value.
    """
    zr, za, zn = (np.asarray(a, float) for a in (z_recovered, z_attacked, z_normal))
    num = np.max(np.abs(zr - zn), axis=(-2, -1))
    den = np.max(np.abs(za - zn), axis=(-2, -1))
    return num / den


def max_tracking_error(t, y_true, reference, t_from=None, t_to=None):
    """``max |x - r|`` over ``[t_from, t_to)`` and both channels, per run [cm].

    ``y_true`` is the noise-free level ``(B, N, 2)``; ``reference`` ``(N, 2)``.
    """
    t = np.asarray(t)
    sel = np.ones(t.shape, bool)
    if t_from is not None:
        sel &= t >= t_from - 1e-9
    if t_to is not None:
        sel &= t < t_to - 1e-9
    if not np.any(sel):
        return np.full(np.shape(y_true)[0], np.nan)
    err = np.abs(np.asarray(y_true)[:, sel, :] - np.asarray(reference)[None, sel, :])
    return err.max(axis=(1, 2))


def emptied_time(t, levels, tol=1e-3):
    """First time an upper tank (h3 or h4) is empty (``<= tol`` cm), per run; ``nan`` if never.

    Returns ``(time (B,), tank (B,))`` where ``tank`` is 3, 4 or 0 for none.
    """
    t = np.asarray(t)
    h = np.asarray(levels)
    empty = h[:, :, 2:] <= tol
    anyk = empty.any(axis=2)
    first = np.argmax(anyk, axis=1)
    has = anyk.any(axis=1)
    times = np.where(has, t[first], np.nan)
    tank = np.zeros(h.shape[0], dtype=int)
    for b in np.flatnonzero(has):
        tank[b] = 3 if empty[b, first[b], 0] else 4
    return times, tank
