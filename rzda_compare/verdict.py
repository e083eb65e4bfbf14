"""What a defender means by "the detector holds": operating requirements, attributable detections, one verdict.

A study states its operating requirements (:class:`Requirements`): a
false-alarm budget and a detection deadline.  Every attacked run is then in
exactly one of four categories (:data:`OUTCOMES`):

``pre_onset``
    The detector alarmed before the attack began.  That alarm is a false
    alarm (the attack-free twin of the run raises it too: before the onset
    the two runs are the same), or, after a fault began, a detection of the
    fault; not a detection of the attack: the run is not asked whether it
    detected the attack.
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
detector holds; tables, maps, the report and the README all call it.  Each
requirement (the false-alarm budget, the missed-or-late budget) is *decided*
from the 95 % Clopper-Pearson interval of its rate [2]_: it passes when the
interval's upper end is within the budget, fails when its lower end is above
it, and is undecided otherwise (:func:`decide`).  So a detector whose true
rate is above a budget passes that requirement with probability at most
2.5 %, and one whose true rate is within it fails with probability at most
2.5 % (:data:`ERROR_RATE`), whatever the number of runs; few runs leave the
requirement undecided instead.  A row passes when both requirements pass,
fails when one fails, and is undecided otherwise.  In a case with a fault,
false alarms are counted before the fault begins; where every attacked run
had alarmed at the fault before the attack began, there is no run left to
ask about the attack (its requirement is ``"moot"``) and the row is decided
``"fault first"`` once its false alarms pass.  The deadline and the
budget are the two sides of the classical trade-off between detection delay
and false alarms [1]_.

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

__all__ = ["OUTCOMES", "DECISIONS", "VERDICTS", "HOLDS", "FAILS", "DECIDED", "DECISION_LEVEL", "ERROR_RATE",
           "Requirements", "first_attributable", "run_deadlines", "classify_runs", "decide", "decisions", "verdict",
           "verdict_rule"]

#: The category of an attacked run (see the module docstring).
OUTCOMES = ("detected", "late", "missed", "pre_onset")

#: The decision on one requirement (:func:`decide`; ``"moot"``: no run is left to ask, see :func:`decisions`).
DECISIONS = ("passes", "fails", "undecided", "moot")

#: Every verdict of :func:`verdict`, in the order legends list them: the row passes, saw a fault before the
#: attack, is undecided, fails on false alarms, on misses or on both, or the detector failed or could not run.
VERDICTS = ("passes", "fault first", "undecided", "false alarms", "misses", "false alarms, misses", "failed",
            "skipped")

#: The verdict under which a detector holds.
HOLDS = frozenset({"passes"})

#: The verdicts of a row decided to fail.
FAILS = frozenset({"false alarms", "misses", "false alarms, misses"})

#: The verdicts of a decided row (more runs would not change them).
DECIDED = HOLDS | FAILS | {"fault first"}

#: The level of the two-sided Clopper-Pearson interval a requirement is decided from (the summary's ``_lo`` and
#: ``_hi`` columns).
DECISION_LEVEL = 0.95

#: The largest probability of a wrong decision on one requirement: passing it when the true rate is above the
#: budget, or failing it when the true rate is within (each tail of the interval).
ERROR_RATE = (1.0 - DECISION_LEVEL) / 2.0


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
        Largest tolerated missed-or-late rate, decided as the false-alarm budget is (:func:`decide`).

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
        if req.far_per_hour is not None:  # over the time monitored for false alarms: to the end, or to a fault
            from .spec.components import fault_start

            fault = fault_start(spec)
            end = float(spec.sim.horizon) if fault is None else fault
            monitored = end - float(spec.evaluation.commissioning[1])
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
    return (f"Each requirement is decided from the 95 % interval of its rate: it passes where the interval's upper "
            f"end is within the budget (false alarms{fb}; attacks missed or seen after the deadline{dl}{mb}), fails "
            f"where its lower end is above, and is undecided otherwise (each wrong decision at most "
            f"{100 * ERROR_RATE:g} % likely). A detector passes where both pass and fails where one fails.")


def _num(row, name, default=np.nan):
    v = row.get(name, default)
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def decide(lo, hi, budget):
    """``"passes"`` where the interval's upper end ``hi`` is within ``budget``, ``"fails"`` where its lower end
    ``lo`` is above it, ``"undecided"`` otherwise (an interval that is not finite, too).

    With the ends of a two-sided Clopper-Pearson interval at :data:`DECISION_LEVEL`, each wrong decision has a
    probability of at most :data:`ERROR_RATE` for any true rate and any number of runs.

    Examples
    --------
    >>> from rzda_compare.stats import binomial_interval
    >>> [decide(*binomial_interval(k, 40), 0.05) for k in (0, 2, 8)]
    ['undecided', 'undecided', 'fails']
    >>> decide(*binomial_interval(0, 80), 0.05)
    'passes'
    """
    lo, hi, budget = float(lo), float(hi), float(budget)
    if np.isfinite(hi) and hi <= budget + 1e-12:
        return "passes"
    if np.isfinite(lo) and lo > budget + 1e-12:
        return "fails"
    return "undecided"


def decisions(summary):
    """Per summary row, the decision on each requirement: a ``DataFrame`` with columns ``false_alarms`` and
    ``misses`` of :data:`DECISIONS` (``""`` where the row's status is not ``ok``).

    False alarms: ``far_lo``, ``far_hi`` against ``far_budget`` (``target_far`` in tables written before
    requirements existed); misses: ``missed_or_late_lo``, ``missed_or_late_hi`` against ``miss_budget``.  A
    table without the intervals leaves the requirement undecided.  A row whose runs are copies of one
    (``runs_alike``: a noise-free case) is decided on its observed rates, which are exact.  In a case with a
    fault (a ``fault_alarm_rate``), misses are ``"moot"`` where every attacked run alarmed before the onset.
    """
    import pandas as pd

    rows = []
    for _, row in summary.iterrows():
        if row.get("status", "ok") != "ok":
            rows.append({"false_alarms": "", "misses": ""})
            continue
        budget = _num(row, "far_budget")
        if not np.isfinite(budget):
            budget = _num(row, "target_far")
        miss_budget = _num(row, "miss_budget", Requirements.miss_budget)
        alike = str(row.get("runs_alike", "")).lower() == "true"  # copies of one run: the rates are exact
        far_lo, far_hi = (_num(row, "far"),) * 2 if alike else (_num(row, "far_lo"), _num(row, "far_hi"))
        unmet_lo, unmet_hi = (_num(row, "missed_or_late"),) * 2 if alike else (
            _num(row, "missed_or_late_lo"), _num(row, "missed_or_late_hi"))
        misses = decide(unmet_lo, unmet_hi, miss_budget)
        if np.isfinite(_num(row, "fault_alarm_rate")) and _num(row, "pre_onset_rate") == 1.0:
            misses = "moot"  # the fault raised the alarm in every attacked run before the attack began
        rows.append({"false_alarms": decide(far_lo, far_hi, budget), "misses": misses})
    return pd.DataFrame(rows, index=summary.index, columns=["false_alarms", "misses"])


def verdict(summary):
    """Per summary row: does the detector hold, decided?  A ``pandas.Series`` of :data:`VERDICTS`.

    - ``"skipped"``: the detector cannot run on the plant (status ``skipped``, the reason in ``error``);
    - ``"failed"``: the row's status is not ``ok`` otherwise;
    - ``"false alarms"``, ``"misses"``, ``"false alarms, misses"``: the requirement(s) named fail
      (:func:`decisions`: the lower end of the rate's 95 % interval is above its budget);
    - ``"passes"``: both requirements pass (the upper ends are within the budgets);
    - ``"fault first"``: false alarms pass, and a fault raised the alarm in every attacked run before the
      attack began (misses ``"moot"``): the detector saw the fault, and no run asks about the attack;
    - ``"undecided"``: otherwise (the runs cannot tell; more runs decide).
    """
    import pandas as pd

    d = decisions(summary)
    out = []
    for (_, row), fa, miss in zip(summary.iterrows(), d["false_alarms"], d["misses"], strict=True):
        if row.get("status", "ok") != "ok":
            out.append("skipped" if row.get("status") == "skipped" else "failed")
        elif fa == "fails" or miss == "fails":
            out.append(", ".join(w for w, x in (("false alarms", fa), ("misses", miss)) if x == "fails"))
        elif miss == "moot":
            out.append("fault first" if fa == "passes" else "undecided")
        else:
            out.append("passes" if fa == miss == "passes" else "undecided")
    return pd.Series(out, index=summary.index, name="verdict", dtype=object)
