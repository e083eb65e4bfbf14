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


# --- detectors compared on the same traces ---------------------------------------------------------------

from rzda_compare.study import run_detector_study, score_detectors, simulate_detector_traces  # noqa: E402

SMALL = {
    "name": "small_detectors", "reference": {"kind": "constant", "level": 10.0}, "noise": {"noise_std": 0.1},
    "attack": {"onset": 700.0, "end": 1000.0},
    "detectors": [{"name": "nominal_residual"}, {"name": "ukf"}, {"name": "controller_replica"},
                  {"name": "luenberger", "label": "broken", "params": {"gain": "bogus"}}],
    "calibration": {"n_runs": 20, "target_far": 0.05},
    "sim": {"n_runs": 6, "horizon": 1000.0},
}


@pytest.fixture(scope="module")
def small_study():
    spec = rc.validate_spec(SMALL)
    traces = simulate_detector_traces(spec)
    return spec, traces, score_detectors(spec, traces)


def test_detector_study_scores_every_detector_on_the_same_traces(small_study):
    spec, traces, res = small_study
    s = res.summary.set_index("detector")
    assert list(s.index) == ["nominal_residual", "ukf", "controller_replica", "broken"]
    ok = s[s.status == "ok"]
    assert (ok.far_calibration <= 0.05).all()
    assert s.loc["controller_replica", "information"] == "u_p, y, r (oracle)"
    assert s.loc["nominal_residual", "information"] == "u_p, y"
    # the oracle sees the attack at once; the paper's detector within the attack window
    assert s.loc["controller_replica", "delay_median"] == 0.0
    assert s.loc["nominal_residual", "missed_rate"] == 0.0
    assert 0.0 <= s.loc["ukf", "auc"] <= 1.0
    # common random numbers: attacked and attack-free runs share the noise before the onset
    k = int(700 / 0.25)
    np.testing.assert_array_equal(traces["normal"].y[:, :k], traces["attacked"].y[:, :k])
    assert not set(traces["calibration"].run_ids) & set(traces["normal"].run_ids)
    runs = res.runs
    assert len(runs) == 3 * 2 * 6 and set(runs.kind) == {"normal", "attacked"}


def test_a_failing_detector_is_a_row_not_a_crash(small_study):
    _, _, res = small_study
    row = res.summary.set_index("detector").loc["broken"]
    assert row.status == "failed"
    assert row.error == "ValueError: Luenberger.gain must be 'dlqe' or 'place' (got 'bogus')"


def test_scoring_is_a_pure_function_of_the_traces(small_study):
    spec, traces, res = small_study
    again = score_detectors(spec, traces)
    pd_cols = ["threshold", "far", "missed_rate", "auc"]
    np.testing.assert_array_equal(again.summary[pd_cols].to_numpy(float), res.summary[pd_cols].to_numpy(float))


@pytest.mark.parametrize("edit, message", [
    ({"detectors": [{"label": "x"}]}, "detectors[0].name: is required"),
    ({"detectors": [{"name": "ukf"}, {"name": "ukf"}]}, "detectors[1].label: duplicate label 'ukf'"),
    ({"detectors": [{"name": "ukf", "gain": 2}]}, "detectors[0].gain: unknown key"),
    ({"calibration": {"n_runs": 20, "target_far": 0.01}}, "calibration.n_runs: 20 attack-free runs cannot resolve"),
    ({"evaluation": {"commissioning": [400.0, 800.0]}}, "evaluation.commissioning: must end by attack.onset"),
    ({"design": {"point": [10.0]}}, "design.point: must have 2 entries"),
])
def test_detector_spec_errors_name_the_field(edit, message):
    with pytest.raises(rc.SpecError) as exc:
        rc.validate_spec({**SMALL, **edit})
    assert str(exc.value).startswith(message)


def test_shipped_detector_study_spec_is_valid():
    spec = rc.load_spec(STUDIES / "detectors_at_design_point.toml")
    assert spec["calibration"]["n_runs"] * spec["calibration"]["target_far"] >= 3  # the 1 % quantile is resolved
    assert {d["name"] for d in spec["detectors"]} == set(rc.available_detectors())
    assert run_detector_study  # the runner the CLI calls


def test_a_users_detector_plugs_in_by_module_and_class(small_study):
    spec, traces, _ = small_study
    spec = rc.validate_spec({**SMALL, "detectors": [{"name": "test_testing:Good", "label": "mine"}]})
    res = score_detectors(spec, traces)
    assert res.summary.status.tolist() == ["ok"] and res.summary.detector.tolist() == ["mine"]
