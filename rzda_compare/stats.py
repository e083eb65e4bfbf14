"""Uncertainty of the scores: binomial intervals for rates, bootstrap intervals for medians and AUCs.

Every rate in a study's ``summary.csv`` is a count of runs out of a number
of runs (false alarms, misses); its interval is the exact binomial
(Clopper-Pearson) interval [1]_.  The median detection delay and the AUC are
not counts; their intervals come from a seeded percentile bootstrap [3]_,
which resamples the runs with replacement as they were drawn: two independent
samples each on its own (stratified), a study's attack-free and attacked run
``i``, which share their noise, together (paired).  :func:`calibration_note`
says when a calibration has too few runs to certify its false-alarm target.

All functions are pure: the bootstrap draws from a
``numpy.random.Generator`` built from the ``seed`` it is given, so the same
inputs and seed give the same bytes.

References
----------
.. [1] C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits illustrated in the case
   of the binomial", Biometrika 26 (1934) 404-413.
.. [2] E. B. Wilson, "Probable inference, the law of succession, and statistical inference",
   J. Amer. Statist. Assoc. 22 (1927) 209-212.
.. [3] B. Efron, R. J. Tibshirani, *An Introduction to the Bootstrap*, Chapman & Hall (1993), ch. 13
   (percentile intervals).
.. [4] D. Bamber, "The area above the ordinal dominance graph and the area below the receiver operating
   characteristic graph", J. Math. Psychol. 12 (1975) 387-415 (AUC = Mann-Whitney statistic).
.. [5] B. D. Jovanovic, P. S. Levy, "A look at the rule of three", Amer. Statist. 51 (1997) 137-139.
"""

from __future__ import annotations

import numpy as np
from scipy import stats as _st

__all__ = ["BINOMIAL_METHODS", "INTERVALS", "binomial_interval", "bootstrap_interval", "median_interval",
           "mean_interval", "rank_auc", "auc_interval", "certifiable_far", "runs_to_certify", "calibration_note"]

BINOMIAL_METHODS = ("clopper_pearson", "wilson")

#: What the ``_lo`` / ``_hi`` columns of a study's summary are, in words (for tables and figure captions).
INTERVALS = ("95 % intervals: exact binomial (Clopper-Pearson) for the rates, percentile bootstrap over runs "
             "for the median delay and the AUCs")

#: Most resampled numbers held at once by :func:`bootstrap_interval` (the resamples are drawn in
#: blocks of rows below this size; the block size depends on the sample sizes only).
_BLOCK = 1 << 22


def _check_level(level):
    if not (isinstance(level, (int, float, np.floating)) and 0 < level < 1):
        raise ValueError(f"level must lie in (0, 1), e.g. 0.95 (got {level!r})")


def binomial_interval(k, n, level=0.95, method="clopper_pearson"):
    """Two-sided confidence interval for a proportion observed as ``k`` successes in ``n`` trials.

    Parameters
    ----------
    k : int or array_like of int
        Successes (false alarms, missed attacks), ``0 <= k <= n``.
    n : int or array_like of int
        Trials (runs), ``n >= 1``; broadcast against ``k``.
    level : float
        Confidence level in ``(0, 1)``.
    method : {"clopper_pearson", "wilson"}
        ``"clopper_pearson"`` (default): the exact interval [1]_, from quantiles of the beta
        distribution; its coverage is at least ``level`` for every true proportion.
        ``"wilson"``: the score interval without continuity correction [2]_; shorter, its coverage is
        ``level`` on average only.

    Returns
    -------
    lo, hi : float or ndarray
        Bounds in ``[0, 1]``; floats when ``k`` and ``n`` are scalars.  ``lo = 0`` when ``k = 0`` and
        ``hi = 1`` when ``k = n`` (exactly, for both methods).

    Raises
    ------
    ValueError
        If ``k`` or ``n`` is not a whole number, ``n < 1``, ``k < 0`` or ``k > n``, ``level`` is
        outside ``(0, 1)`` or ``method`` is unknown.

    Notes
    -----
    Clopper-Pearson: ``lo = B^{-1}(a/2; k, n-k+1)``, ``hi = B^{-1}(1-a/2; k+1, n-k)`` with
    ``a = 1 - level`` and ``B^{-1}`` the beta quantile (``scipy.stats.beta.ppf``).  With no success
    in ``n`` trials, ``hi = 1 - (a/2)^(1/n)``.

    References
    ----------
    .. [1] Clopper, Pearson, Biometrika 26 (1934) 404-413.
    .. [2] Wilson, J. Amer. Statist. Assoc. 22 (1927) 209-212.

    Examples
    --------
    >>> lo, hi = binomial_interval(0, 100)
    >>> print(f"{lo:.4f} {hi:.4f}")
    0.0000 0.0362
    >>> lo, hi = binomial_interval([3, 0], [100, 50], method="wilson")
    >>> lo.shape
    (2,)
    """
    if method not in BINOMIAL_METHODS:
        raise ValueError(f"method must be one of {list(BINOMIAL_METHODS)} (got {method!r})")
    _check_level(level)
    scalar = np.ndim(k) == 0 and np.ndim(n) == 0
    k_arr, n_arr = np.broadcast_arrays(np.asarray(k, float), np.asarray(n, float))
    if not (np.all(np.isfinite(k_arr)) and np.all(k_arr == np.round(k_arr))
            and np.all(np.isfinite(n_arr)) and np.all(n_arr == np.round(n_arr))):
        raise ValueError(f"k and n must be whole numbers (got k={np.asarray(k).tolist()}, "
                         f"n={np.asarray(n).tolist()})")
    if np.any(n_arr < 1):
        raise ValueError(f"n must be >= 1 trial (got n={np.asarray(n).tolist()})")
    if np.any(k_arr < 0) or np.any(k_arr > n_arr):
        raise ValueError(f"k must satisfy 0 <= k <= n (got k={np.asarray(k).tolist()}, n={np.asarray(n).tolist()})")
    a = 1.0 - level
    if method == "clopper_pearson":
        with np.errstate(invalid="ignore", divide="ignore"):
            lo = _st.beta.ppf(a / 2, k_arr, n_arr - k_arr + 1)
            hi = _st.beta.ppf(1 - a / 2, k_arr + 1, n_arr - k_arr)
    else:
        z = _st.norm.ppf(1 - a / 2)
        p = k_arr / n_arr
        den = 1 + z * z / n_arr
        centre = (p + z * z / (2 * n_arr)) / den
        half = z / den * np.sqrt(p * (1 - p) / n_arr + z * z / (4 * n_arr * n_arr))
        lo, hi = np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
    lo = np.where(k_arr == 0, 0.0, lo)
    hi = np.where(k_arr == n_arr, 1.0, hi)
    if scalar:
        return float(lo), float(hi)
    return lo, hi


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
    return bootstrap_interval(lambda r: np.median(r, axis=1), x, n_boot=n_boot, level=level, seed=seed)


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


_CODED_AUC = []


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
    if not _CODED_AUC:
        try:
            from numba import njit
        except ImportError:
            _CODED_AUC.append(None)
        else:
            _CODED_AUC.append(njit(cache=True, nogil=True)(_coded_auc_loop))
    return _CODED_AUC[0]


def certifiable_far(n_runs, level=0.95):
    """Smallest false-alarm rate ``n_runs`` attack-free runs can certify: the bound with no false alarm.

    The one-sided Clopper-Pearson upper bound at ``level`` with 0 false alarms in ``n`` runs,
    ``1 - (1 - level)^(1/n)`` (about ``3 / n`` at 95 %: the rule of three, Jovanovic & Levy 1997).  Whatever
    threshold a calibration chooses, it cannot show a false-alarm rate below this.

    Parameters
    ----------
    n_runs : int
        Attack-free runs.
    level : float
        Confidence level of the one-sided bound.

    Returns
    -------
    float
        The bound.

    Examples
    --------
    >>> print(f"{certifiable_far(300):.5f}")
    0.00994
    """
    _check_level(level)
    n = np.asarray(n_runs, float)
    if np.any(n < 1):
        raise ValueError(f"n_runs must be >= 1 (got {np.asarray(n_runs).tolist()})")
    out = -np.expm1(np.log1p(-level) / n)
    return float(out) if np.ndim(out) == 0 else out


def runs_to_certify(target_far, level=0.95):
    """Fewest attack-free runs whose :func:`certifiable_far` is at most ``target_far``.

    ``ceil(ln(1 - level) / ln(1 - target_far))``: 299 runs for 0.01 and 59 for 0.05 at 95 %.

    Parameters
    ----------
    target_far : float
        The false-alarm rate to certify, in ``(0, 1)``.
    level : float
        Confidence level of the one-sided bound.

    Returns
    -------
    int
        The number of runs.

    Examples
    --------
    >>> runs_to_certify(0.01), runs_to_certify(0.05)
    (299, 59)
    """
    _check_level(level)
    if not 0 < target_far < 1:
        raise ValueError(f"target_far must lie in (0, 1) (got {target_far!r})")
    n = max(1, int(np.ceil(np.log1p(-level) / np.log1p(-target_far))))
    while n > 1 and certifiable_far(n - 1, level) <= target_far:  # guard against round-off in the ratio
        n -= 1
    while certifiable_far(n, level) > target_far:
        n += 1
    return n


def calibration_note(n_runs, target_far, level=0.95):
    """``""`` when ``n_runs`` calibration runs can certify ``target_far``, else one sentence saying why not.

    Rule: the calibration resolves its target when :func:`certifiable_far`, the one-sided
    ``level`` upper bound on the false-alarm rate with *no* false alarm in ``n_runs`` runs, is at
    most ``target_far``.  Otherwise no threshold set from these runs can show, at ``level``, that
    its false-alarm rate is at most the target, even though :func:`rzda_compare.metrics.calibrate_threshold`
    accepts any ``n_runs >= 1 / target_far``.

    Parameters
    ----------
    n_runs : int
        Attack-free calibration runs.
    target_far : float
        The calibration's false-alarm target.
    level : float
        Confidence level of the one-sided bound.

    Returns
    -------
    str
        ``""``, or the sentence.

    Examples
    --------
    >>> calibration_note(300, 0.01)
    ''
    >>> calibration_note(20, 0.05)  # doctest: +NORMALIZE_WHITESPACE
    'calibration.n_runs = 20 attack-free runs cannot resolve target_far = 0.05: even with no false
    alarm the one-sided 95 % upper bound on the false-alarm rate is 0.139; at least 59 runs are needed'
    """
    bound = certifiable_far(n_runs, level)
    if bound <= target_far:
        return ""
    return (f"calibration.n_runs = {int(n_runs)} attack-free runs cannot resolve target_far = {target_far:g}: "
            f"even with no false alarm the one-sided {100 * level:g} % upper bound on the false-alarm rate is "
            f"{bound:.3g}; at least {runs_to_certify(target_far, level)} runs are needed")
