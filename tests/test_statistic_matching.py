"""The statistic-matching attack: a known detector's residual held at its attack-free level."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.nominal_residual import NominalResidual
from rzda_compare.statistic_matching import fork


@pytest.fixture(scope="module")
def matched():
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    a = rc.StatisticMatching(onset=700.0, end=1000.0, amplitude=2.0, direction=[1.0, -1.0])
    kw = dict(horizon=1000.0, noise=rc.MeasurementNoise(std=0.05), n_runs=2, seed=2)
    return model, ctrl, rc.simulate(model, ctrl, rc.Constant(10.0), attack=a, **kw), \
        rc.simulate(model, ctrl, rc.Constant(10.0), **kw), a


def test_the_papers_residual_keeps_its_level_while_the_plant_is_driven_away(matched):
    model, ctrl, tr, free, a = matched
    setup = DetectorSetup(model=model, controller=ctrl, Ts=0.25, n_runs=2)
    res = NominalResidual().reset(setup).run(tr.measured_input, tr.y)
    on = (tr.t >= 700.0 - 1e-9) & (tr.t < 1000.0 - 1e-9)
    level = res[:, (tr.t >= 650.0 - 1e-9) & (tr.t < 700.0 - 1e-9)].mean(axis=1)
    assert np.abs(res[:, on] - level[:, None]).max() < 1e-6
    ramp = np.arange(int(on.sum())) / on.sum()  # from 0 at the onset to 1 at the end
    held = tr.u_p[:, (tr.t >= 650.0 - 1e-9) & (tr.t < 700.0 - 1e-9)].mean(axis=1)
    target = held[:, None] + 2.0 * ramp[None, :, None] * a.unit_direction(np.array([10.0, 10.0]))
    assert np.allclose(tr.u_p[:, on], target, atol=1e-9)
    assert np.abs(tr.z - free.z).max() > 3.0


def test_a_fork_moves_without_moving_the_original():
    model = ft.four_tank(ft.NOMINAL)
    det = NominalResidual().reset(DetectorSetup(model=model, controller=ft.paper_pi(model), n_runs=1))
    u, y = model.steady_state(np.array([10.0, 10.0]))[1][None], np.array([[10.0, 10.0]])
    det.update(u, y)
    before = det.state_.copy()
    f = fork(det)
    f.update(u + 1.0, y + 1.0)
    assert np.array_equal(det.state_, before) and not np.array_equal(f.state_, before)


def test_a_detector_the_attacker_cannot_copy_is_refused():
    model = ft.four_tank(ft.NOMINAL)
    with pytest.raises(ValueError, match="StatisticMatching.detector: zero_dynamics_growth learns from"):
        rc.StatisticMatching(onset=700.0, end=1000.0, detector="zero_dynamics_growth").reset(
            rc.AttackSetup(model=model, controller=ft.paper_pi(model)))
