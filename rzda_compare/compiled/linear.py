"""A compiled linear time-invariant filter over a whole record (the linear baselines' ``run``).

The kernel is generated for the filter's sizes (every value a local scalar, the
loops unrolled) and cached like the plant kernels (:mod:`rzda_compare.compiled`).
Offsets and the residual are formed inside it, so a record of a thousand runs
needs no temporaries of its size.
"""

from __future__ import annotations

import numpy as np

__all__ = ["lti_run", "fir_run", "window_products", "LONG_WINDOW", "COMPENSATED_ADD"]

#: Above this many samples in a sliding window, the compiled back end carries a window's sums from sample to
#: sample (one pass over the record) instead of computing every window's sum or product (its length times the
#: samples); the two agree to round-off.  Shorter windows keep numpy's numbers bit for bit.
LONG_WINDOW = 1000

#: A compiled helper for kernels that carry a sum: ``(s, c) <- s + v`` with Neumaier's compensation ``c`` (the sum
#: is ``s + c``); paste it before a kernel's source.
COMPENSATED_ADD = '''@njit(cache=True, nogil=True, inline="always")
def compensated_add(s, c, v):
    """s + v and the compensation c plus what that addition lost (Neumaier)."""
    t = s + v
    if abs(s) >= abs(v):
        return t, c + ((s - t) + v)
    return t, c + ((v - t) + s)


'''


def _sum(terms):
    return " + ".join(terms) if terms else "0.0"


def _source(n, widths, r, base):
    """The filter with the batch innermost (every run of a sample in turn; the state ``W`` ``(n, B)``, the run
    axis last): the same operations, in the same order, for every run."""
    i8, i12 = " " * 8, " " * 12
    ins = ", ".join(f"v{a}, o{a}" for a in range(len(widths)))
    lines = ["@njit(cache=True, nogil=True)",
             f"def lti(A, Bm, C, D, W, {ins}, base, c0, out):",
             '    """y_k = C w_k + D v_k (or base_k - (c0 + y_k)), w_{k+1} = A w_k + B v_k, v_k = inputs - offsets."""',
             "    for k in range(out.shape[1]):",
             f"{i8}for b in range(W.shape[1]):"]
    lines += [f"{i12}w_{i} = W[{i}, b]" for i in range(n)]
    q = 0
    for a, width in enumerate(widths):
        lines += [f"{i12}v_{q + j} = v{a}[b, k, {j}] - o{a}[{j}]" for j in range(width)]
        q += width
    for i in range(r):
        cw, dv = _sum([f"C[{i}, {j}] * w_{j}" for j in range(n)]), _sum([f"D[{i}, {j}] * v_{j}" for j in range(q)])
        y = f"({cw}) + ({dv})"
        lines.append(f"{i12}out[b, k, {i}] = " + (f"base[b, k, {i}] - (c0[{i}] + ({y}))" if base else y))
    for i in range(n):
        lines.append(f"{i12}W[{i}, b] = ({_sum([f'A[{i}, {j}] * w_{j}' for j in range(n)])}) + "
                     f"({_sum([f'Bm[{i}, {j}] * v_{j}' for j in range(q)])})")
    return "\n".join(lines) + "\n"


def lti_run(A, B, C, D, w0, inputs, *, base=None, c0=None):
    """A linear filter over every run's record: ``(out (runs, N, r), w_N (runs, n))``.

    ``v_k`` is the inputs at sample ``k`` minus their offsets, concatenated
    (``inputs`` is ``[(array (runs, N, q_a), offset (q_a,)), ...]``);
    ``y_k = C w_k + D v_k``, ``w_{k+1} = A w_k + B v_k``.  ``out`` is ``y``,
    or ``base - (c0 + y)`` when ``base`` ``(runs, N, r)`` is given (a residual).
    Compiled with numba (cached on disk); ``None`` when numba is not installed
    (the caller then runs its numpy loop).
    """
    from . import TraceError, _module, available, fallback_warning

    if not available():
        return None
    f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    A, B, C, D = (f64(m) for m in (A, B, C, D))
    n, r = A.shape[0], C.shape[0]
    w = np.ascontiguousarray(np.transpose(np.asarray(w0, dtype=float)))  # (n, runs): the run axis last
    args = []
    for v, off in inputs:
        args += [f64(v), f64(np.broadcast_to(off, np.shape(v)[-1:]))]
    runs, N = np.shape(inputs[0][0])[:2]
    out = np.empty((runs, N, r))
    base_arr = f64(base) if base is not None else np.zeros((1, 1, r))
    c0_arr = f64(np.broadcast_to(0.0 if c0 is None else c0, (r,)))
    try:
        mod = _module(_source(n, [np.shape(v)[-1] for v, _ in inputs], r, base is not None))
    except TraceError as exc:
        fallback_warning("a linear filter", str(exc))
        return None
    mod.lti(A, B, C, D, w, *args, base_arr, c0_arr, out)
    return out, np.ascontiguousarray(w.T)


_FIR = '''
@njit(cache=True, nogil=True)
def fir(seq, w, out):
    """out[b, i] = sum_j seq[b, i + j] w[j], added from 0.0 in the order of j (numpy's matmul of a sliding
    window view, which is not a BLAS operand, adds so); the samples innermost, so the sums of neighbouring
    samples run side by side in vector registers."""
    B, N = out.shape
    for b in range(B):
        for i in range(N):
            out[b, i] = 0.0
        for j in range(w.shape[0]):
            wj = w[j]
            for i in range(N):
                out[b, i] += seq[b, i + j] * wj
'''


def fir_run(seq, weights):
    """``sliding_window_view(seq, len(weights), axis=1) @ weights`` bit for bit: ``(B, L - n + 1)`` for ``seq``
    ``(B, L)``; compiled with numba (cached on disk), ``None`` without it."""
    from . import _module, available

    if not available():
        return None
    seq = np.ascontiguousarray(seq, dtype=float)
    w = np.ascontiguousarray(weights, dtype=float)
    out = np.empty((seq.shape[0], seq.shape[1] - w.shape[0] + 1))
    _module(_FIR).fir(seq, w, out)
    return out


def window_products(seq, weights, backend):
    """``sliding_window_view(seq, len(weights), axis=1) @ weights`` ``(B, L - n + 1)``: on the compiled back end
    :func:`fir_run` when there is more than one window (the same bytes: numpy adds the products of a window view,
    which is not a BLAS operand, in the order of the weights), numpy's product otherwise or without numba."""
    w = np.ascontiguousarray(weights, dtype=float)
    if backend == "compiled" and seq.shape[1] - w.size + 1 > 1:
        out = fir_run(seq, w)
        if out is not None:
            return out
    return np.lib.stride_tricks.sliding_window_view(seq, w.size, axis=1) @ w
