"""The paper's detector: residual bias under mismatch, zero without mismatch, contract basics."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detectors.nominal_residual import NominalResidual


def _run(true_params, level=10.0, horizon=600.0):
    nominal = ft.four_tank(ft.NOMINAL)
    return rc.simulate(ft.four_tank(true_params), ft.paper_pi(nominal), rc.Constant(level), horizon=horizon,
                       detector=NominalResidual(), detector_model=nominal)


def test_residual_vanishes_without_mismatch():
    tr = _run(ft.NOMINAL)
    assert np.abs(tr.residual[0]).max() < 1e-9


@pytest.mark.parametrize("level", [10.0, 5.0])
def test_residual_bias_under_mismatch_is_the_steady_input_gap(level):
    # Theorem 1 says r -> 0; under the paper's mismatch it settles at u*_true(y) - u*_nominal(y)
    tr = _run(ft.TRUE, level)
    r = np.array([level, level])
    gap = ft.four_tank(ft.TRUE).steady_input(r) - ft.four_tank(ft.NOMINAL).steady_input(r)
    np.testing.assert_allclose(tr.residual[0, -1], gap, atol=1e-6)
    assert np.abs(gap).max() > 1.0  # volts, not a rounding error


def test_update_before_reset_and_bad_input_name_detector_and_sample():
    d = NominalResidual()
    with pytest.raises(rc.NotResetError, match=r"NominalResidual.update\(\) called before reset"):
        d.update(np.zeros((1, 2)), np.ones((1, 2)))
    setup = rc.DetectorSetup(model=ft.four_tank(ft.NOMINAL), controller=ft.paper_pi(), n_runs=2)
    d.reset(setup)
    d.update(np.ones((2, 2)), np.full((2, 2), 10.0))
    with pytest.raises(ValueError, match=r"NominalResidual.update\(\) at sample 1: non-finite value in y"):
        d.update(np.ones((2, 2)), np.array([[10.0, np.nan], [10.0, 10.0]]))
    with pytest.raises(ValueError, match=r"at sample 1: expected u_p of shape \(2, 2\) and y of shape \(2, 2\)"):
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
    assert rc.get_detector("rzda_compare.detectors.nominal_residual:NominalResidual") is NominalResidual
    with pytest.raises(ValueError, match="unknown detector 'nope'"):
        rc.get_detector("nope")


def test_saturate_false_runs_the_model_without_input_limits():
    # the nominal model needs 5.75 V on pump 2 at 10 cm and 6.30 V at 12 cm: after a step of the
    # measured levels to 12 cm, with saturate=False a model whose pumps stop at 6 V must behave
    # exactly like one without limits (its state too, not only u_mc).
    limited = ft.four_tank(ft.NOMINAL.replace(u_max=6.0))
    unlimited = ft.four_tank(ft.NOMINAL.replace(u_max=100.0))
    y = np.full((1, 801, 2), 10.0)
    y[:, 1:] = 12.0
    u_p = np.full((1, 801, 2), 2.8)

    def run(model, sat):
        d = NominalResidual(saturate=sat).reset(rc.DetectorSetup(model=model, controller=ft.paper_pi(model)))
        return d.run(u_p, y), d.state_

    free, free_state = run(unlimited, True)
    clipped, _ = run(limited, True)
    assert clipped[0, 1:, 1].min() >= 2.8 - 6.0 - 1e-12  # clipped at 6 V: r >= u_p - 6
    assert free[0, 1:, 1].min() < 2.8 - 6.0 - 0.3  # without limits u_mc goes well above 6 V
    r, state = run(limited, False)
    np.testing.assert_allclose(r, free, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state, free_state, rtol=0, atol=1e-12)


def test_the_nominal_loop_driven_by_the_known_reference_does_not_move_on_a_reference_step():
    """What the reference buys: on the exact model, the reference-driven loop's residual stays at rest
    through a legitimate 10 -> 11 cm step; the paper's output-driven one moves by more than 0.5 V."""
    import rzda_compare as rc
    from rzda_compare import four_tank as ft
    from rzda_compare.detectors.nominal_reference import NominalReferenceLoop

    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    ref = rc.Steps(levels=(10.0, 11.0), times=(300.0,))
    tr = rc.simulate(nominal, ctrl, ref, horizon=700.0, n_runs=1)
    setup = rc.DetectorSetup(model=nominal, controller=ctrl, x_design=(10.0, 10.0), n_runs=1, reference=ref)
    paper = NominalResidual().reset(setup).run(tr.u_p, tr.y)[0]
    known = NominalReferenceLoop().reset(setup).run(tr.u_p, tr.y)[0]
    assert np.abs(known - known[0]).max() < 1e-6
    assert np.abs(paper - paper[0]).max() > 0.5
    info = NominalReferenceLoop().information()
    assert info.oracle and "reference" in info.knows and not NominalResidual().information().oracle
    with pytest.raises(ValueError, match="NominalReferenceLoop is an oracle detector"):
        NominalReferenceLoop().reset(setup.replace(reference=None))
