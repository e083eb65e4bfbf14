"""Scenario runs: the qualitative claims, measured on the package's own runs."""

from pathlib import Path

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare.study import StudyInterrupted, run_scenario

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


@pytest.mark.slow
def test_scenario_c_bias_aware_recovery_holds():
    res = run_scenario(rc.load_spec(STUDIES / "paper_c.toml"))
    assert 700.0 <= _row(res, "attacked").emptied_time < 1000.0
    row = _row(res, "recovery_bias_aware")
    assert np.isnan(row.emptied_time)
    assert row.gamma < 0.3


# --- the study runner ------------------------------------------------------------------------------------

import json  # noqa: E402

import pandas as pd  # noqa: E402
from scipy import stats as scipy_stats  # noqa: E402

import rzda_compare.study as study  # noqa: E402
from rzda_compare.registry import allow_imports  # noqa: E402
from rzda_compare.spec import SpecError  # noqa: E402
from rzda_compare.study import expand_cases, plan_tasks, run_study  # noqa: E402
from rzda_compare.verdict import verdict  # noqa: E402


class Exploding(rc.Detector):
    """A detector that fails after 100 samples (for the failure-is-a-row test: it passes the probe)."""

    parameters = {}

    def _reset(self, setup, rng):
        pass

    def _update(self, u_p, y):
        if self.n_samples_ >= 100:
            raise FloatingPointError("the residual overflowed")
        return np.zeros((u_p.shape[0], 2))


SMALL = {
    "name": "small_detectors", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "nominal_residual"}, {"kind": "ukf"}, {"kind": "controller_replica"},
                  {"kind": "input_drift"}, {"kind": "test_study:Exploding", "label": "broken"}],
    "calibration": {"n_runs": 20, "target_far": 0.05},
    "sim": {"n_runs": 6, "horizon": 1000.0, "block_runs": 8},
}


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    return run_study(SMALL, out, progress="none", allow_imports=True)  # test_study:Exploding


def test_every_detector_is_scored_on_the_same_traces(small_study):
    s = small_study.summary.set_index("detector")
    assert list(s.index) == ["nominal_residual", "ukf", "controller_replica", "input_drift", "broken"]
    ok = s[s.status == "ok"]
    assert (ok.far_calibration <= 0.05).all()
    assert s.loc["controller_replica", "information"] == "u_p, y; controller, reference"
    assert bool(s.loc["controller_replica", "oracle"]) and not bool(s.loc["nominal_residual", "oracle"])
    assert s.loc["nominal_residual", "information"] == "u_p, y; controller, model"
    assert (s.loc["input_drift", "reads"], s.loc["input_drift", "knows"]) == ("u_p", "commissioning")
    assert s.loc["controller_replica", "delay_median"] == 0.0  # the oracle sees the attack at once
    assert s.loc["nominal_residual", "missed_rate"] == 0.0
    r = small_study.results
    ok_rows = r[r.status == "ok"]
    # row = case x detector x run kind x run: 20 calibration + 6 + 6 evaluation runs per detector
    assert len(ok_rows) == 4 * (20 + 6 + 6)
    assert not ok_rows.duplicated(["case", "detector", "kind", "run"]).any()
    assert set(ok_rows[ok_rows.kind == "calibration"].run) == set(range(6, 26))


def test_a_failing_detector_is_a_row_not_a_crash(small_study):
    row = small_study.summary.set_index("detector").loc["broken"]
    assert row.status == "failed"
    assert row.error == "FloatingPointError: the residual overflowed"
    assert small_study.failed


def test_common_random_numbers_in_a_block():
    _, (case,) = expand_cases({**SMALL, "detectors": [{"kind": "nominal_residual"}]})
    lp = study.build_loop(case.spec)
    a = lp.simulate([0, 1])
    b = lp.simulate([0, 1], attack=True)
    k = int(700 / 0.25)
    np.testing.assert_array_equal(a.y[:, :k], b.y[:, :k])


def test_recalibration_from_the_stored_table_needs_no_simulation(small_study):
    again = study.summarize_detection(small_study.results, 0.05)
    s = small_study.summary.set_index("detector")
    for _, row in again.iterrows():
        assert row.threshold == s.loc[row.detector, "threshold"]
        assert row.auc == pytest.approx(s.loc[row.detector, "auc"])
        assert (row.far, row.far_lo, row.far_hi) == tuple(s.loc[row.detector, ["far", "far_lo", "far_hi"]])
        k = round(row.window_alarm_rate * row.n_runs)
        ci = scipy_stats.binomtest(k, row.n_runs).proportion_ci(method="exact")
        assert (row.window_alarm_rate_lo, row.window_alarm_rate_hi) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert (again.n_calibration == 20).all() and (again.n_runs == 6).all()
    assert again.calibration_note.str.endswith("at least 72 runs are needed").all()
    with pytest.raises(ValueError, match=r"missing column\(s\) \['max_window'\]"):
        study.summarize_detection(small_study.results.drop(columns=["max_window"]), 0.05)


INTERVAL_SCORES = ("far", "far_calibration", "missed_rate", "delay_median", "auc", "auc_early")


def test_every_rate_median_delay_and_auc_has_a_95_percent_interval(small_study):
    s = pd.read_csv(small_study.out / "summary.csv")
    ok = s[s.status == "ok"].set_index("detector")
    for m in INTERVAL_SCORES:
        lo, v, hi = ok[f"{m}_lo"], ok[m], ok[f"{m}_hi"]
        defined = lo.notna()
        assert defined.sum() >= 2, m
        assert (lo[defined] <= v[defined]).all() and (v[defined] <= hi[defined]).all(), m
        assert hi.notna().equals(defined)
    r = small_study.results
    for det, row in ok.iterrows():  # the rates' intervals are the exact ones of the counts in results.csv
        runs = r[r.detector == det]
        for m, k, n in (("far", runs[runs.kind == "normal"].alarm.sum(), 6),
                        ("far_calibration", runs[runs.kind == "calibration"].alarm.sum(), 20),
                        ("missed_rate", (~runs[runs.kind == "attacked"].alarm.astype(bool)).sum(), 6)):
            ci = scipy_stats.binomtest(int(k), n).proportion_ci(method="exact")
            assert (row[f"{m}_lo"], row[f"{m}_hi"]) == pytest.approx((ci.low, ci.high), abs=1e-12), (det, m)
    assert ok.loc["ukf", "missed_rate"] == 1.0 and np.isnan(ok.loc["ukf", "delay_median_lo"])  # no delay at all
    assert (ok.loc["controller_replica", "delay_median_lo"], ok.loc["controller_replica", "delay_median_hi"]) == (0, 0)
    # 20 runs pass calibrate_threshold at 0.05 (20 * 0.05 >= 1) but cannot certify it at 95 %
    assert ok.calibration_note.str.startswith("calibration.n_runs = 20 attack-free runs cannot resolve "
                                              "target_far = 0.05").all()


def test_a_calibration_that_resolves_its_target_has_no_note_and_the_same_spec_gives_the_same_bytes(tmp_path):
    spec = {**SMALL, "detectors": [{"kind": "luenberger"}],
            "calibration": {"n_runs": 72, "target_far": 0.05}, "sim": {**SMALL["sim"], "Ts": 1.0, "n_runs": 8}}
    a = run_study(spec, tmp_path / "a", progress="none")
    run_study(spec, tmp_path / "b", progress="none")
    assert a.summary.calibration_note.isna().all()  # an empty field in summary.csv
    assert a.summary.delay_median_lo.notna().all() and (a.summary.auc_early_hi > a.summary.auc_early_lo).any()
    assert (tmp_path / "a" / "summary.csv").read_bytes() == (tmp_path / "b" / "summary.csv").read_bytes()


def test_bootstrap_seeds_differ_per_case_detector_and_score_and_from_the_noise_streams():
    from rzda_compare.study.tables import _bootstrap_seeds

    states = [ss.generate_state(4).tobytes() for case in range(3) for pos in range(4)
              for ss in _bootstrap_seeds(0, case, pos).values()]
    noise = [np.random.SeedSequence(0, spawn_key=(i,)).generate_state(4).tobytes() for i in range(1000)]
    # six scores per detector: delay_median, auc, auc_early, margin_median, excursion_at_alarm, excursion_max
    # (the earlier scores' seeds as before)
    assert len(set(states)) == len(states) == 72 and not set(states) & set(noise)
    assert _bootstrap_seeds(0, 1, 2)["auc"].generate_state(4).tobytes() == states[(1 * 4 + 2) * 6 + 1]
    assert _bootstrap_seeds(1, 1, 2)["auc"].generate_state(4).tobytes() != states[(1 * 4 + 2) * 6 + 1]


def test_a_users_detector_plugs_in_by_module_and_class(tmp_path):
    spec = {**SMALL, "detectors": [{"kind": "test_testing:Good", "label": "mine"}]}
    with pytest.raises(SpecError, match=r"detectors\[0\]\.kind: detector 'test_testing:Good' is not registered"):
        run_study(spec, tmp_path / "refused", progress="none")
    assert not (tmp_path / "refused").exists()
    res = run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    assert res.summary.status.tolist() == ["ok"] and res.summary.detector.tolist() == ["mine"]


SMOKE = STUDIES / "smoke.toml"


def _read(out):
    return {n: pd.read_csv(out / f"{n}.csv") for n in ("results", "summary")}


def test_the_smoke_study_writes_tables_and_a_manifest(tmp_path):
    res = run_study(SMOKE, tmp_path / "o", progress="none")
    assert not res.failed and res.n_cases == 2
    man = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert man["spec_name"] == "smoke" and len(man["spec_hash"]) == 64
    assert man["versions"]["numpy"] and man["cases"][1]["params"] == {"noise.noise_std": 0.1}
    assert man["cases"][0]["evaluation_runs"] == [0, 4] and man["cases"][0]["calibration_runs"] == [4, 24]
    s = _read(tmp_path / "o")["summary"]
    assert "noise.noise_std" in s.columns and sorted(s["noise.noise_std"].unique()) == [0.05, 0.1]
    for name in ("results", "summary", "tradeoff"):  # the top-level tables: pandas' bytes of the stacked cases
        parts = [pd.read_csv(tmp_path / "o" / "cases" / c["case_id"] / f"{name}.csv") for c in man["cases"]]
        want = pd.concat(parts, ignore_index=True).to_csv(index=False).encode()
        assert (tmp_path / "o" / f"{name}.csv").read_bytes() == want, name


def _interrupt_after(monkeypatch, n):
    """Make ``run_task`` raise KeyboardInterrupt (Ctrl-C) after ``n`` tasks; returns the keys it computed."""
    calls = []
    real = study.run_task

    def interrupted(task):
        if len(calls) == n:
            raise KeyboardInterrupt
        calls.append(task.key)
        return real(task)

    monkeypatch.setattr(study.tasks, "run_task", interrupted)  # where the back ends take it from
    return calls


def test_resume_after_an_interruption_recomputes_nothing_and_duplicates_nothing(tmp_path, monkeypatch):
    clean = tmp_path / "clean"
    run_study(SMOKE, clean, progress="none")
    n_tasks = len(plan_tasks(expand_cases(SMOKE)[1]))
    real = study.run_task
    calls = _interrupt_after(monkeypatch, 4)
    out = tmp_path / "killed"
    with pytest.raises(StudyInterrupted, match=r"1 of 2 case\(s\) finished and 1 task\(s\) of unfinished cases"):
        run_study(SMOKE, out, progress="none")
    # the first case (3 tasks) was finished, written, and its task files removed; the 4th task is kept
    assert [p.name for p in (out / "tasks").rglob("*") if p.is_file()] == ["evaluation-0000.npz"]
    assert len(pd.read_csv(out / "summary.csv")) == 3
    resumed = []

    def counting(task):
        resumed.append(task.key)
        return real(task)

    monkeypatch.setattr(study.tasks, "run_task", counting)
    res = run_study(SMOKE, out, progress="none")
    assert len(resumed) == n_tasks - 4 and not set(resumed) & set(calls)
    for name, table in _read(out).items():
        pd.testing.assert_frame_equal(table, _read(clean)[name], check_exact=True)
    assert res.n_computed == n_tasks - 4
    resumed.clear()
    run_study(SMOKE, out, progress="none")  # everything done: nothing computed
    assert resumed == []
    assert not (out / "tasks").exists()  # every case final: no task file left


def test_no_file_in_a_finished_study_folder_is_a_pickle(tmp_path):
    run_study(SMOKE, tmp_path / "o", progress="none")
    files = [p for p in (tmp_path / "o").rglob("*") if p.is_file()]
    assert files
    for p in files:
        head = p.read_bytes()[:2]
        assert head[:1] != b"\x80", f"{p} looks like a pickle"


def test_a_damaged_task_file_is_computed_again_with_a_warning(tmp_path, monkeypatch, capsys):
    from rzda_compare.study.store import task_path

    real = study.run_task
    _interrupt_after(monkeypatch, 1)
    out = tmp_path / "o"
    with pytest.raises(StudyInterrupted):
        run_study(SMOKE, out, progress="none")
    first = plan_tasks(expand_cases(SMOKE)[1])[0]
    p = task_path(out, first)
    p.write_bytes(p.read_bytes()[:100])  # cut short
    monkeypatch.setattr(study.tasks, "run_task", real)
    capsys.readouterr()
    res = run_study(SMOKE, out, progress="none")
    assert f"{p}: cannot be read" in capsys.readouterr().err
    assert not res.failed and res.n_computed == len(plan_tasks(expand_cases(SMOKE)[1]))


def test_a_planted_pickle_in_the_task_folder_is_never_unpickled(tmp_path, monkeypatch):
    import pickle

    from rzda_compare.study.store import task_path

    out = tmp_path / "o"
    real = study.run_task
    _interrupt_after(monkeypatch, 1)
    with pytest.raises(StudyInterrupted):
        run_study(SMOKE, out, progress="none")
    sentinel = tmp_path / "SENTINEL"

    class Boom:
        def __reduce__(self):
            return (open, (str(sentinel), "w"))

    t = plan_tasks(expand_cases(SMOKE)[1])[1]
    task_path(out, t).parent.mkdir(parents=True, exist_ok=True)
    task_path(out, t).write_bytes(pickle.dumps(Boom()))
    task_path(out, t).with_suffix(".pkl").write_bytes(pickle.dumps(Boom()))
    monkeypatch.setattr(study.tasks, "run_task", real)
    run_study(SMOKE, out, progress="none")
    assert not sentinel.exists()


def test_a_raising_case_gives_failed_rows_and_the_others_finish(tmp_path, fail_noise_case):
    fail_noise_case("step size underflow")
    res = run_study(SMOKE, tmp_path / "o", progress="none")
    assert res.failed and res.n_failed == 1
    s = res.summary
    bad = s[s["noise.noise_std"] == 0.1]
    assert (bad.status == "failed").all() and len(bad) == 3
    assert set(bad.error) == {"FloatingPointError: step size underflow"}
    assert (s[s["noise.noise_std"] == 0.05].status == "ok").all()


def test_an_output_folder_of_another_spec_is_refused(tmp_path):
    out = tmp_path / "o"
    run_study(SMOKE, out, progress="none")
    before = (out / "summary.csv").read_bytes()
    other = rc.spec.read_spec_file(SMOKE)
    other["sim"]["n_runs"] = 5
    with pytest.raises(study.StudyError, match="holds the results of another spec \\('smoke'"):
        run_study(other, out, progress="none")
    assert (out / "summary.csv").read_bytes() == before
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(study.StudyError, match="is not empty and holds no study manifest"):
        run_study(SMOKE, tmp_path / "busy", progress="none")


@pytest.mark.parametrize("name", ["paper_a", "paper_b", "paper_c", "paper_d", "detectors_at_design_point", "smoke",
                                  "operating_points", "references", "noise", "mismatch"])
def test_every_shipped_study_is_valid(name):
    raw, cases = expand_cases(STUDIES / f"{name}.toml")
    assert cases and raw["name"] == name


def test_the_resource_estimate_refuses_tasks_that_cannot_fit_naming_the_field():
    from rzda_compare.spec import SpecError
    from rzda_compare.study.cases import check_resources, estimate_resources

    _, cases = expand_cases(SMOKE)
    (e, _) = estimate_resources(cases)
    assert e["samples"] == 1001 and e["runs_per_task"] == 10
    assert e["task_bytes"] == 10 * e["run_bytes"] and 1e5 < e["run_bytes"] < 1e7
    check_resources(cases, memory=1e12)  # fits
    with pytest.raises(SpecError, match=r"^sim.block_runs: 1 task\(s\) at once of 10 runs x 1001 samples need about"):
        check_resources(cases, memory=2 * e["run_bytes"])
    with pytest.raises(SpecError, match=r"^--jobs: 2 task\(s\) at once"):
        check_resources(cases, jobs=2, memory=30 * e["run_bytes"])
    with pytest.raises(SpecError, match=r"^sim.Ts: one run of 1001 samples"):
        check_resources(cases, memory=e["run_bytes"])


class LateNaN(rc.Detector):
    """A detector whose residual turns NaN after 800 samples (passes the probe, fails the study)."""

    parameters = {}

    def _reset(self, setup, rng):
        pass

    def _update(self, u_p, y):
        v = np.nan if self.n_samples_ >= 800 else 0.0
        return np.full((u_p.shape[0], 2), v)


def test_a_residual_that_is_not_finite_fails_its_detector_with_the_sample():
    spec = {**SMALL, "detectors": [{"kind": "nominal_residual"}, {"kind": "test_study:LateNaN", "label": "nan"}],
            "sim": {"n_runs": 2, "horizon": 1000.0, "Ts": 1.0}}
    with allow_imports():
        _, (case,) = expand_cases(spec)
    res = study.run_task(plan_tasks([case])[0])
    assert res["detectors"]["nan"] == {"error": "FloatingPointError: the residual is not finite from sample 800 "
                                                "(t = 800 s, normal runs) on"}
    assert "error" not in res["detectors"]["nominal_residual"]


# --- calibration policies ----------------------------------------------------------------------------------

def _policy_spec(policy, level=10.0, n=200):
    return {"name": "policy", "plant": {"kind": "four_tank"}, "reference": {"level": level},
            "design": {"point": [10.0, 10.0]},
            "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 300.0, "end": 400.0},
            "evaluation": {"commissioning": [100.0, 200.0], "early": 60.0}, "alarm": {"window": [100.0, 200.0]},
            "detectors": [{"kind": "nominal_residual"}, {"kind": "luenberger"}],
            "calibration": {"n_runs": n, "target_far": 0.05, "policy": policy},
            "sim": {"n_runs": n, "horizon": 400.0, "block_runs": 200}}


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["per_case", "commissioned"])
def test_false_alarms_on_runs_the_thresholds_never_saw_are_at_the_target(tmp_path, policy):
    from scipy.stats import binomtest

    res = run_study(_policy_spec(policy), tmp_path, progress="none")
    rows = res.results
    cal = set(rows[rows.kind == "calibration"].run)
    normal = rows[rows.kind == "normal"]
    assert cal and not cal & set(normal.run)  # the thresholds never saw the evaluation runs
    for det, g in normal.groupby("detector"):
        k, n = int(g.alarm.sum()), len(g)
        lo, hi = binomtest(k, n).proportion_ci(confidence_level=0.99)
        assert lo <= 0.05 <= hi, (policy, det, k, n)
    assert set(res.summary.calibration_policy) == {policy}


def test_commissioned_thresholds_are_not_relearned_when_the_operating_point_moves(tmp_path):
    # at 11 cm instead of the design's 10 cm the mismatch bias of the nominal residual moves by more than the
    # commissioned spread: every attack-free run alarms; per case, the baseline is learned again and it does not
    far = {}
    for policy in ("per_case", "commissioned"):
        res = run_study(_policy_spec(policy, level=11.0, n=40), tmp_path / policy, progress="none")
        far[policy] = res.summary.set_index("detector").far
    assert far["commissioned"]["nominal_residual"] == 1.0
    assert far["per_case"]["nominal_residual"] <= 0.2


def test_a_detector_that_cannot_run_on_the_plant_is_a_skipped_row_with_the_reason(tmp_path):
    spec = {"name": "skip", "plant": {"kind": "van_de_vusse"}, "attack": {"kind": "robust_zda"},
            "detectors": [{"kind": "nominal_residual"},
                          {"kind": "augmented_observer", "label": "h3", "params": {"measure": ["h3"]}}],
            "calibration": {"n_runs": 20, "target_far": 0.05}, "sim": {"Ts": 1.0, "n_runs": 2, "save_traces": False}}
    res = run_study(spec, tmp_path / "o", progress="none")
    sm = res.summary.set_index("detector")
    assert sm.loc["nominal_residual", "status"] == "ok"
    assert sm.loc["h3", "status"] == "skipped" and sm.loc["h3", "error"].startswith("VanDeVusse has no signal h3")
    assert verdict(res.summary).tolist() == [verdict(res.summary.iloc[:1]).iloc[0], "skipped"]


def _campaign(policy, n=30):
    spec = _policy_spec(policy, n=n)
    spec["calibration"]["campaign"] = [
        {"label": "step", "reference": {"kind": "steps", "levels": [0.0, 1.0], "times": [250.0]}},
        {"label": "inflow", "disturbances": [{"kind": "process", "params": {"channel": "q4", "size": 0.5,
                                                                             "start": 250.0}}]}]
    return spec


def test_the_campaign_runs_its_conditions_and_its_thresholds_see_them(tmp_path):
    from rzda_compare.spec import validate_spec
    from rzda_compare.study.loop import build_loop

    lp = build_loop(validate_spec(_campaign("campaign")))
    traces = lp.calibration_traces(np.arange(30, 36))
    assert sorted(traces) == ["calibration@0", "calibration@1", "calibration@2"]
    assert [list(tr.run_ids) for tr in traces.values()] == [[30, 33], [31, 34], [32, 35]]  # run i: condition i mod 3
    quiet, step, inflow = (traces[f"calibration@{j}"] for j in range(3))
    late = quiet.t > 350.0
    assert abs(quiet.y[:, late, 0].mean() - 10.0) < 0.1 and step.y[:, late, 0].mean() > 10.8
    assert inflow.signals["h4"][:, -1].mean() > quiet.signals["h4"][:, -1].mean() + 0.5  # tank 4 fills
    sm = {}
    for p in ("commissioned", "campaign"):
        spec = _campaign(p)
        spec["calibration"]["campaign"] = spec["calibration"]["campaign"][:1]  # the step alone
        spec["detectors"] = [{"kind": "nominal_residual"}, {"kind": "nominal_reference"}]
        sm[p] = run_study(spec, tmp_path / p, progress="none").summary.set_index("detector").threshold
    # the same baseline (the quiet design conditions), a threshold that has seen the step: 1.34 -> 4.13
    assert sm["campaign"]["nominal_residual"] > 2 * sm["commissioned"]["nominal_residual"]
    # the oracle is told each condition's reference: 2.90 (19.8 if it were given the design point's)
    assert sm["campaign"]["nominal_reference"] < sm["campaign"]["nominal_residual"]


def test_a_detector_learns_from_the_commissioning_window_only():
    from rzda_compare.spec import validate_spec
    from rzda_compare.study.loop import build_loop

    spec = _policy_spec("per_case", n=30)
    spec["reference"] = {"kind": "steps", "levels": [10.0, 11.0], "times": [250.0]}  # a change after it
    record = build_loop(validate_spec(spec)).commissioning_record()
    assert record["t"][0] == 100.0 and record["t"][-1] == 200.0  # evaluation.commissioning
    assert np.abs(record["y"] - 10.0).max() < 1.0  # the step at 250 s is not in it


def test_the_campaign_names_a_case_only_under_its_policy():
    from rzda_compare.study.cases import expand_cases

    plain, with_campaign = (expand_cases(s)[1] for s in (_policy_spec("per_case", n=30), _campaign("per_case")))
    assert plain[0].case_id == with_campaign[0].case_id
    assert expand_cases(_campaign("campaign"))[1][0].case_id != plain[0].case_id


@pytest.mark.parametrize("campaign, message", [
    (None, "calibration.campaign: is required with policy"),
    ([{"label": "x"}], r"calibration.campaign\[0\]: changes nothing"),
    ([{"reference": {"kind": "steps", "levels": [10.0]}, "when": 1}], r"calibration.campaign\[0\].when: unknown key"),
    ([{"disturbances": [{"kind": "process", "params": {"channel": "q9", "size": 0.5, "start": 1.0}}]}],
     r"calibration.campaign\[0\].disturbances\[0\].params.channel"),
])
def test_a_bad_campaign_is_refused_naming_the_field(campaign, message):
    from rzda_compare.spec import SpecError, validate_spec

    spec = _policy_spec("campaign")
    if campaign is not None:
        spec["calibration"]["campaign"] = campaign
    with pytest.raises(SpecError, match=message):
        validate_spec(spec)


def test_the_damage_an_attack_does_against_each_detector(small_study):
    """The margin a detector leaves the defender before the plant fails, and the attack's success (failure
    before any attributable alarm), each with its interval."""
    s = small_study.summary.set_index("detector")
    assert s.loc["ukf", "attack_success_rate"] == 1.0 and np.isnan(s.loc["ukf", "margin_median"])  # it misses
    for det in ("nominal_residual", "controller_replica", "input_drift"):
        r = s.loc[det]
        assert r["attack_success_rate"] == 0.0
        # every run is caught: the margin is the failure time less the alarm time
        assert r["margin_median"] == pytest.approx(r["failed_time_median"] - 700.0 - r["delay_median"], abs=2.0)
        assert r["margin_median_lo"] <= r["margin_median"] <= r["margin_median_hi"]
    assert s.loc["controller_replica", "margin_median"] == pytest.approx(221.5)


# --- shared work -------------------------------------------------------------------------------------------

def _sibling_cases():
    """A sweep over the three policies and two variations a fixed policy does not see (the design's reference,
    an inflow), with detectors that learn from data and measure extra signals."""
    spec = _campaign("per_case", n=6)
    spec.update(reference=[{"label": "10", "level": 10.0}, {"label": "10 inflow", "level": 10.0}],
                disturbances=[{"kind": "process", "params": {"channel": "q4", "size": [0.0, 0.5], "start": 250.0}}],
                sweep={"zip": [["reference", "disturbances[0].params.size"]]})
    spec["calibration"].update(policy=["per_case", "commissioned", "campaign"], target_far=0.2)
    spec["detectors"] += [{"kind": "data_driven", "params": {"lags": 10}},
                          {"kind": "augmented_observer", "params": {"measure": ["h3"]}}, {"kind": "ukf"}]
    spec["sim"].update(n_runs=4, block_runs=3, Ts=1.0)
    return expand_cases(spec)[1]


def test_tasks_that_simulate_alike_are_grouped_and_give_the_results_of_each_alone(monkeypatch):
    import rzda_compare.study.loop as loop_module
    from rzda_compare.study.tasks import group_tasks, run_tasks

    calls = {"simulate": 0, "detector": 0}

    def counted(name, fn):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return fn(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(loop_module, "simulate", counted("simulate", loop_module.simulate))
    monkeypatch.setattr(rc.Detector, "run", counted("detector", rc.Detector.run))

    cases = _sibling_cases()
    tasks = plan_tasks(cases)
    groups = group_tasks(tasks)
    by_key = {t.key: t for t in tasks}
    assert sorted(t.key for g in groups for t in g) == sorted(by_key)
    policy = {c.case_id: c.spec.calibration.policy for c in cases}
    # each evaluation block: its three policies in one group; the fixed policies' calibration blocks: both
    # variations in one group (a per-case calibration runs the case's own conditions: alone)
    sizes = sorted((g[0].part, len(g), tuple(sorted({policy[t.case.case_id] for t in g}))) for g in groups)
    assert sizes == sorted([("evaluation", 3, ("campaign", "commissioned", "per_case"))] * 4 +
                           [("calibration", 1, ("per_case",))] * 4 +
                           [("calibration", 4, ("campaign", "commissioned"))] * 2)
    alone = {t.key: study.run_task(t) for t in tasks}
    counts_alone, calls["simulate"], calls["detector"] = dict(calls), 0, 0
    together = {r["key"]: r for g in groups for r in run_tasks(g)}
    # what is shared is computed once: a third of the evaluation runs, both fixed policies' calibration runs once
    assert calls["simulate"] < 0.6 * counts_alone["simulate"] and calls["detector"] < 0.6 * counts_alone["detector"]
    assert set(together) == set(alone)
    for key, res in alone.items():
        assert res["status"] == "ok", res["error"]
        for lab, red in res["detectors"].items():
            assert "error" not in red, (key, lab, red)
        _assert_same(together[key], res, key)


def _assert_same(a, b, where):
    if isinstance(b, dict):
        assert set(a) == set(b), where
        for k in b:
            _assert_same(a[k], b[k], f"{where}/{k}")
    elif isinstance(b, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(b, rc.Trace):
        for name in ("y", "u_p", "state"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{where}.{name}")
    else:
        assert a == b or (a != a and b != b), where


def test_work_is_shared_inside_a_group_only_and_residuals_are_read_only_there():
    from rzda_compare.study.loop import build_loop
    from rzda_compare.study.shared import shared_work, trace_key
    from rzda_compare.study.tasks import _residuals

    case = _sibling_cases()[0]
    lp = build_loop(case.spec)
    with shared_work() as work:
        a = lp.simulate([0, 1])
        assert lp.simulate([0, 1]) is a
        assert lp.simulate([0, 1], attack=True) is not a and lp.simulate([0, 2]) is not a
        assert trace_key(a) is not None and any(k[0] == "trace" for k in work)
        det = lp.detector(lp.detector_entries[0])
        first, _ = _residuals(lp, det, [a], ["normal"])
        again, describe = _residuals(lp, lp.detector(lp.detector_entries[0]), [a], ["normal"])
        assert again is first and not first["normal"].flags.writeable and describe == det.describe()
        with shared_work() as inner:  # a task's own context inside its group's: the group's work
            assert inner is work and lp.simulate([0, 1]) is a
        assert lp.simulate([0, 1]) is a
    b = lp.simulate([0, 1])
    assert b is not a
    np.testing.assert_array_equal(b.y, a.y)
    assert trace_key(b) == trace_key(a)


def test_detectors_that_measure_alike_share_one_measurement_and_keep_their_numbers():
    from rzda_compare.study.loop import build_loop
    from rzda_compare.study.shared import shared_work
    from rzda_compare.study.tasks import _measured

    lp = build_loop(_sibling_cases()[0].spec)
    extra = (("h3", 0.1), ("h4", 0.1))
    alone = _measured(lp, lp.simulate([0, 1]), extra, None)
    with shared_work() as work:
        tr = lp.simulate([0, 1])
        first = _measured(lp, tr, extra, work)
        assert _measured(lp, tr, extra, work) is first and not first.flags.writeable
        assert _measured(lp, tr, (("h3", 0.2),), work) is not first
    np.testing.assert_array_equal(first, alone)


def test_studies_run_side_by_side_write_the_bytes_each_writes_alone(tmp_path):
    from rzda_compare.spec import read_spec_file

    other = read_spec_file(SMOKE)
    other.update(name="smoke_b", noise={"noise_std": 0.2})
    for name, spec in (("a", SMOKE), ("b", other)):
        run_study(spec, tmp_path / "alone" / name, progress="none")
    res = study.run_studies([(SMOKE, tmp_path / "together" / "a"), (other, tmp_path / "together" / "b")],
                            progress="none")
    assert [r.n_cases for r in res] == [2, 1] and not any(r.failed for r in res)
    for name in ("a", "b"):
        for table in ("results", "summary", "tradeoff", "scenario"):
            assert (tmp_path / "together" / name / f"{table}.csv").read_bytes() == \
                (tmp_path / "alone" / name / f"{table}.csv").read_bytes(), (name, table)
    # finished: run again, nothing is computed
    assert [r.n_computed for r in study.run_studies([(SMOKE, tmp_path / "together" / "a")], progress="none")] == [0]


def test_studies_side_by_side_check_every_spec_before_writing_anything(tmp_path):
    bad = {"name": "bad", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
           "sim": {"n_runs": 0}}
    with pytest.raises(SpecError, match="sim.n_runs"):
        study.run_studies([(SMOKE, tmp_path / "a"), (bad, tmp_path / "b")], progress="none")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    with pytest.raises(study.StudyError, match="share an output folder"):
        study.run_studies([(SMOKE, tmp_path / "c"), (SMOKE, tmp_path / "c")], progress="none")
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("edit, field, words", [
    ({"sim": {"n_runs": 10 ** 9, "Ts": 10.0}}, "sim.n_runs", "tasks of at most sim.block_runs"),
    ({"sim": {"horizon": 1e308}}, "sim.Ts", "samples per run"),
    ({"sim": {"n_runs": 10 ** 7, "block_runs": 1000, "Ts": 100.0}}, "sim.n_runs", "the tables of one case"),
])
def test_absurd_sizes_are_refused_before_anything_is_planned_or_written(tmp_path, monkeypatch, edit, field, words):
    """The plan's size is estimated from the spec alone: no task list, no folder."""
    from rzda_compare.spec import read_spec_file
    from rzda_compare.study import cases

    monkeypatch.setattr(cases, "_physical_memory", lambda: 16e9)  # the same limits on any machine

    spec = read_spec_file(SMOKE)
    for section, values in edit.items():
        spec[section].update(values)
    with pytest.raises(rc.SpecError) as err:
        rc.run_study(spec, tmp_path / "o", progress="none")
    assert err.value.path == field and words in err.value.reason
    assert not (tmp_path / "o").exists()


def test_a_task_holds_a_range_of_run_ids():
    _, cases = expand_cases(SMOKE)
    tasks = plan_tasks(cases)
    assert all(isinstance(t.run_ids, range) for t in tasks)
    ids = sorted(i for t in tasks if t.case.index == 0 for i in t.run_ids)
    assert ids == list(range(cases[0].n_eval + cases[0].n_calibration))


def test_jobs_above_the_cores_are_refused_and_dask_workers_above_them_warned(tmp_path, monkeypatch):
    from rzda_compare.study import workers

    monkeypatch.setattr(workers, "usable_cores", lambda: 2)
    with pytest.raises(study.StudyError, match=r"^--jobs 3: this machine gives this process 2 core\(s\); give at"):
        rc.run_study(SMOKE, tmp_path / "o", jobs=3, progress="none")
    assert not (tmp_path / "o").exists()
    assert workers.check_jobs(2) == 2
    with pytest.warns(RuntimeWarning, match="--dask-workers 3: more local worker processes than the 2 core"):
        workers.check_dask_workers(3)
    from rzda_compare.report import ReportError, build_report

    with pytest.raises(ReportError, match=r"^--jobs 5: this machine"):
        build_report([tmp_path], jobs=5)


def test_a_plant_whose_integration_diverges_is_said_to_be_the_plant_s_with_the_sample_and_the_hint():
    from types import SimpleNamespace

    from rzda_compare.study.loop import _check_finite_state

    state = np.ones((2, 10, 3))
    state[1, 6:] = np.inf
    tr = SimpleNamespace(state=state, run_ids=np.array([4, 5]))
    class Heater:
        pass

    with pytest.raises(ValueError) as err:
        _check_finite_state(tr, Heater(), 0.5, 1)
    msg = str(err.value)
    assert msg.startswith("Heater: ")
    assert "its state is not finite from sample 6 (t = 3 s, run 5; the state before: [1. 1. 1.])" in msg
    assert "raise sim.n_sub (1 RK4 step(s) per sample now) or lower sim.Ts (0.5 s now)" in msg
    _check_finite_state(SimpleNamespace(state=np.ones((1, 3, 2)), run_ids=None), object(), 1.0, 1)  # finite: quiet
