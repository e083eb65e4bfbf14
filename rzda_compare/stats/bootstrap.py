"""Seeded percentile bootstrap intervals: medians, means and the AUC (stratified or paired by run)."""

from __future__ import annotations

import numpy as np
from scipy import stats as _st

from .rates import (
    _BLOCK,
    _check_level,
)


def bootstrap_interval(statistic, *samples, n_boot=2000, level=0.95, seed=0, min_size=2, paired=False):
    """Percentile bootstrap interval of ``statistic(*samples)``, each sample resampled on its own or in pairs.

    Parameters
    ----------
    statistic : callable
        ``statistic(*resampled) -> (B,)``: vectorised over resamples; it receives one array
        ``(B, n_i)`` per sample (row ``b`` is the ``b``-th resample of sample ``i``) and returns one
        value per row.
    *samples : array_like
        One or more 1-D samples of sizes ``n_i``.  Each is resampled with replacement to its own
        size, independently of the others (a stratified bootstrap: the attack-free and the attacked
        runs keep their numbers), unless ``paired``.
    n_boot : int
        Number of resamples (>= 1).
    level : float
        Confidence level in ``(0, 1)``; the interval is the ``(1-level)/2`` and ``(1+level)/2``
        quantiles of the resampled statistic (``numpy.quantile``, linear interpolation).
    seed : int or numpy.random.SeedSequence
        Seed of the ``numpy.random.Generator`` that draws the resamples; the same seed gives the same
        bytes.
    min_size : int
        Smallest sample size with an interval; with a smaller sample the result is ``(nan, nan)``
        (one value resamples to itself: its "interval" would have width 0).
    paired : bool
        Resample the samples together: they must have one size ``n``, entry ``i`` of every sample
        belongs to unit ``i`` (e.g. the attack-free and the attacked run simulated with the same
        noise), and each resample draws ``n`` units, keeping their entries together.

    Returns
    -------
    lo, hi : float
        The bounds, or ``(nan, nan)`` when a sample has fewer than ``min_size`` values or the
        statistic is not finite on every resample.

    Raises
    ------
    ValueError
        If no sample is given, a sample is not 1-D, paired samples differ in size, ``n_boot < 1``,
        ``level`` is outside ``(0, 1)`` or the statistic does not return one value per resample.

    Notes
    -----
    The bootstrap must resample what was drawn independently [3]_: runs simulated in pairs with
    common random numbers are resampled in pairs (``paired=True``); resampling them on their own
    would treat them as independent and, for a statistic that does not depend on the attack, give
    an interval where the paired design measures no variation at all.

    The percentile interval needs no variance formula, but it is only as good as the sample is
    representative: with few runs its coverage falls below ``level``, and it never extends beyond
    the values the statistic takes on resamples of the data (a median delay interval lies within the
    observed delays; an AUC of 1 gives ``[1, 1]``).  The resamples are drawn in blocks of rows whose
    size depends on the sample sizes only, so the result does not depend on the machine.

    References
    ----------
    .. [3] Efron, Tibshirani, *An Introduction to the Bootstrap* (1993), ch. 13.

    Examples
    --------
    >>> x = np.arange(20.0)
    >>> lo, hi = bootstrap_interval(lambda r: r.mean(axis=1), x, seed=1)
    >>> bool(lo < x.mean() < hi)
    True
    """
    if not samples:
        raise ValueError("give at least one sample to resample")
    if int(n_boot) != n_boot or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1 (got {n_boot!r})")
    _check_level(level)
    xs = [np.asarray(s, float) for s in samples]
    for i, x in enumerate(xs):
        if x.ndim != 1:
            raise ValueError(f"sample {i} must be 1-D (got shape {x.shape})")
    if paired and len({x.size for x in xs}) > 1:
        raise ValueError(f"paired samples must have one size (got sizes {[x.size for x in xs]}); entry i of each "
                         "sample belongs to unit i")
    if min(x.size for x in xs) < max(min_size, 1):
        return np.nan, np.nan
    rng = np.random.default_rng(seed)
    n_boot = int(n_boot)
    rows = max(1, _BLOCK // sum(x.size for x in xs))
    values = []
    for start in range(0, n_boot, rows):
        b = min(rows, n_boot - start)
        if paired:
            idx = rng.integers(0, xs[0].size, size=(b, xs[0].size))
            resampled = [x[idx] for x in xs]
        else:
            resampled = [x[rng.integers(0, x.size, size=(b, x.size))] for x in xs]
        v = np.asarray(statistic(*resampled), float)
        if v.shape != (b,):
            raise ValueError(f"statistic must return one value per resample, shape ({b},) (got shape {v.shape}); "
                             "make it reduce along axis 1")
        values.append(v)
    values = np.concatenate(values)
    if not np.all(np.isfinite(values)):
        return np.nan, np.nan
    a = 1.0 - level
    lo, hi = np.quantile(values, [a / 2, 1 - a / 2])
    return float(lo), float(hi)


def median_interval(values, *, n_boot=2000, level=0.95, seed=0):
    """Bootstrap interval of the median of the finite entries of ``values`` (e.g. detection delays [s]).

    Non-finite entries (``nan`` for a missed attack) are dropped before resampling, so the interval
    is that of the median *given* the runs that were detected, as is the median itself.  Fewer than
    two finite values give ``(nan, nan)``.  See :func:`bootstrap_interval` for the other parameters.

    Parameters
    ----------
    values : array_like
        The per-run values; non-finite ones are dropped.
    n_boot, level, seed
        As :func:`bootstrap_interval`.

    Returns
    -------
    lo, hi : float
        The percentile interval of the median.

    Examples
    --------
    >>> lo, hi = median_interval([30.0, 31.0, np.nan, 35.0, 33.0, 29.0], seed=0)
    >>> bool(29.0 <= lo <= 31.0 <= hi <= 35.0)
    True
    """
    x = np.asarray(values, float).ravel()
    x = x[np.isfinite(x)]
    kernel = _compiled(_coded_median_loop)
    if kernel is None:
        return bootstrap_interval(lambda r: np.median(r, axis=1), x, n_boot=n_boot, level=level, seed=seed)
    # resample each value's position among the distinct values (the same draws as resampling the values); a
    # resample's median is then its middle order statistics, counted: numpy's median of the values, exactly
    u, codes = np.unique(x, return_inverse=True)

    def stat(r):
        out = np.empty(r.shape[0])
        kernel(np.ascontiguousarray(r, dtype=np.intp), u, out)
        return out

    return bootstrap_interval(stat, codes, n_boot=n_boot, level=level, seed=seed)


def _coded_median_loop(r, u, out):  # pragma: no cover - compiled
    """Per row of codes ``r`` (positions among the sorted distinct values ``u``): numpy's median of ``u[r]``, the
    middle value, or the mean ((0 + a) + b) / 2 of the two middle ones."""
    m = u.shape[0]
    n = r.shape[1]
    counts = np.zeros(m, np.int64)
    k_lo, k_hi = (n - 1) // 2, n // 2
    for b in range(r.shape[0]):
        counts[:] = 0
        for j in range(n):
            counts[r[b, j]] += 1
        acc = 0
        lo = -1
        hi = -1
        for c in range(m):
            acc += counts[c]
            if lo < 0 and acc > k_lo:
                lo = c
            if acc > k_hi:
                hi = c
                break
        # numpy's median is the mean of the middle values, a sum from 0.0 (so a zero median is +0.0)
        out[b] = 0.0 + u[lo] if n % 2 == 1 else ((0.0 + u[lo]) + u[hi]) / 2


def mean_interval(values, *, n_boot=2000, level=0.95, seed=0):
    """Bootstrap interval of the mean of the finite entries of ``values`` (e.g. gamma over runs).

    Fewer than two finite values give ``(nan, nan)``.  See :func:`bootstrap_interval` for the parameters.

    Examples
    --------
    >>> lo, hi = mean_interval([0.50, 0.52, 0.55, 0.53], seed=0)
    >>> bool(0.50 <= lo <= 0.525 <= hi <= 0.55)
    True
    """
    x = np.asarray(values, float).ravel()
    x = x[np.isfinite(x)]
    return bootstrap_interval(lambda r: r.mean(axis=1), x, n_boot=n_boot, level=level, seed=seed)


def rank_auc(null_maxima, attack_maxima, axis=-1, *, paired=False):
    """AUC as the Mann-Whitney statistic: ``P(attacked > attack-free) + P(tie) / 2``, vectorised.

    Parameters
    ----------
    null_maxima, attack_maxima : array_like
        Per-run maxima of the statistic of attack-free and attacked runs; the runs lie along
        ``axis``, the other axes (e.g. bootstrap resamples) must agree.
    axis : int
        Axis holding the runs.
    paired : bool
        Attack-free and attacked run ``i`` are twins (the same run with and without the attack, with
        the same noise): compare only runs of different pairs.  A twin pair is not a sample of the
        two distributions drawn apart (for a detector that does not see the attack its two maxima
        are equal), so it is left out: the area is over the ``n (n - 1)`` pairs ``i != j``.

    Returns
    -------
    float or ndarray
        The area, in ``[0, 1]``; 0.5 for a detector whose statistic does not depend on the attack.

    Notes
    -----
    With midranks ``R`` of the pooled maxima, ``AUC = (sum R_attacked - n1 (n1 + 1) / 2) / (n0 n1)``
    [4]_.  It equals the trapezoidal area under the empirical ROC curve when every distinct maximum
    is a threshold, as in :func:`rzda_compare.metrics.roc_from_maxima` with up to ``n_thresholds``
    distinct values (beyond that ``roc_from_maxima`` thins the thresholds and its area is
    approximate).  With ``paired`` the twins' own comparisons are subtracted from that count.

    References
    ----------
    .. [4] Bamber, J. Math. Psychol. 12 (1975) 387-415.

    Examples
    --------
    >>> rank_auc([0.0, 1.0], [1.0, 2.0])
    0.875
    >>> rank_auc([0.0, 1.0], [1.0, 2.0], paired=True)  # only (run 0 attacked, run 1 free) and (1, 0) compared
    0.75
    """
    s0 = np.moveaxis(np.asarray(null_maxima, float), axis, -1)
    s1 = np.moveaxis(np.asarray(attack_maxima, float), axis, -1)
    n0, n1 = s0.shape[-1], s1.shape[-1]
    if n0 == 0 or n1 == 0:
        raise ValueError(f"rank_auc needs at least one run of each kind (got {n0} attack-free, {n1} attacked)")
    if paired and (s0.shape != s1.shape or n0 < 2):
        raise ValueError(f"paired rank_auc needs the same number (>= 2) of attack-free and attacked runs "
                         f"(got {n0} and {n1}); run i of each is one twin pair")
    ranks = _st.rankdata(np.concatenate([s0, s1], axis=-1), method="average", axis=-1)
    wins = ranks[..., n0:].sum(axis=-1) - n1 * (n1 + 1) / 2
    if not paired:
        out = wins / (n0 * n1)
    else:
        own = np.sum((s1 > s0) + 0.5 * (s1 == s0), axis=-1)
        out = (wins - own) / (n0 * (n0 - 1))
    return float(out) if np.ndim(out) == 0 else out


def auc_interval(null_maxima, attack_maxima, *, n_boot=2000, level=0.95, seed=0, paired=False):
    """Bootstrap interval of the AUC (:func:`rank_auc`) of attack-free against attacked maxima.

    By default the attack-free and the attacked runs are resampled independently, each to its own
    number (stratified).  With ``paired=True`` run ``i`` of both kinds is one unit (the design of a
    study, whose attack-free and attacked run ``i`` share their noise), resampled together, and the
    area of each resample compares only draws of different units, as :func:`rank_auc` with
    ``paired=True`` does for the estimate.  (Comparing a unit drawn twice with itself would weight
    the twins' own comparisons about twice as much in a resample as in the estimate, and the
    interval could miss its own estimate.)  Fewer than two runs of either kind, or a ``nan``
    maximum, give ``(nan, nan)``.  See :func:`bootstrap_interval` for the parameters; the draws are
    those of resampling the maxima themselves with the same seed.

    Parameters
    ----------
    null_maxima, attack_maxima : array_like
        Per-run maxima of the statistic, attack-free and attacked.
    n_boot, level, seed
        As :func:`bootstrap_interval`.
    paired : bool
        Run ``i`` of both kinds is one unit (twins).

    Returns
    -------
    lo, hi : float
        The percentile interval of the AUC.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> lo, hi = auc_interval(rng.normal(size=100), rng.normal(1.0, size=100), seed=0)
    >>> bool(0.6 < lo < 0.76 < hi < 0.9)
    True
    """
    s0 = np.asarray(null_maxima, float).ravel()
    s1 = np.asarray(attack_maxima, float).ravel()
    if np.isnan(s0).any() or np.isnan(s1).any():
        return np.nan, np.nan
    u, codes = np.unique(np.concatenate([s0, s1]), return_inverse=True)
    # resample each run's position among the pooled distinct values: the same draws as resampling the
    # values, and the statistic then counts instead of sorting
    c0, c1 = codes[:s0.size], codes[s0.size:]
    if not paired:
        return bootstrap_interval(_coded_auc(u.size), c0, c1, n_boot=n_boot, level=level, seed=seed)
    if s0.size != s1.size:
        raise ValueError(f"paired samples must have one size (got sizes {[s0.size, s1.size]}); entry i of each "
                         "sample belongs to unit i")
    own = (s1 > s0) + 0.5 * (s1 == s0)
    whole = _coded_auc(u.size)

    def stat(r0, r1, units):
        b, n = r0.shape
        wins = whole(r0, r1) * (n * n)
        counts = np.bincount((units.astype(np.intp) + n * np.arange(b)[:, None]).ravel(),
                             minlength=b * n).reshape(b, n).astype(float)
        same = counts * counts
        with np.errstate(invalid="ignore", divide="ignore"):
            return (wins - same @ own) / (n * n - same.sum(axis=1))

    return bootstrap_interval(stat, c0, c1, np.arange(s0.size), n_boot=n_boot, level=level, seed=seed, paired=True)


def _coded_auc(m):
    """:func:`rank_auc` along axis 1 of resampled codes (positions ``0 .. m-1`` among the pooled distinct values).

    Per resample, the attack-free counts per code give, for each attacked run, how many attack-free
    runs lie below it and how many tie with it: ``O(B (n0 + n1 + m))`` against the
    ``O(B n log n)`` sort of midranks.
    """

    def stat(r0, r1):
        b, n0 = r0.shape
        n1 = r1.shape[1]
        kernel = _compiled_coded_auc()
        if kernel is not None:  # the same counts, one resample at a time (exact: sums of halves)
            out = np.empty(b)
            kernel(np.ascontiguousarray(r0, dtype=np.intp), np.ascontiguousarray(r1, dtype=np.intp), m, out)
            return out
        c0 = r0.astype(np.intp) + m * np.arange(b)[:, None]
        counts = np.bincount(c0.ravel(), minlength=b * m).reshape(b, m)
        below = np.cumsum(counts, axis=1) - counts
        c1 = r1.astype(np.intp)
        wins = np.take_along_axis(below, c1, axis=1) + 0.5 * np.take_along_axis(counts, c1, axis=1)
        return wins.sum(axis=1) / (n0 * n1)

    return stat



def _coded_auc_loop(r0, r1, m, out):  # pragma: no cover - compiled
    counts = np.zeros(m)
    below = np.zeros(m)
    n0, n1 = r0.shape[1], r1.shape[1]
    for b in range(r0.shape[0]):
        counts[:] = 0.0
        for j in range(n0):
            counts[r0[b, j]] += 1.0
        acc = 0.0
        for c in range(m):
            below[c] = acc
            acc += counts[c]
        wins = 0.0
        for j in range(n1):
            wins += below[r1[b, j]] + 0.5 * counts[r1[b, j]]
        out[b] = wins / (n0 * n1)


def _compiled_coded_auc():
    """:func:`_coded_auc_loop` compiled (numba, cached on disk), or ``None`` without numba."""
    return _compiled(_coded_auc_loop)


_KERNELS = {}


def _compiled(loop):
    """``loop`` compiled (numba, cached on disk; once per process), or ``None`` without numba."""
    if loop not in _KERNELS:
        try:
            from numba import njit
        except ImportError:
            _KERNELS[loop] = None
        else:
            _KERNELS[loop] = njit(cache=True, nogil=True)(loop)
    return _KERNELS[loop]
