"""The in-loop alarm (the paper's scenarios): a commissioning baseline per run, or one fixed at
commissioning, and the first sample that leaves its band."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    window: tuple | None = None
    n_sigma: float = 5.0
    floor: float | None = None

    def __post_init__(self):
        for name in ("window", "floor"):
            if getattr(self, name) is None:
                raise ValueError(f"alarm.{name} is required (AlarmRule({name}=...); a study takes it from its spec "
                                 "or the plant's study_defaults)")
        t0, t1 = self.window
        if not (0 <= t0 < t1):
            raise ValueError(f"alarm.window must satisfy 0 <= t0 < t1 (got {list(self.window)})")
        if not self.n_sigma >= 0:
            raise ValueError(f"alarm.n_sigma must be >= 0 (got {self.n_sigma!r})")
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


def alarm_exceedance(t, r, rule: AlarmRule, baseline=None):
    """Where the alarm rule is violated, sample by sample (not latched): ``(B, N)`` bool, ``False`` in the window.

    ``baseline = (mean, threshold)`` (each ``(n_r,)``) fixes them for every
    run instead of learning them on each run's commissioning window.
    """
    t = np.asarray(t)
    if baseline is None:
        mean, _, thr = commissioning_baseline(t, r, rule)
    else:
        B = np.shape(r)[0]
        mean, thr = (np.broadcast_to(np.asarray(b, float), (B, np.shape(r)[2])) for b in baseline)
    after = t >= rule.window[1] - 1e-9
    return np.any(np.abs(np.asarray(r) - mean[:, None, :]) > thr[:, None, :], axis=2) & after[None, :]


def alarm_index(t, r, rule: AlarmRule, baseline=None):
    """Index of the first alarm per run (``-1`` when none); see :func:`alarm_exceedance`.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    r : array_like, shape (B, N, n_r)
        Residuals of ``B`` runs.
    rule : AlarmRule
        The commissioning window, ``n_sigma`` and floor.
    baseline : tuple of arrays, optional
        ``(mean, std)`` of each residual channel, fixed for every run (the commissioned policy);
        default: each run's own commissioning window.

    Returns
    -------
    numpy.ndarray of int, shape (B,)
        The first alarming sample of each run, ``-1`` for a run without alarm.
    """
    exceed = alarm_exceedance(t, r, rule, baseline)
    first = np.argmax(exceed, axis=1)
    return np.where(exceed.any(axis=1), first, -1)


def alarm_margin(t, r, rule: AlarmRule, stats=None):
    """Per run, the smallest ``n_sigma`` at which :func:`alarm_index` raises no alarm in it: ``(B,)``.

    A sample of channel ``j`` alarms when ``|r_j - b_j| > max(n_sigma s_j, floor)``, that is when its
    deviation exceeds the floor and ``n_sigma < |r_j - b_j| / s_j``; the margin is the largest such
    ratio after the window (0 when no deviation exceeds the floor, ``inf`` when one does on a
    channel with ``s_j = 0``).  ``stats = (mean, std)`` (each ``(n_r,)``) fixes the baseline for
    every run (the commissioned policy).  A run raises an alarm at ``n_sigma`` exactly when its
    margin exceeds it, so :func:`calibrate_threshold` on the margins of attack-free runs gives the
    ``n_sigma`` of a false-alarm budget.
    """
    t = np.asarray(t)
    r = np.asarray(r, float)
    if stats is None:
        mean, std, _ = commissioning_baseline(t, r, rule)
    else:
        mean, std = (np.broadcast_to(np.asarray(b, float), (r.shape[0], r.shape[2])) for b in stats)
    after = t >= rule.window[1] - 1e-9
    dev = np.abs(r[:, after, :] - mean[:, None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dev > rule.floor, dev / std[:, None, :], 0.0)
    if ratio.shape[1] == 0:
        return np.zeros(r.shape[0])
    return ratio.max(axis=(1, 2))


class CommissionedAlarm:
    """Causal, batched form of :func:`alarm_index` for detectors that act in the loop.

    Feed it one sample at a time with :meth:`update`; it returns the alarm
    state ``(B,)`` (latched: once raised it stays raised).  It agrees with
    :func:`alarm_index` sample for sample.

    Parameters
    ----------
    rule : AlarmRule
        The commissioning window, ``n_sigma`` and floor.
    n_runs : int
        Runs in the batch.
    n_r : int
        Residual channels.
    baseline : tuple of arrays, optional
        ``(mean, threshold)`` per channel, the same for every run (a commissioned baseline);
        default: each run's own commissioning window.
    """

    def __init__(self, rule: AlarmRule, n_runs: int, n_r: int = 2, baseline=None):
        self.rule = rule
        self._n = 0
        self._s1 = np.zeros((n_runs, n_r))
        self._s2 = np.zeros((n_runs, n_r))
        self.mean = None
        self.thr = None
        self._fixed = None
        if baseline is not None:  # a commissioned baseline: (mean, threshold) per channel, the same for every run
            self._fixed = tuple(np.broadcast_to(np.asarray(b, float), (n_runs, n_r)).copy() for b in baseline)
        self.alarm = np.zeros(n_runs, dtype=bool)

    def update(self, t, r):
        w0, w1 = self.rule.window
        if w0 - 1e-9 <= t < w1 - 1e-9:
            self._n += 1
            self._s1 += r
            self._s2 += r * r
        elif t >= w1 - 1e-9:
            if self.mean is None and self._fixed is not None:
                self.mean, self.thr = self._fixed
            if self.mean is None:
                if self._n == 0:
                    raise ValueError(f"alarm.window {list(self.rule.window)} contains no sample of the run")
                self.mean = self._s1 / self._n
                var = np.maximum(self._s2 / self._n - self.mean ** 2, 0.0)
                self.thr = np.maximum(self.rule.n_sigma * np.sqrt(var), self.rule.floor)
            self.alarm |= np.any(np.abs(r - self.mean) > self.thr, axis=1)
        return self.alarm
