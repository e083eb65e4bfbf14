"""Unscented Kalman filter innovation residual on the nominal nonlinear model (a baseline).

References
----------
.. [1] E.A. Wan, R. van der Merwe, "The unscented Kalman filter for
   nonlinear estimation", IEEE AS-SPCC 2000 (scaled sigma points).
.. [2] R. Labbe, filterpy, ``filterpy.kalman.UnscentedKalmanFilter``.
"""

from __future__ import annotations

import numpy as np

from rzda_compare.attacks import rk4_autonomous
from rzda_compare.base import Param
from rzda_compare.compiled import model_flow
from rzda_compare.detector import Detector

__all__ = ["UKF"]


class UKF(Detector):
    """Innovation of an unscented Kalman filter of the nominal plant, with ``u_p`` as known input.

    State: the nominal plant's (four-tank: ``(z1, z2, x1, x2)``); process
    model: the nominal plant integrated over one sample with RK4 and ``u_p``
    held; measurement ``h(x)``.
    Sigma points and weights are filterpy's ``MerweScaledSigmaPoints``.
    At each sample the filter is updated with ``y[k]`` (the innovation
    ``y[k] - y_hat[k|k-1]`` is the residual) and then predicts ``k+1``
    with ``u_p[k]``.  The first sample initialises the state at rest at
    ``y[0]`` (``Plant.rest_state``; residual 0).

    Parameters
    ----------
    normalize : bool
        Return the innovation whitened by its covariance, ``chol(S)^-1 nu``
        (dimensionless), instead of ``nu`` [cm].
    q_std : float
        Process-noise standard deviation per sample on every state [cm].
    r_std : float
        Assumed measurement-noise standard deviation [cm].
    p0_std : float
        Initial state standard deviation [cm].
    alpha, beta, kappa : float
        Merwe scaled sigma-point parameters.
    backend : {"batched", "filterpy"}
        ``"filterpy"`` runs one ``filterpy.kalman.UnscentedKalmanFilter``
        per run (about 1 ms per sample and run on this machine);
        ``"batched"`` runs the same equations vectorised over the batch.
        The two agree to round-off (tested).

    Notes
    -----
    Like any filter driven by the actual plant input, the innovation checks
    consistency of ``(u_p, y)`` with the model; an actuator attack does
    not break it.  The UKF also estimates the upper-tank states, so it
    follows the attack's zero-dynamics drift instead of flagging it.
    """

    uses_design_point = False

    #: the name tables and figures show
    display_name = "UKF"

    knows = ("nominal_model",)
    parameters = {
        "normalize": Param(True, "whiten the innovation by its covariance (dimensionless residual)"),
        "q_std": Param(0.01, "process-noise standard deviation per sample on every state", unit="state units",
                       low=0, low_open=True),
        "r_std": Param(0.1, "assumed measurement-noise standard deviation", unit="output units", low=0,
                       low_open=True),
        "p0_std": Param(1.0, "initial state standard deviation", unit="state units", low=0, low_open=True),
        "alpha": Param(0.1, "Merwe sigma-point spread", low=0, low_open=True),
        "beta": Param(2.0, "Merwe prior-distribution parameter (2: Gaussian)"),
        "kappa": Param(0.0, "Merwe secondary scaling"),
        "backend": Param("batched", "vectorised over runs, or one filterpy UnscentedKalmanFilter per run",
                         choices=("batched", "filterpy")),
    }

    def _reset(self, setup, rng):
        from filterpy.kalman import MerweScaledSigmaPoints

        if self.backend not in ("batched", "filterpy"):
            raise ValueError(f"UKF.backend must be 'batched' or 'filterpy' (got {self.backend!r})")
        for name in ("q_std", "r_std", "p0_std", "alpha"):
            if not getattr(self, name) > 0:
                raise ValueError(f"UKF.{name} must be > 0 (got {getattr(self, name)!r})")
        n, p = setup.model.n_states, setup.n_y
        self.points_ = MerweScaledSigmaPoints(n, alpha=self.alpha, beta=self.beta, kappa=self.kappa)
        self.Q_ = self.q_std ** 2 * np.eye(n)
        self.R_ = self.r_std ** 2 * np.eye(p)
        self.n_residuals_ = p
        self.x_ = None
        self.filters_ = None
        self._flows = {}  # the model's compiled step, built at its first use

    # --- the process model --------------------------------------------------
    def _fx(self, s, u):
        m, st = self.setup_.model, self.setup_
        if self.backend == "batched" and "flow" not in self._flows:
            self._flows["flow"] = model_flow(st)
        flow = self._flows.get("flow") if self.backend == "batched" else None
        if flow is not None:
            shape = s.shape
            u = np.broadcast_to(u, shape[:-1] + (m.n_inputs,))
            return flow.step(s.reshape(-1, shape[-1]), u.reshape(-1, m.n_inputs), st.Ts / st.n_sub,
                             st.n_sub).reshape(shape)
        return rk4_autonomous(lambda v: m.rhs(v, u), s, st.Ts / st.n_sub, st.n_sub)

    def _run(self, u_p, y):
        """A whole record: compiled (one kernel for every run and sample) unless ``backend="filterpy"`` or the
        setup's back end is numpy; the same equations as :meth:`_update`."""
        st = self.setup_
        kern = None
        own = all(getattr(type(self), name) is getattr(UKF, name) for name in
                  ("_update", "_fx", "_init_state", "_sigma_points", "_whiten"))  # a subclass's changes are kept
        if own and self.backend == "batched" and st.backend == "compiled" and st.n_y == st.model.n_outputs:
            from rzda_compare.detectors.ukf_kernel import ukf_kernel

            kern = ukf_kernel(st.model)
        if kern is None:
            return super()._run(u_p, y)
        B, n = u_p.shape[0], st.model.n_states
        started = np.zeros(B, dtype=bool) if self.x_ is None else np.ones(B, dtype=bool)
        if self.x_ is None:
            self.x_ = np.ascontiguousarray(self._init_state(y[:, 0]), dtype=float)
            self.P_ = np.tile(self.p0_std ** 2 * np.eye(n), (B, 1, 1))
            self.sigmas_f_ = np.zeros((B, 2 * n + 1, n))
        x, P, sf = (np.ascontiguousarray(a, dtype=float) for a in (self.x_, self.P_, self.sigmas_f_))
        pts = self.points_
        res = kern.run(x, P, sf, started, u_p, y, pts.Wm, pts.Wc, self.Q_, self.R_,
                       self.alpha ** 2 * (n + self.kappa), self.normalize, st.Ts / st.n_sub, st.n_sub)
        self.x_, self.P_, self.sigmas_f_ = x, P, sf
        return res

    def _init_state(self, y):
        return self.setup_.model.rest_state(y)

    def _update(self, u_p, y):
        if self.backend == "filterpy":
            return self._update_filterpy(u_p, y)
        B = y.shape[0]
        Wm, Wc = self.points_.Wm, self.points_.Wc
        if self.x_ is None:
            self.x_ = self._init_state(y)
            n = self.x_.shape[1]
            self.P_ = np.tile(self.p0_std ** 2 * np.eye(n), (B, 1, 1))
            nu_out = np.zeros((B, self.n_residuals_))
        else:
            sf = self.sigmas_f_                               # (B, 2n+1, n)
            sh = self.setup_.model.output(sf)                 # h(x)
            zp = np.einsum("j,bjk->bk", Wm, sh)
            dz = sh - zp[:, None, :]
            S = np.einsum("j,bjk,bjl->bkl", Wc, dz, dz) + self.R_
            dx = sf - self.x_[:, None, :]
            Pxz = np.einsum("j,bjk,bjl->bkl", Wc, dx, dz)
            K = np.linalg.solve(S, np.swapaxes(Pxz, 1, 2)).swapaxes(1, 2)  # Pxz S^-1
            nu = y - zp
            self.x_ = self.x_ + np.einsum("bkl,bl->bk", K, nu)
            self.P_ = self.P_ - K @ S @ np.swapaxes(K, 1, 2)
            nu_out = self._whiten(nu, S) if self.normalize else nu
        # predict k+1 with u_p[k]; like filterpy, redraw the sigma points from the prior
        sf = self._fx(self._sigma_points(self.x_, self.P_), u_p[:, None, :])
        self.x_ = np.einsum("j,bjk->bk", Wm, sf)
        d = sf - self.x_[:, None, :]
        self.P_ = np.einsum("j,bjk,bjl->bkl", Wc, d, d) + self.Q_
        self.sigmas_f_ = self._sigma_points(self.x_, self.P_)
        return nu_out

    def _sigma_points(self, x, P):
        """Merwe scaled sigma points ``(B, 2n+1, n)``, ordered as filterpy's."""
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        L = np.linalg.cholesky(self.alpha ** 2 * (x.shape[1] + self.kappa) * P)  # columns of L = rows of filterpy's U
        Lt = np.swapaxes(L, 1, 2)
        return np.concatenate([x[:, None, :], x[:, None, :] + Lt, x[:, None, :] - Lt], axis=1)

    @staticmethod
    def _whiten(nu, S):
        Ls = np.linalg.cholesky(S)
        return np.linalg.solve(Ls, nu[..., None])[..., 0]

    def _update_filterpy(self, u_p, y):
        from filterpy.kalman import UnscentedKalmanFilter

        B = y.shape[0]
        out = np.zeros((B, self.n_residuals_))
        if self.filters_ is None:
            x0 = self._init_state(y)
            self.filters_ = []
            for b in range(B):
                n = x0.shape[1]
                f = UnscentedKalmanFilter(n, self.n_residuals_, self.setup_.Ts, hx=self.setup_.model.output,
                                          fx=self._fx_one, points=self.points_)
                f.x = x0[b].copy()
                f.P = self.p0_std ** 2 * np.eye(n)
                f.Q = self.Q_.copy()
                f.R = self.R_.copy()
                self.filters_.append(f)
        else:
            for b, f in enumerate(self.filters_):
                f.update(y[b])
                out[b] = self._whiten(f.y, f.S) if self.normalize else f.y
        for b, f in enumerate(self.filters_):
            f.predict(u=u_p[b])
        return out

    def _fx_one(self, s, dt, u):
        return self._fx(s, u)
