"""Detection delay against the mean time between false alarms, with Lorden's worst case over the onset times
(Basseville & Nikiforov 1993, sec. 4.4 and 6.3), from a study that sweeps the attack's onset."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..stats import binomial_interval

__all__ = ["ONSET", "lorden_table"]

#: The swept column that holds the attack's onset.
ONSET = "attack.onset"


def lorden_table(tradeoff, by=ONSET):
    """Per detector and calibration target: the worst mean delay over the onsets, against the false alarms.

    Lorden's delay of a change detector is ``sup_nu ess sup E[(T - nu)+ | F_nu, T >= nu]``: the worst, over the
    onset ``nu`` and the history before it, of the mean delay of an alarm that had not come before the onset.
    It is estimated here as the largest, over the study's onset times (the cases of column ``by``), of the mean
    delay of the runs that had not alarmed before the onset (``delay_mean_censored`` of the trade-off table):
    the history is searched only as far as the runs' own noise before each onset goes, so the figure is a lower
    bound of Lorden's delay; a run that missed the attack counts as the attack's whole window, a lower bound
    again where any did (``censored``).  The false alarms are the attack-free runs' at the same threshold, as a
    rate per hour of monitored operation and its mean time between false alarms (``mtbfa_hours``: a Poisson
    process of alarms whose per-run probability is the false-alarm rate).

    Parameters
    ----------
    tradeoff : pandas.DataFrame
        A study's ``tradeoff.csv`` (with ``delay_mean_censored``, ``censored_rate`` and ``monitored``).
    by : str
        The column of the onset times.

    Returns
    -------
    pandas.DataFrame
        One row per condition (the other swept fields, as columns), detector and target: ``detector``,
        ``target_far``, ``far``, ``far_per_hour``, ``mtbfa_hours`` with ``mtbfa_hours_lo``
        (from the upper end of the false-alarm rate's 95 % interval: ``inf`` is "no false alarm seen"),
        ``lorden_delay``, ``worst_onset``, ``onsets`` (how many) and ``censored``; empty where the table cannot
        give them.
    """
    need = {"detector", "target_far", "far", "delay_mean_censored", "censored_rate", "monitored", by}
    if tradeoff is None or not len(tradeoff) or not need <= set(tradeoff.columns):
        return pd.DataFrame()
    # the other swept fields are conditions of their own (a field swept together with the onset, as its end, is not)
    from ..spec import swept_columns

    onsets = tradeoff[by].nunique()
    keys = [c for c in swept_columns(tradeoff) if c != by and not (
        tradeoff[c].nunique() == onsets and (tradeoff.groupby(by)[c].nunique() == 1).all())]
    rows = []
    for group, g in tradeoff.groupby(keys + ["detector", "target_far"], sort=False):
        *cond, det, tgt = group
        g = g[np.isfinite(g["delay_mean_censored"].astype(float))]
        if not len(g):
            continue
        worst = g.loc[g["delay_mean_censored"].astype(float).idxmax()]
        far = float(g["far"].astype(float).max())
        hours = float(g["monitored"].astype(float).min()) / 3600.0
        rate = float(-np.log1p(-min(far, 1.0 - 1e-16)) / hours) if hours > 0 else np.nan
        n = int(g["n_free"].min()) if "n_free" in g else 0
        hi = binomial_interval(round(far * n), n)[1] if n else np.nan  # the rate's upper end: MTBFA's lower
        rate_hi = float(-np.log1p(-min(hi, 1.0 - 1e-16)) / hours) if hours > 0 and np.isfinite(hi) else np.nan
        rows.append({**dict(zip(keys, cond, strict=True)), "detector": det, "target_far": float(tgt), "far": far,
                     "far_per_hour": rate,
                     "mtbfa_hours": np.inf if rate == 0 else 1.0 / rate,
                     "mtbfa_hours_lo": 1.0 / rate_hi if rate_hi and np.isfinite(rate_hi) else np.nan,
                     "lorden_delay": float(worst["delay_mean_censored"]), "worst_onset": float(worst[by]),
                     "onsets": int(g[by].nunique()), "censored": bool((g["censored_rate"].astype(float) > 0).any())})
    out = pd.DataFrame(rows)
    out.attrs["conditions"] = keys  # the columns that name a condition
    return out
