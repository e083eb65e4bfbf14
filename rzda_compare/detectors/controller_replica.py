"""Oracle: the controller re-run from the measured output and the *known* reference.

This detector uses information the others do not have (the reference
signal), so it is labelled ``oracle`` in every output.  It bounds what any
input-residual detector can achieve: without noise its residual is exactly
the attack (minus any recovery), whatever the plant.
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param
from rzda_compare.detector import Detector

__all__ = ["ControllerReplica"]


class ControllerReplica(Detector):
    """Residual ``u_p - K(y, r)``: the plant input minus the loop's own PI output.

    The replica's integrator is set at the first sample so that its output
    equals the first ``u_p`` (a loop at rest before any attack); from then
    on it integrates ``r - y`` exactly as the controller does.

    Parameters
    ----------
    saturate : bool
        Saturate the replica's output like the pumps (default True).
    """

    oracle = True

    parameters = {"saturate": Param(True, "saturate the replica's output like the actuators")}

    def _reset(self, setup, rng):
        self.controller_ = setup.controller
        self.reference_ = setup.reference
        self.c_ = None

    def _update(self, u_p, y):
        ctrl = self.controller_
        t = self.n_samples_ * self.setup_.Ts
        r = np.asarray(self.reference_(np.array([t])), float)[0]
        if self.c_ is None:
            self.c_ = (u_p - ctrl.u_ff(r) - ctrl._kp * (r - y)) / ctrl._ki
        u, self.c_ = ctrl.step(self.c_, r, y, self.setup_.Ts)
        if self.saturate:
            u = self.setup_.model.saturate(u)
        return u_p - u
