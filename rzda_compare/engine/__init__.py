"""Batched sampled-data closed-loop simulation of an attacked loop, for any :class:`~rzda_compare.plant.Plant`.

At every sample ``t_k = k Ts`` (zero-order hold on everything computed):

1. measure ``y_k = h(x(t_k)) + n_k``;
2. controller ``u_c`` (the PI: ``u_ff(r) + kp (r - y) + ki c``, ``c += Ts (r - y)``);
3. attack ``alpha_k`` (its state integrated with RK4 over the sample);
4. recovery ``z_r`` (the mitigator's correction from the previous sample); ``u_p = sat(u_c + alpha - z_r)``;
5. the paired detector's residual; alarm; the mitigator updates its correction;
6. the plant is integrated over ``[t_k, t_k + Ts)`` with ``n_sub`` RK4 steps, ``u_p`` held,
   and projected on the physical set (``Plant.project``).

All arrays carry a leading batch axis of ``B`` runs; one call simulates all
runs of a case.  Run ``i`` draws its noise from
``SeedSequence(seed, spawn_key=(i,))``, so it is identical alone or in a batch.
"""

from __future__ import annotations

from .records import (
    DEFAULT_N_SUB,
    DEFAULT_TS,
    MeasurementNoise,
    Trace,
)
from .records import RECORDABLE as RECORDABLE
from .run import (
    simulate,
)

__all__ = ["MeasurementNoise", "Trace", "simulate", "DEFAULT_TS", "DEFAULT_N_SUB"]
