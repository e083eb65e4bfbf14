"""A case's tables from its runs (rzda_compare.study.tables)."""

from types import SimpleNamespace

import numpy as np
import pytest

from rzda_compare.study.tables import _runs_alike, _windows_until_failure


def _spec(onset=10.0, end=20.0, early=4.0):
    return SimpleNamespace(attack=SimpleNamespace(onset=onset, end=end), evaluation=SimpleNamespace(early=early))


def test_the_attack_windows_end_where_the_attacked_run_fails_for_it_and_its_twin():
    """Run 0 fails at 15 s, where its statistic jumps (the emptied tank, not the attack): the windows' maxima
    stop before it, for the attack-free twin too; run 1 does not fail and keeps its whole windows."""
    t = np.arange(10.0, 20.0, 1.0)
    attacked = np.array([[0, 1, 2, 3, 4, 5, 9, 9, 9, 9], [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]], float)
    twin = np.array([[0, 0, 0, 0, 1, 0, 0, 0, 0, 8], [0, 0, 0, 0, 1, 0, 0, 0, 0, 8]], float)
    w = _windows_until_failure(None, None, attacked, twin, t, np.array([15.0, np.nan]), _spec())
    assert w["attacked"][0].tolist() == [4.0, 9.0] and w["normal"][0].tolist() == [1.0, 8.0]
    assert w["attacked"][1].tolist() == [3.0, 3.0]  # the early window [10, 14) ends before either failure
    assert w["window"] == (w["normal"][0], w["attacked"][0]) and w["early"] == (w["normal"][1], w["attacked"][1])
    # a run failing at the onset keeps the onset's sample
    w = _windows_until_failure(None, None, attacked[:1], twin[:1], t, np.array([10.0]), _spec())
    assert w["attacked"][0].tolist() == [0.0]


def test_runs_are_alike_only_when_every_run_is_a_copy_of_one():
    rec = SimpleNamespace(calibration=np.full(5, 2.0), normal=np.full(3, 2.0), outcome=np.array(["detected"] * 3),
                          delay=np.full(3, 4.0))
    assert _runs_alike(rec)
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "normal": np.array([2.0, 2.0, 2.1])}))
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "outcome": np.array(["detected", "late", "late"])}))
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "delay": np.array([4.0, np.nan, 4.0])}))


def _fault_study(role, tmp_path):
    from rzda_compare.study import run_study

    spec = {"name": f"pump_wear_{role}", "plant": {"kind": "four_tank"},
            "reference": {"kind": "constant", "level": 10.0}, "noise": {"noise_std": 0.1},
            "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
            "disturbances": [{"kind": "actuator_drift", "label": "pump_wear", "role": role, "during": "evaluation",
                              "params": {"size": -0.3, "shape": "step", "start": 550.0}}],
            "detectors": [{"kind": "nominal_residual"}, {"kind": "input_drift"}],
            "evaluation": {"commissioning": [300.0, 500.0]},
            "calibration": {"n_runs": 20, "target_far": 0.05}, "sim": {"n_runs": 8, "horizon": 1000.0}}
    return run_study(spec, tmp_path / role, progress="none")


def test_an_alarm_under_a_fault_detects_it_and_is_not_a_false_alarm(tmp_path):
    """The same runs with the pump wear declared a legitimate change and a fault: the thresholds are the same
    (neither is in the calibration runs); as a change every alarm after commissioning is a false alarm, as a
    fault only those before it begins (550 s), and an alarm after it detects the fault."""
    change, fault = _fault_study("change", tmp_path), _fault_study("fault", tmp_path)
    sc, sf = (s.summary.set_index("detector") for s in (change, fault))
    assert (sc.threshold == sf.threshold).all()
    assert "fault_alarm_rate" not in sc and sf.loc["nominal_residual", "fault_alarm_rate"] == 1.0
    assert sc.loc["nominal_residual", "far"] == 1.0 and sf.loc["nominal_residual", "far"] < 0.5
    rc, rf = (s.results[s.results.kind == "normal"].set_index(["detector", "run"]) for s in (change, fault))
    assert (rc.alarm == (rf.alarm | rf.fault_alarm)).all()
    assert (rf.alarm == (rf.max_healthy > rf.threshold)).all()
    # false alarms per hour over the 50 s monitored before the fault, not the whole run
    assert sf.loc["input_drift", "far_per_hour"] == pytest.approx(
        -np.log1p(-sf.loc["input_drift", "far"]) * 3600 / 50.0)


def test_the_tradeoffs_mean_delay_counts_a_miss_as_the_whole_window():
    from rzda_compare.study.tables import _tradeoff

    t_w = np.arange(100.0, 110.0)
    stat = np.zeros((3, 10))
    stat[0, 2:] = 5.0  # detected 2 s after the onset
    stat[1, :] = 0.0  # missed
    stat[2, :] = 5.0
    twin = np.zeros((3, 10))
    pre = np.array([0.0, 0.0, 5.0])  # run 2 alarmed before the onset: not asked
    rows = _tradeoff(np.linspace(0, 1, 100), np.zeros(3), stat, twin, pre, t_w, np.full(3, 160.0), 100.0, 0.05,
                     window=10.0)
    row = next(r for r in rows if r["target_far"] == 0.05)
    assert row["delay_mean_censored"] == (2.0 + 10.0) / 2 and row["censored_rate"] == 0.5 and row["n_free"] == 3
