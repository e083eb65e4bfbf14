"""One judging rule for every passive detector: the statistic of a standardised residual, a threshold
calibrated on attack-free runs, ROC curves and their area."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --- one judging rule for every detector --------------------------------------------------------------

STATISTICS = ("norm", "rms", "cusum")


@dataclass(frozen=True)
class Evaluation:
    """How a residual becomes a decision; the same rule judges every detector.

    1. *Centre and scale*: each run's residual minus its own mean over the
       attack-free commissioning window ``[t0, t1)`` (this removes the
       model-mismatch bias), divided per channel by its own standard
       deviation in that window (floored at ``scale_floor``).
    2. *Statistic* ``s_k`` from ``t1`` on (0 before): ``"norm"`` the
       instantaneous RMS over channels; ``"rms"`` its causal moving RMS
       over the last ``window`` seconds (reaching back into commissioning,
       so it is full from ``t1``); ``"cusum"`` ``g_k = max(0, g_{k-1} + norm_k - drift)``,
       reset to 0 after every alarm (it re-arms).
    3. *Alarm* when ``s_k > h``; ``h`` is calibrated on attack-free runs at
       a target false-alarm probability per run (:func:`calibrate_threshold`).

    Parameters
    ----------
    statistic : {"norm", "rms", "cusum"}
    window : float
        Moving-RMS window [s] (``"rms"``).
    drift : float
        CUSUM drift in scaled units (``"cusum"``); with unit-variance noise
        the norm's mean is about 0.9, so the default 1.0 sits just above it.
    commissioning : (float, float)
        Attack-free window ``[t0, t1)`` [s] for centring and scaling; monitoring starts at ``t1``.
    scale_floor : float
        Smallest per-channel scale, in the residual's units (noise-free
        residuals have standard deviation 0).  A change smaller than this is
        treated as no change: thresholds are never below 1 in scaled units
        (``threshold_floor``), so round-off (``1e-15``) never raises an alarm.
    """

    statistic: str = "rms"
    window: float = 10.0
    drift: float = 1.0
    commissioning: tuple | None = None
    scale_floor: float = 1e-6

    #: smallest threshold, in scaled units: a change of one ``scale_floor`` on a noise-free channel
    threshold_floor = 1.0

    def __post_init__(self):
        if self.statistic not in STATISTICS:
            raise ValueError(f"evaluation.statistic must be one of {list(STATISTICS)} (got {self.statistic!r})")
        if not self.window > 0:
            raise ValueError(f"evaluation.window must be > 0 s (got {self.window!r})")
        if not self.drift >= 0:
            raise ValueError(f"evaluation.drift must be >= 0 (got {self.drift!r})")
        if self.commissioning is None:
            raise ValueError("evaluation.commissioning is required (Evaluation(commissioning=(t0, t1)); a study takes "
                             "it from its spec or the plant's study_defaults)")
        t0, t1 = self.commissioning
        if not 0 <= t0 < t1:
            raise ValueError(f"evaluation.commissioning must satisfy 0 <= t0 < t1 (got {list(self.commissioning)})")
        if not self.scale_floor > 0:
            raise ValueError(f"evaluation.scale_floor must be > 0 (got {self.scale_floor!r})")

    def _window_mask(self, t):
        t = np.asarray(t)
        sel = (t >= self.commissioning[0] - 1e-9) & (t < self.commissioning[1] - 1e-9)
        if not np.any(sel):
            raise ValueError(f"evaluation.commissioning {list(self.commissioning)} contains no sample of the run")
        return sel

    def standardize(self, t, r, baseline=None):
        """Each run's residual minus its commissioning mean, divided by its commissioning standard deviation.

        Per channel, floored at ``scale_floor``; shape ``(B, N, n_r)``.
        Every run is judged on its own commissioning, so runs can be scored
        in any grouping (blocks, workers) with the same result.  With
        ``baseline = (mean, std)`` (each ``(n_r,)``, from :meth:`baseline`)
        every run is centred and scaled by that fixed baseline instead (the
        ``commissioned`` calibration policy).
        """
        r = np.asarray(r, float)
        if baseline is not None:
            mean, std = (np.asarray(b, float) for b in baseline)
            std = np.maximum(std, self.scale_floor)
        else:
            sel = self._window_mask(t)
            seg = r[:, sel, :]
            mean = seg.mean(axis=1, keepdims=True)
            std = np.maximum(seg.std(axis=1, keepdims=True), self.scale_floor)
        out = np.subtract(r, mean)  # (r - mean) / std, in one array
        out /= std
        return out

    def standardized_statistic(self, t, r, baseline=None):
        """``statistic_of(t, standardize(t, r, baseline))`` in one compiled pass, bit for bit (numpy without numba).

        A study judges every residual this way; the two steps allocate four arrays of the residual's size.
        """
        t = np.asarray(t)
        r = np.asarray(r, float)
        sel = self._window_mask(t)
        idx = np.flatnonzero(sel)
        live = np.flatnonzero(t >= self.commissioning[1] - 1e-9)
        contiguous = idx[-1] - idx[0] + 1 == idx.size
        if r.ndim == 3 and r.shape[1] == t.size and t.size > 1 and contiguous and r.shape[2] > 0:
            from ..compiled.statistics import standardized_statistic

            dt = float(np.median(np.diff(t)))
            w = max(1, int(round(self.window / dt)))
            out = standardized_statistic(r, idx[0], idx[-1] + 1, live[0] if live.size else t.size, w,
                                         self.scale_floor, baseline, self.statistic, self.drift)
            if out is not None:
                return out
        return self.statistic_of(t, self.standardize(t, r, baseline))

    def rebaselined(self, t, r, baseline, changes, pause):
        """The residual ``r`` ``(B, N, n_r)`` as a detector that re-baselines after known set-point changes sees it.

        For each change at ``ts`` in ``changes`` [s]: over ``[ts, ts + pause)`` monitoring pauses (the residual
        is held at the baseline's mean, so its standardised value is 0), the mean of the residual over the
        pause's second half, ``[ts + pause / 2, ts + pause)``, becomes the baseline's mean from ``ts + pause``
        on (per run and channel; the baseline's scale is kept).  An attack during a pause is not seen until it
        ends, the price of the re-estimate.  ``baseline`` is the fixed ``(mean, std)`` of :meth:`baseline`.
        """
        t = np.asarray(t)
        r = np.array(r, float)
        mean0 = np.asarray(baseline[0], float)
        for ts in changes:
            hold = (t >= ts - 1e-9) & (t < ts + pause - 1e-9)
            est = (t >= ts + pause / 2 - 1e-9) & (t < ts + pause - 1e-9)
            after = t >= ts + pause - 1e-9
            if est.any():  # (a pause that the run's end cuts short has nothing after it to re-baseline)
                r[:, after, :] -= r[:, est, :].mean(axis=1, keepdims=True) - mean0
            r[:, hold, :] = mean0
        return r

    def baseline(self, t, r):
        """A fixed baseline ``(mean, std)``, each ``(n_r,)``: the commissioning window of all runs ``r`` pooled."""
        sel = self._window_mask(t)
        seg = np.asarray(r, float)[:, sel, :].reshape(-1, np.shape(r)[2])
        return seg.mean(axis=0), seg.std(axis=0)

    def statistic_of(self, t, r_std):
        """The statistic ``(B, N)`` of standardised residuals; for ``"cusum"`` without re-arming.

        Before the end of commissioning the statistic is 0 (not monitored).
        The first crossing of any threshold by the returned CUSUM is also the
        first alarm of the re-arming CUSUM, so per-run maxima calibrate both.
        """
        t = np.asarray(t)
        norm = np.sqrt(np.mean(np.asarray(r_std) ** 2, axis=2))
        live = t >= self.commissioning[1] - 1e-9
        if self.statistic == "rms":
            # causal moving RMS over the last `window` seconds; the window may reach back into the
            # (attack-free, centred) commissioning samples, so it is full from the first monitored sample
            dt = float(np.median(np.diff(t)))
            N = norm.shape[1]
            w = max(1, int(round(self.window / dt)))
            c = np.cumsum(np.pad(norm ** 2, ((0, 0), (1, 0))), axis=1)
            # sample k (1-based) sums c[k] - c[max(k - w, 0)] over k - max(k - w, 0) samples (slices, in place)
            out = c[:, 1:] - np.concatenate([np.repeat(c[:, :1], min(w, N), axis=1), c[:, 1:max(N - w + 1, 1)]],
                                            axis=1)
            k = np.arange(1, N + 1)
            out /= k - np.maximum(k - w, 0)
            np.sqrt(out, out=out)
            out[:, ~live] = 0.0
            return out
        z = np.where(live[None, :], norm, 0.0)
        if self.statistic == "norm":
            return z
        g = np.zeros_like(z)
        acc = np.zeros(z.shape[0])
        for k in range(z.shape[1]):
            if live[k]:
                acc = np.maximum(0.0, acc + z[:, k] - self.drift)
            g[:, k] = acc
        return g

    def alarms(self, t, r_std, thresholds):
        """Alarm events ``(B, N, H)`` for thresholds ``(H,)``; a re-arming CUSUM resets after each."""
        h = np.atleast_1d(np.asarray(thresholds, float))
        if self.statistic != "cusum":
            s = self.statistic_of(t, r_std)
            return s[:, :, None] > h[None, None, :]
        t = np.asarray(t)
        live = t >= self.commissioning[1] - 1e-9
        z = np.sqrt(np.mean(np.asarray(r_std) ** 2, axis=2))
        B, N = z.shape
        out = np.zeros((B, N, h.size), dtype=bool)
        acc = np.zeros((B, h.size))
        for k in range(N):
            if not live[k]:
                continue
            acc = np.maximum(0.0, acc + z[:, k, None] - self.drift)
            fire = acc > h[None, :]
            out[:, k] = fire
            acc = np.where(fire, 0.0, acc)
        return out


def monitored_max(t, stat, t_from, t_to=None):
    """Per-run maximum of a statistic ``(B, N)`` over ``[t_from, t_to)`` (``t_to=None``: to the end)."""
    t = np.asarray(t)
    sel = t >= t_from - 1e-9
    if t_to is not None:
        sel &= t < t_to - 1e-9
    idx = np.flatnonzero(sel)
    if not idx.size:
        raise ValueError(f"no sample in [{t_from:g}, {t_to}) to monitor")
    stat = np.asarray(stat)
    if idx[-1] - idx[0] + 1 == idx.size:  # increasing times: one stretch, read in place (the same maxima)
        return stat[:, idx[0]:idx[-1] + 1].max(axis=1)
    return stat[:, sel].max(axis=1)


#: Relative distance below which calibration maxima are one value (:func:`calibrate_threshold`).
TIE_RTOL = 1e-6


def calibrate_threshold(null_maxima, target_far):
    """Smallest threshold whose false-alarm fraction on attack-free runs is at most ``target_far``.

    A run raises a false alarm when its maximum exceeds the threshold.  With
    ``n`` runs, ``floor(target_far * n)`` of them may exceed it.  Maxima within
    ``TIE_RTOL`` (relative) of the chosen one count as equal to it: the
    threshold is then set just above all of them, so that round-off does not
    decide which attack-free runs alarm.

    Parameters
    ----------
    null_maxima : array_like, shape (n,)
        Each attack-free calibration run's maximum statistic.
    target_far : float
        The false-alarm probability per run, in ``(0, 1)``.

    Returns
    -------
    float
        The threshold (at least :attr:`Evaluation.threshold_floor`).

    Raises
    ------
    ValueError
        If ``target_far`` is outside ``(0, 1)`` or there are fewer than
        ``1 / target_far`` runs (the target cannot be resolved).
    """
    m = np.sort(np.asarray(null_maxima, float))[::-1]
    if not 0 < target_far < 1:
        raise ValueError(f"calibration.target_far must lie in (0, 1) (got {target_far!r})")
    if m.size * target_far < 1 - 1e-12:
        raise ValueError(f"calibration.n_runs: {m.size} attack-free runs cannot resolve a false-alarm "
                         f"probability of {target_far:g}; need at least {int(np.ceil(1 / target_far))}")
    h = float(m[int(np.floor(target_far * m.size + 1e-9))])
    # maxima equal to it up to round-off (a statistic the noise does not move, e.g. a residual that cancels the
    # measurement noise exactly) are one value: the threshold goes above all of them, or round-off would decide
    # which attack-free runs alarm
    tol = TIE_RTOL * max(1.0, abs(h))
    tied = m[np.abs(m - h) <= tol]
    return float(tied.max() + tol) if tied.size > 1 else h


def roc_from_maxima(null_maxima, attack_maxima, n_thresholds=400):
    """ROC from per-run maxima of a statistic over the same window of attack-free and attacked runs.

    A run raises an alarm at threshold ``h`` when its maximum exceeds ``h``.
    Returns ``(thresholds, pfa, pd)`` with thresholds decreasing from
    ``+inf`` to ``-inf`` (so the curve runs from ``(0, 0)`` to ``(1, 1)``).
    """
    s0 = np.asarray(null_maxima, float)
    s1 = np.asarray(attack_maxima, float)
    cand = np.unique(np.concatenate([s0, s1]))
    if cand.size > n_thresholds:
        cand = np.unique(np.quantile(cand, np.linspace(0, 1, n_thresholds)))
    # a threshold just below each candidate makes the runs reaching it count as alarms
    h = np.concatenate([[np.inf], np.nextafter(cand, -np.inf)[::-1], [-np.inf]])
    pfa = (s0[:, None] > h[None, :]).mean(axis=0)
    pd = (s1[:, None] > h[None, :]).mean(axis=0)
    return h, pfa, pd


def roc_curve(t, ev: Evaluation, r_null, r_attack, t_from, t_to, n_thresholds=400):
    """ROC of a detector from residuals of attack-free and attacked runs over ``[t_from, t_to)``.

    Both probabilities are measured on the same window: the false-alarm
    probability is the fraction of attack-free runs whose statistic exceeds
    the threshold in it, the detection probability that of attacked runs;
    a detector blind to the attack has an AUC of 0.5.  (For the CUSUM the
    statistic is taken without re-arming: the first crossing is the same.)

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    ev : Evaluation
        The statistic and its commissioning window.
    r_null, r_attack : array_like, shape (B, N, n_r)
        Residuals of the attack-free and the attacked runs.
    t_from, t_to : float
        The window both probabilities are measured on [s].
    n_thresholds : int
        At most this many thresholds, at quantiles of the runs' maxima.

    Returns
    -------
    thresholds, pfa, pd : numpy.ndarray
        As :func:`roc_from_maxima`: thresholds decreasing, with the false-alarm and detection
        probabilities at each.
    """
    s0 = monitored_max(t, ev.standardized_statistic(t, r_null), t_from, t_to)
    s1 = monitored_max(t, ev.standardized_statistic(t, r_attack), t_from, t_to)
    return roc_from_maxima(s0, s1, n_thresholds)


def reduce_statistic(t, stat, t1, onset, end, early_end, fault_start=None):
    """What the scores need of one detector's statistic ``(B, N)``, per run.

    ``max_monitored`` over ``[t1, end of run]`` (false alarms, calibration),
    ``max_pre`` over ``[t1, onset)``, ``max_window`` over ``[onset, end)``,
    ``max_early`` over ``[onset, early_end)``, and ``stat_window``, the
    statistic itself over ``[onset, end)`` (detection delay at any threshold).
    With a fault beginning at ``fault_start``, also ``max_healthy`` over
    ``[t1, fault_start)`` (the false alarms of a run with a fault) and
    ``max_fault`` over ``[fault_start, end of run]`` (its detection).
    """
    t = np.asarray(t)
    stat = np.asarray(stat)
    win = (t >= onset - 1e-9) & (t < end - 1e-9)
    out = {"max_monitored": monitored_max(t, stat, t1),
           "max_window": monitored_max(t, stat, onset, end),
           "max_early": monitored_max(t, stat, onset, early_end),
           "stat_window": stat[:, win]}
    pre = (t >= t1 - 1e-9) & (t < onset - 1e-9)
    # no sample between commissioning and the onset: nothing there to alarm on
    out["max_pre"] = monitored_max(t, stat, t1, onset) if pre.any() else np.zeros(stat.shape[0])
    if fault_start is not None:
        healthy = (t >= t1 - 1e-9) & (t < fault_start - 1e-9)
        out["max_healthy"] = monitored_max(t, stat, t1, fault_start) if healthy.any() else np.zeros(stat.shape[0])
        out["max_fault"] = monitored_max(t, stat, max(fault_start, t1))
    return out


def auc(pfa, pd):
    """Area under a ROC curve given as arrays sorted by increasing ``pfa`` (trapezoidal rule).

    Parameters
    ----------
    pfa, pd : array_like
        False-alarm and detection probabilities, as :func:`roc_curve` gives.

    Returns
    -------
    float
        The area, in ``[0, 1]``.
    """
    order = np.lexsort((pd, pfa))
    x, y = np.asarray(pfa)[order], np.asarray(pd)[order]
    return float(np.sum(np.diff(x) * (y[1:] + y[:-1]) / 2))
