"""A detector's scores as metric classes: false alarms, outcomes, delay, damage, AUCs, excursion.

A study scores every detector of a case from one :class:`DetectionRecord`: its threshold, the largest
statistic of its calibration runs and of its attack-free twins, every attacked run's outcome and delay,
the plant's failure times, and the zero dynamics' excursion.  Each score is a :class:`DetectionMetric`
whose :meth:`~DetectionMetric.evaluate` returns its summary columns; :data:`DETECTION_METRICS` are the
package's, in the order of ``summary.csv``'s columns.  A metric of one's own (one class, registered in
the entry-point group ``rzda_compare.metrics`` and named in a study's ``[[metrics]]``) returns one value,
or a value and its interval, and gets the columns ``metric_<label>``, ``..._lo``, ``..._hi`` in the
detector's row, as a :class:`~rzda_compare.metrics.Metric` of the runs does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..base import Hyperparameters
from ..stats import auc_interval, binomial_interval, median_interval, rank_auc

__all__ = ["DetectionRecord", "DetectionMetric", "FalseAlarms", "FalseAlarmsPerHour", "FaultAlarms", "Outcomes",
           "DetectionDelay", "Damage", "AUC", "Excursion", "DETECTION_METRICS", "detection_scores", "interval_columns",
           "rate_columns"]


@dataclass(frozen=True)
class DetectionRecord:
    """One detector's runs of one case, as its scores see them (one entry per run, runs in id order).

    Attributes
    ----------
    threshold : float
        The calibrated threshold.
    calibration, normal : numpy.ndarray
        The largest statistic of each calibration run and of each attack-free twin.
    outcome, delay, t_alarm : numpy.ndarray
        Every attacked run's outcome (:data:`rzda_compare.verdict.OUTCOMES`), detection delay [s] (``nan``
        without an attributable alarm) and first attributable alarm [s].
    coincident : numpy.ndarray
        The attacked runs whose first alarm at or after the onset came with (or after) a twin's.
    failure : numpy.ndarray
        The plant's failure time of each attacked run [s] (``nan``: it did not fail); ``event`` names it.
    window, early : tuple of numpy.ndarray
        ``(attack-free, attacked)`` largest statistic over the evaluation window and the early window.
    excursion : tuple of numpy.ndarray, optional
        ``(at_alarm, max)``: the zero dynamics' excursion at the first attributable alarm and the largest.
    seeds : dict
        ``{score: numpy.random.SeedSequence}`` of the bootstrap intervals.
    level : float
        The level of the rates' intervals: the one the verdict decides from (0.95; higher at each stage of a
        sequential design, :attr:`rzda_compare.study.cases.Case.decision_level`).
    monitored : float
        Seconds of each attack-free run monitored for false alarms (the end of commissioning to the end of
        the run, or to the start of a fault; ``nan``: unknown).
    fault : numpy.ndarray, optional
        In a case with a fault (``role = "fault"``), whether each attack-free twin alarmed after the fault
        began (it detected the fault; ``normal`` then holds each twin's largest statistic before the fault).
    """

    threshold: float
    calibration: np.ndarray
    normal: np.ndarray
    outcome: np.ndarray
    delay: np.ndarray
    t_alarm: np.ndarray
    coincident: np.ndarray
    failure: np.ndarray
    window: tuple
    early: tuple
    event: str | None = None
    excursion: tuple | None = None
    seeds: dict = field(default_factory=dict)
    level: float = 0.95
    monitored: float = float("nan")
    fault: np.ndarray | None = None


def interval_columns(out, name, value, interval):
    """``out[name]``, ``out[name_lo]``, ``out[name_hi]``: a value and its interval as three columns."""
    out[name] = value
    out[f"{name}_lo"], out[f"{name}_hi"] = interval


def rate_columns(out, name, k, n, level=0.95):
    """``k / n`` with its Clopper-Pearson interval at ``level`` (``nan`` without runs)."""
    interval_columns(out, name, *((k / n, binomial_interval(k, n, level)) if n else (np.nan, (np.nan, np.nan))))


def _median(out, name, v, seed):
    v = np.asarray(v, float)
    seen = np.isfinite(v)
    interval_columns(out, name, float(np.median(v[seen])) if seen.any() else np.nan,
                   median_interval(v, seed=seed) if seen.any() else (np.nan, np.nan))


class DetectionMetric(Hyperparameters):
    """Base class of a detector's scores: columns of its row in ``summary.csv`` from a :class:`DetectionRecord`.

    Attributes
    ----------
    unit : str
        The unit of its value (a metric of one's own; the package's name theirs in their columns).
    """

    unit = ""

    def evaluate(self, record: DetectionRecord):
        """``{column: value}`` (the package's), or a value or ``(value, (lo, hi))`` (a metric of one's own)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for the report: the first line of the class docstring."""
        return (type(self).__doc__ or type(self).__name__).strip().splitlines()[0].rstrip(".")


class FalseAlarms(DetectionMetric):
    """False-alarm rates: of the attack-free twins (``far``) and of the calibration runs, with intervals."""

    def evaluate(self, record):
        out = {}
        h = record.threshold
        rate_columns(out, "far", int(np.sum(record.normal > h)), int(record.normal.size), record.level)
        rate_columns(out, "far_calibration", int(np.sum(record.calibration > h)), int(record.calibration.size))
        return out


class Outcomes(DetectionMetric):
    """The attacked runs' outcomes as rates: detected, late, missed, before the onset, missed or late, coincident.

    Counted over all attacked runs (``detected_rate + late_rate + missed_rate + pre_onset_rate = 1``);
    ``missed_or_late``, what the verdict reads, over the runs that had not alarmed before the onset.
    """

    def evaluate(self, record):
        out = {}
        n = int(record.outcome.size)
        counts = {k: int(np.sum(record.outcome == k)) for k in ("detected", "late", "missed", "pre_onset")}
        for k, c in counts.items():
            rate_columns(out, f"{k}_rate", c, n)
        rate_columns(out, "missed_or_late", counts["missed"] + counts["late"], n - counts["pre_onset"], record.level)
        rate_columns(out, "coincident_rate", int(np.sum(record.coincident)), n)
        return out


class DetectionDelay(DetectionMetric):
    """Detection delay over the detected and the late runs (the first attributable alarm): mean, median, max."""

    def evaluate(self, record):
        out = {}
        delay = record.delay
        seen = np.isfinite(delay)
        out["delay_mean"] = float(np.mean(delay[seen])) if seen.any() else np.nan
        interval_columns(out, "delay_median", float(np.median(delay[seen])) if seen.any() else np.nan,
                       median_interval(delay, seed=record.seeds["delay_median"]))
        out["delay_max"] = float(np.max(delay[seen])) if seen.any() else np.nan
        return out


class Damage(DetectionMetric):
    """What the attack achieves against the detector where the plant fails (its failure event, e.g. an emptied tank).

    ``<event>_median``: the median failure time.  ``attack_success_rate``: the plant fails before the
    detector's first attributable alarm (or without one), over all attacked runs.  ``margin_median``: the
    median of failure time minus alarm time over the runs detected before the failure, the time a
    defender has to act.  Both with their 95 % intervals; ``nan`` where no run fails.  Nothing for a
    plant without a failure event.
    """

    def evaluate(self, record):
        if not record.event:
            return {}
        failure, t_alarm = np.asarray(record.failure, float), np.asarray(record.t_alarm, float)
        out = {f"{record.event}_median": float(np.nanmedian(failure)) if np.isfinite(failure).any() else np.nan}
        fails = np.isfinite(failure)
        caught = fails & np.isfinite(t_alarm) & (t_alarm <= failure)
        rate_columns(out, "attack_success_rate", int(np.sum(fails & ~caught)), int(failure.size))
        margin = np.where(caught, failure - t_alarm, np.nan)
        interval_columns(out, "margin_median", float(np.median(margin[caught])) if caught.any() else np.nan,
                       median_interval(margin, seed=record.seeds.get("margin_median")) if caught.any()
                       else (np.nan, np.nan))
        return out


class AUC(DetectionMetric):
    """Area under the ROC of the attacked runs' statistic against the attack-free twins', over the window and early.

    The AUCs compare attack-free and attacked runs of different twin pairs only
    (:func:`rzda_compare.stats.rank_auc` with ``paired=True``), with a percentile bootstrap interval that
    resamples the pairs together.
    """

    def evaluate(self, record):
        out = {}
        for name, (s0, s1) in (("auc", record.window), ("auc_early", record.early)):
            paired = s0.size == s1.size and s0.size >= 2
            value = rank_auc(s0, s1, paired=paired) if s0.size and s1.size else np.nan
            interval_columns(out, name, value, auc_interval(s0, s1, seed=record.seeds[name], paired=paired))
        return out


class Excursion(DetectionMetric):
    """How far the zero dynamics had moved at the first attributable alarm, and at most during the attack (medians).

    ``excursion_at_alarm_median`` over the runs with an attributable alarm, ``excursion_max_median`` over
    all attacked runs, each with its bootstrap interval.
    """

    def evaluate(self, record):
        out = {}
        if record.excursion is None:
            return out
        for name, v in zip(("excursion_at_alarm", "excursion_max"), record.excursion, strict=True):
            _median(out, f"{name}_median", v, record.seeds[name])
        return out


class FaultAlarms(DetectionMetric):
    """Faults detected: the share of attack-free runs that alarm after a fault began (``fault_alarm_rate``).

    In a case with a fault (``role = "fault"`` of ``[[disturbances]]``) an alarm after the fault's start is a
    correct detection of the fault, not a false alarm.  The shipped detectors give one alarm for a fault and an
    attack alike, so this rate also says how often a fault alone raises the alarm an attack would: a detector
    that alarms under both cannot tell them apart from its alarm.  Nothing in a case without a fault.
    """

    def evaluate(self, record):
        if record.fault is None:
            return {}
        out = {}
        rate_columns(out, "fault_alarm_rate", int(np.sum(record.fault)), int(np.size(record.fault)), record.level)
        return out


class FalseAlarmsPerHour(DetectionMetric):
    """False alarms in the field's units: the rate per hour of attack-free operation and the mean time between them.

    A run monitored ``T`` seconds that raises a false alarm with probability ``p`` is, for a Poisson process of
    alarms, one of rate ``lam = -ln(1 - p) 3600 / T`` per hour (Basseville & Nikiforov 1993, sec. 4.4;
    :meth:`rzda_compare.verdict.Requirements.per_run` the other way round); ``far_per_hour`` with the interval
    of ``far`` mapped the same way, ``mtbfa_hours = 1 / far_per_hour`` (``inf`` without false alarm; its
    interval from the rate's ends).  A lower bound only where runs alarm more than once: a run counts one.
    """

    def evaluate(self, record):
        from math import isfinite

        t = float(record.monitored)
        if not (isfinite(t) and t > 0):
            return {}
        h = record.threshold
        k, n = int(np.sum(record.normal > h)), int(record.normal.size)
        if not n:
            return {}
        lo, hi = binomial_interval(k, n, record.level)

        def rate(p):
            return float(-np.log1p(-min(p, 1.0 - 1e-16)) * 3600.0 / t)

        out = {}
        interval_columns(out, "far_per_hour", rate(k / n), (rate(lo), rate(hi)))
        mt = [np.inf if r == 0 else 1.0 / r for r in (rate(k / n), rate(hi), rate(lo))]
        interval_columns(out, "mtbfa_hours", mt[0], (mt[1], mt[2]))
        return out


#: The package's scores of every detector, in the order of their columns in ``summary.csv``.
DETECTION_METRICS = (FalseAlarms(), Outcomes(), DetectionDelay(), Damage(), AUC(), Excursion(),
                     FalseAlarmsPerHour(), FaultAlarms())


def detection_scores(record: DetectionRecord, metrics=DETECTION_METRICS) -> dict:
    """The summary columns of ``metrics`` (default: the package's) on ``record``, in their order."""
    out = {}
    for metric in metrics:
        out.update(metric.evaluate(record))
    return out
