"""The paper's input residual with an estimated unknown input: input changes that a disturbance of the
measured dynamics explains are not counted.

The paper's detector compares the plant input with the input of the nominal model closed with the same
controller.  Any legitimate change the model does not contain (an unmeasured inflow, a feed
disturbance, pump wear, model mismatch) makes the plant need another steady input, and the residual
moves for good.  A disturbance observer (Johnson 1971; Chen et al. 2016) estimates such a change as an
unknown input ``d`` acting on the measured part of the dynamics: the nominal model, driven by the
measured ``u_p``, is augmented with ``d`` (a random walk) and corrected by a constant-gain Kalman filter
on ``y``.  The nominal loop of the paper then runs on the model with the estimate ``d_hat`` added, so
at a steady state it needs the input the plant is given, and the residual settles back to zero after
every constant change.

The robust ZDA is not a steady state: it drives the unstable zero dynamics with an input that leaves
``y`` unchanged.  Driven by that same input, the filter's model stays consistent with ``y`` (on an exact
model ``d_hat`` stays zero), so the input residual is the paper's and sees the attack's growing input.

``d`` enters along the output directions of the normal form, ``E = d x / d y`` at fixed zero coordinates
(from :meth:`~rzda_compare.normal_form.NormalForm.state`, at the design point): it changes ``dy/dt`` and
leaves the zero dynamics' equations alone.  Its input-to-output zeros are then the plant's internal
dynamics at fixed output, which must be stable for the filter to exist (they are on the shipped plants);
otherwise :meth:`reset` says so.

References
----------
.. [1] C.D. Johnson, "Accommodation of external disturbances in linear regulator and servomechanism
   problems", IEEE TAC 16(6), 1971 (the disturbance estimated as an augmented state).
.. [2] W.-H. Chen, J. Yang, L. Guo, S. Li, "Disturbance-observer-based control and related methods: an
   overview", IEEE Trans. Industrial Electronics 63(2), 2016.
.. [3] Behnia et al., arXiv 2506.03298 (2025), Section III (the nominal loop and its input residual).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from rzda_compare.attacks import rk4_autonomous
from rzda_compare.base import Param
from rzda_compare.control import kalman_gain, loop_step
from rzda_compare.detector import Detector

__all__ = ["DisturbanceObserver"]


class DisturbanceObserver(Detector):
    """Input residual ``u_p - u_mc`` of the nominal loop run on the model plus an estimated unknown input.

    Two copies of the nominal model, started at rest at the first measurement (``d_hat`` where that rest
    state is at rest under the first ``u_p``, the loop's integrator where its first input is that ``u_p``):

    * the **filter** ``(s_hat, d_hat)``: ``s' = f(s) + g(s) u_p + E d``, ``d' = 0``, integrated with RK4
      between samples and corrected at each sample by ``L (y - h(s_hat))``, ``L = P C' (C P C' + R)^-1`` the
      stationary Kalman filter's gain (from ``control.dlqe``, whose gain is the predictor's, ``A L``) of the
      augmented model linearised at the design point, with process noise
      ``q_std`` per sample on every state, ``d_std`` on ``d`` and measurement noise ``r_std``;
    * the **loop**: the paper's nominal model closed with the loop's controller referenced to ``y``
      (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`), with ``E d_hat`` added to its
      dynamics.

    Knows the controller and the nominal model (the paper's detector's information set).

    Parameters
    ----------
    q_std : float
        Process-noise standard deviation per sample on every state (gain design; state units).
    d_std : float
        Random-walk standard deviation per sample of the unknown input (gain design; output units/s): how
        fast an estimated disturbance may move.  Larger follows legitimate changes faster and explains away
        more of a slow attack.
    r_std : float
        Assumed measurement-noise standard deviation of every output (gain design; output units).
    saturate : bool
        Apply the model's input saturation to ``u_mc`` and to the models' inputs.
    """


    #: the name tables and figures show
    display_name = "disturbance observer"

    knows = ("controller", "nominal_model")

    parameters = {
        "q_std": Param(0.01, "process-noise standard deviation per sample on every state (gain design)",
                       unit="state units", low=0, low_open=True),
        "d_std": Param(0.001, "random-walk standard deviation per sample of the unknown input (gain design)",
                       unit="output units/s", low=0, low_open=True),
        "r_std": Param(0.1, "assumed noise standard deviation of every output (gain design)", unit="output units",
                       low=0, low_open=True),
        "saturate": Param(True, "apply the model's input saturation to u_mc and to the models' inputs"),
    }

    def _reset(self, setup, rng):
        import control as ct

        model = setup.model
        y_star = np.asarray(setup.x_design, float)
        self.E_ = self.disturbance_directions(model, y_star)  # (n, p)
        sys, _, _ = model.linearize(y_star)
        A, C = np.asarray(sys.A), np.asarray(sys.C)
        n, p = A.shape[0], C.shape[0]
        Aa = np.zeros((n + p, n + p))
        Aa[:n, :n], Aa[:n, n:] = A, self.E_
        Ad = expm(Aa * setup.Ts)
        Ca = np.hstack([C, np.zeros((p, p))])
        Q = np.diag([self.q_std ** 2] * n + [self.d_std ** 2] * p)
        try:
            L = kalman_gain(Ad, np.eye(n + p), Ca, Q, self.r_std ** 2 * np.eye(p))
        except (ValueError, np.linalg.LinAlgError, ct.ControlArgument) as exc:
            raise ValueError(f"DisturbanceObserver: no stationary Kalman gain for {model.name} augmented with an "
                             f"unknown input on its outputs at {y_star.tolist()} (its internal dynamics at fixed "
                             f"output must be stable): {exc}") from None
        # dlqe gives the predictor's gain A P C' (C P C' + R)^-1; the correction at the sample takes P C' (...)^-1
        self.L_ = np.linalg.solve(Ad, np.asarray(L))
        self.observer_poles_ = np.linalg.eigvals(Ad - Ad @ self.L_ @ Ca)
        B = setup.n_runs
        self.s_hat_ = self.state_ = None  # the filter's and the loop's states, set at the first sample
        self.d_hat_ = np.zeros((B, p))
        self.c_ = np.zeros((B, setup.controller.n_state))
        self.u_mc_ = np.zeros((B, setup.n_u))
        self._h = setup.Ts / setup.n_sub
        self._f = model.rhs if self.saturate else model.dynamics

    @staticmethod
    def disturbance_directions(model, y_star, eps=1e-6):
        """``E = d x / d y`` at fixed zero coordinates, at the steady state of ``y_star``: ``(n, p)`` (central
        differences of the normal form's :meth:`~rzda_compare.normal_form.NormalForm.state`)."""
        nf = model.normal_form()
        y_star = np.asarray(y_star, float)
        z = nf.z_star(y_star)
        cols = []
        for j in range(y_star.size):
            dy = np.zeros_like(y_star)
            dy[j] = eps * max(1.0, abs(y_star[j]))
            cols.append((nf.state(z, y_star + dy) - nf.state(z, y_star - dy)) / (2 * dy[j]))
        return np.stack(cols, axis=-1)

    def _update(self, u_p, y):
        m, st = self.model_, self.setup_
        if self.s_hat_ is None:
            self._start(u_p, y)
        n = self.s_hat_.shape[-1]
        # the filter: correct on y, then advance with the measured input and the estimate held
        innov = y - m.output(self.s_hat_)
        corr = innov @ self.L_.T
        s = m.project(self.s_hat_ + corr[:, :n])
        self.d_hat_ = self.d_hat_ + corr[:, n:]
        push = self.d_hat_ @ self.E_.T
        f = self._f
        self.s_hat_ = rk4_autonomous(lambda x: f(x, u_p) + push, s, self._h, st.n_sub, m.project)
        # the loop: the paper's nominal loop on the model plus the estimated unknown input
        x_mp = m.output(self.state_)
        u_mc, c_next = loop_step(self.controller_, self.c_, y, x_mp, st.Ts)
        if self.saturate:
            u_mc = m.saturate(u_mc)
        self.u_mc_ = u_mc
        self.c_ = c_next
        self.state_ = rk4_autonomous(lambda x: f(x, u_mc) + push, self.state_, self._h, st.n_sub, m.project)
        return u_p - u_mc

    def _run(self, u_p, y):
        """A whole record in one compiled kernel when the setup's back end is compiled and the loop's controller
        ships its law's kernel (else sample by sample, :meth:`_update`)."""
        st = self.setup_
        kern = None
        if st.backend == "compiled" and st.n_y == st.model.n_outputs and \
                type(self)._update is DisturbanceObserver._update and st.controller.law_kernel(st.Ts) is not None:
            from rzda_compare.compiled import build_kernel
            from rzda_compare.detectors.disturbance_observer_kernel import ObserverKernel

            kern = build_kernel(lambda: ObserverKernel(st.model, st.controller, self.saturate, Ts=st.Ts),
                                f"DisturbanceObserver on {st.model.name}")
        if kern is None:
            return super()._run(u_p, y)
        if self.s_hat_ is None:
            self._start(u_p[:, 0], y[:, 0])
        arrays = [np.array(a, dtype=float) for a in (self.s_hat_, self.d_hat_, self.state_, self.c_)]
        res, self.u_mc_ = kern.run(*arrays, u_p, y, self.L_, self.E_, st.Ts, self._h, st.n_sub)
        self.s_hat_, self.d_hat_, self.state_, self.c_ = arrays
        return res

    def _start(self, u_p, y):
        """Both models at rest at the first measurement; the unknown input that makes the first ``u_p`` hold the
        rest state (least squares on ``E``); the loop's integrator where its first input is that ``u_p``.

        Started from ``d_hat = 0`` instead, the loop would have to travel from the nominal model's steady input
        to the plant's (volts under mismatch) while the estimate converges, and it saturates on the way.
        """
        m, ctrl = self.model_, self.controller_
        self.s_hat_ = m.rest_state(y)
        self.state_ = self.s_hat_.copy()
        drift = self._f(self.s_hat_, u_p)  # (B, n): what keeps the rest state from being at rest under u_p
        self.d_hat_ = -np.linalg.lstsq(self.E_, drift.T, rcond=None)[0].T
        self.c_ = np.asarray(ctrl.state_for_output(u_p, y, y, self.setup_.Ts), float)

    @property
    def model_(self):
        return self.setup_.model

    @property
    def controller_(self):
        return self.setup_.controller

    def recorded(self):
        """The loop's controller output ``u_mc`` and the estimated unknown input ``d_hat``."""
        return {"u_mc": self.u_mc_, "d_hat": self.d_hat_}

    def describe(self):
        return {"observer_pole_max": float(np.max(np.abs(self.observer_poles_)))}
