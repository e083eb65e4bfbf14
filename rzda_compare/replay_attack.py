"""The replay attack: record the measured output, then replay it to the controller and the detectors while
injecting on the actuators.

References
----------
.. [1] Y. Mo, B. Sinopoli, "Secure control against replay attacks", 47th Allerton Conference, 2009.
"""

from __future__ import annotations

import numpy as np

from .attacks import WINDOW, Attack
from .base import Param, ParamError
from .resources import Resources

__all__ = ["ReplayAttack"]


class ReplayAttack(Attack):
    """Replay of the measured output recorded before the onset, with a bias on the plant input.

    Over the last ``record`` seconds before the onset the attacker stores every sample of the measured
    output ``y`` and averages the plant input ``u_p``.  From the onset on, the controller and the
    detectors see the recording played again (in a loop when the attack lasts longer than the
    recording): ``y_seen[k] = y_rec[(k - k_onset) mod n_rec]``, while the attack adds ``bias`` times the
    recorded mean input to the plant input.  It needs no model of the plant; it reads ``y`` and ``u_p``
    and writes the actuators and the sensors.

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    record : float
        Length of the recording before the onset [s]; at most ``onset`` (default: the plant's
        ``study_defaults["attack.record"]``, 100 s on the four-tank and the reactor).
    bias : float or sequence of floats
        Relative change of the plant input during the attack, one for every input or one per input
        (``0.1``: 10 % more than the recorded mean input).
    """

    open_loop = False
    parameters = {
        **WINDOW,
        "record": Param(None, "length of the recording of y before the onset (default: the plant's)", unit="s", low=0,
                        low_open=True, type="number"),
        "bias": Param(0.1, "relative change of the plant input during the attack (0.1: 10 % more than the recorded "
                      "mean), one number or one per input", type="number or numbers"),
    }

    @classmethod
    def _check_params(cls, v, path):
        super()._check_params(v, path)
        if v.get("record") is not None and v.get("onset") is not None and v["record"] > v["onset"]:
            raise ParamError(f"{path}.record", f"must be <= {path}.onset (got {v['record']:g} > {v['onset']:g}): the "
                             "recording is made before the attack")

    def resources(self):
        """No model; reads ``y`` (the recording) and ``u_p`` (its mean); writes the actuators and the sensors."""
        return Resources(model="none", reads=("y", "u_p"), writes=("actuators", "sensors"))

    def _reset(self, setup, rng):
        if not float(self.record) <= float(self.onset):
            raise ValueError(f"attack.record must be <= attack.onset (got {self.record!r} > {self.onset!r})")
        self.n_rec_ = max(1, int(round(float(self.record) / setup.Ts)))
        self.rec_ = []  # the recorded samples of y, (B, p) each, the last n_rec_ before the onset
        self.u_rec_ = []  # and of u_p, (B, m) each
        self.k_ = 0  # samples since the onset

    def _watch(self, t, y, u_p):
        if t < float(self.onset) - float(self.record) - 1e-9:
            return
        self.rec_.append(np.array(y, dtype=float))
        self.u_rec_.append(np.array(u_p, dtype=float))
        if len(self.rec_) > self.n_rec_:
            self.rec_.pop(0)
            self.u_rec_.pop(0)

    def _start(self, x_star, y):
        if not self.rec_:
            raise ValueError("ReplayAttack: nothing was recorded before the onset (the loop must run from before "
                             "attack.onset - attack.record)")
        self.recording_ = np.stack(self.rec_)  # (n, B, p)
        self.u_bar_ = np.mean(self.u_rec_, axis=0)

    def _alpha(self, y):
        return np.asarray(self.bias, float) * self.u_bar_

    def _beta(self, t, r, y):
        return self.recording_[self.k_ % len(self.recording_)] - y

    def _advance(self, y, u_p):
        self.k_ += 1
