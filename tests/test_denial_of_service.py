"""The denial-of-service attack: one channel's last value before the onset held."""

import numpy as np

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.denial_of_service import DenialOfService


def _run(channel, backend="compiled"):
    model = ft.four_tank(ft.NOMINAL)
    return rc.simulate(model, ft.paper_pi(model), rc.Steps([10.0, 11.0], [750.0]), horizon=1000.0,
                       attack=DenialOfService(onset=700.0, end=1000.0, channel=channel),
                       noise=rc.MeasurementNoise(std=0.05), n_runs=2, seed=1, backend=backend)


def test_the_sensors_last_reading_is_held():
    tr = _run("sensors")
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    last = np.flatnonzero(tr.t < 700.0 - 1e-9)[-1]
    assert np.allclose(tr.y[:, on], (tr.y[:, last] - tr.beta[:, last])[:, None], atol=1e-12)
    assert np.all(tr.alpha == 0)


def test_the_plant_keeps_its_last_input_whatever_the_controller_commands():
    tr = _run("actuators")
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    last = np.flatnonzero(tr.t < 700.0 - 1e-9)[-1]
    assert np.allclose(tr.u_p[:, on], tr.u_p[:, last][:, None], atol=1e-9)
    assert np.abs(tr.u_c[:, on] - tr.u_p[:, on]).max() > 0.1  # the reference step is not followed
    numpy = _run("actuators", backend="numpy")
    assert np.allclose(numpy.u_p, tr.u_p, atol=1e-12) and np.allclose(numpy.x, tr.x, atol=1e-12)
