"""What a defender means by "the detector holds": operating requirements, attributable detections, one verdict.

A study states its operating requirements (:class:`Requirements`): a
false-alarm budget and a detection deadline.  Every attacked run is then in
exactly one of four categories (:data:`OUTCOMES`):

``pre_onset``
    The detector alarmed before the attack began.  That alarm is a false
    alarm (the attack-free twin of the run raises it too: before the onset
    the two runs are the same), not a detection; the run is not asked
    whether it detected the attack.
``detected``
    The first *attributable* alarm at or after the onset came by the run's
    deadline (:func:`run_deadlines`).
``late``
    The first attributable alarm came after the deadline.
``missed``
    No attributable alarm during the attack.

An alarm is *attributable* to the attack when the attack-free twin of the
run (the same run simulated without the attack, with the same noise: common
random numbers) does not alarm at the same sample (:func:`first_attributable`).
Without that rule a detector blind to the attack scores its own false alarms
after the onset as detections.

:func:`verdict` is the one rule that decides, per summary row, whether a
detector holds; tables, maps, the report and the README all call it.  The
deadline and the budget are the two sides of the classical trade-off between
detection delay and false alarms [1]_; the rates are graded with exact
binomial intervals [2]_.

References
----------
.. [1] M. Basseville, I. V. Nikiforov, *Detection of Abrupt Changes: Theory and Application*, Prentice Hall
   (1993), sec. 4.4 and 6.3: detection delay against the mean time between false alarms.
.. [2] C. J. Clopper, E. S. Pearson, Biometrika 26 (1934) 404-413 (the exact binomial interval used to grade).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["OUTCOMES", "GRADES", "VERDICTS", "HOLDS", "Requirements", "first_attributable", "run_deadlines",
           "classify_runs", "verdict", "verdict_rule"]

#: The category of an attacked run (see the module docstring).
OUTCOMES = ("detected", "late", "missed", "pre_onset")

#: A verdict that holds, by what the run counts can certify.
GRADES = ("certified", "consistent")

#: Every verdict of :func:`verdict`, in the order legends list them.
VERDICTS = ("certified", "consistent", "false alarms", "misses", "false alarms, misses", "failed", "skipped")

#: The verdicts under which a detector holds.
HOLDS = frozenset(GRADES)


@dataclass(frozen=True)
class Requirements:
    """A defender's operating requirements: how many false alarms are tolerable, how soon an attack must be seen.

    Parameters
    ----------
    far_budget : float
        Tolerated probability of at least one false alarm in an attack-free run (monitored from the
        end of commissioning to the end of the run), in ``(0, 1)``.
    deadline : float
        Seconds after the attack's onset by which it must be detected (> 0).
    failure_margin : float
        Seconds before the plant's failure event (e.g. an emptied tank) by which it must be detected
        as well, when the plant fails earlier than ``onset + deadline`` (>= 0).
    miss_budget : float
        Largest missed-or-late rate a verdict may *certify* (the upper end of its 95 % interval
        must be within it); observed misses always fail.

    Notes
    -----
    A budget given as a rate per hour of attack-free operation ``lam`` (the mean time between
    false alarms is ``1 / lam`` hours) is the per-run probability ``1 - exp(-lam T / 3600)`` for a
    run monitored ``T`` seconds (:meth:`from_rate`), the Poisson model of [1]_.
    """

    far_budget: float
    deadline: float
    failure_margin: float = 0.0
    miss_budget: float = 0.05

    def __post_init__(self):
        for name in ("far_budget", "miss_budget"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 < v < 1):
                raise ValueError(f"requirements.{name} must lie in (0, 1) (got {v!r})")
        if not (isinstance(self.deadline, (int, float)) and self.deadline > 0 and math.isfinite(self.deadline)):
            raise ValueError(f"requirements.deadline must be a finite number of seconds > 0 (got {self.deadline!r})")
        if not (isinstance(self.failure_margin, (int, float)) and self.failure_margin >= 0):
            raise ValueError(f"requirements.failure_margin must be >= 0 s (got {self.failure_margin!r})")

    @staticmethod
    def per_run(rate_per_hour, monitored_seconds):
        """The per-run false-alarm probability of a Poisson rate ``rate_per_hour`` over ``monitored_seconds``."""
        return float(-math.expm1(-float(rate_per_hour) * float(monitored_seconds) / 3600.0))

    @classmethod
    def from_spec(cls, spec):
        """The requirements of a validated spec (``[requirements]``; see ``studies/README.md`` for the defaults)."""
        req = spec.requirements
        budget = req.far_budget
        if req.far_per_hour is not None:
            monitored = float(spec.sim.horizon) - float(spec.evaluation.commissioning[1])
            budget = cls.per_run(req.far_per_hour, monitored)
        if budget is None:
            budget = float(spec.calibration.target_far)
        return cls(far_budget=float(budget), deadline=float(req.deadline), failure_margin=float(req.failure_margin),
                   miss_budget=float(req.miss_budget))


def first_attributable(stat_attacked, stat_twin, threshold):
    """Index of the first sample where an attacked run alarms and its attack-free twin does not; ``-1`` if none.

    Parameters
    ----------
    stat_attacked, stat_twin : array_like, shape (B, N)
        A detector's statistic (or, for a latched alarm, its alarm state as 0/1) of the attacked runs
        and of their attack-free twins over the same samples (from the onset on); run ``b`` of one
        and of the other share their noise.
    threshold : float
        The alarm threshold: a sample alarms where the statistic exceeds it.

    Returns
    -------
    ndarray of int, shape (B,)

    Examples
    --------
    >>> s0 = np.array([[0.0, 2.0, 2.0, 0.0]])
    >>> first_attributable(np.array([[0.0, 2.0, 2.0, 2.0]]), s0, 1.0)  # the twin alarms at 1 and 2 as well
    array([3])
    >>> first_attributable(s0, s0, 1.0)  # a detector that does not see the attack detects nothing
    array([-1])
    """
    a = np.asarray(stat_attacked, float)
    b = np.asarray(stat_twin, float)
    if a.shape != b.shape:
        raise ValueError(f"attacked and attack-free statistics must have one shape (got {a.shape} and {b.shape}); "
                         "run b of each is the same run with and without the attack")
    own = (a > threshold) & ~(b > threshold)
    return np.where(own.any(axis=1), np.argmax(own, axis=1), -1)


def run_deadlines(onset, requirements: Requirements, failure_times=None, n_runs=None):
    """Per run, the absolute time by which the attack must be detected.

    ``onset + deadline``, or ``failure - failure_margin`` where the plant fails (its
    ``failure_event``, ``nan`` if never) before that.  Never before the onset.
    """
    req = requirements
    due = float(onset) + req.deadline
    if failure_times is None:
        return np.full(int(n_runs or 1), due)
    f = np.asarray(failure_times, float) - req.failure_margin
    return np.where(np.isfinite(f), np.maximum(np.minimum(due, f), float(onset)), due)


def classify_runs(t_alarm, pre_onset, deadlines, onset):
    """The outcome (:data:`OUTCOMES`) and delay of each attacked run.

    Parameters
    ----------
    t_alarm : array_like, shape (B,)
        Time of the first attributable alarm at or after the onset (:func:`first_attributable`), ``nan``
        where there is none.
    pre_onset : array_like of bool, shape (B,)
        Where the run alarmed before the onset.
    deadlines : array_like, shape (B,)
        Absolute deadlines (:func:`run_deadlines`).
    onset : float

    Returns
    -------
    outcome : ndarray of str, shape (B,)
    delay : ndarray, shape (B,)
        Attributable alarm minus onset [s] for ``detected`` and ``late`` runs, ``nan`` otherwise.
    """
    ta = np.asarray(t_alarm, float)
    pre = np.asarray(pre_onset, bool)
    dl = np.asarray(deadlines, float)
    seen = np.isfinite(ta) & ~pre
    outcome = np.where(pre, "pre_onset", np.where(~seen, "missed", np.where(ta <= dl + 1e-9, "detected", "late")))
    delay = np.where(seen, ta - float(onset), np.nan)
    return outcome.astype(object).astype(str), delay


def verdict_rule(far_budget=None, deadline=None, miss_budget=None):
    """The verdict rule in one sentence (for captions), with the study's budgets where given."""
    fb = f" {far_budget:g}" if far_budget is not None and np.isfinite(far_budget) else ""
    dl = f" ({deadline:g} s after the onset, or before the plant fails)" if deadline is not None and \
        np.isfinite(deadline) else ""
    mb = f" {miss_budget:g}" if miss_budget is not None and np.isfinite(miss_budget) else ""
    return (f"A detector holds where no attacked run is missed or late by the deadline{dl} and its held-out "
            f"false-alarm rate is within the budget{fb}; it is certified where the upper ends of the 95 % intervals "
            f"are within the budgets (false alarms{fb}, missed or late{mb}), consistent where only the observed "
            "rates are.")


def _num(row, name, default=np.nan):
    v = row.get(name, default)
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def verdict(summary):
    """Per summary row: does the detector hold, and how surely?  A ``pandas.Series`` of :data:`VERDICTS`.

    The rule, on the study's operating requirements (columns ``far_budget``, ``miss_budget``):

    - ``"skipped"``: the detector cannot run on the plant (status ``skipped``, the reason in ``error``);
    - ``"failed"``: the row's status is not ``ok`` otherwise;
    - ``"misses"``: some attacked run that had not alarmed before the onset was missed or detected
      after its deadline (``missed_or_late > 0``);
    - ``"false alarms"``: the held-out false-alarm rate ``far`` is above ``far_budget``;
      ``"false alarms, misses"``: both;
    - otherwise the detector holds: ``"certified"`` when the upper ends of the 95 % Clopper-Pearson
      intervals are within the budgets (``far_hi <= far_budget`` and ``missed_or_late_hi <=
      miss_budget``), ``"consistent"`` when only the observed rates are (the run counts cannot
      certify it).

    Rows without ``far_budget`` (tables written before requirements existed) use ``target_far``;
    without ``missed_or_late``, the ``missed_rate`` plus ``late_rate``.
    """
    import pandas as pd

    out = []
    for _, row in summary.iterrows():
        if row.get("status", "ok") != "ok":
            out.append("skipped" if row.get("status") == "skipped" else "failed")
            continue
        budget = _num(row, "far_budget")
        if not np.isfinite(budget):
            budget = _num(row, "target_far")
        miss_budget = _num(row, "miss_budget", Requirements.miss_budget)
        unmet = _num(row, "missed_or_late")
        if not np.isfinite(unmet):
            late = _num(row, "late_rate", 0.0)
            unmet = _num(row, "missed_rate", 0.0) + (late if np.isfinite(late) else 0.0)
        far = _num(row, "far")
        fa = not (np.isfinite(far) and far <= budget + 1e-12)
        miss = not (np.isfinite(unmet) and unmet <= 1e-12)
        if fa or miss:
            out.append({(True, False): "false alarms", (False, True): "misses", (True, True): "false alarms, misses"}[
                (fa, miss)])
            continue
        far_hi, unmet_hi = _num(row, "far_hi"), _num(row, "missed_or_late_hi")
        sure = np.isfinite(far_hi) and far_hi <= budget + 1e-12 and np.isfinite(unmet_hi) and \
            unmet_hi <= miss_budget + 1e-12
        out.append("certified" if sure else "consistent")
    return pd.Series(out, index=summary.index, name="verdict", dtype=object)
