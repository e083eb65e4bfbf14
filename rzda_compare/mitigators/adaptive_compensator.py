"""Scenario D's comparison method: an adaptive compensator of the input deviation (a model-reference adaptive law)."""

from __future__ import annotations

import numpy as np

from ..base import Param
from ..mitigation import SWITCHES, Mitigator


class AdaptiveCompensator(Mitigator):
    """Output-driven adaptive actuator-attack compensator: the resilient baseline of Scenario D.

    A stand-in for the paper's unnamed comparison method ("a resilient
    control strategy ... to recover nonlinear affine systems under actuator
    attack"), in the style of Jin, Haddad and Yucelen (IEEE TAC 2017),
    adapted to the affine plant ``x' = F(z, x) + G (u + alpha)``.  A
    reference model gives the output the loop should have,
    ``x_m' = (r - x_m) / tau_m``; the tracking error ``e = y - x_m`` drives
    an estimate of the actuator attack,

        ``theta' = gamma J e - sigma theta``,   ``J = du*/dx`` at ``r(0)``,

    and ``theta`` is subtracted from the plant input.  ``J``, the nominal
    model's steady input per cm of level, maps an output error to the input
    error that would hold it; with the diagonal ``G_n`` in its place (the
    textbook ``B^T P e``) channel 2 of this non-minimum-phase plant, whose
    static gain is reversed, runs away even without an attack.  ``sigma``
    is the leakage (sigma-modification).  It needs no detector
    (``switch="always"`` by default) and uses only ``y`` and the reference,
    which the controller has.

    Against a robust ZDA the output hardly moves (that is the attack's
    design), so ``e`` and hence ``theta`` stay small.

    Parameters
    ----------
    gamma : float
        Adaptation rate [1/s].  Together with the loop's PI, rates above
        about 0.01 1/s destabilise the loop even without an attack
        (measured: 0.07 cm drift at 0.01, 1.3 cm at 0.02 with 0.05 cm noise).
    tau_m : float
        Reference-model time constant [s].
    sigma : float
        Leakage of the estimate [1/s].
    switch : {"always", "alarm", "onset"}
    """

    #: the name tables and figures show
    display_name = "adaptive compensator"

    parameters = {
        "gamma": Param(0.003, "adaptation rate", unit="1/s", low=0, low_open=True),
        "tau_m": Param(50.0, "reference-model time constant", unit="s", low=0, low_open=True),
        "sigma": Param(0.001, "leakage of the estimate (sigma-modification)", unit="1/s", low=0),
        "switch": Param("always", "when the compensation starts (onset: an oracle switch)", choices=SWITCHES),
    }

    def _reset(self, setup, rng):
        for name in ("gamma", "tau_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"AdaptiveCompensator.{name} must be > 0 (got {getattr(self, name)!r})")
        if not self.sigma >= 0:
            raise ValueError(f"AdaptiveCompensator.sigma must be >= 0 (got {self.sigma!r})")
        if setup.reference is None:
            raise ValueError("AdaptiveCompensator needs MitigatorSetup.reference (the loop's reference)")
        B = setup.n_runs
        r0 = np.asarray(setup.reference(np.array([0.0])), float)[0]
        eps = 1e-5 * np.where(r0 != 0, r0, 1.0)  # relative to the set-point; absolute at a set-point of 0
        m = setup.model
        self.J_ = np.column_stack([(m.steady_input(r0 + e, check=False) - m.steady_input(r0 - e, check=False))
                                   / (2 * eps[j]) for j, e in enumerate(np.diag(eps))])
        self.theta_ = np.zeros((B, m.n_inputs))
        self.x_m_ = None

    def _switch_on(self, new, baseline):
        self.theta_[new] = 0.0

    def _update(self, y, residual):
        st = self.setup_
        r = np.asarray(st.reference(np.array([self.n_samples_ * st.Ts])), float)[0]
        if self.x_m_ is None:
            self.x_m_ = y.copy()
        e = y - self.x_m_
        a = np.exp(-st.Ts / self.tau_m)
        self.x_m_ = a * self.x_m_ + (1 - a) * r  # exact discretisation of x_m' = (r - x_m) / tau_m
        act = self.active_[:, None]
        step = self.gamma * e @ self.J_.T - self.sigma * self.theta_
        self.theta_ = np.where(act, self.theta_ + st.Ts * step, 0.0)
        return self.theta_.copy()
