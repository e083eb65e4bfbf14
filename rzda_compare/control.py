"""Controllers: the decentralised PI with static feedforward of paper eq. (contsim).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (contsim).
.. [2] K.H. Johansson, IEEE TCST 8(3), 2000, the P+ decentralised PI
   (K = 1.5, -0.12; Ti = 110 s, 220 s; sensor gain 0.5 V/cm).
"""

from __future__ import annotations

import numpy as np

from .plants.four_tank import NOMINAL, FourTank, FourTankParams

__all__ = ["PIController", "paper_pi", "closed_loop_poles"]

#: Johansson's P+ gains with the 0.5 V/cm sensor gain folded in (paper eq. contsim).
PAPER_KP = (0.75, -0.06)
PAPER_KI = (0.0068, -0.00027)


class PIController:
    """Decentralised PI with static feedforward, ``u = u_ff(r) + kp e + ki c``, ``c' = e``.

    The error is ``e = r - y`` (DESIGN.md errata: the printed ``y - r`` with
    the printed gains gives a diverging loop).  The feedforward is the
    steady input of ``model`` at the reference (paper eq. contsim):
    ``u_ff(r) = M^{-1} (a_L sqrt(2 g r1), a_R sqrt(2 g r2))``.

    The object holds only its parameters; the integrator state ``c`` is an
    array passed in and out, so one controller serves a whole batch of runs
    and also the detector's copy of the loop.

    Parameters
    ----------
    kp, ki : sequence of 2 floats
        Diagonal proportional [V/cm] and integral [V/(cm s)] gains.
    model : FourTank or FourTankParams, optional
        The model the feedforward is built from (``NOMINAL`` by default).
    feedforward : bool
        Use the static feedforward (default True).
    """

    def __init__(self, kp=PAPER_KP, ki=PAPER_KI, model=None, feedforward=True):
        self.kp = tuple(float(v) for v in kp)
        self.ki = tuple(float(v) for v in ki)
        if len(self.kp) != 2 or len(self.ki) != 2:
            raise ValueError(f"kp and ki must have 2 entries (got {kp!r}, {ki!r})")
        if any(v == 0 for v in self.ki):
            raise ValueError(f"ki entries must be non-zero (got {ki!r})")
        if model is None:
            model = NOMINAL
        if isinstance(model, FourTankParams):
            model = FourTank(model)
        if not isinstance(model, FourTank):
            raise TypeError(f"model must be a FourTank or FourTankParams (got {type(model).__name__})")
        self.model = model
        self.feedforward = bool(feedforward)
        self._kp = np.array(self.kp)
        self._ki = np.array(self.ki)

    def __repr__(self):
        return (f"PIController(kp={self.kp}, ki={self.ki}, model={self.model.params!r}, "
                f"feedforward={self.feedforward})")

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)`` [V]."""
        if not self.feedforward:
            return np.zeros(np.shape(r))
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """Controller output ``u_c`` for integrator state ``c``, reference ``r`` and measurement ``y``."""
        return self.u_ff(r) + self._kp * (r - y) + self._ki * c

    def integrator_for(self, u_target, r):
        """Integrator state that makes the output ``u_target`` when ``y = r`` (a loop at rest)."""
        return (np.asarray(u_target, float) - self.u_ff(r)) / self._ki


def paper_pi(model=None) -> PIController:
    """The PI of paper eq. (contsim) in the corrected reading, feedforward from ``model`` (nominal by default)."""
    return PIController(PAPER_KP, PAPER_KI, model=model)


def closed_loop_poles(plant, controller: PIController, x_ref, sign=+1):
    """Poles [1/s] of ``plant`` linearised at ``x_ref`` in closed loop with the PI's gains.

    ``sign=+1``: ``e = r - y`` (the corrected reading); ``sign=-1``: ``e = y - r``
    (as printed).  The integrator state is ``c' = e``.
    """
    sys, _, _ = plant.linearize(x_ref)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    Kp, Ki = np.diag(controller.kp), np.diag(controller.ki)
    Acl = np.block([[A - sign * B @ Kp @ C, B @ Ki], [-sign * C, np.zeros((2, 2))]])
    return np.linalg.eigvals(Acl)
