"""The worst-case search by resource class (rzda_compare.attack_search) and rzda attack-search."""

import numpy as np
import pandas as pd

from rzda_compare.attack_search import CLASSES, Searcher, attacker_slack, score_attack, search_attack, warm_starts
from rzda_compare.search_study import run_attack_search
from rzda_compare.study.cases import expand_cases
from rzda_compare.study.loop import build_loop

SMALL = {
    "name": "search_small", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "controller_replica"}, {"kind": "zero_dynamics_growth"}],
    "evaluation": {"commissioning": [300.0, 500.0]}, "alarm": {"window": [300.0, 500.0]},
    "calibration": {"n_runs": 20, "target_far": 0.05},
    "sim": {"n_runs": 6, "horizon": 1000.0, "block_runs": 10, "save_traces": False},
    "attack_search": {"classes": ["actuators", "sensors", "readback"], "knowledge": ["detector"], "n_train": 3,
                      "budget": 40},
}


def _searcher():
    _, cases = expand_cases(SMALL)
    lp = build_loop(cases[0].spec)
    return lp, Searcher(lp, n_basis=20, n_train=3)


def test_the_attackers_rule_allows_a_quieter_statistic_and_rides_the_twin_only_by_the_margin():
    h, live = 1.0, np.ones((1, 3), bool)
    assert attacker_slack(np.array([[0.97, 0.5, 0.1]]), np.array([[0.1, 0.9, 0.2]]), live, h, 0.02) <= 0
    assert attacker_slack(np.array([[0.99, 0.5, 0.1]]), np.array([[0.1, 0.9, 0.2]]), live, h, 0.02) > 0
    assert attacker_slack(np.array([[1.1, 0.5, 0.1]]), np.array([[1.09, 0.9, 0.2]]), live, h, 0.02) <= 0


def test_warm_starts_write_only_the_classes_channels():
    lp, s = _searcher()
    sensors = {st.label for st in warm_starts(s, CLASSES["sensors"])}
    assert sensors and all(label.startswith("steering") for label in sensors)
    actuators = {st.label for st in warm_starts(s, CLASSES["actuators"])}
    assert {"robust ZDA", "bias step", "override +u1"} <= actuators and not any("steering" in x for x in actuators)


def test_the_oracle_replica_stops_every_actuator_attack_but_not_a_sensor_attack_steering_its_controller():
    lp, s = _searcher()
    replica = next(e for e in lp.detector_entries if e.label == "controller_replica")
    act = search_attack(s, "actuators", replica, budget=40)
    assert not act["found"] and act["evaluations"] <= 40
    sens = search_attack(s, "sensors", replica, budget=40)
    assert sens["found"] and sens["start"].startswith("steering")
    row = score_attack(s, sens, replica)
    assert row["stealthy_rate"] == 1.0 and row["damage_median"] > 1.0  # cm of the upper tanks, unseen


def test_rzda_attack_search_writes_a_row_per_case_class_and_detector_and_resumes(tmp_path):
    table = run_attack_search(SMALL, tmp_path)
    assert len(table) == 3 * 2 and set(table.resources) == {"actuators", "sensors", "readback"}
    readback = table[table.resources == "readback"]
    assert (readback.damage_median == 0).all() and readback.note.str.contains("does not reach the plant").all()
    saved = pd.read_csv(tmp_path / "attack_search.csv")
    again = run_attack_search(SMALL, tmp_path)  # every search saved: nothing is computed again
    assert len(again) == len(saved) and np.allclose(again.damage_median, saved.damage_median)


def test_a_population_of_feedback_attacks_with_signals_added_is_the_same_compiled_and_on_numpy():
    import rzda_compare as rc
    from rzda_compare import four_tank as ft
    from rzda_compare.attack_search import Perturbed
    from rzda_compare.signal_attack import SignalAttack

    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    rng = np.random.default_rng(1)
    runs = []
    for backend in ("compiled", "numpy"):
        base = rc.ControllerSteering(onset=300.0, end=500.0, amplitude=np.repeat([0.2, 0.6], 2), band=[0.5, 1.0])
        extra = SignalAttack(onset=300.0, end=500.0, n_basis=6, alpha=rng.normal(0, 0.05, (4, 6, 2)),
                             beta=rng.normal(0, 0.05, (4, 6, 2)))
        rng = np.random.default_rng(1)
        runs.append(rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, attack=Perturbed(base=base, extra=extra),
                                noise=rc.MeasurementNoise(std=0.1), run_ids=[0, 1, 0, 1], backend=backend))
    for name in ("y", "u_p", "x", "alpha", "beta"):
        assert np.allclose(getattr(runs[0], name), getattr(runs[1], name), atol=1e-9, rtol=0), name
    assert not np.allclose(runs[0].u_p[0], runs[0].u_p[2])  # the two amplitudes differ on the same noise
