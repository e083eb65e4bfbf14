"""Metrics: alarm rule (offline and causal agree), gamma, detection time, emptied tank."""

import numpy as np
import pytest

import rzda_compare as rc


def test_causal_alarm_agrees_with_offline_rule():
    rng = np.random.default_rng(1)
    t = np.arange(0, 1000, 0.5)
    r = rng.normal(size=(4, len(t), 2)) * 0.1 + np.array([2.0, -3.0])
    r[1, t >= 800, 0] += 1.0  # run 1: a step at 800 s
    rule = rc.AlarmRule(window=(400, 700), n_sigma=5, floor=0.05)
    idx = rc.alarm_index(t, r, rule)
    online = rc.CommissionedAlarm(rule, 4)
    first = np.full(4, -1)
    for k, tk in enumerate(t):
        a = online.update(tk, r[:, k])
        first[(first < 0) & a] = k
    np.testing.assert_array_equal(first, idx)
    assert t[idx[1]] == 800.0
    assert rc.detection_time(t, idx, 700.0)[1] == pytest.approx(100.0)


def test_alarm_uses_deviation_from_baseline_not_raw_size():
    t = np.arange(0, 1000, 1.0)
    r = np.full((1, len(t), 2), 3.0)  # a large constant bias is not an alarm
    assert rc.alarm_index(t, r, rc.AlarmRule(window=(100, 500)))[0] == -1


def test_detection_time_nan_for_false_or_missing_alarm():
    t = np.arange(10.0)
    dt = rc.detection_time(t, np.array([-1, 3, 8]), onset=5.0)
    assert np.isnan(dt[0]) and np.isnan(dt[1]) and dt[2] == 3.0
    np.testing.assert_array_equal(rc.false_alarm(t, np.array([-1, 3, 8]), 5.0), [False, True, False])


def test_gamma_definition():
    zn = np.zeros((1, 5, 2))
    za = zn.copy()
    za[0, :, 0] = [0, 1, 2, 4, 8]
    zr = zn.copy()
    zr[0, 2, 1] = -0.4
    assert rc.attack_success_rate(zr, za, zn)[0] == pytest.approx(0.05)
    assert rc.attack_success_rate(za, za, zn)[0] == 1.0


def test_emptied_time_reports_tank():
    t = np.arange(4.0)
    h = np.ones((2, 4, 4))
    h[0, 2:, 3] = 0.0
    times, tank = rc.emptied_time(t, h)
    assert times[0] == 2.0 and tank[0] == 4
    assert np.isnan(times[1]) and tank[1] == 0


def test_bad_alarm_rule():
    with pytest.raises(ValueError, match=r"alarm.window must satisfy 0 <= t0 < t1 \(got \[700, 400\]\)"):
        rc.AlarmRule(window=(700, 400))
