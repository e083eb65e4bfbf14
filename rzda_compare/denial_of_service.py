"""The denial-of-service attack: the packets of one channel stop arriving, and the receiver holds the last value it
got (Teixeira et al.'s DoS at its resources: disruption of one channel's availability, no model).

- ``channel = "sensors"``: the controller and the detectors keep reading the last measurement before the onset;
- ``channel = "actuators"``: the plant keeps the last input it received before the onset.  The injection that
  produces it is ``u_hold - u_c``, for which the attacker runs a copy of the controller
  (:class:`~rzda_compare.steering.ControllerCopy`, so it knows the controller, as a gateway that drops the
  controller's packets knows what it drops).

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (the DoS attack among the resource classes).
.. [2] S. Amin, A.A. Cardenas, S.S. Sastry, "Safe and secure networked control systems under denial-of-service
   attacks", HSCC 2009.
"""

from __future__ import annotations

import numpy as np

from .attacks import WINDOW, Attack
from .base import Param
from .resources import Resources
from .steering import ControllerCopy

__all__ = ["DenialOfService"]


class DenialOfService(Attack):
    """One channel's last value before the onset held over the attack window.

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    channel : {"sensors", "actuators"}
        The channel whose packets stop.
    """

    open_loop = False
    parameters = {**WINDOW, "channel": Param("sensors", "the channel whose packets stop: the measurements or the "
                                             "plant input", choices=("sensors", "actuators"))}

    def resources(self):
        """No model; reads ``y`` (the sensors' last value) or ``y``, ``u_p`` and the reference with the controller
        (the actuators'); writes that channel."""
        if self.channel == "sensors":
            return Resources(model="none", reads=("y",), writes=("sensors",))
        return Resources(model="none", reads=("y", "u_p", "reference"), writes=("actuators",), knows=("controller",))

    def _reset(self, setup, rng):
        self.copy_ = None
        if self.channel == "actuators":
            if setup.controller is None:
                raise ValueError("DenialOfService(channel='actuators') knows the controller: it needs "
                                 "AttackSetup.controller")
            self.copy_ = ControllerCopy(setup.controller, setup.Ts)
        self.y_last_ = self.u_last_ = self.r_ = None

    def signal(self, t, r, y):
        self.r_ = np.asarray(r, float)
        return super().signal(t, r, y)

    def _watch(self, t, y, u_p):
        self.y_last_ = np.array(y, dtype=float)
        self.u_last_ = np.array(u_p, dtype=float)
        if self.copy_ is not None:
            if not self.copy_.started():
                self.copy_.start(u_p, self.r_, y)
            self.copy_.advance(self.r_, np.asarray(y, float))

    def _start(self, x_star, y):
        if self.y_last_ is None:
            raise ValueError("DenialOfService: the loop was not watched before the onset (the attack must start "
                             "after the first sample)")

    def _alpha(self, y):
        if self.copy_ is None:
            return np.zeros_like(self.u_last_)
        return self.u_last_ - self.copy_.command(self.r_, np.asarray(y, float))

    def _beta(self, t, r, y):
        return self.y_last_ - np.asarray(y, float)

    def _advance(self, y, u_p):
        if self.copy_ is not None:
            self.copy_.advance(self.r_, np.asarray(y, float))
