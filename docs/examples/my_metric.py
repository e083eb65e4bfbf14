"""Metrics in one class each: how far the attack moves the plant input away from its attack-free twin
(a score of the runs), and how often a detector sees the attack within a minute (a score of a detector).

Register them as an entry point of your package (``[project.entry-points."rzda_compare.metrics"]``,
``input_deviation = "my_metric:InputDeviation"``) or name them ``my_metric:InputDeviation`` and
``my_metric:DetectedWithin`` with ``--allow-imports``.
"""

import numpy as np

from rzda_compare.base import Param
from rzda_compare.metrics import Metric
from rzda_compare.metrics.detection import DetectionMetric
from rzda_compare.stats import binomial_interval


class InputDeviation(Metric):
    """RMS over the attack window of the applied input minus its attack-free twin's."""

    unit = "V"
    reads = ("u_p",)  # recorded for it (the state and what derives from it always are)

    def evaluate(self, group):
        w = group.window
        d = group.attacked["u_p"][:, w] - group.normal["u_p"][:, w]  # (B, N_window, m)
        return np.sqrt(np.mean(d ** 2, axis=(1, 2)))


class DetectedWithin(DetectionMetric):
    """Fraction of the attacked runs a detector sees within its time of the onset (Clopper-Pearson interval)."""

    parameters = {"within": Param(60.0, "how soon after the onset an alarm counts", unit="s", low=0, low_open=True)}
    unit = ""  # a fraction of the runs

    def evaluate(self, record):
        # record.delay: each attacked run's detection delay [s], nan without an attributable alarm
        k, n = int(np.sum(record.delay <= self.within)), int(record.delay.size)
        return k / n, binomial_interval(k, n)
