"""The augmented observer: extra sensors reveal the zero dynamics only to a model that does not follow u_p."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup, measure_signals
from rzda_compare.detectors.augmented_observer import AugmentedObserver


@pytest.fixture(scope="module")
def exact_attack():
    """The robust ZDA on the exact nominal plant (no mismatch, no noise): 100 s at rest, attack from 100 s."""
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    attack = rc.RobustZDA(onset=100.0, end=300.0, delta0=0.05)
    tr = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=300.0, attack=attack)
    return model, ctrl, tr


def _residual(det, model, ctrl, tr, names):
    setup = DetectorSetup(model=model, controller=ctrl, x_design=(10.0, 10.0), Ts=0.25, n_runs=1, measured=names)
    det.reset(setup)
    y = np.concatenate([tr.y, measure_signals(tr.signals, [(n, 0.0) for n in names], 0, tr.run_ids)], axis=-1)
    return det.run(tr.u_p, y)


def test_the_nominal_loop_sees_the_upper_tank_drain_and_the_input_driven_observer_does_not(exact_attack):
    model, ctrl, tr = exact_attack
    loop = _residual(AugmentedObserver(measure=["h3", "h4"]), model, ctrl, tr, ("h3", "h4"))
    u_p = _residual(AugmentedObserver(measure=["h3", "h4"], drive="u_p"), model, ctrl, tr, ("h3", "h4"))
    before, during = tr.t < 100.0, tr.t >= 200.0
    drop = tr.signals["h3"][0, 0] - tr.signals["h3"][0, -1]
    assert drop > 1.0  # the attack drains tank 3 while h1, h2 stay put
    assert np.abs(loop[0, before]).max() < 1e-6
    # the nominal loop holds h3 where the nominal plant holds y: its residual on h3 is the drop itself
    assert loop[0, -1, 2] == pytest.approx(-drop, rel=0.05)
    # driven by the attacked input, the exact model drains exactly as the plant does: nothing to see
    assert np.abs(u_p[0, during]).max() < 1e-3 * drop


def test_extra_measurements_are_seeded_per_run_and_independent_of_the_batch():
    sig = {"h3": np.zeros((3, 50))}
    both = measure_signals(sig, [("h3", 0.1)], 7, [0, 1, 2])
    alone = measure_signals({"h3": np.zeros((1, 50))}, [("h3", 0.1)], 7, [2])
    assert np.array_equal(both[2], alone[0])
    assert abs(both.std() - 0.1) < 0.03


def test_a_signal_the_plant_does_not_have_is_refused():
    model = ft.four_tank(ft.NOMINAL)
    with pytest.raises(ValueError, match="DetectorSetup.measured: FourTank has no signal 'h5'"):
        DetectorSetup(model=model, controller=ft.paper_pi(model), measured=("h5",))


def test_the_engine_supplies_the_extra_sensors_to_an_in_loop_detector(exact_attack):
    model, ctrl, tr = exact_attack
    det = AugmentedObserver(measure=["h3"], noise_std=0.0)
    tr2 = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=300.0, attack=rc.RobustZDA(onset=100.0, end=300.0,
                                                                                          delta0=0.05), detector=det)
    offline = _residual(AugmentedObserver(measure=["h3"], noise_std=0.0), model, ctrl, tr, ("h3",))
    assert np.allclose(tr2.residual, offline, atol=1e-9)


def test_a_setup_without_the_extra_signals_is_refused_naming_them():
    model = ft.four_tank(ft.NOMINAL)
    setup = DetectorSetup(model=model, controller=ft.paper_pi(model))
    with pytest.raises(ValueError, match=r"needs DetectorSetup.measured = \('h3', 'h4'\)"):
        AugmentedObserver(measure=["h3", "h4"]).reset(setup)
    with pytest.raises(ValueError, match=r"needs DetectorSetup.measured = \('h3', 'h4'\)"):
        AugmentedObserver().reset(setup)  # unset measure: every signal that is not an output


def test_driven_by_the_reconstructed_command_it_sees_the_attack_without_the_reference(exact_attack):
    """What the drive buys: the reconstructed command does not carry the attack, so the measured upper levels
    leave the model's; the u_p-driven observer sees nothing on the same run."""
    model, ctrl, tr = exact_attack
    k = tr.t < 80.0
    record = {"t": tr.t[k], "u_p": tr.u_p[0, k], "y": tr.y[0, k]}
    names = ("h3", "h4")
    setup = DetectorSetup(model=model, controller=ctrl, x_design=(10.0, 10.0), Ts=0.25, n_runs=1, measured=names,
                          commissioning=record)
    det = AugmentedObserver(measure=list(names), drive="command")
    assert det.needs_commissioning and det.information().knows == ("controller", "nominal_model", "commissioning")
    det.reset(setup)
    y = np.concatenate([tr.y, measure_signals(tr.signals, [(n, 0.0) for n in names], 0, tr.run_ids)], axis=-1)
    r = det.run(tr.u_p, y)
    assert np.abs(r[0, tr.t < 100.0]).max() < 1e-9
    assert np.abs(r[0, tr.t >= 200.0]).max() > 0.1
    with pytest.raises(ValueError, match="learns from commissioning data"):
        AugmentedObserver(measure=list(names), drive="command").reset(setup.replace(commissioning=None))
