"""The compiled kernel of the zero-dynamics growth's sliding fit over a long window
(:class:`~rzda_compare.detectors.zero_dynamics_growth.ZeroDynamicsGrowth`).

The fit's weights are ``a + c rho^(n-1-j)`` over the window (``rho = exp(-lambda Ts)``: the least-squares slope
on ``[1, g]``), so the window's product is ``a S_i + c E_i`` with the window's sum ``S`` and its exponentially
weighted sum ``E``, both carried from sample to sample: ``S_(i+1) = S_i + s_(i+n) - s_i`` (compensated) and
``E_(i+1) = rho E_i + s_(i+n) - rho^n s_i`` (stable: an error decays by ``rho`` per sample).  One pass over
the record instead of ``n`` multiplications per sample; it agrees with the direct products to round-off."""

from __future__ import annotations

import numpy as np

from rzda_compare.compiled.codegen import _module, available
from rzda_compare.compiled.linear import COMPENSATED_ADD
from rzda_compare.compiled.trace import TraceError

_SOURCE = COMPENSATED_ADD + '''@njit(cache=True, nogil=True)
def growth_fit(seq, n, rho, rhon, a, c, out):
    """out[b, i] = sum_j (a + c rho^(n-1-j)) seq[b, i + j], the sums carried from i to i + 1."""
    B, N = out.shape
    for b in range(B):
        s = 0.0
        cs = 0.0
        e = 0.0
        for j in range(n):
            v = seq[b, j]
            s, cs = compensated_add(s, cs, v)
            e = e * rho + v
        out[b, 0] = a * (s + cs) + c * e
        for i in range(1, N):
            v_in = seq[b, i + n - 1]
            v_out = seq[b, i - 1]
            s, cs = compensated_add(s, cs, v_in)
            s, cs = compensated_add(s, cs, -v_out)
            e = rho * e + (v_in - rhon * v_out)
            out[b, i] = a * (s + cs) + c * e
'''


def growth_fit(seq, n, rate, Ts):
    """The fit's slopes ``(B, L - n + 1)`` of every window of ``n`` samples of ``seq`` ``(B, L)``, or ``None``
    without numba or a writable kernel cache."""
    if not available():
        return None
    try:
        mod = _module(_SOURCE)
    except TraceError:
        return None
    rho = float(np.exp(-rate * Ts))
    g = rho ** (n - 1 - np.arange(n))
    X = np.column_stack([np.ones(n), g])
    a, c = np.linalg.inv(X.T @ X)[1]  # pinv(X)[1] = a + c g
    seq = np.ascontiguousarray(seq, dtype=float)
    out = np.empty((seq.shape[0], seq.shape[1] - n + 1))
    mod.growth_fit(seq, int(n), rho, rho ** n, float(a), float(c), out)
    return out
