"""The naive injection and the covert attack that hides it with the attacker's model."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.injection_attacks import BiasInjection, CovertAttack


def _run(attack, noise=0.0, horizon=600.0, model=None):
    plant = ft.four_tank(ft.NOMINAL)
    return rc.simulate(plant, ft.paper_pi(plant), rc.Constant(10.0), horizon=horizon, attack=attack,
                       attack_model=model or plant, noise=rc.MeasurementNoise(std=noise), n_runs=2, seed=4)


@pytest.mark.parametrize("noise, tol", [(0.0, 1e-12), (0.05, 0.01)])
def test_the_covert_attack_on_an_exact_model_leaves_the_measured_output_of_the_attack_free_run(noise, tol):
    """Without noise the loop sees the attack-free output to round-off (8.9e-15 cm); with 0.05 cm of noise the
    attacker starts its model from a noisy measurement, and the nonlinear plant leaves 0.005 cm (a tenth of the
    noise)."""
    free = _run(None, noise)
    covert = _run(CovertAttack(onset=200.0, end=600.0, size=0.1), noise)
    window = covert.t < 600.0 - 1e-9  # the attack window (its end excluded)
    assert np.abs(covert.y[:, window] - free.y[:, window]).max() < tol
    assert np.abs(covert.x - free.x).max() > 0.5  # while the plant moves
    u_before = covert.u_p[:, (covert.t >= 150.0) & (covert.t < 200.0)].mean(axis=1)  # its 50 s of observation
    assert np.allclose(covert.alpha[:, (covert.t > 250.0) & window], 0.1 * u_before[:, None], rtol=1e-9)


def test_under_mismatch_what_the_model_gets_wrong_shows():
    covert = _run(CovertAttack(onset=200.0, end=600.0, size=0.1), model=ft.four_tank(ft.TRUE))
    free = _run(None)
    window = covert.t < 600.0 - 1e-9
    assert np.abs(covert.y[:, window] - free.y[:, window]).max() > 0.01


def test_the_naive_injection_is_visible_in_the_output_and_ramps_as_declared():
    ramp = _run(BiasInjection(onset=200.0, end=600.0, size=0.1, shape="ramp", ramp_end=400.0))
    k = np.searchsorted(ramp.t, [300.0, 500.0])
    a = ramp.alpha[0, k]
    assert a[0] == pytest.approx(0.5 * a[1], rel=1e-9)  # half way up the ramp at 300 s, full from 400 s
    step = _run(BiasInjection(onset=200.0, end=600.0, size=0.1))
    assert np.abs(step.y[:, step.t > 210.0] - 10.0).max() > 0.05  # the loop sees the step before it corrects


def test_the_resources_are_declared():
    assert BiasInjection().resources().writes == ("actuators",) and BiasInjection().resources().model == "none"
    assert CovertAttack().resources().writes == ("actuators", "sensors")


def test_a_study_gives_an_attacker_with_full_model_knowledge_the_true_plant(tmp_path):
    """Under the paper's mismatch the covert attack computed from the true plant hides its injection from every
    output residual; computed from the nominal model it shows (the model's error)."""
    from rzda_compare.spec import validate_spec
    from rzda_compare.study.loop import build_loop

    spec = {"name": "covert", "plant": {"kind": "four_tank"}, "reference": {"level": 10.0},
            "attack": {"kind": "covert", "onset": 200.0, "end": 400.0, "size": 0.1},
            "evaluation": {"commissioning": [100.0, 200.0], "early": 60.0}, "alarm": {"window": [100.0, 200.0]},
            "detectors": [{"kind": "luenberger"}], "calibration": {"n_runs": 20, "target_far": 0.05},
            "sim": {"n_runs": 1, "horizon": 400.0}}
    gaps = {}
    for model in ("nominal", "true"):
        spec["attack"]["model"] = model
        lp = build_loop(validate_spec(spec))
        free, covert = lp.simulate([0]), lp.simulate([0], attack=True)
        window = covert.t < 400.0 - 1e-9
        gaps[model] = np.abs(covert.y[:, window] - free.y[:, window]).max()
    assert gaps["true"] < 1e-9 < 0.01 < gaps["nominal"]
    assert CovertAttack(model="true").resources().model == "true"
