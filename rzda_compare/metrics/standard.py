"""Metrics the package ships as plugins (entry-point group ``rzda_compare.metrics``)."""

from __future__ import annotations

import numpy as np

from .plugins import Metric

__all__ = ["OutputDeviation"]


class OutputDeviation(Metric):
    """RMS over the attack window of the measured output minus its attack-free twin's (what the attack shows).

    A stealthy attack keeps it at the level of the measurement noise's differences, which cancel between the
    twins (they share their noise): the value is then what the attack itself moved the measured output by.
    """

    unit = "output units"
    reads = ("y",)

    def evaluate(self, group):
        w = group.window
        d = group.attacked["y"][:, w] - group.normal["y"][:, w]
        return np.sqrt(np.mean(d ** 2, axis=(1, 2)))
