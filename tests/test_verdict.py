"""The verdict: requirements, attributable detections, the grade; a detector blind to the attack detects nothing."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rzda_compare.base import Param
from rzda_compare.detector import Detector
from rzda_compare.study import run_study
from rzda_compare.verdict import (
    ERROR_RATE,
    Requirements,
    classify_runs,
    decide,
    decisions,
    first_attributable,
    run_deadlines,
    verdict,
)


class OutputNoise(Detector):
    """Blind to the attack by construction: the measured output's change over one sample, ``y[k] - y[k-1]``.

    Under a robust ZDA the true output stays on its reference, so this residual is the sensor noise's
    difference: attacked run ``i`` and its attack-free twin (the same noise) alarm at the same samples.
    """

    reads = ("y",)
    parameters = {"gain": Param(1.0, "scale of the residual", low=0, low_open=True)}

    def _reset(self, setup, rng):
        self.last_ = None

    def _run(self, u_p, y):
        prev = np.concatenate([y[:, :1] if self.last_ is None else self.last_, y[:, :-1]], axis=1)
        self.last_ = y[:, -1:]
        return float(self.gain) * (y - prev)


BLIND = {
    "name": "blind", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "test_verdict:OutputNoise", "label": "blind"}, {"kind": "nominal_residual"}],
    "evaluation": {"statistic": "norm", "commissioning": [400.0, 700.0]},
    "calibration": {"n_runs": 40, "target_far": 0.25},
    "requirements": {"far_budget": 0.25},
    "sim": {"Ts": 0.5, "horizon": 1000.0, "n_runs": 40, "save_traces": False},
}


@pytest.fixture(scope="module")
def blind(tmp_path_factory):
    return run_study(BLIND, tmp_path_factory.mktemp("blind"), progress="none", allow_imports=True)


def test_a_detector_blind_to_the_attack_detects_nothing(blind):
    sm = blind.summary.set_index("detector")
    row = sm.loc["blind"]
    # its false alarms after the onset are its twins' too: none is attributed to the attack
    assert row.detected_rate == 0.0 and row.missed_rate + row.late_rate + row.pre_onset_rate == 1.0
    assert row.coincident_rate >= 0.2  # what the old scoring counted as detections (10 of 40 runs here)
    assert row.auc_lo <= 0.5 <= row.auc_hi and row.auc_early_lo <= 0.5 <= row.auc_early_hi
    assert verdict(sm.reset_index()).iloc[0] in ("misses", "false alarms, misses")
    # the paper's detector sees the attack in every run, and none of its detections is its twin's alarm
    paper = sm.loc["nominal_residual"]
    assert paper.missed_rate == 0 and paper.detected_rate > 0 and paper.coincident_rate == 0


def test_attacked_rows_carry_their_outcome_and_the_rates_add_up(blind):
    att = blind.results[(blind.results.kind == "attacked") & (blind.results.detector == "blind")]
    assert set(att.outcome) <= {"detected", "late", "missed", "pre_onset"}
    assert att.alarm_before_onset.sum() == (att.outcome == "pre_onset").sum()
    assert np.isnan(att.detection_delay[att.outcome == "missed"]).all()
    sm = blind.summary.set_index("detector").loc["blind"]
    assert sm.pre_onset_rate == pytest.approx((att.outcome == "pre_onset").mean())
    # a pre-onset alarm is the twin's false alarm too: before the onset the two runs are the same
    nrm = blind.results[(blind.results.kind == "normal") & (blind.results.detector == "blind")]
    pre_twin = nrm.set_index("run").max_pre > nrm.threshold.iloc[0]
    assert (att.set_index("run").alarm_before_onset == pre_twin).all()


def test_an_alarm_counts_where_the_twin_is_quiet():
    s0 = np.array([[0.0, 2.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    s1 = np.array([[0.0, 2.0, 2.0, 0.0, 2.0], [0.0, 0.0, 2.0, 2.0, 0.0]])
    assert first_attributable(s1, s0, 1.0).tolist() == [4, 2]
    with pytest.raises(ValueError, match="one shape"):
        first_attributable(s1, s0[:1], 1.0)


def test_outcomes_by_deadline_and_failure():
    req = Requirements(far_budget=0.05, deadline=60.0, failure_margin=5.0)
    dl = run_deadlines(700.0, req, [np.nan, 730.0, 690.0])
    assert dl.tolist() == [760.0, 725.0, 700.0]  # a plant that fails before the onset: due at the onset
    out, delay = classify_runs([720.0, 726.0, np.nan], [False, False, False], dl, 700.0)
    assert out.tolist() == ["detected", "late", "missed"]
    assert delay[:2].tolist() == [20.0, 26.0] and np.isnan(delay[2])
    out, delay = classify_runs([720.0], [True], [760.0], 700.0)
    assert out.tolist() == ["pre_onset"] and np.isnan(delay[0])


def test_a_rate_per_hour_is_a_per_run_probability():
    from rzda_compare.spec import validate_spec

    spec = {"name": "h", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
            "detectors": [{"kind": "nominal_residual"}], "requirements": {"far_per_hour": 0.1},
            "sim": {"horizon": 1200.0}, "evaluation": {"commissioning": [400.0, 700.0]},
            "calibration": {"target_far": 0.01}}
    assert Requirements.from_spec(validate_spec(spec)).far_budget == pytest.approx(1 - np.exp(-0.1 * 500 / 3600))
    default = validate_spec({**spec, "requirements": {}})
    assert Requirements.from_spec(default).far_budget == 0.01  # default: the calibration target
    # with a fault from 900 s the false alarms are counted over the 200 s before it
    wear = {"kind": "actuator_drift", "role": "fault", "params": {"size": -0.05, "start": 900.0, "stop": 1100.0}}
    faulty = validate_spec({**spec, "disturbances": [wear]})
    assert Requirements.from_spec(faulty).far_budget == pytest.approx(1 - np.exp(-0.1 * 200 / 3600))


def test_each_requirement_is_decided_from_the_ends_of_its_interval():
    from rzda_compare.stats import binomial_interval as ci

    base = {"status": "ok", "far_budget": 0.05, "miss_budget": 0.05}

    def row(fa, n_fa, miss, n_miss):
        (fl, fh), (ml, mh) = ci(fa, n_fa), ci(miss, n_miss)
        return {"far": fa / n_fa, "far_lo": fl, "far_hi": fh, "missed_or_late": miss / n_miss,
                "missed_or_late_lo": ml, "missed_or_late_hi": mh}

    rows = [
        row(0, 80, 0, 80),  # both upper ends within 5 %: passes
        row(0, 40, 0, 40),  # 40 clean runs reach 8.8 %: undecided
        row(4, 40, 0, 40),  # 4 of 40 false alarms, [2.8, 23.7] %: undecided, not failed
        row(10, 40, 0, 80),  # the lower end above 5 %: fails on false alarms
        row(0, 80, 20, 40),
        row(10, 40, 20, 40),
        {"status": "failed"},
        {"status": "skipped"},
        {**row(40, 40, 0, 1), "missed_or_late": np.nan, "missed_or_late_lo": np.nan, "missed_or_late_hi": np.nan},
    ]
    got = verdict(pd.DataFrame([{**base, **r} for r in rows]))
    # the last: every run alarmed before the onset, so nothing can be said of misses; the false alarms decide
    assert got.tolist() == ["passes", "undecided", "undecided", "false alarms", "misses", "false alarms, misses",
                            "failed", "skipped", "false alarms"]
    d = decisions(pd.DataFrame([{**base, **r} for r in rows[:3]]))
    assert d.to_dict("list") == {"false_alarms": ["passes", "undecided", "undecided"],
                                 "misses": ["passes", "undecided", "undecided"]}
    assert decisions(pd.DataFrame([{**base, **rows[0]}]).drop(columns=["far_lo", "far_hi"]))["false_alarms"][0] == \
        "undecided"  # a table without intervals decides nothing


def test_a_fault_seen_before_the_attack_leaves_no_run_to_ask_about_it():
    """In a case with a fault (a fault_alarm_rate), every attacked run alarmed at the fault before the onset: misses
    are moot, and the row is decided "fault first" once its false alarms (before the fault) pass."""
    from rzda_compare.stats import binomial_interval as ci

    none = {"missed_or_late": np.nan, "missed_or_late_lo": np.nan, "missed_or_late_hi": np.nan, "pre_onset_rate": 1.0}
    rows = []
    for k, n in ((0, 80), (0, 40), (20, 40)):
        lo, hi = ci(k, n)
        rows.append({"status": "ok", "far_budget": 0.05, "far": k / n, "far_lo": lo, "far_hi": hi, **none,
                     "fault_alarm_rate": 1.0})
    rows.append({**rows[0], "fault_alarm_rate": np.nan})  # no fault: nothing to say of misses, undecided
    rows.append({**rows[0], "pre_onset_rate": 0.5, "missed_or_late_lo": 0.0, "missed_or_late_hi": 0.04})
    rows.append({"status": "ok", "far_budget": 0.05, "far": 0.0, "far_lo": np.nan, "far_hi": np.nan, **none,
                 "fault_alarm_rate": 1.0, "runs_alike": True})  # noise-free: exact rates, fault first too
    sm = pd.DataFrame(rows)
    assert verdict(sm).tolist() == ["fault first", "undecided", "false alarms", "undecided", "passes", "fault first"]
    assert decisions(sm)["misses"].tolist()[:3] == ["moot"] * 3


@pytest.mark.parametrize("true_rate", [0.05, 0.025, 0.10])
def test_the_decision_rule_errs_at_most_at_its_stated_rate(true_rate):
    """Simulated: a detector whose false-alarm rate equals the 5 % budget, one at half of it, one at twice; runs
    of 40, 80, 200 and 500.  One within the budget is failed, and one above it passed, in at most ERROR_RATE
    (2.5 %) of the studies: computed exactly from the binomial law, and checked on 20,000 simulated studies."""
    from scipy import stats as st

    from rzda_compare.stats import binomial_interval

    budget = 0.05
    rng = np.random.default_rng(41)
    for n in (40, 80, 200, 500):
        k = np.arange(n + 1)
        lo, hi = binomial_interval(k, n)
        said = np.array([decide(a, b, budget) for a, b in zip(lo, hi, strict=True)])
        wrong = said == ("fails" if true_rate <= budget else "passes")
        exact = float(st.binom.pmf(k, n, true_rate)[wrong].sum())
        assert exact <= ERROR_RATE, (n, exact)
        draws = rng.binomial(n, true_rate, 20_000)
        assert abs(wrong[draws].mean() - exact) <= 4 * np.sqrt(exact * (1 - exact) / 20_000) + 1e-12
    # and the rule decides with enough runs: at half the budget and 500 runs, 81 % of studies pass
    lo, hi = binomial_interval(np.arange(501), 500)
    assert st.binom.pmf(np.arange(501), 500, 0.025)[hi <= budget].sum() == pytest.approx(0.809, abs=0.001)


def test_bad_requirements_are_refused_naming_the_field():
    from rzda_compare.spec import SpecError, validate_spec

    base = {"name": "x", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
            "detectors": [{"kind": "nominal_residual"}]}
    for req, field in (({"far_budget": 1.5}, "requirements.far_budget"), ({"deadline": 0}, "requirements.deadline"),
                       ({"deadline": 400.0}, "requirements.deadline"),
                       ({"far_budget": 0.1, "far_per_hour": 1.0}, "requirements"),
                       ({"miss_budget": 0}, "requirements.miss_budget"), ({"dead_line": 5}, "requirements.dead_line")):
        with pytest.raises(SpecError) as err:
            validate_spec({**base, "requirements": req})
        assert err.value.path == field


STORED = sorted((Path(__file__).resolve().parent.parent / "docs" / "results").glob("*/summary.csv"))


@pytest.mark.parametrize("path", STORED, ids=[p.parent.name for p in STORED])
def test_stored_study_tables_keep_the_verdict_and_auc_promises(path):
    """The shipped studies' tables behind the README: every AUC interval contains its estimate, and no case
    passes unless the upper ends of its false-alarm and missed-or-late intervals are within their budgets (or,
    for runs that are copies of one, the rates themselves)."""
    from rzda_compare.verdict import HOLDS

    sm = pd.read_csv(path)
    for col in ("auc", "auc_early"):
        ok = sm[sm[f"{col}_lo"].notna()]
        assert ((ok[f"{col}_lo"] <= ok[col] + 1e-12) & (ok[col] <= ok[f"{col}_hi"] + 1e-12)).all(), col
    held = sm[verdict(sm).isin(HOLDS)]
    alike = held["runs_alike"].eq(True) if "runs_alike" in held else pd.Series(False, index=held.index)
    far = held["far"].where(alike, held["far_hi"])
    unmet = held["missed_or_late"].where(alike, held["missed_or_late_hi"])
    assert (far <= held["far_budget"] + 1e-12).all()
    assert (unmet <= held["miss_budget"] + 1e-12).all()
    rates = sm[["detected_rate", "late_rate", "missed_rate", "pre_onset_rate"]].sum(axis=1)
    assert np.allclose(rates[sm["status"] == "ok"], 1.0)
