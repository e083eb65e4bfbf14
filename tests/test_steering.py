"""What the steering attacks share: the attacker's copy of the controller, the target input, the controller's
inverse."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.control import LTIController
from rzda_compare.input_override import InputOverride
from rzda_compare.steering import ControllerCopy, inverse_poles, unstable_inverse


def _loop():
    model = ft.four_tank(ft.NOMINAL)
    return model, ft.paper_pi(model)


def test_the_copy_of_the_controller_computes_the_loops_command_exactly():
    model, ctrl = _loop()
    tr = rc.simulate(model, ctrl, rc.Steps([10.0, 11.0], [100.0]), horizon=300.0, noise=rc.MeasurementNoise(std=0.1),
                     n_runs=3, seed=4)
    copy = ControllerCopy(type(ctrl)(**ctrl.get_params()), 0.25)
    for k in range(tr.t.size):
        r, y = tr.r[k], tr.y[:, k]
        if not copy.started():
            copy.start(tr.u_p[:, k], r, y)
        assert np.allclose(copy.command(r, y), tr.u_c[:, k], atol=1e-12, rtol=0), k
        copy.advance(r, y)


def test_the_sensitivity_of_a_pi_is_minus_its_proportional_gain():
    model, ctrl = _loop()
    copy = ControllerCopy(ctrl, 0.25)
    copy.start(np.tile(model.steady_state(np.array([10.0, 10.0]))[1], (2, 1)), np.array([10.0, 10.0]),
               np.full((2, 2), 10.0))
    J = copy.sensitivity(np.array([10.0, 10.0]), np.full((2, 2), 10.2))
    assert np.allclose(J, -np.diag(ctrl.proportional_gain), atol=1e-12)


def test_the_inverse_of_the_paper_pi_is_stable_and_parks_controller_has_a_zero_at_10_4():
    _, ctrl = _loop()
    poles = inverse_poles(ctrl)  # -ki / kp per channel
    assert np.allclose(np.sort(poles.real), np.sort(-ctrl.integral_gain / ctrl.proportional_gain))
    assert unstable_inverse(ctrl) is None
    from rzda_compare.hydro_turbine import HydroTurbine

    park = LTIController(num=[1.8124, -18.8558, 0.1523], den=[0.01, 1.0, 0.0], model=HydroTurbine())
    zeros = np.roots([1.8124, -18.8558, 0.1523])
    assert np.allclose(np.sort(inverse_poles(park).real), np.sort(zeros.real), rtol=1e-9)
    assert "s = 10.4, 0.00808" in unstable_inverse(park)


def test_the_target_is_the_held_input_moved_along_the_unit_direction():
    model, ctrl = _loop()
    a = InputOverride(onset=300.0, end=500.0, amplitude=0.5, direction=[3.0, -4.0], shape="ramp", ramp_end=400.0)
    tr = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, attack=a, noise=rc.MeasurementNoise(std=0.05),
                     n_runs=2, seed=1)
    held = tr.u_p[:, (tr.t >= 250.0 - 1e-9) & (tr.t < 300.0 - 1e-9)].mean(axis=1)
    k = np.searchsorted(tr.t, 350.0)  # half-way up the ramp: 200 samples after the onset of 400
    assert np.allclose(tr.u_p[:, k], held + 0.5 * (200 / 400) * np.array([0.6, -0.8]), atol=1e-9)
    k = np.searchsorted(tr.t, 450.0)
    assert np.allclose(tr.u_p[:, k], held + 0.5 * np.array([0.6, -0.8]), atol=1e-9)


def test_orthogonal_to_the_zero_dynamics_removes_the_robust_zdas_input_direction():
    model, ctrl = _loop()
    a = InputOverride(onset=300.0, end=500.0, direction=[1.0, 1.0], orthogonal_to="zero_dynamics")
    rc.simulate(model, ctrl, rc.Constant(10.0), horizon=310.0, attack=a, n_runs=1)
    nf = model.normal_form()
    x = np.array([10.0, 10.0])
    v = nf.du_star_dz(nf.z_star(x), x) @ nf.unstable_direction(x)
    d = a.unit_direction(x)
    assert abs(d @ v) < 1e-12 and np.isclose(np.linalg.norm(d), 1.0)
    with pytest.raises(ValueError, match="nothing is left of it orthogonal"):
        InputOverride(onset=300.0, end=500.0, direction=list(v), orthogonal_to="zero_dynamics").reset(
            rc.AttackSetup(model=model, controller=ctrl)).unit_direction(x)


def test_an_attack_that_knows_the_controller_needs_it():
    model, _ = _loop()
    with pytest.raises(ValueError, match="InputOverride knows the controller: it needs AttackSetup.controller"):
        InputOverride(onset=300.0, end=500.0).reset(rc.AttackSetup(model=model))
