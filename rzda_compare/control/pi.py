"""The decentralised PI with static feedforward (the paper's, Johansson's), with optional anti-windup."""

from __future__ import annotations

import numpy as np

from ..base import Param
from ..plant import Plant
from .base import ANTI_WINDUP, Controller

__all__ = ["PIController"]


class PIController(Controller):
    """Decentralised PI with static feedforward, ``u = u_ff(r) + kp e + ki c``, ``c' = e``.

    The error is ``e = r - y`` (the paper prints ``y - r``, with which its
    gains give a diverging loop).  The feedforward is the steady input of
    ``model`` at the reference (paper eq. contsim).

    Parameters
    ----------
    kp, ki : sequence of floats, one per channel
        Diagonal proportional [input unit per output unit] and integral
        [same, per s] gains.
    model : Plant
        The model the feedforward is built from (the nominal model).
    feedforward : bool
        Use the static feedforward (default True).
    anti_windup : {"none", "conditional"}
        ``"conditional"``: a channel's integrator holds while its output is
        outside the model's input limits and the error would push it further.
    """

    parameters = {
        "kp": Param([1.0], "proportional gains, one per channel", unit="input unit per output unit", type="numbers"),
        "ki": Param([0.01], "integral gains, one per channel (non-zero)", unit="input unit per output unit per s",
                    type="numbers"),
        "feedforward": Param(True, "add the nominal model's steady input at the reference"),
        "anti_windup": Param("none", "integrator anti-windup", choices=ANTI_WINDUP),
    }

    @classmethod
    def _param_names(cls):
        return [*cls.parameters, "model"]

    def __init__(self, kp, ki, model, feedforward=True, anti_windup="none"):
        if isinstance(kp, Plant) or isinstance(ki, Plant):
            raise TypeError("PIController(kp, ki, model): the plant is the model (PIController(kp, ki, model=plant)); "
                            "rzda_compare.control.suggest_pi(plant, y_star) suggests gains for a new plant")
        self.kp = tuple(float(v) for v in np.ravel(kp))
        self.ki = tuple(float(v) for v in np.ravel(ki))
        if not isinstance(model, Plant):
            raise TypeError(f"PIController.model must be a Plant (got {type(model).__name__})")
        m = model.n_inputs
        if len(self.kp) != m or len(self.ki) != m:
            raise ValueError(f"PIController.kp and ki must have {m} entries, one per input of {model.name} "
                             f"(got {list(kp)!r} and {list(ki)!r})")
        if not all(np.isfinite(v) for v in self.kp + self.ki):
            raise ValueError(f"PIController.kp and ki must be finite (got {list(kp)!r}, {list(ki)!r})")
        if any(v == 0 for v in self.ki):
            raise ValueError(f"PIController.ki entries must be non-zero (got {list(ki)!r})")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"PIController.anti_windup must be one of {list(ANTI_WINDUP)} (got {anti_windup!r})")
        self.model = model
        self.feedforward = bool(feedforward)
        self.anti_windup = anti_windup
        self._kp = np.array(self.kp)
        self._ki = np.array(self.ki)
        self.n_state = m

    @property
    def proportional_gain(self):
        """``kp`` as an array, one gain per output (read-only copy)."""
        return self._kp.copy()

    @property
    def integral_gain(self):
        """``ki`` as an array, one gain per output (read-only copy)."""
        return self._ki.copy()

    def pi_form(self):
        """``(kp, ki)`` without anti-windup, unless a subclass changes :meth:`output` or :meth:`step`.

        Returns
        -------
        tuple of ndarray or None
        """
        own = type(self).output is PIController.output and type(self).step is PIController.step
        return (self.proportional_gain, self.integral_gain) if own and self.anti_windup == "none" else None

    def state_space(self):
        """``(0, I, diag(ki), diag(kp))``: the integrators ``c' = e`` and ``u = kp e + ki c`` (anti-windup aside)."""
        m = len(self.kp)
        return np.zeros((m, m)), np.eye(m), np.diag(self._ki), np.diag(self._kp)

    def __repr__(self):
        return (f"PIController(kp={self.kp}, ki={self.ki}, model={self.model!r}, "
                f"feedforward={self.feedforward}, anti_windup={self.anti_windup!r})")

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)``."""
        if not self.feedforward:
            return np.zeros(np.shape(r)[:-1] + (self.model.n_inputs,))
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """Controller output ``u_c`` for integrator state ``c``, reference ``r`` and measurement ``y``."""
        return self.u_ff(r) + self._kp * (r - y) + self._ki * c

    def _u_ff_held(self, r):
        """``u_ff(r)``, computed again only when ``r`` changes (a reference is mostly held)."""
        last = getattr(self, "_held", None)
        if last is None or last[0].shape != np.shape(r) or not (last[0] == r).all():  # array_equal, without its checks
            r = np.array(r, dtype=float)
            last = self._held = (r, self.u_ff(r))
        return last[1]

    def step(self, c, r, y, Ts):
        """``(u_c, c_next)``: the output now and the integrator after one sample of ``Ts``."""
        e = r - y
        u = self._u_ff_held(r) + self._kp * e + self._ki * c
        if self.anti_windup == "none":
            return u, c + Ts * e
        m = self.model
        push = self._ki * e  # the direction the integrator moves the output
        hold = ((u >= m.u_max) & (push > 0)) | ((u <= m.u_min) & (push < 0))
        return u, np.where(hold, c, c + Ts * e)

    def initial_state(self, u_target, r):
        """Integrator state that makes the output ``u_target`` when ``y = r`` (a loop at rest)."""
        return (np.asarray(u_target, float) - self.u_ff(r)) / self._ki

    integrator_for = initial_state

    def state_for_output(self, u_target, r, y, Ts):
        """The integrators ``(u_target - u_ff(r) - kp (r - y)) / ki``."""
        return (u_target - self.u_ff(r) - self.proportional_gain * (r - y)) / self.integral_gain
