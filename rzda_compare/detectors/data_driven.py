"""Data-driven baseline: the plant input predicted from the measured output by a regression learnt at commissioning.

References
----------
.. [1] J.C. Willems, P. Rapisarda, I. Markovsky, B.L.M. De Moor, "A note on
   persistency of excitation", Systems & Control Letters 54(4), 325-329,
   2005 (the windows of a trajectory, stacked in a Hankel matrix, span the
   system's behaviour).
.. [2] P. Van Overschee, B. De Moor, *Subspace Identification for Linear
   Systems: Theory - Implementation - Applications*, Kluwer, 1996
   (least squares on block-Hankel matrices of past data).
.. [3] V. Krishnan, F. Pasqualetti, "Data-driven attack detection for linear
   systems", arXiv:2003.07949, 2020 (attack detection from recorded
   attack-free data, with no model).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param, ParamError
from rzda_compare.detector import Detector

__all__ = ["DataDriven"]


class DataDriven(Detector):
    """Input residual ``u_p - u_hat``: the plant input minus a linear prediction learnt from commissioning data.

    The prediction is a regression on a Hankel window of the measured
    output (and, optionally, of past inputs)::

        u_hat[k] = c + sum_{l=0}^{L-1} H_l y[k-l] + sum_{l=1}^{q} G_l u_p[k-l]

    with ``L = lags`` and ``q = input_lags``; ``n_r = m``.  ``c``, ``H_l``
    and ``G_l`` are fitted by ridge-regularised least squares on the
    block-Hankel matrix of the attack-free commissioning record
    ``DetectorSetup.commissioning`` (Willems et al. 2005; Van Overschee &
    De Moor 1996), over the rows whose target time lies in ``fit_window``:
    by default the whole record.  No plant model, controller or reference
    is used, only recorded ``(u_p, y)``, as in data-driven attack detection
    (Krishnan & Pasqualetti 2020).  Until a run has ``L - 1`` (or ``q``)
    past samples, the missing ones are taken equal to its first sample (a
    loop at rest).

    Parameters
    ----------
    lags : int
        Output window ``L`` [samples]: ``y[k], ..., y[k-L+1]``.
    input_lags : int
        Past inputs ``q`` [samples]: ``u_p[k-1], ..., u_p[k-q]`` (default 0,
        the output only; see Notes).
    ridge : float
        Tikhonov weight, relative to the mean squared norm of the centred
        regressor columns (``0``: plain least squares).  The intercept is
        not penalised.
    fit_window : (float, float), optional
        Times ``[t0, t1)`` [s] of the commissioning record whose samples are
        fitted (their regressors may reach before ``t0``).

    Notes
    -----
    What is identifiable: in closed loop with a PI controller at a constant
    reference, ``u[k] = u_ff(r) + kp (r - y[k]) + ki Ts sum_{j<k} (r - y[j])``
    before any attack.  A window of ``L`` outputs captures the proportional
    term and the last ``L - 1`` samples of the integral; the older part is
    absorbed into ``c``, and its slow wander is this residual's floor
    without attack.  Under an actuator attack ``u_p = u_c + alpha`` the
    residual is ``alpha`` plus the controller's reaction older than the
    window.

    With ``input_lags >= 1`` (and ``lags >= 2``) the regression is exact for
    a PI: ``u[k] - u[k-1]`` depends only on ``y[k]``, ``y[k-1]`` and ``r``.
    But the residual is then the one-step prediction error, the attack's
    increment ``alpha[k] - alpha[k-1]``: a jump at the onset, then the
    attack's growth per sample (0.2 mV in the first seconds at the design
    point, where ``alpha`` itself is 30 mV).  Without attack it is round-off (or the
    ridge's bias), because a simulated actuator adds no noise of its own;
    that sensitivity would not survive actuator noise or quantisation on a
    real loop.  The default is therefore the output-only regression, whose
    floor (the integral's wander) is set by the measurement noise.

    The reference must be constant over the record and the runs (a
    reference change moves ``c`` and shows as an attack), the loop close
    to linear around its operating point, and the record free of
    saturation.
    """

    uses_design_point = False

    #: the name tables and figures show
    display_name = "data-driven"

    knows = ()
    needs_commissioning = True

    parameters = {
        "lags": Param(40, "output window of the regression", unit="samples", low=1),
        "input_lags": Param(0, "past plant inputs in the regression (0: the output only)", unit="samples", low=0),
        "ridge": Param(1e-6, "Tikhonov weight relative to the mean squared regressor norm", low=0),
        "fit_window": Param(None, "times [t0, t1) of the commissioning record that are fitted (default all)",
                            unit="s", type="numbers", nullable=True, length=2, low=0),
    }

    @classmethod
    def _check_params(cls, values, path):
        w = values.get("fit_window")
        if w is not None and not w[0] < w[1]:
            raise ParamError(f"{path}.fit_window", f"must satisfy t0 < t1 (got {list(w)})")

    def _reset(self, setup, rng):
        name = type(self).__name__
        self._validated_lags()
        L, q = int(self.lags), int(self.input_lags)
        rec = setup.commissioning
        t, u, y = rec["t"], rec["u_p"], rec["y"]
        N, m, p = t.size, setup.n_u, setup.n_y
        H = max(L - 1, q)  # past samples a row needs
        n_par = p * L + m * q + 1
        rows = np.arange(H, N)
        if self.fit_window is not None:
            t0, t1 = (float(v) for v in self.fit_window)
            rows = rows[(t[rows] >= t0 - 1e-9) & (t[rows] < t1 - 1e-9)]
        if rows.size < n_par:
            raise ValueError(f"{name}: the commissioning record gives {rows.size} regression rows (N = {N} samples, "
                             f"lags = {L}, input_lags = {q}, fit_window = {self.fit_window}); the fit has {n_par} "
                             "unknowns and needs at least as many rows: record longer or use fewer lags")
        X = self._regressors(u[None], y[None], H)[0][rows - H]
        U = u[rows]
        mx, mu = X.mean(axis=0), U.mean(axis=0)
        Xc, Uc = X - mx, U - mu
        lam = float(self.ridge) * float(np.sum(Xc ** 2)) / Xc.shape[1]
        if lam > 0:
            A = np.vstack([Xc, np.sqrt(lam) * np.eye(Xc.shape[1])])
            b = np.vstack([Uc, np.zeros((Xc.shape[1], m))])
        else:
            A, b = Xc, Uc
        theta = np.linalg.lstsq(A, b, rcond=None)[0]  # (p L + m q, m)
        self.coef_y_ = theta[:p * L].reshape(L, p, m)  # [l, j, i]: weight of y_j[k-l] in u_i
        self.coef_u_ = theta[p * L:].reshape(q, m, m)  # [l, j, i]: weight of u_j[k-1-l] in u_i
        self.intercept_ = mu - mx @ theta
        self.fit_residual_rms_ = np.sqrt(np.mean((Uc - Xc @ theta) ** 2, axis=0))
        self.n_history_ = H
        self.y_hist_ = None  # (B, H, p) and (B, H, m): the last H samples, built at the first sample
        self.u_hist_ = None

    def _validated_lags(self):
        name = type(self).__name__
        for k, low in (("lags", 1), ("input_lags", 0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{name}.{k} must be an integer >= {low} (got {v!r})")
        if not (np.isfinite(self.ridge) and self.ridge >= 0):
            raise ValueError(f"{name}.ridge must be >= 0 (got {self.ridge!r})")

    def _regressors(self, u, y, H):
        """Rows ``[y[k], ..., y[k-L+1], u[k-1], ..., u[k-q]]`` for ``k = H .. N-1`` of ``(B, N, .)`` arrays."""
        L, q = int(self.lags), int(self.input_lags)
        N = y.shape[1]
        cols = [y[:, H - l:N - l] for l in range(L)] + [u[:, H - l:N - l] for l in range(1, q + 1)]
        return np.concatenate(cols, axis=2)

    def _run(self, u_p, y):
        H = self.n_history_
        if self.y_hist_ is None:
            self.y_hist_ = np.repeat(y[:, :1], H, axis=1)
            self.u_hist_ = np.repeat(u_p[:, :1], H, axis=1)
        ys = np.concatenate([self.y_hist_, y], axis=1)
        us = np.concatenate([self.u_hist_, u_p], axis=1)
        m, p = u_p.shape[2], y.shape[2]
        pred = np.broadcast_to(self.intercept_, u_p.shape).copy()
        for i in range(m):
            for j in range(p):
                pred[:, :, i] += self._fir(ys[:, :, j], self.coef_y_[:, j, i], H)
            for j in range(m):
                if self.coef_u_.shape[0]:
                    pred[:, :, i] += self._fir(us[:, :, j], np.concatenate([[0.0], self.coef_u_[:, j, i]]), H)
        self.y_hist_ = ys[:, ys.shape[1] - H:]
        self.u_hist_ = us[:, us.shape[1] - H:]
        return u_p - pred

    def _fir(self, x, b, H):
        """``sum_l b[l] x[k - l]`` for the samples after the ``H`` of history, added from ``l = len(b) - 1`` down
        to 0: the same numbers on both back ends (compiled, or numpy's product of a sliding window view, which is
        not handed to BLAS; ``scipy.signal.lfilter`` is, through ``np.convolve``, whose rounding then depends on
        the machine)."""
        from rzda_compare.compiled.linear import window_products

        return window_products(x, b[::-1], self.setup_.backend)[:, H - b.size + 1:]

    def _update(self, u_p, y):
        return self._run(u_p[:, None], y[:, None])[:, 0]

    def describe(self):
        return {"fit_residual_rms": float(np.max(self.fit_residual_rms_))}
