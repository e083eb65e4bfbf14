"""A sequential design (``[sequential]``): runs added in stages until every verdict is decided, at a level that
keeps the decision's error rate, the same bytes serially, in parallel and resumed."""

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from rzda_compare import study
from rzda_compare.spec import SpecError, validate_spec
from rzda_compare.study import run_study
from rzda_compare.study.cases import expand_cases
from rzda_compare.study.store import StudyInterrupted
from rzda_compare.verdict import ERROR_RATE, verdict

SEQ = {
    "name": "seq", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "nominal_residual"}, {"kind": "controller_replica"}, {"kind": "input_drift"}],
    "evaluation": {"statistic": "norm", "commissioning": [400.0, 700.0]},
    "calibration": {"n_runs": 60, "target_far": 0.02}, "requirements": {"far_budget": 0.05},
    "sim": {"Ts": 1.0, "horizon": 1000.0, "n_runs": 20, "block_runs": 10, "save_traces": False},
    "sequential": {"max_runs": 120, "stage_runs": 40},
}


def _digests(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*.csv"))}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "serial"
    return run_study(SEQ, out, progress="none"), out


def test_runs_are_added_until_every_verdict_is_decided_at_the_spent_level(serial):
    res, out = serial
    case = expand_cases(SEQ)[1][0]
    assert case.stages() == [(0, 20), (20, 60), (60, 100), (100, 120)]
    assert case.decision_level == pytest.approx(1 - 2 * ERROR_RATE / 4)  # 98.75 %: the error spent over 4 looks
    sm = res.summary
    n = int(sm["n_runs"].iloc[0])
    # it stopped at the first stage's end where no detector was undecided, or at the cap
    assert n in (20, 60, 100, 120) and (n == 120 or not (verdict(sm) == "undecided").any())
    assert (sm["decision_level"] == case.decision_level).all() and (sm["max_runs"] == 120).all()
    # the rates' intervals are at that level
    from rzda_compare.stats import binomial_interval

    k = round(sm["far"].iloc[0] * n)
    assert (sm["far_lo"].iloc[0], sm["far_hi"].iloc[0]) == pytest.approx(binomial_interval(k, n, case.decision_level))
    r = res.results
    assert (r[r.kind == "attacked"].groupby("detector").size() == n).all()
    # the calibration runs come after the cap: no stage moves them, nor the thresholds set on them
    cal = r[r.kind == "calibration"]
    assert cal["run"].min() == 120 and cal["run"].max() == 179
    man = json.loads((out / "manifest.json").read_text())["cases"][0]
    assert man["stages"] == [[0, 20], [20, 60], [60, 100], [100, 120]] and man["calibration_runs"] == [120, 180]


def test_a_run_and_the_thresholds_are_the_same_whatever_the_stages(serial, tmp_path):
    """Run ``i`` is the same run in any stage, and the thresholds, set on the calibration runs after the cap, do
    not move: stages of 20 instead of 40 give the same rows for the runs both have."""
    res, _ = serial
    other = run_study({**SEQ, "sequential": {"max_runs": 120, "stage_runs": 20}}, tmp_path / "o", progress="none")
    a, b = res.results, other.results
    n = min(int(res.summary["n_runs"].iloc[0]), int(other.summary["n_runs"].iloc[0]))
    cols = ["detector", "kind", "run", "threshold", "max_monitored", "max_window", "outcome"]

    def rows(t):
        return t[t["run"] < n][cols].sort_values(["detector", "kind", "run"]).reset_index(drop=True)

    pd.testing.assert_frame_equal(rows(a), rows(b), check_exact=True)
    cal = res.results[res.results.kind == "calibration"]
    assert (cal["run"] >= 120).all() and len(rows(a)) > 0


def test_serial_parallel_and_resumed_runs_write_the_same_bytes(serial, tmp_path, monkeypatch):
    _, clean = serial
    par = tmp_path / "par"
    run_study(SEQ, par, jobs=2, progress="none")
    assert _digests(par) == _digests(clean)
    calls = []
    real = study.run_task

    def interrupted(task):
        if len(calls) == 5:  # inside the second stage
            raise KeyboardInterrupt
        calls.append(task.key)
        return real(task)

    monkeypatch.setattr(study.tasks, "run_task", interrupted)
    out = tmp_path / "killed"
    with pytest.raises(StudyInterrupted):
        run_study(SEQ, out, progress="none")
    monkeypatch.setattr(study.tasks, "run_task", real)
    res = run_study(SEQ, out, progress="none")
    assert _digests(out) == _digests(clean)
    n_tasks = 6 + sum(-(-(hi - lo) // 10) for lo, hi in expand_cases(SEQ)[1][0].stages()
                      if hi <= int(res.summary["n_runs"].iloc[0]))
    assert res.n_computed == n_tasks - 5  # the saved tasks, of both stages, were not computed again


def test_a_dask_cluster_runs_the_stages_to_the_same_bytes(serial, tmp_path):
    """The stages go through one round of the pool each: a Dask cluster gives the serial run's bytes."""
    distributed = pytest.importorskip("distributed")
    _, clean = serial
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        run_study(SEQ, tmp_path / "dask", dask_workers=cluster, progress="none")
    assert _digests(tmp_path / "dask") == _digests(clean)


@pytest.mark.parametrize("looks", [[40, 80, 160, 400], [20, 60, 100, 140, 180, 220, 260, 300, 340, 380]])
def test_the_spent_level_keeps_a_wrong_decision_over_every_look_within_the_error_rate(looks):
    """Simulated: a detector whose false-alarm rate is exactly the budget (the hardest case for failing it
    wrongly) and one at twice it; stopping at the first look that decides, with each look's interval at the
    spent level, a wrong decision (failing the first, passing the second) comes in at most ERROR_RATE of the
    studies (union bound over the looks; 20,000 simulated studies, seeded)."""
    from rzda_compare.stats import binomial_interval
    from rzda_compare.verdict import decide

    level = 1 - 2 * ERROR_RATE / len(looks)
    rng = np.random.default_rng(7)
    for true, wrong_word in ((0.05, "fails"), (0.10, "passes")):
        alarms = np.cumsum(rng.random((20_000, looks[-1])) < true, axis=1)
        wrong = np.zeros(20_000, bool)
        undecided = np.ones(20_000, bool)
        for n in looks:
            k = alarms[:, n - 1]
            lo, hi = binomial_interval(k, n, level)
            said = np.array([decide(a, b, 0.05) for a, b in zip(lo, hi, strict=True)])
            wrong |= undecided & (said == wrong_word)
            undecided &= said == "undecided"
        assert wrong.mean() <= ERROR_RATE + 3 * np.sqrt(ERROR_RATE * (1 - ERROR_RATE) / 20_000), (true, wrong.mean())


@pytest.mark.parametrize("section, field", [({"max_runs": 10}, "sequential.max_runs"),
                                            ({"stage_runs": 10}, "sequential.stage_runs"),
                                            ({"max_runs": 0}, "sequential.max_runs")])
def test_a_bad_sequential_design_is_refused_naming_the_field(section, field):
    with pytest.raises(SpecError) as err:
        validate_spec({**SEQ, "sequential": section})
    assert err.value.path == field


def test_a_fixed_design_keeps_its_case_ids_and_files():
    """Without ``[sequential]`` a case has the id and the stored spec it had before the section existed."""
    fixed = {k: v for k, v in SEQ.items() if k != "sequential"}
    case = expand_cases(fixed)[1][0]
    assert not case.sequential and case.stages() == [(0, 20)] and case.decision_level == 0.95
    assert case.case_id == expand_cases({**fixed, "sequential": {}})[1][0].case_id
    assert case.case_id != expand_cases(SEQ)[1][0].case_id
