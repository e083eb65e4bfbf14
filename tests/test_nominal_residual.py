"""The paper's detector: residual bias under mismatch, zero without mismatch, contract basics."""

import numpy as np
import pytest

import rzda_compare as rc
from detectors.nominal_residual import NominalResidual


def _run(true_params, level=10.0, horizon=600.0):
    nominal = rc.four_tank(rc.NOMINAL)
    return rc.simulate(rc.four_tank(true_params), rc.paper_pi(nominal), rc.Constant(level), horizon=horizon,
                       detector=NominalResidual(), detector_model=nominal)


def test_residual_vanishes_without_mismatch():
    tr = _run(rc.NOMINAL)
    assert np.abs(tr.residual[0]).max() < 1e-9


@pytest.mark.parametrize("level", [10.0, 5.0])
def test_residual_bias_under_mismatch_is_the_steady_input_gap(level):
    # Theorem 1 says r -> 0; under the paper's mismatch it settles at u*_true(y) - u*_nominal(y)
    tr = _run(rc.TRUE, level)
    r = np.array([level, level])
    gap = rc.four_tank(rc.TRUE).steady_input(r) - rc.four_tank(rc.NOMINAL).steady_input(r)
    np.testing.assert_allclose(tr.residual[0, -1], gap, atol=1e-6)
    assert np.abs(gap).max() > 1.0  # volts, not a rounding error


def test_update_before_reset_and_bad_input_name_detector_and_sample():
    d = NominalResidual()
    with pytest.raises(rc.NotResetError, match=r"NominalResidual.update\(\) called before reset"):
        d.update(np.zeros((1, 2)), np.ones((1, 2)))
    setup = rc.DetectorSetup(model=rc.four_tank(rc.NOMINAL), controller=rc.paper_pi(), n_runs=2)
    d.reset(setup)
    d.update(np.ones((2, 2)), np.full((2, 2), 10.0))
    with pytest.raises(ValueError, match=r"NominalResidual.update\(\) at sample 1: non-finite value in y"):
        d.update(np.ones((2, 2)), np.array([[10.0, np.nan], [10.0, 10.0]]))
    with pytest.raises(ValueError, match=r"at sample 1: expected u_p and y of shape \(2, 2\)"):
        d.update(np.ones((1, 2)), np.ones((1, 2)))


def test_params_clone_repr():
    d = NominalResidual(saturate=False)
    assert d.get_params() == {"saturate": False}
    assert repr(d.clone()) == "NominalResidual(saturate=False)"
    with pytest.raises(TypeError, match=r"unrecognized keyword\(s\): \['satruate'\]"):
        d.set_params(satruate=True)


def test_registry_finds_the_paper_detector():
    assert "nominal_residual" in rc.available_detectors()
    assert rc.get_detector("nominal_residual") is NominalResidual
    assert rc.get_detector("detectors.nominal_residual:NominalResidual") is NominalResidual
    with pytest.raises(ValueError, match="unknown detector 'nope'"):
        rc.get_detector("nope")
