"""The replay attack: the controller and the detectors see the recording while the plant is driven away."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detectors.nominal_residual import NominalResidual
from rzda_compare.replay_attack import ReplayAttack


@pytest.fixture(scope="module")
def replayed():
    model = ft.four_tank(ft.NOMINAL)
    attack = ReplayAttack(onset=300.0, end=700.0, record=100.0, bias=0.1)
    tr = rc.simulate(model, ft.paper_pi(model), rc.Constant(10.0), horizon=700.0, attack=attack,
                     noise=rc.MeasurementNoise(std=0.05), n_runs=3, seed=2)
    return tr


def test_the_measured_output_during_the_replay_is_the_recorded_one(replayed):
    tr = replayed
    rec = (tr.t >= 200.0 - 1e-9) & (tr.t < 300.0 - 1e-9)  # the 100 s before the onset, 400 samples
    during = (tr.t >= 300.0 - 1e-9) & (tr.t < 700.0 - 1e-9)  # the attack window, end excluded
    n = int(rec.sum())
    k = np.flatnonzero(during)
    expected = tr.y[:, rec][:, (k - k[0]) % n]  # played again in a loop
    assert np.allclose(tr.y[:, during], expected, atol=1e-12, rtol=0)


def test_the_bias_moves_the_true_plant_and_not_what_the_loop_sees(replayed):
    tr = replayed
    before = (tr.t > 200.0) & (tr.t < 300.0)
    late = (tr.t > 600.0) & (tr.t < 700.0 - 1e-9)
    # the controller sees a quiet loop, so its command stays where it was; the plant gets 10 % more input
    assert np.abs(tr.u_c[:, late].mean(axis=1) - tr.u_c[:, before].mean(axis=1)).max() < 0.05
    assert np.all(tr.u_p[:, late].mean(axis=1) > 1.05 * tr.u_p[:, before].mean(axis=1))
    assert np.all(tr.x[:, late].mean(axis=1) > 10.5)  # the true levels rise
    assert np.abs(tr.y[:, late].mean(axis=1) - 10.0).max() < 0.05  # what the loop sees does not


def test_an_input_residual_sees_the_bias_behind_the_replay(replayed):
    """The replay hides the output; the injection on the input stays visible to a detector of u_p."""
    tr = replayed
    model = ft.four_tank(ft.NOMINAL)
    from rzda_compare.detector import DetectorSetup

    det = NominalResidual().reset(DetectorSetup(model=model, controller=ft.paper_pi(model), x_design=(10.0, 10.0),
                                                n_runs=tr.n_runs))
    r = det.run(tr.u_p, tr.y)
    before, late = (tr.t > 200.0) & (tr.t < 300.0), (tr.t > 400.0) & (tr.t < 700.0 - 1e-9)
    shift = np.abs(r[:, late].mean(axis=1) - r[:, before].mean(axis=1)).max(axis=1)
    assert np.all(shift > 0.15)  # the 10 % bias on u_p (0.26 / 0.30 V at 10 cm) against a quiet recorded y


def test_a_recording_longer_than_the_time_before_the_onset_is_refused():
    with pytest.raises(rc.ParamError, match="record: must be <= attack.onset"):
        ReplayAttack.validate_params({"onset": 50.0, "end": 100.0, "record": 80.0}, "attack")
