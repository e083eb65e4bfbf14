"""Detector plugins: the plant input's change since the first sample in 15 lines (reads u_p only), and one with
parameters that learns from the commissioning record."""

import numpy as np

from rzda_compare import Detector, Param


class InputStep(Detector):
    parameters = {}
    knows = ()  # reads u_p and y, knows nothing else

    def _reset(self, setup, rng):
        self.u0_ = None

    def _update(self, u_p, y):
        if self.u0_ is None:
            self.u0_ = np.array(u_p, copy=True)
        return u_p - self.u0_


class InputAboveCommissioning(Detector):
    """The plant input's distance from its mean at commissioning, per channel, smoothed (a detector with parameters
    that learns from the commissioning record)."""

    parameters = {
        "tau": Param(20.0, "time constant of the smoothing", unit="s", low=0, low_open=True),
        "absolute": Param(False, "report |u - u0| instead of u - u0"),
    }
    knows = ("commissioning",)  # the attack-free record of the same loop, made before the watched runs
    needs_commissioning = True  # the study (and the contract loop) hands it setup.commissioning

    def _reset(self, setup, rng):
        rec = setup.commissioning  # {"t": (N,), "u_p": (N, m), "y": (N, p)}, one run at setup.Ts, read-only
        self.u0_ = rec["u_p"].mean(axis=0)  # (m,): the commissioning level
        self.a_ = float(np.exp(-setup.Ts / self.tau))  # one pole at -1/tau, sampled at Ts
        self.s_ = np.zeros((setup.n_runs, setup.model.n_inputs))  # run state: one row per run

    def _update(self, u_p, y):
        d = u_p - self.u0_
        self.s_ = self.a_ * self.s_ + (1.0 - self.a_) * (np.abs(d) if self.absolute else d)
        return self.s_.copy()  # (n_runs, m): the residual; the study's statistic is applied on top of it
