"""Linearised Luenberger observer residual (a baseline).

References
----------
.. [1] F. Pasqualetti, F. Dörfler, F. Bullo, "Attack detection and
   identification in cyber-physical systems", IEEE TAC 58(11), 2013
   (observer-based detection filters).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param
from rzda_compare.control import kalman_gain
from rzda_compare.detector import Detector

__all__ = ["Luenberger"]


class Luenberger(Detector):
    """Output residual ``y - y_hat`` of a linear observer of the nominal plant.

    The nominal model is linearised at the design operating point
    (``control.linearize``) and discretised at ``Ts`` with a zero-order hold
    (``control.c2d``).  In deviation variables around the design point
    ``(s*, u*)`` the observer is the one-step predictor

        ``s_hat[k+1] = A s_hat[k] + B (u_p[k] - u*) + L (y[k] - x* - C s_hat[k])``

    driven by the measured plant input ``u_p``; the residual is the
    innovation ``y[k] - x* - C s_hat[k]`` [cm].

    Parameters
    ----------
    gain : {"dlqe", "place"}
        Observer gain: the stationary Kalman gain (``control.dlqe``) for
        process noise ``q_std`` and measurement noise ``r_std``, or pole
        placement (``control.place`` on the dual system) at ``poles``.
    q_std : float
        Process-noise standard deviation per sample on every state [cm] (``dlqe``).
    r_std : float
        Measurement-noise standard deviation [cm] (``dlqe``).
    poles : sequence of 4 floats, optional
        Discrete-time observer poles (``place``); default ``exp(-Ts / 20 s)``
        spread over ``0.98 .. 0.95``.

    Notes
    -----
    An observer driven by the *actual* plant input checks that ``(u_p, y)``
    is consistent with the plant model.  An actuator attack passes through
    the real plant, so it keeps that consistency: for an exact linear model
    the innovation does not depend on the input at all.  What this residual
    sees of an attack is only model mismatch and the nonlinearity the
    attack drives the plant into.
    """


    #: the name tables and figures show
    display_name = "Luenberger"

    knows = ("nominal_model",)
    parameters = {
        "gain": Param("dlqe", "observer gain: stationary Kalman gain or pole placement", choices=("dlqe", "place")),
        "q_std": Param(0.01, "process-noise standard deviation per sample on every state (dlqe)",
                       unit="state units", low=0, low_open=True),
        "r_std": Param(0.1, "measurement-noise standard deviation (dlqe)", unit="output units", low=0,
                       low_open=True),
        "poles": Param(None, "discrete-time observer poles (place); default exp(-Ts / (20..35 s))",
                       type="numbers", nullable=True, low=-1, high=1, low_open=True, high_open=True),
    }

    def _reset(self, setup, rng):
        import control as ct

        if self.gain not in ("dlqe", "place"):
            raise ValueError(f"Luenberger.gain must be 'dlqe' or 'place' (got {self.gain!r})")
        sysd, s_eq, u_eq = setup.model.linearize(setup.x_design, Ts=setup.Ts)
        A, B, C = np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C)
        if self.gain == "dlqe":
            if not (self.q_std > 0 and self.r_std > 0):
                raise ValueError(f"Luenberger.q_std and r_std must be > 0 (got {self.q_std!r}, {self.r_std!r})")
            n, p = A.shape[0], C.shape[0]
            L = kalman_gain(A, np.eye(n), C, self.q_std ** 2 * np.eye(n), self.r_std ** 2 * np.eye(p))
        else:
            poles = self.poles
            n = A.shape[0]
            if poles is None:
                poles = np.exp(-setup.Ts / np.linspace(20.0, 35.0, n))
            poles = np.asarray(poles, float)
            if poles.shape != (n,) or np.any(np.abs(poles) >= 1):
                raise ValueError(f"Luenberger.poles must be {n} values inside the unit circle (got {self.poles!r})")
            L = np.asarray(ct.place(A.T, C.T, poles)).T
        self.A_, self.B_, self.C_, self.L_ = A, B, C, np.asarray(L)
        self.s_eq_, self.u_eq_ = s_eq, u_eq
        self.observer_poles_ = np.linalg.eigvals(A - self.L_ @ C)
        self.y_eq_ = setup.model.output(s_eq)
        self.n_residuals_ = C.shape[0]
        self.s_hat_ = None

    def _update(self, u_p, y):
        if self.s_hat_ is None:
            # start at the equilibrium of the first measurement, in deviation variables
            s0 = self.setup_.model.rest_state(y)
            self.s_hat_ = s0 - self.s_eq_
        innov = y - self.y_eq_ - self.s_hat_ @ self.C_.T
        self.s_hat_ = self.s_hat_ @ self.A_.T + (u_p - self.u_eq_) @ self.B_.T + innov @ self.L_.T
        return innov

    def _run(self, u_p, y):
        """A whole record through the compiled observer (``setup.backend == "compiled"``), else sample by sample.

        The observer as one linear system: input ``(u_p - u*, y - y*)``, output the innovation.
        """
        out = None
        if self.setup_.backend == "compiled":
            from rzda_compare.compiled.linear import lti_run

            if self.s_hat_ is None:
                self.s_hat_ = self.setup_.model.rest_state(y[:, 0]) - self.s_eq_
            A, B, C, L = self.A_, self.B_, self.C_, self.L_
            p, m = C.shape[0], B.shape[1]
            out = lti_run(A - L @ C, np.hstack([B, L]), -C, np.hstack([np.zeros((p, m)), np.eye(p)]), self.s_hat_,
                          [(u_p, self.u_eq_), (y, self.y_eq_)])
        if out is None:
            return super()._run(u_p, y)
        innov, self.s_hat_ = out
        return innov

    def describe(self):
        return {"observer_pole_max": float(np.max(np.abs(self.observer_poles_)))}
