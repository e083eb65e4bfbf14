"""Attacks that inject on the actuators with no regard for the zero dynamics: the naive bias or ramp, and the
covert attack that hides it from the sensors with the attacker's model.

References
----------
.. [1] R.S. Smith, "Covert misappropriation of networked control systems: presenting a feedback structure",
   IEEE Control Systems Magazine 35(1), 2015.
.. [2] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for
   resource-limited adversaries", Automatica 51, 2015 (bias injection among the resource classes).
"""

from __future__ import annotations

import numpy as np

from .attacks import WINDOW, Attack, rk4_autonomous
from .base import Param, ParamError
from .resources import Resources

__all__ = ["BiasInjection", "CovertAttack"]


class BiasInjection(Attack):
    """A step or a ramp on the plant input, relative to the input the loop held before the onset.

    ``alpha(t) = size * g(t) * u_bar``, with ``u_bar`` the plant input averaged over the ``observe``
    seconds before the onset and ``g`` a step (1 from the onset) or a ramp (0 at the onset to 1 at
    ``ramp_end``, then 1).  It needs no model and reads only ``u_p``; the output shows it (the naive
    attack every detector should see).

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    size : float or sequence of floats
        Relative change of the plant input, one for every input or one per input (``0.1``: 10 % more).
    shape : {"step", "ramp"}
    ramp_end : float, optional
        ``ramp``: when the full size is reached (default: the end of the attack).
    observe : float
        Seconds before the onset over which the attacker averages ``u_p``.
    """

    open_loop = False
    parameters = {
        **WINDOW,
        "size": Param(0.1, "relative change of the plant input (0.1: 10 % more than before the onset), one number "
                      "or one per input", type="number or numbers"),
        "shape": Param("step", "step, or a ramp from zero at the onset to size at ramp_end", choices=("step", "ramp")),
        "ramp_end": Param(None, "ramp: when the full size is reached (default: the end of the attack)", unit="s",
                          nullable=True, type="number"),
        "observe": Param(50.0, "seconds before the onset over which the plant input is averaged", unit="s", low=0,
                         low_open=True),
    }

    @classmethod
    def _check_params(cls, v, path):
        super()._check_params(v, path)
        if v.get("ramp_end") is not None and not v["ramp_end"] > v["onset"]:
            raise ParamError(f"{path}.ramp_end", f"must be > {path}.onset (got {v['ramp_end']:g})")

    def resources(self):
        """No model; reads ``u_p`` (the input level it scales); writes the actuators."""
        return Resources(model="none", reads=("u_p",), writes=("actuators",))

    def _reset(self, setup, rng):
        self.u_sum_, self.n_obs_ = None, 0
        self.k_ = 0

    def _watch(self, t, y, u_p):
        """Before the onset: the running sum of the plant input over the last ``observe`` seconds."""
        if t >= float(self.onset) - float(self.observe) - 1e-9:
            u = np.asarray(u_p, float)
            self.u_sum_ = u.copy() if self.u_sum_ is None else self.u_sum_ + u
            self.n_obs_ += 1

    def _start(self, x_star, y):
        if self.u_sum_ is None:
            raise ValueError(f"{type(self).__name__}: the plant input was not observed before the onset (the loop "
                             "must run from before attack.onset - attack.observe)")
        self.u_bar_ = self.u_sum_ / self.n_obs_

    def _gain(self):
        if self.shape == "step":
            return 1.0
        t = self.k_ * self.setup_.Ts
        span = (float(self.ramp_end) if self.ramp_end is not None else float(self.end)) - float(self.onset)
        return min(1.0, t / span)

    def _alpha(self, y):
        return np.asarray(self.size, float) * self._gain() * self.u_bar_

    def _advance(self, y, u_p):
        self.k_ += 1


class CovertAttack(BiasInjection):
    """The injection of :class:`BiasInjection`, hidden from the sensors by the attacker's model (Smith 2015).

    From the onset the attacker runs two copies of its model from the same state (the rest state of the
    measured output at the onset): one driven by the plant input it reads, ``u_p``, one by the input
    without its injection, ``u_p - alpha``.  It adds the difference of their outputs to the measured
    output, ``beta = h(x_free) - h(x_attacked)``, so that the controller and the detectors see the
    output the loop would have without the attack.  On an exact model (the attacker's model is the true
    plant) the measured output equals the attack-free run's (with the same noise) up to the integration
    error; under mismatch what the model gets wrong shows.

    Parameters
    ----------
    model : {"nominal", "true"}
        The attacker's model: the nominal model (the defender's), or the true plant (full model
        knowledge; a study then gives the attack the true plant).
    onset, end, size, shape, ramp_end, observe
        As :class:`BiasInjection`.
    """

    parameters = {**BiasInjection.parameters,
                  "model": Param("nominal", "the attacker's model: the nominal model or the true plant",
                                 choices=("nominal", "true"))}

    def resources(self):
        """Its model of the plant; reads ``y`` (the starting state) and ``u_p``; writes actuators and sensors."""
        return Resources(model=self.model, reads=("y", "u_p"), writes=("actuators", "sensors"))

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        self.x_att_ = self.x_free_ = None

    def _start(self, x_star, y):
        super()._start(x_star, y)
        x0 = self.setup_.model.rest_state(np.asarray(y, float))
        self.x_att_, self.x_free_ = x0.copy(), x0.copy()

    def _beta(self, t, r, y):
        m = self.setup_.model
        return m.output(self.x_free_) - m.output(self.x_att_)

    def _advance(self, y, u_p):
        m, st = self.setup_.model, self.setup_
        u_p = np.asarray(u_p, float)
        u_free = u_p - self._alpha(y)
        h = st.Ts / st.n_sub
        self.x_att_ = rk4_autonomous(lambda x: m.rhs(x, u_p), self.x_att_, h, st.n_sub, m.project)
        self.x_free_ = rk4_autonomous(lambda x: m.rhs(x, u_free), self.x_free_, h, st.n_sub, m.project)
        super()._advance(y, u_p)
