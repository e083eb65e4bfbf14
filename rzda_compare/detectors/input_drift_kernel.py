"""The compiled kernel of the input drift's moving sum over a long window
(:class:`~rzda_compare.detectors.input_drift.InputDrift`): the window's sum carried from sample to sample,
``S_k = S_(k-1) + u_k - u_(k-w)``, each addition compensated (Neumaier), so the cost is one pass over the
record whatever the window; a record run in pieces gives the same numbers as in one call (the sum, its
compensation and the window's inputs are the state carried between calls)."""

from __future__ import annotations

import numpy as np

from rzda_compare.compiled.codegen import _Compiled, _module, available
from rzda_compare.compiled.linear import COMPENSATED_ADD
from rzda_compare.compiled.trace import TraceError

_SOURCE = COMPENSATED_ADD + '''@njit(cache=True, nogil=True)
def moving_sum(seq, hi, lo, out):
    """out[b, k, j]: the sum of the w = seq.shape[1] - out.shape[1] inputs ending at seq[b, w + k, j]
    (seq: the window's w inputs before the new ones, then the new ones), carried in (hi, lo), compensated."""
    B, N, m = out.shape
    w = seq.shape[1] - N
    for b in range(B):
        for j in range(m):
            s = hi[b, j]
            c = lo[b, j]
            for k in range(N):
                s, c = compensated_add(s, c, seq[b, w + k, j])
                s, c = compensated_add(s, c, -seq[b, k, j])
                out[b, k, j] = s + c
            hi[b, j] = s
            lo[b, j] = c
'''


class MovingSum(_Compiled):
    """The moving sum of the last ``w`` inputs of ``B`` runs of ``m`` channels, compiled, from rest (zeros
    before the first input).  Raises :class:`TraceError` when numba is missing or the kernel cannot be
    written.  Pickles without its module (a worker loads it again from the cache)."""

    source = _SOURCE

    def __init__(self, B, w, m):
        if not available():
            raise TraceError("numba is not installed")
        self.module = _module(_SOURCE)
        self.window = np.zeros((B, w, m))  # the last w inputs, oldest first
        self.hi, self.lo = np.zeros((B, m)), np.zeros((B, m))

    def __call__(self, u):
        """The sums ``(B, N, m)`` at each new input of ``u`` ``(B, N, m)``; the state moves on."""
        B, N, m = u.shape
        w = self.window.shape[1]
        seq = np.ascontiguousarray(np.concatenate([self.window, np.asarray(u, float)], axis=1))
        out = np.empty((B, N, m))
        self.module.moving_sum(seq, self.hi, self.lo, out)
        self.window = seq[:, seq.shape[1] - w:].copy()
        return out
