"""The closed loop as components on named signals (:class:`ClosedLoop`), their contract
(:class:`LoopComponent`) and the standard parts: the plant, sensors (the measured plant input among them),
controller, actuator, attack, detector, alarm, recovery.

A spec adds components in ``[[components]]`` by registered name (entry-point group
``rzda_compare.components``): ``readback`` (the measured plant input's noise, resolution and lag) and
``actuator_lag`` (first-order actuator dynamics) ship with the package.
"""

from .closed_loop import EXOGENOUS, ClosedLoop
from .contract import SIGNALS, LoopComponent, LoopContext, LoopError
from .kernel import Kernel, compile_loop, signal
from .sensors import READBACK_STREAM, ActuatorLag, Readback

__all__ = ["ClosedLoop", "LoopComponent", "LoopContext", "LoopError", "SIGNALS", "EXOGENOUS",
           "Readback", "ActuatorLag", "READBACK_STREAM", "Kernel", "compile_loop", "signal"]
