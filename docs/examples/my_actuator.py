"""A pump that follows its voltage with a first-order lag, and whose voltage readback is noisy: one loop
component, in one file.

Register it as an entry point of your package (``[project.entry-points."rzda_compare.components"]``,
``slow_pump = "my_actuator:SlowPump"``) or name it ``my_actuator:SlowPump`` with ``--allow-imports``.
"""

import math

import numpy as np

from rzda_compare.base import Hyperparameters, Param
from rzda_compare.components import LoopComponent


class SlowPump(Hyperparameters, LoopComponent):
    """A pump with first-order dynamics and a noisy readback.

    The applied input follows the saturated command, ``w_k = a w_{k-1} + (1 - a) u_k`` with
    ``a = exp(-Ts / tau)`` (at rest at the first command); the readback the detectors read is
    ``w_k`` plus Gaussian noise of standard deviation ``readback_std`` from a stream of its own.
    """

    role = "actuator"
    wraps = ("u_p",)  # rewrites the applied input after the saturation
    writes = ("u_m",)  # and is the loop's readback of it (replacing the exact one)
    parameters = {
        "tau": Param(10.0, "time constant of the pump's response", "s", low=0.0, low_open=True),
        "readback_std": Param(0.01, "standard deviation of the readback noise", "V", low=0.0),
    }

    def start(self, ctx):
        self.a_ = math.exp(-ctx.Ts / self.tau)
        self.w_ = None
        # a stream of its own (run i, stream 7001): no other noise of the loop moves
        self.noise_ = np.stack([g.standard_normal((ctx.n_samples, ctx.plant.n_inputs)) for g in ctx.stream(7001)],
                               axis=1) * self.readback_std

    def output(self, k, s):
        u = s["u_p"]
        self.w_ = u if self.w_ is None else self.a_ * self.w_ + (1.0 - self.a_) * u
        return {"u_p": self.w_, "u_m": self.w_ + self.noise_[k]}
