"""A compiled linear time-invariant filter over a whole record (the linear baselines' ``run``)."""

from __future__ import annotations

import numpy as np

__all__ = ["lti_run"]

_KERNEL = None


def _lti(A, Bm, C, D, w, v, out):  # pragma: no cover - compiled
    runs, N, q = v.shape
    n = A.shape[0]
    r = C.shape[0]
    wn = np.empty(n)
    for b in range(runs):
        for k in range(N):
            for i in range(r):
                acc = 0.0
                for j in range(n):
                    acc += C[i, j] * w[b, j]
                acc2 = 0.0
                for j in range(q):
                    acc2 += D[i, j] * v[b, k, j]
                out[b, k, i] = acc + acc2
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * w[b, j]
                acc2 = 0.0
                for j in range(q):
                    acc2 += Bm[i, j] * v[b, k, j]
                wn[i] = acc + acc2
            for i in range(n):
                w[b, i] = wn[i]


def lti_run(A, B, C, D, w0, v):
    """``y_k = C w_k + D v_k``, ``w_{k+1} = A w_k + B v_k`` for every run: ``(y (runs, N, r), w_N (runs, n))``.

    ``w0`` is ``(runs, n)``, ``v`` ``(runs, N, q)``.  Compiled with numba (cached on disk); ``None`` when
    numba is not installed (the caller then runs its numpy loop).
    """
    global _KERNEL
    if _KERNEL is None:
        try:
            from numba import njit
        except ImportError:
            return None
        _KERNEL = njit(cache=True, nogil=True)(_lti)
    f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    w = np.array(w0, dtype=float, order="C")
    v = f64(v)
    out = np.empty(v.shape[:2] + (np.shape(C)[0],))
    _KERNEL(f64(A), f64(B), f64(C), f64(D), w, v, out)
    return out, w
