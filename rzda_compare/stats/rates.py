"""Rates of runs: exact binomial intervals, and what a number of attack-free runs can certify."""

from __future__ import annotations

import functools

import numpy as np
from scipy import stats as _st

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
    if isinstance(k, (int, np.integer)) and isinstance(n, (int, np.integer)) and isinstance(level, float):
        return _scalar_interval(int(k), int(n), level, method)  # a study asks for the same few counts again
    return _interval(k, n, level, method)


@functools.lru_cache(maxsize=4096)
def _scalar_interval(k, n, level, method):
    """:func:`binomial_interval` of whole counts, remembered (an error is raised again, not remembered)."""
    return _interval(k, n, level, method)


def _interval(k, n, level, method):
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


def certifiable_far(n_runs, level=0.95):
    """Smallest false-alarm rate ``n_runs`` attack-free runs can certify: the bound with no false alarm.

    The upper end of the two-sided Clopper-Pearson interval at ``level`` with 0 false alarms in ``n`` runs,
    the interval the verdict decides from (:func:`rzda_compare.verdict.decide`): ``1 - ((1 - level) / 2)^(1/n)``
    (about ``3.7 / n`` at 95 %; the rule of three, Jovanovic & Levy 1997, for the one-sided bound).  Whatever
    threshold a calibration chooses, a verdict on these runs cannot pass a false-alarm budget below this.

    Parameters
    ----------
    n_runs : int
        Attack-free runs.
    level : float
        Confidence level of the two-sided interval.

    Returns
    -------
    float
        The bound.

    Examples
    --------
    >>> print(f"{certifiable_far(300):.5f}")
    0.01222
    """
    _check_level(level)
    n = np.asarray(n_runs, float)
    if np.any(n < 1):
        raise ValueError(f"n_runs must be >= 1 (got {np.asarray(n_runs).tolist()})")
    out = -np.expm1(np.log((1.0 - level) / 2.0) / n)
    return float(out) if np.ndim(out) == 0 else out


def runs_to_certify(target_far, level=0.95):
    """Fewest attack-free runs whose :func:`certifiable_far` is at most ``target_far``: without a false alarm,
    the fewest runs on which the verdict can pass that budget.

    ``ceil(ln((1 - level) / 2) / ln(1 - target_far))``: 368 runs for 0.01 and 72 for 0.05 at 95 %.

    Parameters
    ----------
    target_far : float
        The false-alarm rate to certify, in ``(0, 1)``.
    level : float
        Confidence level of the two-sided interval.

    Returns
    -------
    int
        The number of runs.

    Examples
    --------
    >>> runs_to_certify(0.01), runs_to_certify(0.05)
    (368, 72)
    """
    _check_level(level)
    if not 0 < target_far < 1:
        raise ValueError(f"target_far must lie in (0, 1) (got {target_far!r})")
    n = max(1, int(np.ceil(np.log((1.0 - level) / 2.0) / np.log1p(-target_far))))
    while n > 1 and certifiable_far(n - 1, level) <= target_far:  # guard against round-off in the ratio
        n -= 1
    while certifiable_far(n, level) > target_far:
        n += 1
    return n


def calibration_note(n_runs, target_far, level=0.95):
    """``""`` when ``n_runs`` calibration runs can certify ``target_far``, else one sentence saying why not.

    Rule: the calibration resolves its target when :func:`certifiable_far`, the upper end of the
    ``level`` interval of the false-alarm rate with *no* false alarm in ``n_runs`` runs, is at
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
        Confidence level of the two-sided interval.

    Returns
    -------
    str
        ``""``, or the sentence.

    Examples
    --------
    >>> calibration_note(400, 0.01)
    ''
    >>> calibration_note(20, 0.05)  # doctest: +NORMALIZE_WHITESPACE
    'calibration.n_runs = 20 attack-free runs cannot resolve target_far = 0.05: even with no false
    alarm the upper end of the 95 % interval of the false-alarm rate is 0.168; at least 72 runs are needed'
    """
    bound = certifiable_far(n_runs, level)
    if bound <= target_far:
        return ""
    return (f"calibration.n_runs = {int(n_runs)} attack-free runs cannot resolve target_far = {target_far:g}: "
            f"even with no false alarm the upper end of the {100 * level:g} % interval of the false-alarm rate is "
            f"{bound:.3g}; at least {runs_to_certify(target_far, level)} runs are needed")
