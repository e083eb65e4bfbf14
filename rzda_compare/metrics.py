"""Pure functions that judge runs: alarms, detection time, attack success rate, tracking.

Every detector is judged by the same rules.  Only functions here may use
the attack's onset time; no detector or mitigator sees it.

The alarm rule (paper scenarios): during an attack-free *commissioning
window* ``[t0, t1)`` declared by the spec, the residual's per-channel mean
``b`` and standard deviation ``s`` are learned.  From ``t1`` on, an alarm is
raised at the first sample where any channel satisfies
``|r_j - b_j| > max(n_sigma * s_j, floor_j)``.  The residual's raw size is
not used: under model mismatch the nominal-model residual settles at a bias
of volts without any attack (see the errata in the report and the README).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section V (indices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "AlarmRule", "CommissionedAlarm", "commissioning_baseline", "alarm_exceedance", "alarm_index",
    "alarm_margin", "detection_time",
    "attack_success_rate", "max_tracking_error", "false_alarm",
    "gamma_note", "GAMMA_MIN_EFFECT", "Evaluation", "STATISTICS", "monitored_max", "calibrate_threshold",
    "roc_from_maxima", "roc_curve", "reduce_statistic", "auc",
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


def detection_time(t, alarm_idx, onset):
    """First alarm minus onset [s] per run; ``nan`` when there is no alarm at or after onset.

    Alarms before onset are false alarms: they are counted by
    :func:`false_alarm` and give ``nan`` here.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    alarm_idx : array_like of int, shape (B,)
        First alarm index per run (``-1``: none), as :func:`alarm_index` gives.
    onset : float
        The attack's onset [s].

    Returns
    -------
    numpy.ndarray, shape (B,)
        Delay of the first alarm after the onset [s], ``nan`` without one.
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
    """True where the first alarm came before the attack's onset.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    alarm_idx : array_like of int, shape (B,)
        First alarm index per run (``-1``: none).
    onset : float
        The attack's onset [s].

    Returns
    -------
    numpy.ndarray of bool, shape (B,)
        Whether each run's first alarm precedes the onset.
    """
    t = np.asarray(t)
    idx = np.asarray(alarm_idx)
    return (idx >= 0) & (t[np.clip(idx, 0, len(t) - 1)] < onset - 1e-9)


def attack_success_rate(z_recovered, z_attacked, z_normal):
    """Attack success rate ``gamma = ||z_r - z_n||_inf / ||z_a - z_n||_inf`` (paper §V).

    ``||.||_inf`` is the maximum over time and every component of the
    absolute value.

    Parameters
    ----------
    z_recovered, z_attacked, z_normal : array_like, shape (B, N, n_z) or (N, n_z)
        Zero-dynamics trajectories on the same time grid: with attack and
        recovery, with attack and no recovery, without attack.

    Returns
    -------
    numpy.ndarray, shape (B,) or ()
        ``gamma`` per run: 0 when the recovery undid the attack, 1 when it did
        nothing; ``nan`` where the attack did not move the zero dynamics.
    """
    zr, za, zn = (np.asarray(a, float) for a in (z_recovered, z_attacked, z_normal))
    num = np.max(np.abs(zr - zn), axis=(-2, -1))
    den = np.max(np.abs(za - zn), axis=(-2, -1))
    scale = 1.0 + np.max(np.abs(zn), axis=(-2, -1))
    moved = den > GAMMA_MIN_EFFECT * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(moved, num / np.where(moved, den, 1.0), np.nan)


#: Smallest effect of the attack on the zero dynamics, relative to ``1 + max |z_normal|``, for which
#: ``gamma`` is defined; below it the attack moved nothing and ``gamma`` is ``nan``.
GAMMA_MIN_EFFECT = 1e-9


def gamma_note(z_attacked, z_normal):
    """Why ``gamma`` is ``nan`` per run (``""`` where it is defined)."""
    za, zn = np.asarray(z_attacked, float), np.asarray(z_normal, float)
    den = np.max(np.abs(za - zn), axis=(-2, -1))
    scale = 1.0 + np.max(np.abs(zn), axis=(-2, -1))
    return np.where(den > GAMMA_MIN_EFFECT * scale, "",
                    "undefined: the attack did not move the zero dynamics (max |z_attacked - z_normal| "
                    "below 1e-9 of their size)")


def max_tracking_error(t, y_true, reference, t_from=None, t_to=None):
    """``max |y - r|`` over ``[t_from, t_to)`` and every output, per run (output units).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    y_true : array_like, shape (B, N, p)
        The noise-free outputs of ``B`` runs.
    reference : array_like, shape (N, p)
        The reference.
    t_from, t_to : float, optional
        The interval (default: the whole record).

    Returns
    -------
    numpy.ndarray, shape (B,)
        The largest tracking error of each run (``nan`` for an empty interval).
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
            return (r - mean) / np.maximum(std, self.scale_floor)
        sel = self._window_mask(t)
        seg = r[:, sel, :]
        mean = seg.mean(axis=1, keepdims=True)
        std = np.maximum(seg.std(axis=1, keepdims=True), self.scale_floor)
        return (r - mean) / std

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
        z = np.where(live[None, :], norm, 0.0)
        if self.statistic == "norm":
            return z
        if self.statistic == "rms":
            # causal moving RMS over the last `window` seconds; the window may reach back into the
            # (attack-free, centred) commissioning samples, so it is full from the first monitored sample
            dt = float(np.median(np.diff(t)))
            w = max(1, int(round(self.window / dt)))
            c = np.cumsum(np.pad(norm ** 2, ((0, 0), (1, 0))), axis=1)
            k = np.arange(1, norm.shape[1] + 1)
            lo = np.maximum(k - w, 0)
            return np.where(live[None, :], np.sqrt((c[:, k] - c[:, lo]) / (k - lo)), 0.0)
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
    if not np.any(sel):
        raise ValueError(f"no sample in [{t_from:g}, {t_to}) to monitor")
    return np.asarray(stat)[:, sel].max(axis=1)


def calibrate_threshold(null_maxima, target_far):
    """Smallest threshold whose false-alarm fraction on attack-free runs is at most ``target_far``.

    A run raises a false alarm when its maximum exceeds the threshold.  With
    ``n`` runs, ``floor(target_far * n)`` of them may exceed it.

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
    return float(m[int(np.floor(target_far * m.size + 1e-9))])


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
    s0 = monitored_max(t, ev.statistic_of(t, ev.standardize(t, r_null)), t_from, t_to)
    s1 = monitored_max(t, ev.statistic_of(t, ev.standardize(t, r_attack)), t_from, t_to)
    return roc_from_maxima(s0, s1, n_thresholds)


def reduce_statistic(t, stat, t1, onset, end, early_end):
    """What the scores need of one detector's statistic ``(B, N)``, per run.

    ``max_monitored`` over ``[t1, end of run]`` (false alarms, calibration),
    ``max_pre`` over ``[t1, onset)``, ``max_window`` over ``[onset, end)``,
    ``max_early`` over ``[onset, early_end)``, and ``stat_window``, the
    statistic itself over ``[onset, end)`` (detection delay at any threshold).
    """
    t = np.asarray(t)
    stat = np.asarray(stat)
    win = (t >= onset - 1e-9) & (t < end - 1e-9)
    out = {"max_monitored": monitored_max(t, stat, t1),
           "max_window": monitored_max(t, stat, onset, end),
           "max_early": monitored_max(t, stat, onset, early_end),
           "stat_window": stat[:, win]}
    out["max_pre"] = monitored_max(t, stat, t1, onset) if onset > t1 + 1e-9 else np.zeros(stat.shape[0])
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
