"""The linearised loop's bound beside a found attack (rzda_compare.attack_bounds)."""

import numpy as np

from rzda_compare.attack_bounds import linearised_bound
from rzda_compare.attack_search import Searcher
from rzda_compare.study.cases import expand_cases
from rzda_compare.study.loop import build_loop

SPEC = {
    "name": "bounds_small", "plant": {"kind": "four_tank"}, "reference": {"kind": "constant", "level": 10.0},
    "noise": {"noise_std": 0.1}, "attack": {"kind": "robust_zda", "onset": 700.0, "end": 1000.0},
    "detectors": [{"kind": "controller_replica"}, {"kind": "zero_dynamics_growth"}],
    "evaluation": {"commissioning": [300.0, 500.0]}, "alarm": {"window": [300.0, 500.0]},
    "calibration": {"n_runs": 20, "target_far": 0.05},
    "sim": {"n_runs": 4, "horizon": 1000.0, "block_runs": 10, "save_traces": False},
}


def _setup():
    _, cases = expand_cases(SPEC)
    lp = build_loop(cases[0].spec)
    return lp, Searcher(lp, n_basis=10, n_train=3), {e.label: e for e in lp.detector_entries}


def test_the_replica_is_blind_to_the_sensors_and_bounds_the_actuators():
    lp, s, det = _setup()
    sens = linearised_bound(s, det["controller_replica"], ("sensors",))
    assert sens["bound"] == np.inf and sens["blind"] == "sensors"
    assert sens["bound_note"] == "unbounded: blind to the sensors"
    act = linearised_bound(s, det["controller_replica"], ("actuators",))
    assert np.isfinite(act["bound"]) and act["blind"] == ""


def test_the_growth_test_reads_the_input_only_so_actuators_and_sensors_together_cancel_it():
    lp, s, det = _setup()
    both = linearised_bound(s, det["zero_dynamics_growth"], ("actuators", "sensors"))
    assert both["bound"] == np.inf and "actuators" in both["blind"]


def test_the_readback_gets_no_bound():
    lp, s, det = _setup()
    out = linearised_bound(s, det["controller_replica"], ("actuators", "readback"))
    assert np.isnan(out["bound"]) and out["bound_note"] == "the readback is not linearised"
