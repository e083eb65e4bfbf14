"""Controller: the corrected PI reading gives a stable loop, the printed one does not."""

import numpy as np

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.control import closed_loop_poles
from rzda_compare.four_tank import PAPER_KI, PAPER_KP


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
