"""Oracle: the controller re-run from the measured output and the *known* reference.

This detector uses information the others do not have (the reference
signal), so it is labelled ``oracle`` in every output.  Against an attack
on the actuators alone it bounds what any input-residual detector can
achieve: without noise its residual is exactly the attack (minus any
recovery), whatever the plant.  It is blind to an attack on the sensors
that steers the loop through its controller
(:class:`~rzda_compare.controller_steering.ControllerSteering`: the
readings and the input it sees are exactly consistent with the controller)
and to a readback that shows the controller's command
(:class:`~rzda_compare.readback_attack.ReadbackAttack`).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param
from rzda_compare.detector import Detector

__all__ = ["ControllerReplica"]


class ControllerReplica(Detector):
    """Residual ``u_p - K(y, r)``: the plant input minus the loop's own controller output.

    The replica's state is set at the first sample so that its output
    equals the first ``u_p`` (a loop at rest before any attack,
    :meth:`~rzda_compare.control.Controller.state_for_output`); from then
    on it runs exactly as the controller does.

    Parameters
    ----------
    saturate : bool
        Saturate the replica's output like the pumps (default True).
    """

    uses_design_point = False

    #: the name tables and figures show
    display_name = "controller replica"

    knows = ("controller",)
    oracle = True

    parameters = {"saturate": Param(True, "saturate the replica's output like the actuators")}

    def _reset(self, setup, rng):
        self.controller_ = setup.controller
        self.reference_ = setup.reference
        self.c_ = None

    def _run(self, u_p, y):
        """A whole record at once: compiled, or with numpy (the PI's integrator is a running sum: ``np.cumsum``
        adds in the loop's order); both give the residuals of :meth:`_update` exactly."""
        ctrl = self.controller_
        Ts, N = self.setup_.Ts, u_p.shape[1]
        form = ctrl.pi_form()
        if form is None and ctrl.law_kernel(Ts) is None:  # sample by sample through the controller's own step
            return super()._run(u_p, y)
        r = np.asarray(self.reference_((self.n_samples_ + np.arange(N)) * Ts), float)
        if self.c_ is None and form is not None:
            kp, ki = form
            self.c_ = (u_p[:, 0] - ctrl.u_ff(r[0]) - kp * (r[0] - y[:, 0])) / ki
        elif self.c_ is None:  # as _update starts it
            self.c_ = np.asarray(ctrl.state_for_output(u_p[:, 0], np.broadcast_to(r[0], y[:, 0].shape), y[:, 0], Ts),
                                 float)
        if self.setup_.backend == "compiled" and u_p.shape[2] == y.shape[2]:
            from rzda_compare.detectors.controller_replica_kernel import replica_run

            c = np.array(self.c_, dtype=float, order="C")
            res = replica_run(self.setup_.model, ctrl, c, r, u_p, y, Ts, self.saturate)
            if res is not None:
                self.c_ = c
                return res
        if form is None:  # the law's kernel did not compile: sample by sample, from the state set above
            return super()._run(u_p, y)
        kp, ki = form
        uff = ctrl.u_ff_sequence(r)
        e = r[None] - y
        c = np.cumsum(np.concatenate([self.c_[:, None], Ts * e], axis=1), axis=1)
        u = uff[None] + kp * e + ki * c[:, :N]
        self.c_ = c[:, N]
        if self.saturate:
            u = self.setup_.model.saturate(u)
        return u_p - u

    def _update(self, u_p, y):
        ctrl = self.controller_
        t = self.n_samples_ * self.setup_.Ts
        r = np.asarray(self.reference_(np.array([t])), float)[0]
        if self.c_ is None:
            self.c_ = np.asarray(ctrl.state_for_output(u_p, np.broadcast_to(r, y.shape), y, self.setup_.Ts), float)
        u, self.c_ = ctrl.step(self.c_, r, y, self.setup_.Ts)
        if self.saturate:
            u = self.setup_.model.saturate(u)
        return u_p - u
