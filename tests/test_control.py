"""Controller: the corrected PI reading gives a stable loop, the printed one does not."""

import numpy as np

import rzda_compare as rc
from rzda_compare.control import PAPER_KI, PAPER_KP


def _closed_loop_poles(sign):
    plant = rc.four_tank(rc.TRUE)
    z, u = plant.steady_state([10.0, 10.0])
    lin = plant.nlsys().linearize(np.r_[z, 10.0, 10.0], u)
    A, B, C = lin.A, lin.B, lin.C
    Kp, Ki = np.diag(PAPER_KP), np.diag(PAPER_KI)
    # sign=+1: e = r - y (corrected); sign=-1: e = y - r (as printed); c' = e
    Acl = np.block([[A - sign * B @ Kp @ C, B @ Ki], [-sign * C, np.zeros((2, 2))]])
    return np.linalg.eigvals(Acl)


def test_corrected_pi_is_stable_and_slow():
    poles = _closed_loop_poles(+1)
    assert np.all(poles.real < 0)
    slowest = poles.real.max()
    assert -0.003 < slowest < -0.0005  # DESIGN.md: slowest pole near -0.0013 1/s


def test_printed_pi_sign_diverges():
    assert _closed_loop_poles(-1).real.max() > 0


def test_feedforward_is_nominal_steady_input_and_integrator_holds_target():
    ctrl = rc.paper_pi()
    r = np.array([10.0, 10.0])
    np.testing.assert_allclose(ctrl.u_ff(r), rc.four_tank(rc.NOMINAL).steady_input(r))
    target = rc.four_tank(rc.TRUE).steady_input(r)
    c = ctrl.integrator_for(target, r)
    np.testing.assert_allclose(ctrl.output(c, r, r), target)
