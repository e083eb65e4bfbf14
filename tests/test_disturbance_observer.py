"""The disturbance observer: the paper's input residual, with constant legitimate changes explained away."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.disturbance_observer import DisturbanceObserver
from rzda_compare.detectors.nominal_residual import NominalResidual
from rzda_compare.disturbances import ProcessDisturbance


def _residual(det, model, ctrl, tr):
    det.reset(DetectorSetup(model=model, controller=ctrl, x_design=(10.0, 10.0), Ts=0.25, n_runs=tr.u_p.shape[0]))
    return det.run(tr.u_p, tr.y)


def test_the_unknown_input_enters_along_the_outputs_at_fixed_zero_coordinates():
    model = ft.four_tank(ft.NOMINAL)
    E = DisturbanceObserver.disturbance_directions(model, np.array([10.0, 10.0]))
    nf = model.normal_form()
    x = model.steady_state(np.array([10.0, 10.0]))[0]
    # it moves the outputs one for one and leaves the zero coordinates where they are
    assert model.output_jacobian(x) @ E == pytest.approx(np.eye(2), abs=1e-6)
    dz = (nf.zero_coordinates(x + 1e-4 * E[:, 0]) - nf.zero_coordinates(x)) / 1e-4
    assert np.abs(dz).max() < 1e-6


def test_model_mismatch_at_rest_is_explained_where_the_paper_residual_is_volts():
    model, true = ft.four_tank(ft.NOMINAL), ft.four_tank(ft.TRUE)
    ctrl = ft.paper_pi(model)
    tr = rc.simulate(true, ctrl, rc.Constant(10.0), horizon=300.0)
    paper = _residual(NominalResidual(), model, ctrl, tr)
    do = _residual(DisturbanceObserver(), model, ctrl, tr)
    assert np.abs(paper[0, -1]).min() > 1.0
    assert np.abs(do).max() < 1e-6


def test_a_constant_inflow_is_explained_away_and_the_attack_is_not():
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    inflow = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=3000.0,
                         disturbances=[ProcessDisturbance(channel="q4", size=0.5, start=500.0)])
    paper = _residual(NominalResidual(), model, ctrl, inflow)[0, -1]
    do = _residual(DisturbanceObserver(), model, ctrl, inflow)
    assert np.abs(paper).max() > 0.2  # the paper's residual keeps the inflow's steady input for good
    # the estimate explains it: the residual returns towards zero at the nominal loop's slow rate
    assert np.abs(do[0, -1]).max() < 0.1 * np.abs(paper).max()
    attack = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=400.0,
                         attack=rc.RobustZDA(onset=100.0, end=400.0, delta0=0.05))
    # on the exact model the filter stays consistent with the attacked input: the residual is the paper's
    a_paper = _residual(NominalResidual(), model, ctrl, attack)
    a_do = _residual(DisturbanceObserver(), model, ctrl, attack)
    k = np.argmax(np.abs(a_paper[0, :, 0]))
    assert np.abs(a_paper[0, k]).max() > 1.0
    assert a_do[0, k] == pytest.approx(a_paper[0, k], rel=0.02)


def test_it_knows_what_the_paper_detector_knows():
    assert DisturbanceObserver().information() == NominalResidual().information()
