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

from .bootstrap import (
    auc_interval,
    bootstrap_interval,
    mean_interval,
    median_interval,
    rank_auc,
)
from .rates import (
    BINOMIAL_METHODS,
    INTERVALS,
    binomial_interval,
    calibration_note,
    certifiable_far,
    runs_to_certify,
)

__all__ = ["BINOMIAL_METHODS", "INTERVALS", "binomial_interval", "bootstrap_interval", "median_interval",
           "mean_interval", "rank_auc", "auc_interval", "certifiable_far", "runs_to_certify", "calibration_note"]
