"""The readback attack: the robust ZDA with the measured plant input replayed or spoofed."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.controller_replica import ControllerReplica


def _run(mode, backend="compiled", **kw):
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    a = rc.ReadbackAttack(onset=700.0, end=1000.0, delta0=0.05, mode=mode, record=100.0)
    return model, ctrl, rc.simulate(model, ctrl, rc.Constant(10.0), horizon=1000.0, attack=a, backend=backend,
                                    noise=rc.MeasurementNoise(std=0.05), n_runs=2, seed=2, **kw)


def test_replay_shows_the_recorded_readback_and_the_plant_gets_the_robust_zda():
    model, ctrl, tr = _run("replay")
    rec = (tr.t >= 600.0 - 1e-9) & (tr.t < 700.0 - 1e-9)
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    k = np.flatnonzero(on)
    assert np.array_equal(tr.u_m[:, on], tr.u_p[:, rec][:, (k - k[0]) % int(rec.sum())])
    assert np.array_equal(tr.u_m[:, ~on], tr.u_p[:, ~on])
    assert np.abs(tr.alpha[:, on]).max() > 0.1


def test_command_mode_makes_the_oracle_replica_blind():
    model, ctrl, tr = _run("command")
    setup = DetectorSetup(model=model, controller=ctrl, Ts=0.25, n_runs=2, reference=rc.Constant(10.0))
    res = ControllerReplica().reset(setup).run(tr.measured_input, tr.y)
    assert np.abs(res).max() < 1e-9
    assert np.abs(tr.u_m - tr.u_p).max() > 1.0


def test_compiled_and_numpy_agree():
    a, b = (_run("replay", backend=be)[2] for be in ("compiled", "numpy"))
    assert np.allclose(a.u_m, b.u_m, atol=1e-9, rtol=0) and np.allclose(a.x, b.x, atol=1e-9, rtol=0)


def test_an_in_loop_detector_is_refused():
    with pytest.raises(ValueError, match="ReadbackAttack writes the readback after the loop"):
        _run("replay", detector=rc.make_detector("nominal_residual"))
