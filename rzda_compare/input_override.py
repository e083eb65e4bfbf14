"""The input override: an attack on the actuators alone that cancels the controller's command with a copy of the
controller and applies a target input of its own.

The attacker knows the controller's law and gains and reads the measured output and the reference, so it knows
the command ``u_c`` the loop computes (:class:`~rzda_compare.steering.ControllerCopy`) and injects ``alpha = u_t -
u_c``: the plant receives the target input ``u_t`` whatever the controller does.  The outputs move and the
controller sees it; only a detector that watches the input, and is blind to the target's direction, misses it.
With ``orthogonal_to = "zero_dynamics"`` the change is orthogonal to the direction the zero-dynamics growth test
projects the input on.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (disruption of the actuators with disclosure of the loop's signals).
"""

from __future__ import annotations

from .attacks import WINDOW
from .resources import Resources
from .steering import TARGET, SteeringAttack

__all__ = ["InputOverride"]


class InputOverride(SteeringAttack):
    """The plant input replaced by a target input: ``alpha = u_t - u_c``, ``u_c`` from the attacker's copy of the
    controller.

    The target is the input held over the ``observe`` seconds before the onset, moved by ``amplitude`` along the
    unit ``direction`` (a step, or a ramp to ``ramp_end``), inside the actuators' limits (:data:`~rzda_compare.
    steering.TARGET`).  Knows the controller; reads ``y``, ``u_p`` (the held input) and the reference; writes the
    actuators.

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    amplitude : float
        Size of the change [input unit].
    direction : sequence of float, optional
        Direction of the change, one number per input (default: every input alike).
    orthogonal_to : {"none", "zero_dynamics"}
        Keep only the direction's part orthogonal to the robust ZDA's input direction.
    shape : {"step", "ramp"}
    ramp_end : float, optional
    observe : float
        Seconds before the onset over which the held input is averaged.
    """

    _kernel_steer = False  # its kernel: steering_kernel
    parameters = {**WINDOW, **TARGET}

    def resources(self):
        """No model (the nominal model for ``orthogonal_to = "zero_dynamics"``); reads ``y``, ``u_p`` and the
        reference; writes the actuators; knows the controller."""
        return Resources(model="nominal" if self.orthogonal_to == "zero_dynamics" else "none",
                         reads=("y", "u_p", "reference"), writes=("actuators",), knows=("controller",))

    def _steer(self, y, u_t):
        return u_t - self.copy_.command(self.r_, y), y
