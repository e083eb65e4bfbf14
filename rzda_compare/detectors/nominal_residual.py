"""The paper's detector: the nominal model closed with the same PI, driven by the measured output.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section III, eqs. (mnonlinear),
   (mcontnon), (resnon).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.attacks import rk4_autonomous
from rzda_compare.base import Param
from rzda_compare.compiled import model_flow
from rzda_compare.control import PIController, loop_rest_state, loop_step
from rzda_compare.detector import Detector

__all__ = ["NominalResidual"]


class NominalResidual(Detector):
    """Nominal-model input residual ``r = u_p - u_mc`` (paper eq. resnon).

    A copy of the nominal plant ``(z_mp, x_mp)`` is closed with the loop's PI
    controller, whose reference is the measured plant output ``y``:
    ``u_mc = u_ff(y) + kp (y - x_mp) + ki s_mc``, ``s_mc' = y - x_mp``.  The
    model is integrated between samples with RK4 and ``u_mc`` held.

    The model starts at rest at the first measurement, in the state
    ``Plant.rest_state(y_0)`` (for the four-tank: ``x_mp = y_0`` and the
    upper tanks at the levels that hold it, or the nearest consistent state
    when a noisy ``y_0`` would need a negative pump voltage), ``s_mc = 0``.
    Nothing else about the run is used.  It publishes ``u_mc`` and the
    model's output ``y_model`` (:meth:`recorded`).

    Parameters
    ----------
    saturate : bool
        Apply the model's input saturation to ``u_mc`` and to the model's
        input (default True).  ``False`` runs the nominal model without any
        input limit.

    Notes
    -----
    Under model mismatch the residual does not go to zero without attack
    (the paper's Theorem 1 claims it does): the plant's integrator settles
    where the true plant needs, the model's where the nominal one needs, so
    ``r`` settles at ``u*_true(y) - u*_nominal(y)``, volts at the paper's
    parameters.  Alarms therefore look at the residual's change from a
    commissioning baseline (see :mod:`rzda_compare.metrics`).
    """

    uses_design_point = False

    #: the name tables and figures show
    display_name = "nominal residual"

    parameters = {"saturate": Param(True, "apply the model's input saturation to u_mc and to the model's input")}
    #: what the nominal loop's controller is referenced to: the measured output (the paper's), or the known
    #: reference signal (:class:`~rzda_compare.detectors.nominal_reference.NominalReferenceLoop`, an oracle)
    _drive = "output"

    def _reset(self, setup, rng):
        self.reference_ = setup.reference
        B = setup.n_runs
        self.model_ = setup.model
        self.controller_ = setup.controller
        self.state_ = None  # (B, n) the model's state; built at the first sample
        # a PI runs as its integrators (the paper's loop); any other controller through its step(), started at
        # rest at the first measured output
        self._pi = isinstance(setup.controller, PIController)
        self.s_ = np.zeros((B, setup.n_u)) if self._pi else None
        self.u_mc_ = np.zeros((B, setup.n_u))
        self.y_model_ = np.full((B, setup.n_y), np.nan)
        self._h = setup.Ts / setup.n_sub
        self._f = setup.model.rhs if self.saturate else setup.model.dynamics
        self._flow = model_flow(setup, saturate=self.saturate)
        self._kern = {}  # the compiled loop, looked up at the first sample (_kernel)

    def _update(self, u_p, y):
        kern = self._kernel()
        if kern is not None:  # one sample of the compiled loop: the same bytes as below (the tests compare them)
            return self._run_kernel(kern, u_p[:, None], y[:, None])[:, 0]
        m = self.model_
        if self.state_ is None:
            self.state_ = m.rest_state(y)
        x_mp = m.output(self.state_)
        self.y_model_ = x_mp.copy()  # the model's output, published through recorded()
        ref = y
        if self._drive == "reference":  # the known reference at this sample, one row per run
            t = (self.n_samples_) * self.setup_.Ts
            ref = np.broadcast_to(np.asarray(self.reference_(np.array([t])), float)[0], y.shape)
        if self.s_ is None:
            self.s_ = loop_rest_state(self.controller_, m, y, self.setup_.Ts)
        u_mc, s_next = loop_step(self.controller_, self.s_, ref, x_mp, self.setup_.Ts)
        if self.saturate:
            u_mc = m.saturate(u_mc)
        self.u_mc_ = u_mc
        r = u_p - u_mc
        # advance the model over one sample with u_mc held
        self.s_ = s_next
        if self._flow is not None:
            self.state_ = self._flow.step(self.state_, u_mc, self._h, self.setup_.n_sub)
            return r
        f = self._f
        self.state_ = rk4_autonomous(lambda s: f(s, u_mc), self.state_, self._h, self.setup_.n_sub)
        return r

    def _kernel(self):
        """The compiled loop when the setup's back end is compiled and this loop has one (a controller with a law
        kernel, as many outputs measured as the model has, this class's own update), else ``None``; looked up once
        per reset."""
        if "kernel" in self._kern:
            return self._kern["kernel"]
        st = self.setup_
        kern = None
        if st.backend == "compiled" and st.n_y == st.model.n_outputs and type(self)._update is NominalResidual._update \
                and st.controller.law_kernel(st.Ts) is not None and (self._drive == "output" or
                                                                      self.reference_ is not None):
            from rzda_compare.compiled import build_kernel
            from rzda_compare.detectors.nominal_residual_kernel import NominalLoopKernel

            kern = build_kernel(lambda: NominalLoopKernel(st.model, st.controller, self.saturate, Ts=st.Ts),
                                f"NominalResidual on {st.model.name}")
        self._kern["kernel"] = kern
        return kern

    def _run(self, u_p, y):
        """A whole record in one compiled kernel when the setup's back end is compiled (else sample by sample)."""
        kern = self._kernel()
        if kern is None:
            return super()._run(u_p, y)
        return self._run_kernel(kern, u_p, y)

    def _run_published(self, u_p, y):
        """The compiled loop over a whole record with ``u_mc`` and ``y_model`` of every sample (what
        :meth:`recorded` publishes after each :meth:`update`): the same kernel as one sample at a time, so the
        same bytes; ``None`` without the compiled loop."""
        kern = self._kernel()
        if kern is None or type(self).recorded is not NominalResidual.recorded:  # a subclass publishing its own
            return None
        self._check_reset("run")
        k0 = self.n_samples_
        res = self._run_kernel(kern, np.asarray(u_p, float), np.asarray(y, float), record=True)
        self.n_samples_ = k0 + u_p.shape[1]
        u_mc, y_model = self.u_mc_, self.y_model_
        self.u_mc_, self.y_model_ = u_mc[:, -1].copy(), y_model[:, -1].copy()  # as after the last update
        return res, {"u_mc": u_mc, "y_model": y_model}

    def _run_kernel(self, kern, u_p, y, record=False):
        st = self.setup_
        if self.state_ is None:
            self.state_ = np.ascontiguousarray(self.model_.rest_state(y[:, 0]), dtype=float)
        if self.s_ is None:  # not a PI: the law's state at rest at the first measured output (as _update)
            self.s_ = loop_rest_state(self.controller_, self.model_, y[:, 0], st.Ts)
        X = np.ascontiguousarray(self.state_, dtype=float)
        C = np.ascontiguousarray(self.s_, dtype=float)
        ref = y
        if self._drive == "reference":  # the known reference at these samples (elementwise in t, as _update reads it)
            t = (self.n_samples_ + np.arange(y.shape[1])) * st.Ts
            ref = np.ascontiguousarray(np.broadcast_to(np.asarray(self.reference_(t), float), y.shape[1:])[None])
        res, self.u_mc_, self.y_model_ = kern.run(X, C, u_p, ref, st.Ts, self._h, st.n_sub, record=record)
        self.state_, self.s_ = X, C
        return res

    def recorded(self):
        """The nominal loop's controller output ``u_mc`` and the model's output ``y_model``."""
        return {"u_mc": self.u_mc_, "y_model": self.y_model_}
