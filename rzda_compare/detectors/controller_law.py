"""The controller-law residual without the reference: the loop's own controller re-run from the measured
output, around the set-point the loop held at commissioning.

A defender who knows the controller law and its gains but not the reference signal can still rebuild
the controller's output from the measured ``y``: it takes the set-point from the attack-free
commissioning record (the mean measured output there) and runs the same law on ``r_hat - y``.  While
the reference stays at the commissioned set-point the residual is the attack's input deviation, as for
the oracle :class:`~rzda_compare.detectors.controller_replica.ControllerReplica`; a legitimate change
of the reference is, to this defender, a change it cannot tell from an attack.  No plant model is used.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "Revealing stealthy attacks in control
   systems", Allerton 2012 (reconstructing the controller's command from the measured output).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.detectors.controller_replica import ControllerReplica
from rzda_compare.references import Constant

__all__ = ["ControllerLaw"]


class ControllerLaw(ControllerReplica):
    """Residual ``u_p - K(y, r_hat)``: the loop's controller re-run around the commissioning set-point.

    ``r_hat`` is the mean measured output of the commissioning record
    (``DetectorSetup.commissioning``); the replica's integrator is set at the
    first sample so that its output equals the first ``u_p``, as the oracle
    replica's is.  Knows the controller law and the commissioning record; no
    model, no reference.

    Parameters
    ----------
    saturate : bool
        Saturate the replica's output like the actuators (default True).
    """

    #: the name tables and figures show
    display_name = "controller law"

    knows = ("controller",)
    oracle = False
    needs_commissioning = True

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        y = np.asarray(setup.commissioning["y"], float)
        self.setpoint_ = y.mean(axis=0)  # (p,) the set-point the loop held at commissioning
        self.reference_ = Constant(self.setpoint_)
