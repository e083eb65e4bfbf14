"""Controllers: the contract, the decentralised PI with static feedforward, and any LTI controller.

A controller's state (the integrators) is an array passed in and out, so
one controller object serves a whole batch of runs and also the detector's
copy of the loop (the paper's detector closes the nominal model with *the
same* controller).  It is built for a model: the feedforward is that
model's steady input at the reference.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (contsim).
.. [2] K.J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, §3.5
   (anti-windup by conditional integration).
"""

from .base import ANTI_WINDUP, DISCRETISATIONS, Controller, closed_loop_poles, kalman_gain
from .kernel import LawKernel, PIKernel, StateSpaceKernel
from .loops import loop_rest_state, loop_step
from .lti import LTIController
from .pi import PIController
from .tuning import PISuggestion, suggest_pi

__all__ = ["Controller", "PIController", "LTIController", "closed_loop_poles", "loop_step", "loop_rest_state",
           "kalman_gain", "ANTI_WINDUP", "DISCRETISATIONS", "LawKernel", "PIKernel", "StateSpaceKernel", "suggest_pi",
           "PISuggestion"]
