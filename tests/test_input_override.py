"""The input override: the plant receives the attacker's input whatever the controller commands."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.controller_replica import ControllerReplica
from rzda_compare.detectors.zero_dynamics_growth import ZeroDynamicsGrowth


@pytest.fixture(scope="module")
def overridden():
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    kw = dict(horizon=1000.0, noise=rc.MeasurementNoise(std=0.05), n_runs=3, seed=2)
    a = rc.InputOverride(onset=700.0, end=1000.0, amplitude=1.0, direction=[1.0, 1.0], orthogonal_to="zero_dynamics",
                         shape="step")
    return model, ctrl, rc.simulate(model, ctrl, rc.Constant(10.0), attack=a, **kw), \
        rc.simulate(model, ctrl, rc.Constant(10.0), **kw), a


def test_the_plant_input_is_the_target_while_the_controller_commands_otherwise(overridden):
    model, ctrl, tr, free, a = overridden
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    held = tr.u_p[:, (tr.t >= 650.0 - 1e-9) & (tr.t < 700.0 - 1e-9)].mean(axis=1)
    target = held[:, None] + a.unit_direction(np.array([10.0, 10.0]))
    assert np.allclose(tr.u_p[:, on], target, atol=1e-9, rtol=0)
    assert np.abs(tr.u_c[:, on] - tr.u_p[:, on]).max() > 0.5  # the controller answers the moving levels
    assert np.abs(tr.z - free.z).max() > 1.0  # the upper tanks leave their levels (cm)


def test_orthogonal_to_the_zero_dynamics_the_growth_test_sees_nothing_the_replica_sees_it(overridden):
    model, ctrl, tr, free, a = overridden
    on = (tr.t >= 710.0) & (tr.t < 1000.0 - 1e-9)
    commissioning = {"t": free.t[:2000], "u_p": free.u_p[0, :2000], "y": free.y[0, :2000]}
    setup = DetectorSetup(model=model, controller=ctrl, Ts=0.25, n_runs=3, x_design=(10.0, 10.0),
                          commissioning=commissioning, reference=rc.Constant(10.0))
    growth = [ZeroDynamicsGrowth().reset(setup).run(t.measured_input, t.y) for t in (tr, free)]
    assert np.abs(growth[0][:, on]).max() < np.abs(growth[1][:, on]).max()  # held input: less than the noise's
    replica = ControllerReplica().reset(setup).run(tr.measured_input, tr.y)
    assert np.abs(replica[:, on]).max() > 0.5


def test_compiled_and_numpy_agree():
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    a = rc.InputOverride(onset=300.0, end=500.0, amplitude=0.8, direction=[1.0, -1.0])
    runs = [rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, attack=a, noise=rc.MeasurementNoise(std=0.05),
                        n_runs=2, seed=1, backend=b) for b in ("compiled", "numpy")]
    assert np.allclose(runs[0].u_p, runs[1].u_p, atol=1e-9, rtol=0)
    assert np.allclose(runs[0].x, runs[1].x, atol=1e-9, rtol=0)
