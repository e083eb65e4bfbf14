"""The disclosure form of the robust zero-dynamics attack: the attacker reads the plant input and output and
runs a disturbance observer on its model (Park et al., IEEE TAC 2019)."""

from __future__ import annotations

import numpy as np

from .attacks import RobustZDA, rk4_autonomous
from .base import Param
from .resources import Resources


class DisclosureZDA(RobustZDA):
    """Robust ZDA with disclosure resources (Park et al., IEEE TAC 2019), per output channel.

    The attacker reads the measured output ``y`` and the actual plant input
    ``u_p``.  Its copy of the nominal zero dynamics is driven by the
    measured output instead of the fixed ``x*``:

        ``delta' = H_n(delta + z*_n, y)``,
        ``alpha_0 = u*_n(delta + z*_n, y) - u*_n(z*_n, y)``,

    and a first-order disturbance observer per output channel (time
    constant ``tau``; the relative degree is 1) estimates what the nominal
    model misses in the output dynamics,

        ``p' = L_f h_n(delta + z*_n, y) + L_g h_n u_p + (y - p) / tau``,  ``d_hat = (y - p) / tau``.

    The attack cancels the *change* of that discrepancy since onset:
    ``alpha = alpha_0 - (L_g h_n)^{-1} (d_hat - d_0)``, where
    ``d_0 = -L_f h_n(z*_n, x*) - L_g h_n u_bar`` is the discrepancy of the
    loop at rest, with ``u_bar`` the plant input averaged (exponentially,
    time constant ``observe_window``) before the onset; the observer starts
    there.  The observer needs the output dynamics ``L_f h`` and a constant
    decoupling matrix ``L_g h`` in closed form (the four-tank's ``F`` and
    ``G``); other plants are refused at ``reset``.

    Under the paper's mismatch ``d_0`` is volts' worth; cancelling it too
    would shift the loop's steady input at onset, which is not stealthy.
    What is cancelled is the part of the attack's effect on the true plant
    that the nominal model does not predict.  Without noise the true output
    then stays nearer ``x*`` early on than under the open-loop eq. (2); with
    noisy ``y`` the observer passes about ``sigma / (tau G_n)`` volts of
    noise into ``alpha`` (0.4 V at 0.1 cm), which an input residual sees.

    With ``drive="reference"`` the zero-dynamics copy and ``alpha_0`` use
    ``x*`` instead of ``y`` (the open-loop eq. (2) plus the observer).

    Measured on scenario A without noise (``tau = 5 s``): driven by the
    output, ``max |y - r|`` is 0.040 cm over 700-850 s, but the observer also
    cancels the attack's own push on the true plant, so its zero dynamics
    hardly move early and the output drifts by 2.4 cm later.  Driven by
    ``x*``, ``max |y - r|`` is 0.56 cm until tank 3 runs dry at 970 s,
    against 0.81 cm (dry at 921.5 s) for eq. (2).

    Parameters
    ----------
    tau : float
        Disturbance-observer time constant [s].
    observe_window : float
        Time constant [s] of the attacker's average of ``u_p`` before the onset.
    drive : {"output", "reference"}
        What drives the attacker's zero-dynamics copy: the measured output
        (Park et al.) or the fixed ``x*``.
    onset, end, delta0, x_star
        As for :class:`RobustZDA`.
    """

    open_loop = False
    parameters = {
        **{k: v for k, v in RobustZDA.parameters.items() if k != "form"},  # its own alpha: no printed form
        "tau": Param(5.0, "disturbance-observer time constant", unit="s", low=0, low_open=True),
        "observe_window": Param(50.0, "time constant of the attacker's average of u_p before the onset", unit="s",
                                low=0, low_open=True),
        "drive": Param("output", "what drives the zero-dynamics copy: the measured output or x*",
                       choices=("output", "reference")),
    }

    def resources(self):
        """The nominal model; reads ``y`` and ``u_p`` (its observer and its average of the input), and the
        reference when ``x*`` is taken from it; writes the actuators."""
        return Resources(model="nominal", reads=("y", "u_p") + (("reference",) if self.x_star is None else ()),
                         writes=("actuators",))

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"attack.tau must be > 0 s (got {self.tau!r})")
        if not (np.isfinite(self.observe_window) and self.observe_window > 0):
            raise ValueError(f"attack.observe_window must be > 0 s (got {self.observe_window!r})")
        if self.drive not in ("output", "reference"):
            raise ValueError(f"attack.drive must be 'output' or 'reference' (got {self.drive!r})")
        self.check_model(setup.model)
        self.u_bar_ = None
        self.p_ = None
        self.d0_ = None

    @classmethod
    def check_model(cls, model):
        """Refuse a model without the closed forms the attack reads (:attr:`Plant.F`, ``H``, ``g_diag``).

        Parameters
        ----------
        model : Plant
            The attacker's model.
        """
        reason = cls._missing(model)
        if reason:
            raise ValueError(reason)

    @staticmethod
    def _missing(model):
        if model.F is None or model.H is None or model.g_diag is None:
            return (f"DisclosureZDA needs the output dynamics F and a constant diagonal L_g h (g_diag) of "
                    f"the model in closed form (Plant.F, Plant.H, Plant.g_diag); {model.name} has none")
        return None

    def skip(self, model):
        """The model gives no closed forms F, H, g_diag (:attr:`~rzda_compare.plant.Plant.F`).

        Parameters
        ----------
        model : Plant

        Returns
        -------
        str or None
        """
        return self._missing(model)

    def _observe(self, u_p):
        """Before the onset: the attacker's running average of the plant input (disclosure)."""
        u_p = np.asarray(u_p, float)
        if self.u_bar_ is None or self.u_bar_.shape != u_p.shape:
            self.u_bar_ = u_p.copy()
        else:
            self.u_bar_ = self.u_bar_ + (self.setup_.Ts / self.observe_window) * (u_p - self.u_bar_)

    def _start(self, x_star, y):
        super()._start(x_star, y)
        self.p_ = np.tile(x_star, (self.setup_.n_runs, 1)) if y is None else np.array(y, dtype=float)
        self.d0_ = None

    def _drive(self, y, shape):
        return np.broadcast_to(self.x_star_, shape) if (y is None or self.drive == "reference") else y

    def _alpha(self, y):
        m = self.setup_.model
        delta, z_n = self.delta_, self.z_n_
        yd = self._drive(y, delta.shape)
        a0 = -(m.F(delta + z_n, yd) - m.F(z_n, yd)) / m.g_diag
        if self.d0_ is None:  # the onset sample: the observer has not moved yet
            return a0
        return a0 - ((y - self.p_) / self.tau - self.d0_) / m.g_diag

    def _advance(self, y, u_p):
        m, st = self.setup_.model, self.setup_
        z_n, xs = self.z_n_, self.x_star_
        if self.d0_ is None:  # discrepancy of the loop at rest, from what the attacker saw before the onset
            u_bar = u_p if self.u_bar_ is None else self.u_bar_
            self.d0_ = -m.F(z_n, np.broadcast_to(xs, y.shape)) - m.g_diag * u_bar
            self.p_ = y - self.tau * self.d0_
        yd = self._drive(y, self.delta_.shape)
        n = self.delta_.shape[1]

        def f(s):
            d, q = s[:, :n], s[:, n:]
            return np.concatenate([m.H(d + z_n, yd), m.F(d + z_n, yd) + m.g_diag * u_p + (y - q) / self.tau],
                                  axis=1)

        s = rk4_autonomous(f, np.concatenate([self.delta_, self.p_], axis=1), st.Ts / st.n_sub, st.n_sub)
        self.delta_, self.p_ = s[:, :n], s[:, n:]


def __getattr__(name):
    """``FilteredDisclosureZDA``, which moved to :mod:`rzda_compare.filtered_disclosure`, for one release with a
    :class:`DeprecationWarning`."""
    if name == "FilteredDisclosureZDA":
        import importlib
        import warnings

        warnings.warn("rzda_compare.disclosure_attack.FilteredDisclosureZDA moved to "
                      "rzda_compare.filtered_disclosure.FilteredDisclosureZDA; this name goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module("rzda_compare.filtered_disclosure").FilteredDisclosureZDA
    raise AttributeError(f"module 'rzda_compare.disclosure_attack' has no attribute {name!r}")
