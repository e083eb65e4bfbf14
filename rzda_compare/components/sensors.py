"""The measured plant input (actuator readback) and the actuator's own dynamics, as loop components a spec
declares in ``[[components]]``.

Detectors read the plant input as it is *measured*, ``u_m``, never the input applied to the plant: a real
defender reads a pump's voltage or a valve's position through a sensor of its own, with its noise, its
resolution and its lag.  By default the readback is exact (``u_m`` is ``u_p``, the same array), and every
table is what it was before the readback existed.
"""

from __future__ import annotations

import math

import numpy as np

from ..base import Hyperparameters, Param
from ..compiled.codegen import _each
from .contract import LoopComponent
from .kernel import Kernel, signal

__all__ = ["Readback", "ActuatorLag", "READBACK_STREAM", "first_order"]

#: The readback noise's stream: run ``i`` draws it from ``SeedSequence(seed, spawn_key=(i, 3000))``
#: (the outputs' noise is ``(i,)``, the disturbances' ``(i, 1000 + j)``, the extra sensors' ``(i, 2000 + j)``).
READBACK_STREAM = 3000


def first_order(tau, Ts):
    """The factor ``a = exp(-Ts / tau)`` of the discrete first-order lag ``v_k = a v_{k-1} + (1 - a) u_k``
    (``tau = 0``: ``a = 0``, no lag)."""
    return 0.0 if tau == 0 else math.exp(-float(Ts) / float(tau))


class Readback(Hyperparameters, LoopComponent):
    """The measured plant input: ``u_m`` from the applied ``u_p`` through a sensor.

    At sample ``k``: a first-order lag ``v_k = a v_{k-1} + (1 - a) u_p,k`` (``a = exp(-Ts / tau)``,
    ``v_0 = u_p,0``: the sensor at rest), Gaussian noise of standard deviation ``noise_std``, then the
    converter's resolution ``quantum``: ``u_m = quantum * round((v_k + n_k) / quantum)``.  Each step is left
    out when its parameter is 0; with all three 0 the readback is exact and leaves the loop (``u_m`` is
    ``u_p``).  Run ``i``'s noise comes from ``SeedSequence(seed, spawn_key=(i, 3000))``: no other stream moves.

    Parameters
    ----------
    noise_std : float
        Standard deviation of the readback noise [input unit], on every input.
    quantum : float
        Resolution of the readback [input unit] (0: continuous).
    tau : float
        Time constant of the readback's lag [s] (0: none).
    """

    role = "sensor"
    trusted = True
    reads = ("u_p",)
    writes = ("u_m",)
    parameters = {
        "noise_std": Param(0.0, "standard deviation of the readback noise, on every input", "input unit", low=0.0),
        "quantum": Param(0.0, "resolution of the readback (0: continuous)", "input unit", low=0.0),
        "tau": Param(0.0, "time constant of the readback's first-order lag (0: none)", "s", low=0.0),
    }

    @property
    def label(self):
        return "readback"

    def identity(self):
        return self.noise_std == 0 and self.quantum == 0 and self.tau == 0

    def start(self, ctx):
        self.a_ = first_order(self.tau, ctx.Ts)
        self.v_ = None
        m = ctx.plant.n_inputs
        self.noise_ = None
        if self.noise_std > 0:  # (N, B, m), drawn once
            self.noise_ = np.stack([g.standard_normal((ctx.n_samples, m)) for g in ctx.stream(READBACK_STREAM)],
                                   axis=1) * float(self.noise_std)

    def _read(self, k, u):
        v = u if self.v_ is None or self.a_ == 0 else self.a_ * self.v_ + (1.0 - self.a_) * u
        self.v_ = v
        if self.noise_ is not None:
            v = v + self.noise_[k]
        if self.quantum > 0:
            v = self.quantum * np.round(v / self.quantum)
        return v

    def kernel(self, ctx):
        """The exact readback's: ``u_m = u_p`` (a readback with noise, resolution or lag has none: the engine
        runs it after a compiled loop, :meth:`whole`)."""
        if not self.identity():
            return None
        return Kernel(sample=_each(ctx.plant.n_inputs, signal("u_m", "{i}") + " = " + signal("u_p", "{i}"),
                                   " " * 12))

    def output(self, k, s):
        if self.identity():
            return {"u_m": s["u_p"]}
        return {"u_m": self._read(k, s["u_p"])}

    def whole(self, s):
        u = s["u_p"]  # (B, N, m)
        if self.identity():
            return {"u_m": u}
        out = np.empty_like(u)
        self.v_ = None
        for k in range(u.shape[1]):
            out[:, k] = self._read(k, np.ascontiguousarray(u[:, k]))
        return {"u_m": out}


class ActuatorLag(Hyperparameters, LoopComponent):
    """First-order actuator dynamics on the applied input: ``u_p`` is rewritten as
    ``w_k = a w_{k-1} + (1 - a) u_p,k`` (``a = exp(-Ts / tau)``, ``w_0 = u_p,0``: at rest), held over the
    sample as every input.  A pump whose speed follows its voltage with time constant ``tau``.

    Parameters
    ----------
    tau : float
        Time constant [s] (0: none, the component leaves the loop).
    """

    role = "actuator"
    trusted = True
    wraps = ("u_p",)
    parameters = {"tau": Param(0.0, "time constant of the actuator's first-order response (0: none)", "s", low=0.0)}

    @property
    def label(self):
        return "actuator lag"

    def identity(self):
        return self.tau == 0

    def start(self, ctx):
        self.a_ = first_order(self.tau, ctx.Ts)
        self.w_ = None

    def kernel(self, ctx):
        """The lag compiled: its state ``W`` ``(m, B)``, the first sample at rest (as :meth:`output`)."""
        m, i12 = ctx.plant.n_inputs, " " * 12
        u = signal("u_p", "{i}")
        return Kernel(arrays={"lag_W": np.zeros((m, ctx.n_runs)), "lag_a": np.array([first_order(self.tau, ctx.Ts)])},
                      setup="    lag_a0 = lag_a[0]\n",
                      sample=_each(m, f"lag_W[{{i}}, b] = {u} if k == 0 else lag_a0 * lag_W[{{i}}, b] + "
                                      f"(1.0 - lag_a0) * {u}", i12) + _each(m, f"{u} = lag_W[{{i}}, b]", i12))

    def output(self, k, s):
        u = s["u_p"]
        self.w_ = u if self.w_ is None else self.a_ * self.w_ + (1.0 - self.a_) * u
        return {"u_p": self.w_}
