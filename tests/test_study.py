"""Scenario runs: the qualitative claims, measured on the package's own runs."""

from pathlib import Path

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare.study import run_scenario, write_scenario

STUDIES = Path(__file__).resolve().parent.parent / "studies"


@pytest.fixture(scope="module")
def scenario_a():
    return run_scenario(rc.load_spec(STUDIES / "paper_a.toml"))


def _row(res, kind):
    return res.table[res.table.kind == kind].iloc[0]


def test_without_recovery_an_upper_tank_empties_while_outputs_stay_near_reference(scenario_a):
    row = _row(scenario_a, "attacked")
    assert 700.0 <= row.emptied_time < 1000.0
    assert row.emptied_tank == 3
    # documented bound: max |x - r| < 1 cm from onset until the tank is empty (measured 0.81 cm)
    assert row.max_track_err_attack < 1.0
    tr = scenario_a.traces["attacked"]
    early = (tr.t >= 700) & (tr.t < 800)
    assert np.abs(tr.x[0, early] - tr.r[early]).max() < 0.2  # measured 0.14 cm
    # the attack is not small: the zero dynamics move by many cm
    assert np.abs(tr.z[0] - scenario_a.traces["normal"].z[0]).max() > 5.0


def test_bias_aware_recovery_keeps_zero_dynamics_bounded(scenario_a):
    row = _row(scenario_a, "recovery_bias_aware")
    assert np.isnan(row.emptied_time)
    assert row.gamma_attack_window < 0.01
    assert row.gamma < 0.2
    tr, normal = scenario_a.traces["recovery_bias_aware"], scenario_a.traces["normal"]
    win = (tr.t >= 700) & (tr.t < 1000)
    assert np.abs(tr.z[0, win] - normal.z[0, win]).max() < 0.1


def test_literal_recovery_learns_the_mismatch_bias_and_fails(scenario_a):
    assert _row(scenario_a, "recovery_literal").gamma > 1.0


def test_no_detector_alarm_before_onset_in_noise_free_scenario(scenario_a):
    assert not scenario_a.table.false_alarm.any()
    assert _row(scenario_a, "attacked").detection_time > 0.0


def test_results_written(scenario_a, tmp_path):
    out = write_scenario(scenario_a, tmp_path / "a")
    assert (out / "results.csv").exists() and (out / "traces_attacked.npz").exists()
    tr = rc.Trace.load(out / "traces_normal.npz")
    np.testing.assert_array_equal(tr.h, scenario_a.traces["normal"].h)


@pytest.mark.slow
def test_scenario_c_bias_aware_recovery_holds():
    res = run_scenario(rc.load_spec(STUDIES / "paper_c.toml"))
    assert 700.0 <= _row(res, "attacked").emptied_time < 1000.0
    row = _row(res, "recovery_bias_aware")
    assert np.isnan(row.emptied_time)
    assert row.gamma < 0.3
