"""A test matched to the robust ZDA's signature: growth of the input at the nominal zero dynamics' rate.

A robust zero-dynamics attack must excite the unstable zero-dynamics mode.  Its input deviation is
``alpha(t) = u*(delta(t) + z*, x*) - u*(z*, x*)`` with ``delta`` growing along the unstable eigenvector
``w`` at the rate ``lambda > 0`` of the nominal zero dynamics, so near its onset ``alpha`` grows as
``e^{lambda t} v`` with ``v = (du*/dz) w`` (both from the nominal model's normal form).  A legitimate
change of the plant input settles at the closed loop's stable rates instead.

The detector projects the plant input's deviation from its commissioning mean on ``v`` and, over a
sliding window of ``N`` samples, fits ``s_j = c + b e^{lambda (t_j - t_k)}`` by least squares: ``c``
absorbs a constant offset (a legitimate step that has settled), ``b`` is the growing component at the
newest sample, in input units.  The residual is ``b``; its least-squares weights are fixed by
``lambda``, ``Ts`` and ``N``, so the statistic is a linear filter of the input (the generalised
likelihood ratio of a known-rate exponential against a constant in white noise, Willsky & Jones 1976;
Basseville & Nikiforov 1993, ch. 7).  Knows the nominal model and the commissioning record; reads
``u_p`` only.

Measured on the four-tank (P+, the paper's loop, 0.05 cm noise, window 81 s = 2 / lambda): the attack's
statistic reaches 23, 39 and 90 commissioning standard deviations 30, 60 and 100 s after the onset, but
an attack-free 10 -> 11 cm reference step reaches 101 (of the other sign): the closed loop's transient
after a step also projects on the growth template.  Adding the linearised closed loop's modes as
nuisance regressors (``control.closed_loop_poles``) does not separate them over such a window: the
slow modes are nearly collinear with the constant and the growth, and the attack's statistic falls to
2-4 standard deviations.  So this test is matched to the attack at rest, not robust to reference changes.

References
----------
.. [1] A.S. Willsky, H.L. Jones, "A generalized likelihood ratio approach to the detection and
   estimation of jumps in linear systems", IEEE TAC 21(1), 1976.
.. [2] M. Basseville, I.V. Nikiforov, *Detection of Abrupt Changes: Theory and Application*,
   Prentice Hall, 1993.
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param, PlantError
from rzda_compare.compiled.linear import LONG_WINDOW, window_products
from rzda_compare.detector import Detector
from rzda_compare.detectors.zero_dynamics_growth_kernel import growth_fit

__all__ = ["ZeroDynamicsGrowth"]


class ZeroDynamicsGrowth(Detector):
    """Residual: the input's component that grows at the nominal zero dynamics' rate along their direction.

    Parameters
    ----------
    window : float, optional
        Length of the sliding fit [s]; unset: ``2 / lambda`` (two e-foldings of the attack).
    """


    #: the name tables and figures show
    display_name = "zero-dynamics growth"

    knows = ("nominal_model",)
    reads = ("u_p",)
    needs_commissioning = True

    parameters = {"window": Param(None, "length of the sliding fit (unset: two e-foldings of the unstable "
                                  "zero-dynamics mode, 2 / lambda)", unit="s", type="number", nullable=True, low=0,
                                  low_open=True)}

    def _reset(self, setup, rng):
        model, y0 = setup.model, np.asarray(setup.x_design, float)
        nf = model.normal_form()
        try:
            w = nf.unstable_direction(y0)
        except PlantError as exc:
            raise ValueError(f"ZeroDynamicsGrowth: {exc}") from None
        self.rate_ = float(np.max(nf.eigenvalues(y0).real))  # lambda [1/s]
        z0 = nf.z_star(y0)
        v = np.asarray(nf.du_star_dz(z0, y0) @ w, float).reshape(setup.n_u)
        self.direction_ = v / np.linalg.norm(v)
        window = float(self.window) if self.window is not None else 2.0 / self.rate_
        n = max(3, int(round(window / setup.Ts)))
        self.n_window_ = n
        g = np.exp(self.rate_ * setup.Ts * (np.arange(n) - (n - 1)))  # oldest .. newest (= 1)
        X = np.column_stack([np.ones(n), g])
        self.weights_ = np.linalg.pinv(X)[1]  # b = weights . s over the window
        self.u_ref_ = np.asarray(setup.commissioning["u_p"], float).mean(axis=0)
        self.history_ = None  # the last n - 1 projections, oldest first (the first one repeated at the start)
        self.n_residuals_ = 1

    def _run(self, u_p, y):
        s = (u_p - self.u_ref_) @ self.direction_  # (B, N)
        if self.history_ is None:
            self.history_ = np.repeat(s[:, :1], self.n_window_ - 1, axis=1)
        seq = np.concatenate([self.history_, s], axis=1)
        self.history_ = seq[:, seq.shape[1] - (self.n_window_ - 1):]
        if self.setup_.backend == "compiled" and self.n_window_ > LONG_WINDOW:  # Park's 8,000 samples at 1 ms
            out = growth_fit(seq, self.n_window_, self.rate_, self.setup_.Ts)
            if out is not None:
                return out[..., None]
        return window_products(seq, self.weights_, self.setup_.backend)[..., None]  # compiled: 4x on 324 samples

    def _update(self, u_p, y):
        return self._run(u_p[:, None], y[:, None])[:, 0]

    def describe(self):
        return {"rate": float(self.rate_), "window_samples": int(self.n_window_),
                "direction": [float(x) for x in self.direction_]}
