"""The built-in detector scores (rzda_compare.metrics.detection)."""

import numpy as np
import pytest

from rzda_compare.metrics.detection import DetectionRecord, FalseAlarmsPerHour
from rzda_compare.stats import binomial_interval
from rzda_compare.verdict import Requirements


def _record(alarms, n, monitored):
    normal = np.r_[np.full(alarms, 2.0), np.zeros(n - alarms)]
    empty = np.zeros(0)
    return DetectionRecord(threshold=1.0, calibration=np.zeros(10), normal=normal, outcome=empty, delay=empty,
                           t_alarm=empty, coincident=empty, failure=empty, window=(empty, empty),
                           early=(empty, empty), monitored=monitored)


def test_false_alarms_per_hour_invert_the_per_run_probability_of_a_poisson_process():
    """4 of 40 runs of 500 s: the rate whose per-run probability (Requirements.per_run) is 10 %, and its interval
    the same map of the interval of the rate per run; the mean time between false alarms its inverse."""
    out = FalseAlarmsPerHour().evaluate(_record(4, 40, 500.0))
    assert Requirements.per_run(out["far_per_hour"], 500.0) == pytest.approx(0.1, rel=1e-12)
    lo, hi = binomial_interval(4, 40)
    assert Requirements.per_run(out["far_per_hour_lo"], 500.0) == pytest.approx(lo, rel=1e-12)
    assert Requirements.per_run(out["far_per_hour_hi"], 500.0) == pytest.approx(hi, rel=1e-12)
    assert out["mtbfa_hours"] == pytest.approx(1 / out["far_per_hour"])
    assert (out["mtbfa_hours_lo"], out["mtbfa_hours_hi"]) == pytest.approx((1 / out["far_per_hour_hi"],
                                                                           1 / out["far_per_hour_lo"]))
    none = FalseAlarmsPerHour().evaluate(_record(0, 40, 500.0))
    assert none["far_per_hour"] == 0 and none["mtbfa_hours"] == np.inf and np.isfinite(none["mtbfa_hours_lo"])
    assert FalseAlarmsPerHour().evaluate(_record(1, 40, float("nan"))) == {}  # no monitored time: no columns
