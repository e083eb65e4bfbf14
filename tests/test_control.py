"""Controllers: the corrected PI reading gives a stable loop, the printed one does not; an LTI controller is its
transfer function, sampled, and the loop's stability check covers it."""

import control as ct
import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.control import LTIController, closed_loop_poles
from rzda_compare.four_tank import PAPER_KI, PAPER_KP
from rzda_compare.hydro_turbine import HYDRO_LU, HYDRO_NU, HYDRO_SU, HydroTurbine


def _closed_loop_poles(sign):
    ctrl = rc.PIController(PAPER_KP, PAPER_KI, ft.four_tank(ft.NOMINAL))
    return closed_loop_poles(ft.four_tank(ft.TRUE), ctrl, [10.0, 10.0], sign)


def test_corrected_pi_is_stable_and_slow():
    poles = _closed_loop_poles(+1)
    assert np.all(poles.real < 0)
    slowest = poles.real.max()
    assert -0.003 < slowest < -0.0005  # slowest pole near -0.0013 1/s


def test_printed_pi_sign_diverges():
    assert _closed_loop_poles(-1).real.max() > 0


def test_feedforward_is_nominal_steady_input_and_integrator_holds_target():
    ctrl = ft.paper_pi()
    r = np.array([10.0, 10.0])
    np.testing.assert_allclose(ctrl.u_ff(r), ft.four_tank(ft.NOMINAL).steady_input(r))
    target = ft.four_tank(ft.TRUE).steady_input(r)
    c = ctrl.integrator_for(target, r)
    np.testing.assert_allclose(ctrl.output(c, r, r), target)


# --- LTIController -------------------------------------------------------------------------------------------

#: (1.8124 s^2 - 18.8558 s + 0.1523) / (s (0.01 s + 1)), Park et al.'s controller
PARK_NUM, PARK_DEN = [1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0]


def test_pi_closed_loop_poles_are_the_integrator_block_form():
    """The general formula (the controller's state space) gives the PI's own block matrix."""
    true, ctrl = ft.four_tank(ft.TRUE), rc.PIController(PAPER_KP, PAPER_KI, ft.four_tank(ft.NOMINAL))
    sys, _, _ = true.linearize([10.0, 10.0])
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    Kp, Ki = np.diag(PAPER_KP), np.diag(PAPER_KI)
    block = np.block([[A - B @ Kp @ C, B @ Ki], [-C, np.zeros((2, 2))]])
    np.testing.assert_allclose(np.sort_complex(closed_loop_poles(true, ctrl, [10.0, 10.0])),
                               np.sort_complex(np.linalg.eigvals(block)), rtol=1e-12)


def test_lti_controller_is_its_transfer_function_sampled():
    c = LTIController(PARK_NUM, PARK_DEN, model=HydroTurbine())
    A, B, C, D = c.state_space()
    w = np.logspace(-2, 3, 20)
    np.testing.assert_allclose(ct.ss(A, B, C, D)(1j * w), ct.tf(PARK_NUM, PARK_DEN)(1j * w), rtol=1e-10)
    # step() runs the Tustin discretisation: the same samples as python-control's response of c2d
    Ts = 0.01
    e = np.sin(0.7 * np.arange(200) * Ts)[:, None]
    sd = ct.c2d(ct.tf(PARK_NUM, PARK_DEN), Ts, method="tustin")
    ref = ct.forced_response(sd, T=np.arange(200) * Ts, U=e[:, 0]).outputs
    state, out = c.initial_state(np.zeros(1), np.zeros(1), Ts=Ts), []
    for k in range(200):
        u, state = c.step(state[None], np.zeros((1, 1)), -e[k][None], Ts)
        state = state[0]
        out.append(u[0, 0])
    np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)


def test_lti_controller_starts_at_rest_with_the_target_output():
    c = LTIController(PARK_NUM, PARK_DEN, model=HydroTurbine())
    for Ts in (None, 0.01):
        s = c.initial_state(np.array([0.21]), np.zeros(1), Ts=Ts)
        u, nxt = c.step(s[None], np.zeros((1, 1)), np.zeros((1, 1)), 0.01 if Ts is None else Ts)
        if Ts is not None:  # at rest in the law that runs: the state does not move and the output is the target
            np.testing.assert_allclose(nxt[0], s, atol=1e-12)
            np.testing.assert_allclose(u[0], [0.21], rtol=1e-12)
    np.testing.assert_allclose(c.output(c.initial_state(np.array([0.21]), np.zeros(1)), np.zeros(1), np.zeros(1)),
                               [0.21], rtol=1e-12)


@pytest.mark.parametrize("params", [HYDRO_NU, HYDRO_SU, HYDRO_LU], ids=["NU", "SU", "LU"])
def test_parks_controller_stabilises_every_uncertainty_case(params):
    c = LTIController(PARK_NUM, PARK_DEN, model=HydroTurbine())
    poles = closed_loop_poles(HydroTurbine(params), c, [0.0])
    assert poles.shape == (5,) and poles.real.max() < -0.15


@pytest.mark.parametrize("kwargs, message", [
    ({"num": [1.0, 2.0, 3.0], "den": [1.0, 0.0]}, "must be proper"),
    ({"num": [1.0], "den": [0.0, 0.0]}, "den must not be all zeros"),
    ({"num": [1.0], "den": [1.0, float("nan")]}, "finite numbers"),
    ({"num": [1.0], "den": [1.0, 1.0], "method": "magic"}, "method must be one of"),
])
def test_lti_controller_refuses_bad_laws(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LTIController(model=HydroTurbine(), **kwargs)


def test_a_spec_with_an_unstable_lti_loop_is_refused_naming_the_controller():
    from rzda_compare.spec.probes import _check_stability
    from rzda_compare.spec.schema import SpecError

    bad = LTIController([-5.0], [1.0, 0.0], model=HydroTurbine())  # an integrator of the wrong sign
    with pytest.raises(SpecError, match=r"controller.*does not stabilise the linearised loop of HydroTurbine.*"
                                        r"LTIController\(num=\[-5.0\]"):
        _check_stability(HydroTurbine(), bad, np.array([0.0]))


def test_kalman_gain_is_dlqes_gain_solved_once_and_handed_out_as_a_copy():
    import control as ct

    from rzda_compare.control.base import _GAINS, kalman_gain

    rng = np.random.default_rng(4)
    A = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    C = rng.normal(size=(2, 3))
    args = (A, np.eye(3), C, 0.01 * np.eye(3), 0.1 * np.eye(2))
    L = kalman_gain(*args)
    assert np.array_equal(L, ct.dlqe(*args)[0])
    held = len(_GAINS)
    L[:] = 0.0  # the caller's copy
    assert np.array_equal(kalman_gain(*args), ct.dlqe(*args)[0]) and len(_GAINS) == held
