"""The judging rule's statistic compiled: each run's residual centred and scaled, then its norm, moving RMS or
CUSUM, in one pass (:meth:`rzda_compare.metrics.Evaluation.standardized_statistic`).

The numbers are numpy's bit for bit: every sum is added in the order numpy adds it.  The commissioning mean
and variance are sums over the samples of the window that numpy takes from a boolean-indexed copy, whose
samples are not the innermost axis in memory: sequential, whatever the number of channels.  The mean over
channels is a reduction along the innermost axis: numpy's pairwise sum (from 0, one by one below 8
elements, eight partial sums up to 128, halves above).  The tests compare the kernel with numpy on every
shape the rule meets.
"""

from __future__ import annotations

import numpy as np

from .codegen import _module, available

__all__ = ["standardized_statistic"]

_SOURCE = '''
@njit(cache=True, nogil=True)
def _block(a, lo, n):
    """numpy's pairwise_sum of a[lo:lo + n] for n <= 128: one by one below 8, else eight partial sums."""
    if n < 8:
        s = 0.0
        for i in range(lo, lo + n):
            s += a[i]
        return s
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        s += a[lo + i]
        i += 1
    return s


@njit(cache=True, nogil=True)
def _half(n):
    n2 = n // 2
    return n2 - n2 % 8


@njit(cache=True, nogil=True)
def _pairwise(a, lo, n):
    """numpy's pairwise_sum of a[lo:lo + n]: above 128 elements the sum of the two halves' (the first half's
    length a multiple of 8), evaluated with an explicit stack in the recursion's order."""
    if n <= 128:
        return _block(a, lo, n)
    slo = np.empty(64, np.int64)
    sn = np.empty(64, np.int64)
    sph = np.zeros(64, np.int64)
    sleft = np.empty(64)
    top = 0
    slo[0] = lo
    sn[0] = n
    sph[0] = 0
    val = 0.0
    have = False
    while top >= 0:
        if have:  # a child's sum for frame top
            if sph[top] == 1:  # the left half: now the right one
                sleft[top] = val
                sph[top] = 2
                have = False
                n2 = _half(sn[top])
                top += 1
                slo[top] = slo[top - 1] + n2
                sn[top] = sn[top - 1] - n2
                sph[top] = 0
            else:  # the right half: this frame's sum goes to its parent
                val = sleft[top] + val
                top -= 1
            continue
        m = sn[top]
        if m <= 128:
            val = _block(a, slo[top], m)
            top -= 1
            have = True
        else:
            sph[top] = 1
            top += 1
            slo[top] = slo[top - 1]
            sn[top] = _half(m)
            sph[top] = 0
    return val


@njit(cache=True, nogil=True)
def _reduce_inner(a, lo, n):
    """numpy's add.reduce of a[lo:lo + n] along the innermost axis: the pairwise sum (from 0)."""
    return _pairwise(a, lo, n)


@njit(cache=True, nogil=True)
def statistic(r, i0, i1, live, w, floor, mean_in, std_in, kind, drift, out):
    """r (B, N, k) residuals; the commissioning window [i0, i1); monitoring from sample `live`; the moving
    window w samples; mean_in/std_in (k,) a fixed baseline (empty: each run's own); kind 0 norm, 1 rms,
    2 cusum; out (B, N)."""
    B, N, k = r.shape
    n = i1 - i0
    mean = np.empty(k)
    std = np.empty(k)
    norm = np.empty(N)
    sq = np.empty(k)
    hist = np.empty(N + 1)
    acc = np.empty(N)
    inv = 1.0 / k
    pow2 = (k & (k - 1)) == 0
    L = live if live < N else N
    e = w - 1 if w - 1 < N else N
    fw = float(w)
    for b in range(B):
        if mean_in.shape[0] == 0:
            for j in range(k):
                s = r[b, i0, j]
                for i in range(i0 + 1, i1):
                    s += r[b, i, j]
                m = s / n
                d = r[b, i0, j] - m
                v = d * d
                for i in range(i0 + 1, i1):
                    d = r[b, i, j] - m
                    v += d * d
                sd = np.sqrt(v / n)
                mean[j] = m
                std[j] = sd if (sd >= floor or sd != sd) else floor
        else:
            for j in range(k):
                mean[j] = mean_in[j]
                sd = std_in[j]
                std[j] = sd if (sd >= floor or sd != sd) else floor
        if k < 8:  # the channels one after another over all samples (numpy adds fewer than 8 one by one)
            m0 = mean[0]
            s0 = std[0]
            for i in range(N):
                z = (r[b, i, 0] - m0) / s0
                acc[i] = z * z
            for j in range(1, k):
                mj = mean[j]
                sj = std[j]
                for i in range(N):
                    z = (r[b, i, j] - mj) / sj
                    acc[i] += z * z
            if pow2:  # x * (1 / k) is x / k rounded alike when 1 / k is exact
                for i in range(N):
                    norm[i] = np.sqrt(acc[i] * inv)
            else:
                for i in range(N):
                    norm[i] = np.sqrt(acc[i] / k)
        else:
            for i in range(N):
                for j in range(k):
                    z = (r[b, i, j] - mean[j]) / std[j]
                    sq[j] = z * z
                # up to 128 channels the block itself: a call of the pairwise sum costs three times the sum
                norm[i] = np.sqrt((_block(sq, 0, k) if k <= 128 else _reduce_inner(sq, 0, k)) / k)
        if kind == 1:
            c = 0.0
            hist[0] = 0.0
            for i in range(N):
                c += norm[i] * norm[i]
                hist[i + 1] = c
            # not monitored, the window filling up, the full window: three loops without a branch
            for i in range(L):
                out[b, i] = 0.0
            for i in range(L, e):
                out[b, i] = np.sqrt(hist[i + 1] / (i + 1))
            for i in range(max(L, e), N):
                out[b, i] = np.sqrt((hist[i + 1] - hist[i + 1 - w]) / fw)
        elif kind == 0:
            for i in range(L):
                out[b, i] = 0.0
            for i in range(L, N):
                out[b, i] = norm[i]
        else:
            a = 0.0
            for i in range(N):
                if i >= live:
                    v = a + norm[i] - drift
                    a = v if (v > 0.0 or v != v) else 0.0
                out[b, i] = a
'''

_KINDS = {"norm": 0, "rms": 1, "cusum": 2}


def standardized_statistic(r, i0, i1, live, window, floor, baseline, statistic, drift):
    """The statistic ``(B, N)`` of ``r`` ``(B, N, k)`` (see the module's docstring), or ``None`` without numba."""
    if not available():
        return None
    mod = _module(_SOURCE)
    r = np.require(r, dtype=float, requirements=["C", "W"])
    if baseline is None:
        mean = std = np.zeros(0)
    else:
        mean, std = (np.require(np.asarray(v, float).reshape(-1), requirements=["C", "W"]) for v in baseline)
    out = np.empty(r.shape[:2])
    mod.statistic(r, int(i0), int(i1), int(live), int(window), float(floor), mean, std, _KINDS[statistic],
                  float(drift), out)
    return out
