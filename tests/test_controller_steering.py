"""The controller-steering attack: readings that make the loop's own controller apply the attacker's input."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.controller_replica import ControllerReplica


def _run(attack, backend="compiled", n_runs=3):
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    kw = dict(horizon=1000.0, noise=rc.MeasurementNoise(std=0.05), n_runs=n_runs, seed=2, backend=backend)
    return model, ctrl, rc.simulate(model, ctrl, rc.Constant(10.0), attack=attack, **kw), \
        rc.simulate(model, ctrl, rc.Constant(10.0), **kw)


@pytest.fixture(scope="module")
def steered():
    # 0.5 V along (1, -1): the second channel's proportional gain is -0.06 V/cm, so the readings move by about
    # 6 cm (a larger step would need a negative level, which the attack does not send)
    a = rc.ControllerSteering(onset=700.0, end=1000.0, amplitude=0.5, direction=[1.0, -1.0], shape="step")
    return (*_run(a), a)


def test_the_controller_itself_commands_the_target_and_the_actuators_are_untouched(steered):
    model, ctrl, tr, free, a = steered
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    assert np.all(tr.alpha == 0)
    held = tr.u_p[:, (tr.t >= 650.0 - 1e-9) & (tr.t < 700.0 - 1e-9)].mean(axis=1)
    assert np.allclose(tr.u_p[:, on], held[:, None] + 0.5 * a.unit_direction(np.array([10.0, 10.0])), atol=1e-9,
                       rtol=0)
    assert np.allclose(tr.u_c[:, on], tr.u_p[:, on], atol=1e-12, rtol=0)
    assert np.abs(tr.z - free.z).max() > 1.0


def test_the_oracle_replica_is_blind_to_it(steered):
    model, ctrl, tr, free, a = steered
    setup = DetectorSetup(model=model, controller=ctrl, Ts=0.25, n_runs=3, reference=rc.Constant(10.0))
    res = ControllerReplica().reset(setup).run(tr.measured_input, tr.y)
    assert np.abs(res).max() < 1e-9  # the readings and the input are exactly consistent with the controller


def test_a_band_keeps_the_readings_near_the_reference():
    a = rc.ControllerSteering(onset=700.0, end=1000.0, amplitude=2.0, direction=[1.0, -1.0], band=[0.5, 1.4])
    model, ctrl, tr, free = _run(a, n_runs=2)
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    assert tr.y[:, on].min() >= 10.0 - 0.5 - 1e-12 and tr.y[:, on].max() <= 10.0 + 1.4 + 1e-12
    assert np.abs(tr.z - free.z).max() > 1.0  # the integrators still carry the input away


def test_compiled_and_numpy_agree():
    a = rc.ControllerSteering(onset=700.0, end=1000.0, amplitude=1.0)
    runs = [_run(a, backend=b, n_runs=2)[2] for b in ("compiled", "numpy")]
    assert np.allclose(runs[0].y, runs[1].y, atol=1e-9, rtol=0)
    assert np.allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)


def test_a_controller_with_an_unstable_inverse_is_refused():
    from rzda_compare.hydro_turbine import HydroTurbine

    model = HydroTurbine()
    ctrl = rc.LTIController(num=[1.8124, -18.8558, 0.1523], den=[0.01, 1.0, 0.0], model=model)
    with pytest.raises(ValueError, match="ControllerSteering: the controller has zeros in the right half-plane"):
        rc.ControllerSteering(onset=2.0, end=5.0).reset(rc.AttackSetup(model=model, Ts=0.01, controller=ctrl))
    assert "right half-plane" in rc.ControllerSteering().skip(model)
