"""An output-residual observer that also measures unmeasured states (a structural defence).

A zero-dynamics attack is stealthy because the zero dynamics are invisible
in the measured output.  Measuring some of the states that carry them
(the upper tanks of the four-tank, ``cA`` of the van de Vusse reactor)
makes them observable from the measurements, and an observer's output
residual then sees the attack.  This detector asks the engine for those
extra measurements (each with its own sensor noise).

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "Revealing
   stealthy attacks in control systems", Allerton 2012 (adding sensors
   and modifying the system's structure to reveal zero-dynamics attacks).
.. [2] F. Pasqualetti, F. Dörfler, F. Bullo, "Attack detection and
   identification in cyber-physical systems", IEEE TAC 58(11), 2013
   (undetectable attacks and zero dynamics of the measured system).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.attacks import rk4_autonomous
from rzda_compare.base import Param
from rzda_compare.compiled import model_flow
from rzda_compare.control import kalman_gain, loop_rest_state, loop_step
from rzda_compare.detector import Detector, Information

__all__ = ["AugmentedObserver"]


class AugmentedObserver(Detector):
    """Output residual of the nominal plant on ``y`` and extra measured signals.

    Measurements ``m``: the plant outputs ``y`` and the named signals in
    ``measure`` (the plant's :meth:`~rzda_compare.plant.Plant.signals`, e.g.
    ``h3``, ``h4`` [cm] on the four-tank, or a state such as ``cA``
    [mol/L]), each measured with Gaussian noise of standard deviation
    ``noise_std`` (drawn by the engine from its own seeded stream).  The
    residual is ``m[k] - h_m(s_hat[k])`` on every measured channel
    (``p + len(measure)`` channels, in their units).  What drives the
    nominal model ``s_hat`` is the choice that matters:

    * ``drive = "loop"`` (default): the nominal model closed with the loop's
      controller whose reference is the measured output, as in the paper's
      detector (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`);
      the model's upper states settle where the nominal plant holds ``y``, so
      a zero-dynamics drift of the measured states shows as a growing residual.
    * ``drive = "u_p"``: a constant-gain observer driven by the measured plant
      input, corrected by ``L (m - h_m(s_hat))`` with the stationary Kalman
      filter gain (``P C' (C P C' + R)^-1``, from ``control.dlqe``) of the model linearised at the design point with
      the augmented measurement map.  It checks that ``(u_p, m)`` is
      consistent with the model; an actuator attack passes through the real
      plant and stays consistent, so it sees the attack only through model
      mismatch, however many states it measures.
    * ``drive = "command"``: the same corrected observer driven by the
      controller's command reconstructed from ``y`` (the loop's controller
      law run on ``r_hat - y``, ``r_hat`` the mean measured output of the
      commissioning record, its integrator set so that the first command
      equals the first ``u_p``).  An actuator attack is then an unknown input
      the model does not receive, and its effect on the measured states shows
      in the residual (Teixeira et al.'s revealing construction for a defender
      without the reference); a legitimate change of the reference looks to
      it like an attack.

    Parameters
    ----------
    measure : list of str
        Signals measured besides ``y`` (default the four-tank's upper levels).
    noise_std : float
        Standard deviation of the extra sensors' noise (their unit).
    drive : {"loop", "u_p", "command"}
    q_std : float
        Process-noise standard deviation per sample on every state (``u_p`` gain design).
    r_std : float
        Assumed noise standard deviation of every measured channel (``u_p`` gain design).
    saturate : bool
        ``loop``: apply the model's input saturation to the nominal loop's input.
    """

    #: the name tables and figures show
    display_name = "augmented observer"

    parameters = {
        "measure": Param(None, "signals measured besides y, by the plant's signal names (unset: every signal that "
                         "is not an output; four-tank h3, h4, van de Vusse cA)", type="strings", nullable=True),
        "noise_std": Param(0.1, "noise standard deviation of the extra sensors", unit="signal units", low=0),
        "drive": Param("loop", "what drives the nominal model: its own loop closed with the controller on y, or the "
                       "measured plant input (u_p) or the controller's command reconstructed from y around the "
                       "commissioning set-point (command), both with a Kalman correction",
                       choices=("loop", "u_p", "command")),
        "q_std": Param(0.01, "u_p, command: process-noise standard deviation per sample on every state (gain design)",
                       unit="state units", low=0, low_open=True),
        "r_std": Param(0.1, "u_p, command: assumed noise standard deviation of every measured channel (gain design)",
                       unit="output units", low=0, low_open=True),
        "saturate": Param(True, "loop: apply the model's input saturation to the nominal loop's input"),
    }

    def extra_measurements(self, model=None):
        """``((name, noise_std), ...)``: what the engine measures for this detector besides ``y``.

        Unset ``measure`` measures every signal of ``model`` that is not an output (none without a model).
        """
        return tuple((str(name), float(self.noise_std)) for name in self._measured(model))

    def skip(self, model):
        """The plant has no signal besides its outputs to measure, or not the ones named in ``measure``.

        Parameters
        ----------
        model : Plant
            The nominal model.

        Returns
        -------
        str or None
        """
        names = model.signal_names()
        want = self._measured(model)
        if not want:
            return f"{model.name} has no signal besides its outputs to measure (signals: {', '.join(names)})"
        bad = [n for n in want if n not in names]
        return f"{model.name} has no signal {', '.join(bad)} (signals: {', '.join(names)})" if bad else None

    def _measured(self, model):
        if self.measure is not None:
            return tuple(self.measure)
        if model is None:
            return ()
        outputs = {o.name for o in model.outputs}
        return tuple(n for n in model.signal_names() if n not in outputs)

    @property
    def needs_commissioning(self):
        """The reconstructed command (``drive = "command"``) takes its set-point from the commissioning record."""
        return self.drive == "command"

    @property
    def uses_design_point(self):
        """The constant-gain observers (``drive = "u_p"``, ``"command"``) are linearised at the design point; the
        nominal loop (``"loop"``) is not."""
        return self.drive != "loop"

    def information(self):
        """Reads ``u_p``, ``y`` and the measured signals; knows the nominal model, the controller unless the
        model is driven by the measured ``u_p``, and the commissioning record when it drives the model with the
        reconstructed command."""
        knows = {"loop": ("controller", "nominal_model"), "u_p": ("nominal_model",),
                 "command": ("controller", "nominal_model", "commissioning")}.get(self.drive, ())
        extra = tuple(str(n) for n in self.measure) if self.measure is not None else ("the unmeasured signals",)
        return Information(reads=("u_p", "y") + extra, knows=knows)

    def _measure(self, s):
        model = self.setup_.model
        sig = model.signals(s)
        return np.concatenate([model.output(s)] + [np.asarray(sig[n])[..., None] for n in self.measure_], axis=-1)

    def _reset(self, setup, rng):
        self._flows = {}  # the model's compiled steps, built at their first use
        model = setup.model
        names = model.signal_names()
        self.measure_ = self._measured(model)
        if not self.measure_:
            raise ValueError(f"AugmentedObserver: {model.name} has no signal besides its outputs to measure (signals: "
                             f"{', '.join(names)})")
        bad = [n for n in self.measure_ if n not in names]
        if bad:
            raise ValueError(f"AugmentedObserver.measure must name signals of {model.name} (known: "
                             f"{', '.join(names)}; got {list(self.measure_)!r})")
        if tuple(setup.measured) != tuple(self.measure_):
            raise ValueError(f"AugmentedObserver measures {list(self.measure_)} besides y: it needs "
                             f"DetectorSetup.measured = {tuple(self.measure_)} and y with those columns after the "
                             f"outputs (got measured = {tuple(setup.measured)}); the engine and the study runner "
                             "supply them")
        if self.drive not in ("loop", "u_p", "command"):
            raise ValueError(f"AugmentedObserver.drive must be 'loop', 'u_p' or 'command' (got {self.drive!r})")
        self.n_residuals_ = model.n_outputs + len(self.measure_)
        self._h = setup.Ts / setup.n_sub
        self.s_hat_ = None
        self.c_ = None  # the loop's controller state, at rest at the first sample
        if self.drive == "loop":
            self.observer_poles_ = None
            return
        if self.drive == "command":  # the set-point the loop held at commissioning; the command's integrator
            self.setpoint_ = np.asarray(setup.commissioning["y"], float)[:, :model.n_outputs].mean(axis=0)
        sysd, s_eq, u_eq = model.linearize(setup.x_design, Ts=setup.Ts)
        A = np.asarray(sysd.A)
        n = A.shape[0]
        C = np.empty((setup.n_y, n))
        for j in range(n):  # the augmented measurement map, linearised by central differences
            d = np.zeros(n)
            d[j] = 1e-6 * max(1.0, abs(s_eq[j]))
            C[:, j] = (self._measure(s_eq + d) - self._measure(s_eq - d)) / (2 * d[j])
        L = kalman_gain(A, np.eye(n), C, self.q_std ** 2 * np.eye(n), self.r_std ** 2 * np.eye(C.shape[0]))
        # dlqe gives the predictor's gain A P C' (C P C' + R)^-1; the correction at the sample takes P C' (...)^-1
        self.L_ = np.linalg.solve(A, np.asarray(L))
        self.observer_poles_ = np.linalg.eigvals(A - A @ self.L_ @ C)

    def _update(self, u_p, y):
        model = self.setup_.model
        p = model.n_outputs
        if self.s_hat_ is None:
            self.s_hat_ = model.rest_state(y[:, :p])
        innov = y - self._measure(self.s_hat_)
        if self.drive == "loop":  # the nominal loop: the controller's reference is the measured output
            y_out = y[:, :p]
            x_mp = model.output(self.s_hat_)
            if self.c_ is None:
                self.c_ = loop_rest_state(self.setup_.controller, model, y_out, self.setup_.Ts)
            u, self.c_ = loop_step(self.setup_.controller, self.c_, y_out, x_mp, self.setup_.Ts)
            if self.saturate:
                u = model.saturate(u)
            flow = self._flow("loop", saturate=self.saturate)
            if flow is not None:
                self.s_hat_ = flow.step(self.s_hat_, u, self._h, self.setup_.n_sub)
                return innov
            f = model.rhs if self.saturate else model.dynamics
            self.s_hat_ = rk4_autonomous(lambda x: f(x, u), self.s_hat_, self._h, self.setup_.n_sub)
            return innov
        u = u_p if self.drive == "u_p" else self._command(u_p, y[:, :p])
        s = self.s_hat_ + innov @ self.L_.T
        flow = self._flow("input", project=True)
        if flow is not None:
            self.s_hat_ = flow.step(s, u, self._h, self.setup_.n_sub)
            return innov
        self.s_hat_ = rk4_autonomous(lambda x: model.rhs(x, u), s, self._h, self.setup_.n_sub, model.project)
        return innov

    def _run(self, u_p, y):
        """A whole record in one compiled kernel when the setup's back end is compiled (for the loop and the
        command: a controller with a law kernel); else sample by sample (:meth:`_update`)."""
        st = self.setup_
        model, ctrl, p = st.model, st.controller, st.model.n_outputs
        kern = None
        own = all(getattr(type(self), k) is getattr(AugmentedObserver, k) for k in ("_update", "_measure", "_command"))
        if st.backend == "compiled" and own and (self.drive == "u_p" or ctrl.law_kernel(st.Ts) is not None):
            from rzda_compare.compiled import build_kernel
            from rzda_compare.detectors.augmented_observer_kernel import AugmentedKernel

            kern = build_kernel(lambda: AugmentedKernel(model, ctrl, self._measure, self.drive, self.saturate,
                                                        Ts=st.Ts),
                                f"AugmentedObserver on {model.name}")
        if kern is None:
            return super()._run(u_p, y)
        if self.s_hat_ is None:
            self.s_hat_ = model.rest_state(y[:, 0, :p])
        m = model.n_inputs
        r0, ff0 = np.zeros(m), np.zeros(m)
        if self.drive == "loop" and self.c_ is None:
            self.c_ = loop_rest_state(ctrl, model, y[:, 0, :p], st.Ts)
        elif self.drive == "command":
            if self.c_ is None:
                r = np.broadcast_to(self.setpoint_, y[:, 0, :p].shape)
                self.c_ = np.asarray(ctrl.state_for_output(u_p[:, 0], r, y[:, 0, :p], st.Ts), float)
            r0, ff0 = np.asarray(self.setpoint_, float), ctrl.u_ff(np.array(self.setpoint_, dtype=float))
        s_hat = np.array(self.s_hat_, dtype=float)
        c = np.zeros((u_p.shape[0], kern.law.n_state)) if self.c_ is None else np.array(self.c_, dtype=float)
        L = getattr(self, "L_", np.zeros((model.n_states, y.shape[2])))
        res = kern.run(s_hat, c, u_p, y, L, r0, ff0, st.Ts, self._h, st.n_sub)
        self.s_hat_ = s_hat
        if self.drive != "u_p":
            self.c_ = c
        return res

    def _command(self, u_p, y):
        """The controller's command rebuilt from ``y`` around the commissioning set-point (saturated like the
        actuators); its integrator starts where the first command equals the first ``u_p``."""
        ctrl, r = self.setup_.controller, self.setpoint_
        if self.c_ is None:
            self.c_ = np.asarray(ctrl.state_for_output(u_p, np.broadcast_to(r, y.shape), y, self.setup_.Ts), float)
        u, self.c_ = ctrl.step(self.c_, r, y, self.setup_.Ts)
        return self.setup_.model.saturate(u)

    def _flow(self, key, **kw):
        """The model's compiled step for this run (built at its first use; ``None`` on numpy)."""
        flows = self.__dict__.setdefault("_flows", {})
        if key not in flows:
            flows[key] = model_flow(self.setup_, **kw)
        return flows[key]

    def describe(self):
        if self.observer_poles_ is None:
            return {}
        return {"observer_pole_max": float(np.max(np.abs(self.observer_poles_)))}
