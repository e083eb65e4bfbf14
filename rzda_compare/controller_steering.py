"""The controller-steering attack: an attack on the sensors alone that makes the loop's own controller apply the
attacker's input.

The attacker knows the controller's law and gains and reads the measured output and the reference; it runs a copy
of the controller on what it lets the controller see (:class:`~rzda_compare.steering.ControllerCopy`).  At every
sample it chooses the reading ``y_seen`` whose command is its target input ``u_t``: for a controller affine in
``y``, ``y_seen = y + (du_c/dy)^+ (u_t - u_c(y))``.  The plant input is then the controller's own command, so a
detector that re-runs the controller on the readings it is given (the controller replica, the controller law)
sees a loop that is exactly consistent; the plant, driven by ``u_t``, leaves its operating point unseen.

With ``band`` the readings are kept within ``[r - band[0], r + band[1]]`` (what an operator watching them would
accept): the controller's command then only drifts towards the target, through its integrators.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (sensor disruption with disclosure and knowledge of the controller).
.. [2] R.S. Smith, "Covert misappropriation of networked control systems: presenting a feedback structure",
   IEEE Control Systems Magazine 35(1), 2015.
"""

from __future__ import annotations

import numpy as np

from .attacks import WINDOW
from .resources import Resources
from .steering import BAND, TARGET, SteeringAttack, unstable_inverse

__all__ = ["ControllerSteering"]


class ControllerSteering(SteeringAttack):
    """Sensor injection ``beta = y_seen - y`` that makes the controller command the target input.

    ``y_seen = y + (du_c/dy)^+ (u_t - u_c(y))`` from the attacker's copy of the controller, kept in the band
    when one is given and in the plant's output range; the actuators are untouched (``alpha = 0``).  The target is
    :data:`~rzda_compare.steering.TARGET`'s.  Knows the controller; reads ``y``, ``u_p`` and the reference; writes
    the sensors.

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    amplitude, direction, orthogonal_to, shape, ramp_end, observe
        The target input (:class:`~rzda_compare.input_override.InputOverride`).
    band : (float, float), optional
        Readings kept within ``[r - band[0], r + band[1]]`` on every output.
    """

    _kernel_steer = True  # its kernel: steering_kernel
    parameters = {**WINDOW, **TARGET, **BAND}

    def resources(self):
        """No model (the nominal model for ``orthogonal_to = "zero_dynamics"``); reads ``y``, ``u_p`` and the
        reference; writes the sensors; knows the controller."""
        return Resources(model="nominal" if self.orthogonal_to == "zero_dynamics" else "none",
                         reads=("y", "u_p", "reference"), writes=("sensors",), knows=("controller",))

    def skip(self, model):
        """The reason when every controller the plant declares (``controller_of``) has an unstable inverse (Park's
        hydro-turbine loop: its PD with integral action has a zero at s = +10.4 1/s)."""
        from .registry import resolve

        loops = getattr(type(model), "controller_of", {})
        reasons = []
        for table in loops.values():
            table = dict(table)
            try:
                ctrl = resolve("controller", table.pop("kind"))(**table, model=model)
            except Exception:  # noqa: BLE001 - a controller that cannot be built here says nothing about the attack
                return None
            reasons.append(unstable_inverse(ctrl))
        return reasons[0] if reasons and all(reasons) else None

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        reason = unstable_inverse(setup.controller)
        if reason:
            raise ValueError(f"{type(self).__name__}: {reason}")

    def _steer(self, y, u_t):
        u_c = self.copy_.command(self.r_, y)
        J = self.copy_.sensitivity(self.r_, y)  # (B, m, p)
        seen = y + np.einsum("bpm,bm->bp", np.linalg.pinv(J), u_t - u_c)
        return np.zeros_like(u_t), self._band(seen)
