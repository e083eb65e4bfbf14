"""Metrics: alarm rule (offline and causal agree), gamma, detection time, emptied tank."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft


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
    assert rc.alarm_index(t, r, rc.AlarmRule(window=(100, 500), floor=0.05))[0] == -1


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
    times, tank = ft.emptied_time(t, h)
    assert times[0] == 2.0 and tank[0] == 4
    assert np.isnan(times[1]) and tank[1] == 0


def test_bad_alarm_rule():
    with pytest.raises(ValueError, match=r"alarm.window must satisfy 0 <= t0 < t1 \(got \[700, 400\]\)"):
        rc.AlarmRule(window=(700, 400), floor=0.05)


# --- the shared evaluation rule -----------------------------------------------------------------------

from rzda_compare.metrics import (  # noqa: E402
    Evaluation,
    auc,
    calibrate_threshold,
    monitored_max,
    reduce_statistic,
    roc_curve,
)

T = np.arange(0, 100.0, 1.0)  # 1 s samples


def _ev(**kw):
    return Evaluation(commissioning=(10.0, 40.0), **kw)


def test_standardize_uses_each_runs_own_commissioning_mean_and_spread():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(4, T.size, 2)) * [2.0, 0.5] + [[[3.0, -1.0]], [[0.0, 5.0]], [[1.0, 1.0]], [[2.0, 2.0]]]
    ev = _ev()
    z = ev.standardize(T, r)
    sel = (T >= 10) & (T < 40)
    np.testing.assert_allclose(z[:, sel].mean(axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(z[:, sel].std(axis=1), 1, atol=1e-12)
    np.testing.assert_array_equal(ev.standardize(T, r[1:2]), z[1:2])  # a run alone is scored as in a batch
    flat = np.zeros((1, T.size, 1))
    assert np.all(ev.standardize(T, flat) == 0)  # noise-free: the floor, no division by zero


def test_norm_and_rms_statistics():
    z = np.zeros((1, T.size, 2))
    z[0, 50:, 0] = 2.0  # a step of 2 in one channel -> norm sqrt(2)
    s = _ev(statistic="norm").statistic_of(T, z)
    np.testing.assert_allclose(s[0, 50:], np.sqrt(2.0))
    assert np.all(s[0, :50] == 0)
    rms = _ev(statistic="rms", window=5.0).statistic_of(T, z)
    np.testing.assert_allclose(rms[0, 50:55], np.sqrt(2.0 * np.arange(1, 6) / 5.0))  # the window fills up
    np.testing.assert_allclose(rms[0, 55:], np.sqrt(2.0))


@pytest.mark.parametrize("n, window", [(40, 5.0), (40, 40.0), (12, 30.0), (3, 2.0), (2, 9.0)])
def test_the_moving_rms_is_the_root_mean_square_over_the_last_window(n, window):
    t = np.arange(n) * 1.0
    r = np.random.default_rng(n).normal(size=(3, n, 2))
    ev = Evaluation(statistic="rms", window=window, commissioning=(0.0, 1.0))
    norm2 = np.mean(r ** 2, axis=2)
    w = int(window)
    want = np.array([[np.sqrt(norm2[b, max(0, k - w + 1):k + 1].mean()) for k in range(n)] for b in range(3)])
    want[:, t < 1.0] = 0.0  # not monitored before the end of commissioning
    np.testing.assert_allclose(ev.statistic_of(t, r), want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("stat", ["norm", "rms", "cusum"])
@pytest.mark.parametrize("channels", [1, 2, 3, 9])
@pytest.mark.parametrize("fixed", [False, True])
def test_the_compiled_statistic_is_numpys_bit_for_bit(stat, channels, fixed):
    """One pass over the residual (a study judges every one this way) gives standardize + statistic_of's bytes:
    windows of fewer and more than 128 samples (numpy's pairwise blocks), a constant channel (the floor)."""
    rng = np.random.default_rng(channels)
    for n, ts, window in ((41, 1.0, (0.0, 5.0)), (1201, 0.25, (100.0, 200.0)), (4001, 0.25, (300.0, 500.0))):
        t = np.arange(n) * ts
        ev = Evaluation(statistic=stat, window=10.0, commissioning=window)
        r = rng.normal(size=(3, n, channels)) * rng.uniform(0.01, 5.0, channels) + rng.normal(size=channels)
        r[1, :, 0] = 0.3
        base = ev.baseline(t, r) if fixed else None
        want = ev.statistic_of(t, ev.standardize(t, r, base))
        assert np.array_equal(ev.standardized_statistic(t, r, base), want), (n, ts)


def test_cusum_accumulates_and_rearms_after_each_alarm():
    z = np.zeros((1, T.size, 1))
    z[0, 50:, 0] = 3.0  # norm 3, drift 1 -> +2 per sample
    ev = _ev(statistic="cusum", drift=1.0)
    g = ev.statistic_of(T, z)
    np.testing.assert_allclose(g[0, 50:53], [2.0, 4.0, 6.0])
    al = ev.alarms(T, z, [5.0])[0, :, 0]
    # alarms every third sample: 2, 4, 6 > 5 -> alarm, reset, 2, 4, 6 ...
    assert list(np.flatnonzero(al)[:3]) == [52, 55, 58]
    assert np.flatnonzero(al)[0] == 52  # the first alarm


def test_commissioning_is_not_monitored():
    z = np.zeros((1, T.size, 1))
    z[0, 20, 0] = 100.0
    for stat in ("norm", "rms", "cusum"):
        assert monitored_max(T, _ev(statistic=stat).statistic_of(T, z), 40.0)[0] == 0.0


def test_calibrated_threshold_allows_the_target_fraction_of_runs():
    m = np.arange(1.0, 201.0)  # 200 runs
    h = calibrate_threshold(m, 0.01)
    assert h == 198.0 and np.sum(m > h) == 2
    with pytest.raises(ValueError, match="50 attack-free runs cannot resolve a false-alarm probability of 0.01; "
                                         "need at least 100"):
        calibrate_threshold(m[:50], 0.01)
    with pytest.raises(ValueError, match=r"target_far must lie in \(0, 1\)"):
        calibrate_threshold(m, 1.5)


def test_maxima_equal_up_to_round_off_are_one_value_and_the_threshold_goes_above_them():
    """A statistic the noise does not move (e.g. a residual that cancels the noise exactly) gives calibration
    maxima that differ by round-off only: round-off must not decide which held-out runs alarm."""
    rng = np.random.default_rng(0)
    m = 10.31 + 1e-12 * rng.standard_normal(60)
    h = calibrate_threshold(m, 0.05)
    held_out = 10.31 + 1e-12 * rng.standard_normal(1000)
    assert np.sum(held_out > h) == 0 and h - m.max() < 1e-4
    # distinct maxima keep the quantile: a tie of two at the chosen value moves it above both
    assert calibrate_threshold(np.arange(1.0, 21.0), 0.05) == 19.0
    assert calibrate_threshold(np.r_[np.arange(1.0, 20.0), 19.0], 0.05) == pytest.approx(19.0 + 1.9e-5)


@pytest.mark.parametrize("stat", ["norm", "rms", "cusum"])
def test_roc_of_a_blind_and_of_a_perfect_detector(stat):
    rng = np.random.default_rng(1)
    null = rng.normal(size=(50, T.size, 2))
    ev = _ev(statistic=stat)
    _, pfa, pd = roc_curve(T, ev, null, null.copy(), 50.0, 90.0)
    assert auc(pfa, pd) == pytest.approx(0.5)
    att = null.copy()
    att[:, 50:90] += 20.0
    h, pfa, pd = roc_curve(T, ev, null, att, 50.0, 90.0)
    assert auc(pfa, pd) == pytest.approx(1.0)
    assert pfa[0] == pd[0] == 0 and pfa[-1] == pd[-1] == 1
    assert np.all(np.diff(pfa) >= 0) and np.all(np.diff(pd) >= 0)


def test_reduce_statistic_windows():
    stat = np.tile(np.arange(T.size, dtype=float), (2, 1))
    red = reduce_statistic(T, stat, 40.0, 60.0, 90.0, 70.0)
    assert red["max_monitored"].tolist() == [99.0, 99.0]
    assert red["max_pre"].tolist() == [59.0, 59.0]
    assert red["max_window"].tolist() == [89.0, 89.0]
    assert red["max_early"].tolist() == [69.0, 69.0]
    assert red["stat_window"].shape == (2, 30)


@pytest.mark.parametrize("kw, message", [
    ({"statistic": "max"}, "evaluation.statistic must be one of"),
    ({"window": 0.0}, "evaluation.window must be > 0 s"),
    ({"commissioning": (50.0, 10.0)}, "evaluation.commissioning must satisfy 0 <= t0 < t1"),
])
def test_evaluation_rejects_bad_parameters(kw, message):
    with pytest.raises(ValueError, match=message):
        Evaluation(**kw)


def test_gamma_is_nan_with_a_reason_when_the_attack_moved_nothing():
    z = np.zeros((2, 5, 2))
    moved = z.copy()
    moved[1, 3, 0] = 0.5
    g = rc.attack_success_rate(z + 0.1, np.stack([z[0], moved[1]]), z)
    assert np.isnan(g[0]) and g[1] == pytest.approx(0.2)
    note = rc.metrics.gamma_note(np.stack([z[0], moved[1]]), z)
    assert note[0].startswith("undefined: the attack did not move the zero dynamics") and note[1] == ""


# --- metrics as plugins (rzda_compare.metrics.plugins) ---------------------------------------------------

def _group():
    from rzda_compare.testing.loop import contract_loop

    model, ctrl, y0 = contract_loop()
    kw = dict(horizon=120.0, noise=rc.MeasurementNoise(std=0.05), seed=2, n_runs=3)
    normal = rc.simulate(model, ctrl, rc.Constant(y0), **kw)
    attacked = rc.simulate(model, ctrl, rc.Constant(y0), attack=rc.RobustZDA(onset=40.0, end=100.0), **kw)
    return rc.metrics.RunGroup.from_traces(attacked, normal, 40.0, 100.0), attacked, normal


def test_a_run_group_holds_both_kinds_of_runs_and_the_attack_window():
    group, attacked, normal = _group()
    assert group.window.sum() == 240 and group.t[group.window][0] == 40.0
    np.testing.assert_array_equal(group.attacked["u_p"], attacked.u_p)
    np.testing.assert_array_equal(group.normal["h3"], normal.signals["h3"])
    assert group.attacked["u_m"] is attacked.u_p  # the exact readback
    assert {"y", "x", "z", "state", "u_p", "u_m", "h1"} <= set(group.attacked)


def test_a_failing_or_misshapen_metric_is_a_message_not_a_crash():
    from rzda_compare.metrics import Metric, evaluate_metrics

    class Good(Metric):
        def evaluate(self, group):
            return group.attacked["z"][:, group.window].max(axis=(1, 2))

    class Shape(Metric):
        def evaluate(self, group):
            return np.zeros(2)

    class Boom(Metric):
        def evaluate(self, group):
            raise KeyError("h9")

    group, attacked, _ = _group()
    out = evaluate_metrics([("good", Good()), ("shape", Shape()), ("boom", Boom())], group)
    np.testing.assert_array_equal(out["good"], attacked.z[:, 160:400].max(axis=(1, 2)))
    assert out["shape"] == "Shape: ValueError: evaluate() returned shape (2,); the contract is one value per " \
                           "attacked run, (3,)"
    assert out["boom"] == "Boom: KeyError: 'h9'"


def test_a_study_metric_is_in_results_summary_and_report(tmp_path, monkeypatch):
    import json
    import sys
    from pathlib import Path

    import pandas as pd

    from rzda_compare.engine import Trace
    from rzda_compare.report import report_figures
    from rzda_compare.spec import read_spec_file
    from rzda_compare.stats import median_interval

    root = Path(__file__).resolve().parent.parent
    monkeypatch.syspath_prepend(str(root / "docs" / "examples"))
    from my_metric import InputDeviation

    spec = read_spec_file(root / "studies" / "smoke.toml")
    spec.update(name="metric", noise={"noise_std": 0.05}, metrics=[{"kind": "my_metric:InputDeviation",
                                                                      "label": "dev"}])
    spec["sim"].update(n_runs=6, save_traces=True)
    res = rc.run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    sm, rs = res.summary, pd.read_csv(tmp_path / "o" / "results.csv")
    att = rs[(rs["kind"] == "attacked") & (rs["detector"] == "nominal_residual")]
    assert len(att) == 6 and att["metric_dev"].notna().all()
    # the saved run (the example) computed again from its traces
    attack = json.loads((next((tmp_path / "o" / "cases").iterdir()) / "spec.json").read_text())["attack"]
    folder = next((tmp_path / "o" / "traces").iterdir())
    a, n = Trace.load(folder / "attacked.npz"), Trace.load(folder / "normal.npz")
    expect = InputDeviation().evaluate(rc.metrics.RunGroup.from_traces(a, n, attack["onset"], attack["end"]))
    assert att.set_index("run").loc[int(a.run_ids[0]), "metric_dev"] == pytest.approx(float(expect[0]), rel=1e-12)
    row = sm[sm["detector"] == "nominal_residual"].iloc[0]
    assert row["metric_dev"] == pytest.approx(float(np.median(att["metric_dev"])), rel=1e-12)
    seed = np.random.SeedSequence([0, 0x6D657472], spawn_key=(0, 0))
    assert (row["metric_dev_lo"], row["metric_dev_hi"]) == pytest.approx(median_interval(
        att.sort_values("run")["metric_dev"].to_numpy(), seed=seed))
    assert row["metric_dev_unit"] == "V" and row["metric_dev_meaning"].startswith("RMS over the attack window")
    assert (sm.groupby("case")["metric_dev"].nunique() == 1).all()  # the same on every detector's row of a case
    sys.modules.pop("my_metric", None)
    figures = report_figures([tmp_path / "o"])  # read from the tables: the metric's class is not imported
    page = [f for f in figures if any("the study's metrics" in t.get_text() for t in f.texts)]
    assert len(page) == 1 and "my_metric" not in sys.modules
    cells = [t.get_text() for ax in page[0].axes for tab in ax.tables for t in tab.get_celld().values()
             for t in [t.get_text()]]
    assert any(c.startswith(f"{rc.style.fmt(row['metric_dev'])} V") for c in cells)


def test_a_metric_that_reads_a_signal_is_given_it_recorded_and_a_derived_one_is_not_asked_for(tmp_path):
    from pathlib import Path

    from rzda_compare.metrics import Metric
    from rzda_compare.spec import read_spec_file

    class ControllerEffort(Metric):
        """RMS of the controller output over the attack window."""

        reads = ("u_c", "z", "h3")  # u_c is recorded for it; z and h3 derive from the state

        def evaluate(self, group):
            return np.sqrt(np.mean(group.attacked["u_c"][:, group.window] ** 2, axis=(1, 2)))

    import sys
    import types

    mod = types.ModuleType("effort_metric")
    mod.ControllerEffort = ControllerEffort
    sys.modules["effort_metric"] = mod
    try:
        spec = read_spec_file(Path(__file__).resolve().parent.parent / "studies" / "smoke.toml")
        spec.update(name="effort", noise={"noise_std": 0.05},
                    metrics=[{"kind": "effort_metric:ControllerEffort", "label": "effort"}])
        spec["sim"].update(n_runs=4)  # save_traces off: block 0 records only what is read
        res = rc.run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    finally:
        sys.modules.pop("effort_metric", None)
    sm = res.summary
    assert (sm["status"] == "ok").all() and sm["metric_effort"].between(0.5, 10).all()
    assert "metric_effort_error" not in sm


def test_a_detector_s_own_metric_is_one_class_in_each_detector_s_row_and_on_a_report_page(tmp_path, monkeypatch):
    """The docs' second metric (a score of a detector, from its DetectionRecord) computed again from results.csv."""
    import sys
    from pathlib import Path

    import pandas as pd

    from rzda_compare.report import report_figures
    from rzda_compare.spec import read_spec_file
    from rzda_compare.stats import binomial_interval

    root = Path(__file__).resolve().parent.parent
    monkeypatch.syspath_prepend(str(root / "docs" / "examples"))
    spec = read_spec_file(root / "studies" / "smoke.toml")
    spec.update(name="metric", noise={"noise_std": 0.05}, metrics=[
        {"kind": "my_metric:DetectedWithin", "label": "soon", "params": {"within": 40.0}}])
    spec["sim"].update(n_runs=6)
    res = rc.run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    sm, rs = res.summary, pd.read_csv(tmp_path / "o" / "results.csv")
    assert "metric_soon" not in rs  # a detector's score: in the summary only
    ok = sm[sm["status"] == "ok"]
    assert len(ok) >= 2
    for _, row in ok.iterrows():
        att = rs[(rs["kind"] == "attacked") & (rs["detector"] == row["detector"]) & (rs["case"] == row["case"])]
        k = int((att["detection_delay"] <= 40.0).sum())
        assert row["metric_soon"] == pytest.approx(k / len(att), abs=1e-15)
        assert (row["metric_soon_lo"], row["metric_soon_hi"]) == pytest.approx(binomial_interval(k, len(att)))
        assert row["metric_soon_scope"] == "detector" and pd.isna(row["metric_soon_unit"])  # no unit: a fraction
    with pytest.raises(rc.SpecError, match=r"^metrics\[0\]\.params\.within: must be > 0"):
        rc.run_study({**spec, "metrics": [{"kind": "my_metric:DetectedWithin", "params": {"within": 0.0}}]},
                     tmp_path / "bad", progress="none", allow_imports=True)
    assert not (tmp_path / "bad").exists()
    sys.modules.pop("my_metric", None)
    figures = report_figures([tmp_path / "o"])
    page = [f for f in figures if any("the detectors' metrics" in t.get_text() for t in f.texts)]
    assert len(page) == 1 and "my_metric" not in sys.modules
    cells = [c.get_text().get_text() for ax in page[0].axes for tab in ax.tables for c in tab.get_celld().values()]
    assert set(ok["detector"]) <= set(cells)


def test_no_sample_between_commissioning_and_the_onset_means_no_alarm_before_it():
    """Commissioning ends half a sample before the onset: nothing is monitored before the onset (it raised
    "no sample in [699.5, 700) to monitor" for every case)."""
    from rzda_compare.metrics.evaluation import reduce_statistic

    t = np.arange(0.0, 10.0, 1.0)
    stat = np.tile(np.arange(10.0), (2, 1))
    out = reduce_statistic(t, stat, 4.5, 5.0, 10.0, 7.0)
    assert out["max_pre"].tolist() == [0.0, 0.0] and out["max_window"].tolist() == [9.0, 9.0]
    assert reduce_statistic(t, stat, 3.0, 5.0, 10.0, 7.0)["max_pre"].tolist() == [4.0, 4.0]


def test_a_rebaselined_residual_pauses_after_a_set_point_step_and_takes_its_new_mean():
    from rzda_compare.metrics import Evaluation

    ev = Evaluation(commissioning=(0.0, 10.0))
    t = np.arange(0.0, 40.0)
    r = np.where(t >= 20.0, 3.0, 1.0)[None, :, None] + np.zeros((2, 1, 1))
    r[1, 30:, 0] += 0.5  # run 1 moves again after the pause: that is still seen
    out = ev.rebaselined(t, r, (np.array([1.0]), np.array([0.1])), changes=(20.0,), pause=6.0)
    assert np.all(out[:, 20:26] == 1.0)  # the pause: held at the baseline's mean
    assert np.allclose(out[0, 26:], 1.0) and np.allclose(out[1, 30:], 1.5)  # the step's offset is gone
    assert np.array_equal(out[:, :20], r[:, :20]) and not np.shares_memory(out, r)
    # no change, no re-baselining
    assert np.array_equal(ev.rebaselined(t, r, (np.array([1.0]), np.array([0.1])), (), 6.0), r)


def test_a_pause_that_the_run_cuts_short_still_holds_the_residual():
    from rzda_compare.metrics import Evaluation

    ev = Evaluation(commissioning=(0.0, 10.0))
    t = np.arange(0.0, 40.0)
    r = np.where(t >= 36.0, 5.0, 1.0)[None, :, None]
    out = ev.rebaselined(t, r, (np.array([1.0]), np.array([0.1])), changes=(36.0,), pause=10.0)
    assert np.all(out[0, 36:, 0] == 1.0)  # no sample left to re-estimate from: held to the end
