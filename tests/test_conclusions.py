"""The conclusions are written from the tables: sentences and the paper's claims follow what the rows say."""

import numpy as np
import pandas as pd
import pytest

from rzda_compare.conclusions import claim_rows, holds_table, verdict_sentences


def _decided(frame, n=80):
    """``frame`` with the 95 % intervals of its rates over ``n`` runs: 0 of 80 passes a 5 % budget, a half fails."""
    from rzda_compare.stats import binomial_interval

    for rate in ("far", "missed_or_late"):
        k = (frame[rate] * n).round().astype(int)
        frame[f"{rate}_lo"], frame[f"{rate}_hi"] = binomial_interval(k.to_numpy(), n)
    return frame


def _summary():
    rows = []
    for case, pol in enumerate(["per_case"] * 2 + ["commissioned"] * 2):
        for det, far, unmet, delay in (("nominal_residual", 0.0, 0.0 if case == 0 else 0.5, 30.0),
                                        ("input_drift", 0.0, 0.0, 5.0), ("ukf", 0.0, 1.0, np.nan)):
            if pol == "commissioned" and det != "ukf":
                far = 1.0
            rows.append({"case": case, "detector": det, "status": "ok", "calibration.policy": pol, "far": far,
                         "far_hi": far + 0.09, "far_budget": 0.05, "miss_budget": 0.05, "missed_or_late": unmet,
                         "missed_or_late_hi": unmet + 0.09, "delay_median": delay, "pre_onset_rate": 0.0})
    return _decided(pd.DataFrame(rows))


def test_the_sentences_name_who_holds_most_and_what_beats_the_paper():
    text = verdict_sentences(_summary(), plant="four tank", reference="nominal_residual")
    assert not any("paper" in x for x in verdict_sentences(_summary(), plant="four tank"))  # no paper named
    assert text[0] == ("Four tank, calibrated per case: input drift passes in 2 of 2 conditions (0 failed, 0 "
                       "undecided), median delay 5 s, no false alarm where it passes.")
    assert text[1] == "The paper's detector passes in 1 of 2 (misses in 1)."
    assert text[2] == "Passes in a larger share of its conditions than the paper's detector: input drift (2 of 2)."
    assert text[3].endswith("no detector passes in any of the 2 conditions; of their 6 (detector, condition) pairs 6 "
                            "fail.")
    # 40 runs without an alarm or a miss cannot pass a 5 % budget (the interval reaches 8.8 %): undecided
    few = _decided(_summary(), n=40)
    t40 = holds_table(few, "calibration.policy").set_index(["group", "detector"])
    assert tuple(t40.loc[("per_case", "input_drift"), ["holds", "fails", "undecided"]]) == (0, 0, 2)
    t = holds_table(_summary(), "calibration.policy").set_index(["group", "detector"])
    assert t.loc[("commissioned", "nominal_residual"), "false_alarms"] == 2


def test_each_claim_is_scored_from_the_runs():
    rows = [{"kind": "normal", "run": 0, "detection_time": np.nan, "false_alarm": False, "max_track_err_attack": 0.1},
            {"kind": "attacked", "run": 0, "detection_time": 40.0, "outcome": "late", "false_alarm": False,
             "residual_attack_gap": 0.05, "max_track_err_attack": 0.2, "failed_time": 760.0},
            {"kind": "recovery_x", "run": 0, "detection_time": 40.0, "outcome": "late", "false_alarm": False,
             "nn_attack_gap": 0.5, "max_track_err_attack": 1.5, "failed_time": 760.0, "emptied_time": 760.0}]
    got = {r[0]: r[1:] for r in claim_rows(pd.DataFrame(rows), {"recovery_x": "X"}, {"detection_time": 0.0},
                                           "failed_time")}
    assert got["detection time (paper: 0 s)"] == ["median 40 s after the onset; 0 of 1 runs detected by the "
                                                  "deadline (late 1)", "no"]
    assert got["the residual converges to the attack (Theorem 1)"][1] == "yes"  # gap 0.05 < 0.1
    assert got["the recovery's output converges to the attack (X)"][1] == "no"
    assert got["the plant stays within its limits under recovery (X)"] == ["1 of 1 runs fail (emptied in 1)", "no"]
    # tracking is judged against the attack-free runs' own error, not against zero
    assert got["the output follows the reference (X)"] == ["max |y - r| 1.5 from the onset, 0.1 without attack "
                                                           "(band 0.2); the plant failed in 1 of 1 runs", "no"]
    assert got["without interfering with the closed loop (no alarm without attack)"][1] == "yes"


def test_the_best_detector_of_each_information_set():
    from rzda_compare.conclusions import best_per_set

    sm = _summary()
    sm["information"] = sm["detector"].map({"nominal_residual": "u_p, y; controller, model",
                                            "input_drift": "u_p; commissioning", "ukf": "u_p, y; model"})
    best = best_per_set(sm).set_index(["group", "information"])
    assert best.loc[("per_case", "u_p; commissioning"), "detector"] == "input_drift"
    assert best.loc[("per_case", "u_p, y; controller, model"), "holds"] == 1
    assert best.loc[("commissioned", "u_p, y; model"), "holds"] == 0
    assert best_per_set(sm.drop(columns="information")).empty  # tables without information sets


def _changes_summary():
    """Two detectors of one set and one of another, under no change and a reference step, two conditions each."""
    rows = []
    for change_i, (ref, size) in enumerate((("10 cm", 0.0), ("step to 11 cm", 0.0), ("10 cm", 0.5))):
        for cond in range(2):
            case = 2 * change_i + cond
            for det, info, unmet in (("paper", "u_p, y; controller, model", 0.0 if change_i == 0 else 1.0),
                                     ("other", "u_p, y; controller, model", 1.0),
                                     ("law", "u_p, y; controller, commissioning", 0.0 if change_i != 1 else 1.0)):
                rows.append({"case": case, "reference": ref, "disturbances[0].params.size": size, "detector": det,
                             "information": info, "oracle": False, "status": "ok", "calibration.policy": "per_case",
                             "far": 0.0, "far_lo": 0.0, "far_hi": 0.05, "far_budget": 0.05, "miss_budget": 0.05,
                             "missed_or_late": unmet, "missed_or_late_hi": min(1.0, unmet + 0.05),
                             "missed_rate": 0.0, "late_rate": unmet, "delay_median": 10.0 + cond,
                             "pre_onset_rate": 0.0})
    return _decided(pd.DataFrame(rows))


def test_each_legitimate_change_is_named_by_what_differs_from_the_first_condition():
    from rzda_compare.conclusions import change_labels

    sm = _changes_summary()
    labels = change_labels(sm, ["reference", "disturbances[0].params.size"],
                           {"reference": "reference", "disturbances[0].params.size": "inflow"})
    assert list(dict.fromkeys(labels)) == ["none", "reference step to 11 cm", "inflow"]
    assert (change_labels(sm, []) == "none").all()


def test_what_each_piece_of_information_buys_is_the_best_of_each_set_per_change():
    from rzda_compare.conclusions import change_labels, change_sentences, information_table

    sm = _changes_summary()
    labels = change_labels(sm, ["reference", "disturbances[0].params.size"],
                           {"reference": "reference", "disturbances[0].params.size": "inflow"})
    t = information_table(sm, labels).set_index(["information", "change"])
    paper_set = "u_p, y; controller, model"
    assert t.loc[(paper_set, "none"), "detector"] == "paper" and t.loc[(paper_set, "none"), "detectors"] == 2
    assert t.loc[(paper_set, "none"), "holds"] == 2 and t.loc[(paper_set, "inflow"), "holds"] == 0
    law = t.loc[("u_p, y; controller, commissioning", "inflow")]
    assert (law["holds"], law["cases"], law["late_rate"]) == (2, 2, 0.0)
    text = change_sentences(sm, labels, "paper")
    # a detector that holds exactly where the paper's does (law, under the step: both fail) says nothing there
    assert text == ["Other fails where it holds with no change (per case 0 of 2 against 2).",
                    "Law holds where the paper's detector does not under inflow (per case 2 of 2 against 0)."]


def test_the_best_detector_is_named_among_those_without_the_reference_and_the_oracle_beside_it():
    sm = _summary()
    sm["oracle"] = (sm["detector"] == "input_drift").astype(object)  # pretend it knows the reference
    sm.loc[sm.index[-1], ["oracle", "status"]] = [np.nan, "failed"]  # a failed row has no oracle flag
    text = verdict_sentences(sm, plant="four tank")
    assert text[0].startswith("Four tank, calibrated per case: nominal residual passes in 1 of 2 conditions")
    assert text[1].startswith("Placed with the controller, knowing the set-point: input drift (with the controller) "
                              "passes in 2 of 2 conditions")


def test_each_attack_gets_a_sentence_naming_who_holds_against_it_always_and_never():
    from rzda_compare.conclusions import attack_sentences, attack_table

    rows = []
    for att in ("replay", "covert"):
        for case in range(2):
            for det, unmet in (("input_drift", 0.0), ("luenberger", 1.0),
                               ("ukf", 0.0 if (att, case) == ("covert", 0) else 1.0)):
                rows.append({"case": case, "attack": att, "detector": det, "status": "ok", "far": 0.0, "far_hi": 0.05,
                             "far_budget": 0.05, "miss_budget": 0.05, "missed_or_late": unmet,
                             "missed_or_late_hi": unmet, "delay_median": 5.0, "pre_onset_rate": 0.0,
                             "information": "u_p; -", "oracle": False})
    sm = _decided(pd.DataFrame(rows))
    t = attack_table(sm).set_index(["attack", "detector"])
    assert t.loc[("covert", "ukf"), "holds"] == 1 and t.loc[("replay", "input_drift"), "holds"] == 2
    assert attack_sentences(sm) == [
        "Replay: held in all 2 conditions by input drift; in none by Luenberger, UKF.",
        "Covert: held in all 2 conditions by input drift; in none by Luenberger; 1 detector in some."]
    # the matrix's rows (what the report's page and the README draw): one per detector, a cell per attack
    from rzda_compare.conclusions import attack_matrix_rows

    attacks, matrix = attack_matrix_rows(sm.drop(index=sm.index[(sm["attack"] == "covert")
                                                               & (sm["detector"] == "luenberger")]))
    assert attacks == ["replay", "covert"]
    cells = {r["detector"]: r["cells"] for r in matrix}
    assert [r["detector"] for r in matrix] == ["input_drift", "luenberger", "ukf"]
    assert cells["input_drift"] == [(2, 2, 5.0), (2, 2, 5.0)]
    assert cells["luenberger"][1] is None and cells["luenberger"][0][:2] == (0, 2)
    assert np.isnan(cells["luenberger"][0][2]) and cells["ukf"][1] == (1, 2, 5.0)


def test_the_worst_case_table_takes_each_detectors_worst_condition_and_names_who_limits_the_damage_most():
    from rzda_compare.conclusions import worst_case_sentences, worst_case_table

    def row(case, det, damage, stealthy=1.0, success=0.0, found=True):
        return {"case": case, "detector": det, "status": "ok", "damage_median": damage, "damage_median_lo": damage,
                "damage_median_hi": damage, "stealthy_rate": stealthy, "stealthy_rate_lo": 0.9,
                "stealthy_rate_hi": 1.0, "success_rate": success, "success_rate_lo": 0.0, "success_rate_hi": 0.1,
                "delta0": 1e-3 if found else 0.0, "gain": 1.0 if found else np.nan, "found": found}

    wc = pd.DataFrame([row(0, "a", 0.5, stealthy=0.95), row(1, "a", 2.0, success=0.1), row(0, "b", 0.01),
                       row(1, "b", 0.02), row(0, "c", 0.0, found=False), row(1, "c", 1e-6),
                       {"case": 0, "detector": "d", "status": "skipped"}])
    sm = pd.DataFrame([{"case": c, "detector": d, "status": "ok", "x.size": s, "information": inf, "oracle": o}
                       for c, s in ((0, 0.0), (1, 0.5)) for d, inf, o in
                       (("a", "u_p; model", False), ("b", "u_p, y; model", False), ("c", "u_p, y; reference", True))])
    from rzda_compare.conclusions import study_changes

    spec = {"sweep": {"zip": [["x.size"]]}}
    x = study_changes(sm, spec)[sm["case"] == 1].iloc[0]  # the change case 1 makes
    assert x != "none"
    t = worst_case_table(wc, sm, spec).set_index("detector")
    assert list(t.index) == ["a", "b", "c"]  # sets in reading order, the oracle last; the skipped search left out
    assert t.loc["a", "damage_median"] == 2.0 and t.loc["a", "condition"] == x  # its worst condition
    assert t.loc["b", "condition"] == x and t.loc["c", "damage_median"] == 1e-6
    assert not t.loc["a", "stealthy_everywhere"] and t.loc["b", "stealthy_everywhere"]
    s = worst_case_sentences(t.reset_index(), " cm")
    assert "b limits the damage most" in s[0] and f"a limits it least (2 cm, under {x})" in s[0]
    assert s[1] == "Placed with the controller, knowing the set-point: c limits it to 1e-06 cm."
    assert s[2] == "The plant fails with no alarm under a (10 % of the runs)."
    assert "under 2 of 3 detectors" in s[3] and "lowest: 95 %" in s[3]  # over the conditions, not the worst one


def test_the_verdict_in_a_minute_names_who_passes_most_and_tabulates_each_plant():
    from rzda_compare.conclusions import minute_lines, needs_words, plant_table

    sm = _changes_summary()
    spec = {"sweep": {"zip": [["reference", "disturbances[0].params.size"]]},
            "disturbances": [{"kind": "process", "label": "inflow"}]}
    sm["far_per_hour"] = 0.0
    lines = minute_lines([("four-tank", sm, spec)])
    # law passes in 4 of 6 (no change and inflow), paper in 2 (no change), other nowhere
    assert lines[0].startswith("**four-tank**: against the robust ZDA, law passes most (it needs input, output; "
                               "controller, record); calibrated per condition, in 4 of 6 conditions")
    assert "no false alarm seen" in lines[0] and lines[-1].startswith("Not searched")
    header, rows, never, caption = plant_table(sm, spec)
    assert header[:2] == ["detector", "needs"] and header[-2:] == ["median delay", "false alarms / h"]
    assert [r[0] for r in rows] == ["law", "paper"] and never == ["other"]
    assert rows[0][2:2 + len(header) - 4] == ["2/0/0", "0/2/0", "2/0/0"]
    assert "conditions passed/failed/undecided of 2" in caption
    assert needs_words("u_p, y, h3; controller, reference") == "input, output, h3; controller, set-point"
    assert minute_lines([]) == []


def test_a_detector_that_does_not_use_the_design_point_counts_each_condition_once():
    from rzda_compare.conclusions import distinct_conditions, holds_table

    rows = [{"detector": det, "design.point": dp, "calibration.policy": pol, "uses_design_point": uses}
            for pol in ("per_case", "commissioned") for dp in ("[10.0,10.0]", "[7.0,7.0]")
            for det, uses in (("luenberger", True), ("nominal_residual", False))]
    sm = pd.DataFrame(rows)
    kept = distinct_conditions(sm)
    # per case, nominal_residual at 7 cm repeats its rows at 10 cm; commissioned, the design point is where it was
    # commissioned, so its rows differ
    gone = sm[(sm.detector == "nominal_residual") & (sm["design.point"] == "[7.0,7.0]")
              & (sm["calibration.policy"] == "per_case")]
    assert list(sm.index.difference(kept.index)) == list(gone.index)
    assert distinct_conditions(sm.drop(columns="uses_design_point")).equals(sm.drop(columns="uses_design_point"))
    # a policy that is not swept is read from calibration_policy; a design point zipped with the reference gives
    # no two rows that differ in the design point alone
    fixed = pd.DataFrame([{"detector": "d", "design.point": dp, "calibration_policy": "commissioned",
                           "uses_design_point": False} for dp in ("[10.0,10.0]", "[7.0,7.0]")])
    assert len(distinct_conditions(fixed)) == 2
    zipped = pd.DataFrame([{"detector": "d", "design.point": dp, "reference": ref, "calibration_policy": "per_case",
                            "uses_design_point": "False"}
                           for dp, ref in (("[10.0,10.0]", "10 cm"), ("[7.0,7.0]", "7 cm"))])
    assert len(distinct_conditions(zipped)) == 2
    full = _summary().assign(**{"design.point": ["[10.0,10.0]", "[10.0,10.0]", "[10.0,10.0]", "[7.0,7.0]",
                                                 "[7.0,7.0]", "[7.0,7.0]"] * 2, "uses_design_point": False})
    t = holds_table(full, "calibration.policy").set_index(["group", "detector"])
    assert t.loc[("per_case", "input_drift"), "cases"] == 1 and t.loc[("commissioned", "input_drift"), "cases"] == 2


def test_a_fault_column_counts_fault_first_and_how_often_the_fault_alone_alarms():
    from rzda_compare.conclusions import plant_table

    sm = _changes_summary()
    spec = {"sweep": {"zip": [["reference", "disturbances[0].params.size"]]},
            "disturbances": [{"kind": "actuator_drift", "label": "pump_wear", "role": "fault"}]}
    sm["far_per_hour"] = 0.0
    wear = sm["disturbances[0].params.size"] == 0.5
    sm["fault_alarm_rate"] = np.where(wear, np.where(sm.detector == "law", 1.0, 0.25), np.nan)
    first = wear & (sm.detector == "law") & (sm.case == 5)
    sm.loc[first, ["missed_or_late", "missed_or_late_lo", "missed_or_late_hi", "pre_onset_rate"]] = [np.nan, np.nan,
                                                                                                     np.nan, 1.0]
    header, rows, never, caption = plant_table(sm, spec)
    assert header[4] == "pump wear (fault)" and header[5] == "fault alarms"
    law = next(r for r in rows if r[0] == "law")
    assert law[4] == "1/0/0; 1 fault first" and law[5] == "100 %"
    paper = next(r for r in rows if r[0] == "paper")
    assert paper[4] == "0/2/0" and paper[5] == "25 %"


def test_the_tracking_claim_needs_a_plant_that_survives():
    """Scenario B's recovery keeps |y - r| within the attack-free runs' band until tank 3 empties at 760 s: the
    output does not follow the reference (it read "yes" while every run failed)."""
    rows = [{"kind": "normal", "run": 0, "detection_time": np.nan, "false_alarm": False, "max_track_err_attack": 1.5,
             "failed_time": np.nan},
            {"kind": "recovery_x", "run": 0, "detection_time": 40.0, "false_alarm": False, "nn_attack_gap": 0.01,
             "max_track_err_attack": 1.5, "failed_time": 760.0}]
    got = {r[0]: r[1:] for r in claim_rows(pd.DataFrame(rows), {"recovery_x": "NN"}, {}, "failed_time")}
    text, met = got["the output follows the reference (NN)"]
    assert met == "no" and text.endswith("; the plant failed in 1 of 1 runs")
    rows[1]["failed_time"] = np.nan
    got = {r[0]: r[1:] for r in claim_rows(pd.DataFrame(rows), {"recovery_x": "NN"}, {}, "failed_time")}
    assert got["the output follows the reference (NN)"][1] == "yes"


def test_a_noise_free_detection_time_says_the_floor_sets_it():
    rows = [{"kind": "attacked", "run": 0, "detection_time": 12.0, "outcome": "detected", "false_alarm": False}]
    text = claim_rows(pd.DataFrame(rows), {}, {"detection_time": 0.0}, None, 0.05)[0][1]
    assert text.endswith("noise-free: the threshold is at least alarm.floor = 0.05, which the residual must first "
                         "exceed, so the floor sets this time, not the detector")
    assert "floor" not in claim_rows(pd.DataFrame(rows), {}, {"detection_time": 0.0})[0][1]
    at_once = [{**rows[0], "detection_time": 0.0}]  # the printed attack's step: seen at the onset, floor or not
    assert "floor" not in claim_rows(pd.DataFrame(at_once), {}, {"detection_time": 0.0}, None, 0.05)[0][1]


def test_lordens_delay_is_the_worst_mean_delay_over_the_onsets_with_the_false_alarms_in_hours():
    from rzda_compare.conclusions import lorden_table

    rows = []
    for onset, delays in ((550.0, (4.0, 6.0)), (700.0, (9.0, 7.0)), (800.0, (5.0, 5.0))):
        for tgt, d, far, cens in ((0.01, delays[0], 0.0, 0.0), (0.05, delays[1], 0.05, 0.1)):
            rows.append({"detector": "a", "attack.onset": onset, "target_far": tgt, "far": far,
                         "delay_mean_censored": d, "censored_rate": cens if onset == 700.0 else 0.0,
                         "monitored": 500.0, "n_free": 200})
    t = lorden_table(pd.DataFrame(rows)).set_index("target_far")
    assert t.loc[0.01, "lorden_delay"] == 9.0 and t.loc[0.01, "worst_onset"] == 700.0
    assert t.loc[0.05, "lorden_delay"] == 7.0 and bool(t.loc[0.05, "censored"]) and not bool(t.loc[0.01, "censored"])
    # 5 % of 500-s runs: a Poisson rate of -ln(0.95) per 500 s, one false alarm every 2.7 h
    assert t.loc[0.05, "mtbfa_hours"] == pytest.approx(500.0 / 3600.0 / -np.log(0.95))
    assert np.isinf(t.loc[0.01, "mtbfa_hours"]) and 0 < t.loc[0.01, "mtbfa_hours_lo"] < np.inf
    assert lorden_table(pd.DataFrame(rows).drop(columns="attack.onset")).empty


def test_lordens_delay_keeps_the_other_swept_fields_apart():
    from rzda_compare.conclusions import lorden_table

    rows = [{"detector": "a", "attack.onset": onset, "attack.end": onset + 200.0, "plant.mismatch": mm,
             "target_far": 0.01, "far": 0.0, "delay_mean_censored": d + 10 * mm, "censored_rate": 0.0,
             "monitored": 500.0, "n_free": 100}
            for mm in (0.0, 1.0) for onset, d in ((550.0, 4.0), (700.0, 9.0))]
    t = lorden_table(pd.DataFrame(rows))
    assert t.attrs["conditions"] == ["plant.mismatch"]  # the end moves with the onset: not a condition
    assert t.set_index("plant.mismatch")["lorden_delay"].to_dict() == {0.0: 9.0, 1.0: 19.0}
