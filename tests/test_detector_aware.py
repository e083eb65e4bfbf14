"""The detector-aware attack (rzda_compare.detector_aware): the scaled robust ZDA family, the stealth rule, the
search, and rzda worst-case."""

import json

import numpy as np
import pandas as pd
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector_aware import ScaledZDA, _judge, run_worst_case, worst_case_attack
from rzda_compare.spec import SpecError
from rzda_compare.study import run_study
from rzda_compare.study.cases import expand_cases
from rzda_compare.study.loop import build_loop
from rzda_compare.study.store import StudyError

SMALL = {
    "name": "worst_small", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "scaled_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "nominal_residual"}, {"kind": "controller_law"}, {"kind": "ukf"}],
    "evaluation": {"commissioning": [300.0, 500.0]}, "alarm": {"window": [300.0, 500.0]},
    "calibration": {"n_runs": 20, "target_far": 0.05},
    "sim": {"n_runs": 10, "horizon": 1000.0, "block_runs": 10, "save_traces": False},
    "worst_case": {"n_train": 10, "popsize": 4, "maxiter": 3},
}


def _loop(spec=SMALL):
    _, cases = expand_cases(spec)
    return build_loop(cases[0].spec)


def test_gain_one_is_the_robust_zda_and_the_gain_scales_its_input():
    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    kw = dict(onset=700.0, end=1000.0, delta0=0.05)
    runs = [rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), horizon=900.0, attack=a,
                        detector_model=nominal, noise=rc.MeasurementNoise(std=0.05))
            for a in (rc.RobustZDA(**kw), ScaledZDA(**kw), ScaledZDA(gain=0.5, **kw))]
    assert np.array_equal(runs[0].alpha, runs[1].alpha)
    assert np.abs(runs[0].alpha).max() > 0.01
    # the gain scales the injected input; the attacker's copy of the zero dynamics is the same
    np.testing.assert_allclose(runs[2].alpha, 0.5 * runs[1].alpha, rtol=0, atol=1e-15)


def test_the_stealth_rule_counts_attributable_alarms_until_the_failure_and_bounds_the_rise():
    t = np.arange(6.0)
    twin = np.array([[0.5, 0.5, 0.5, 0.5, 0.5, 0.5], [0.5, 1.2, 0.5, 0.5, 0.5, 0.5]])
    stat = twin + np.array([0.0, 0.0, 0.1, 0.2, 0.3, 0.9])  # the attack's rise grows
    exc = np.tile(np.arange(6.0), (2, 1))
    # no failure: run 0's statistic crosses h = 1 at sample 5, where its twin does not: detected
    damage, stealthy, slack = _judge(t, stat, twin, exc, np.array([np.nan, np.nan]), 1.0, 0.02)
    assert stealthy.tolist() == [False, False] and damage.tolist() == [5.0, 5.0]
    assert slack == pytest.approx([0.9 - 0.02, 0.9 - 0.02])
    # the plant fails at t = 3: the span ends there (an alarm after it helps no one), the damage too
    damage, stealthy, slack = _judge(t, stat, twin, exc, np.array([3.0, 3.0]), 1.0, 0.02)
    assert stealthy.tolist() == [True, True] and damage.tolist() == [2.0, 2.0]
    # the twin's own alarm (run 1, sample 1) is no detection; the rise bound still holds the attacker to 2 %
    assert slack == pytest.approx([0.1 - 0.02, 0.1 - 0.02])
    # without an attack the rule holds and nothing is detected
    _, stealthy, slack = _judge(t, twin, twin, 0 * exc, np.array([np.nan, np.nan]), 1.0, 0.02)
    assert stealthy.all() and (slack <= 0).all()


@pytest.fixture(scope="module")
def searched():
    lp = _loop()
    rows = {e.label: worst_case_attack(lp, e, n_train=10, popsize=4, maxiter=3) for e in lp.detector_entries}
    return lp, rows


@pytest.mark.slow
def test_a_noise_free_residual_leaves_the_attacker_next_to_nothing(searched):
    _, rows = searched
    # the controller law's residual is u_p - C(y): exactly the injection, judged against the scale floor (1e-6 V)
    law, paper = rows["controller_law"], rows["nominal_residual"]
    assert law["found"] and law["delta0"] < 1e-8 and law["damage_median"] < 1e-5
    assert law["damage_median"] < 1e-3 * paper["damage_median"]


def test_the_attack_found_stays_stealthy_on_every_scored_run_of_the_study(searched, tmp_path):
    lp, rows = searched
    row = rows["nominal_residual"]
    assert row["found"] and row["train_slack"] <= 0 and row["stealthy_rate"] == 1.0
    assert row["damage_median"] > 0 and row["evaluations"] >= 16
    # the study itself, run with the attack found, scores it on the same runs: no attributable alarm in any
    spec = {**SMALL, "attack": {**SMALL["attack"], "delta0": float(row["delta0"]), "gain": float(row["gain"])},
            "detectors": [{"kind": "nominal_residual"}]}
    res = run_study(spec, tmp_path / "s", progress="none")
    s = res.summary.iloc[0]
    assert s.threshold == pytest.approx(row["threshold"], rel=1e-12)  # the threshold the attacker was given
    att = res.results[res.results.kind == "attacked"]
    assert len(att) == 10 and not att.alarm.any() and (s.detected_rate, s.late_rate) == (0.0, 0.0)
    assert s.excursion_max_median == pytest.approx(row["damage_median"], rel=1e-6)
    # the statistic stays below the threshold in every scored run (its twin does not alarm in the window either)
    nrm = res.results[res.results.kind == "normal"].set_index("run")
    below = att.set_index("run").max_window < s.threshold
    assert (below | (nrm.max_window > s.threshold)).all()


def test_a_detector_blind_to_the_attack_lets_it_do_more_damage(searched):
    _, rows = searched
    assert rows["ukf"]["found"] and rows["ukf"]["damage_median"] > 10 * rows["nominal_residual"]["damage_median"]


def test_rzda_worst_case_writes_one_row_per_case_and_detector_and_resumes(tmp_path):
    spec = {**SMALL, "detectors": [{"kind": "controller_law"}, {"kind": "controller_replica"}]}
    with pytest.raises(SpecError, match=r"detectors: no detector labelled \['nope'\]"):
        run_worst_case(spec, tmp_path / "refused", detectors=["nope"])
    assert not (tmp_path / "refused").exists()
    lines = []
    table = run_worst_case(spec, tmp_path / "w", jobs=2, progress=lines.append)  # two worker processes
    assert table.detector.tolist() == ["controller_law", "controller_replica"] and (table.status == "ok").all()
    assert len(lines) == 2 and pd.read_csv(tmp_path / "w" / "worst_case.csv").shape[0] == 2
    saved = sorted((tmp_path / "w" / "worst_case").glob("*.json"))
    assert len(saved) == 2 and json.loads(saved[0].read_text())["detector"] == "controller_law"
    # a second call computes nothing: every search is saved
    again = []
    run_worst_case(spec, tmp_path / "w", progress=again.append)
    assert again == []
    # another spec's searches are not mixed in: refused before anything is written
    other = {**spec, "noise": {"noise_std": 0.2}}
    with pytest.raises(StudyError, match="holds the searches of another spec"):
        run_worst_case(other, tmp_path / "w")
    assert len(list((tmp_path / "w" / "worst_case").glob("*.json"))) == 2


def test_no_stealthy_member_is_a_row_saying_so():
    lp = _loop()
    entry = next(e for e in lp.detector_entries if e.label == "controller_law")
    # offsets from 0.1 cm up: the controller law sees every one of them at once
    row = worst_case_attack(lp, entry, delta0=(0.1, 1.0), n_train=4, popsize=2, maxiter=1)
    assert not row["found"] and row["delta0"] == 0.0 and row["damage_median"] == 0.0 and row["train_slack"] > 0
