"""The compiled kernel of the unscented Kalman filter (:class:`~rzda_compare.detectors.ukf.UKF`): its step over a
whole record, run by run and with the batch innermost, the model's ``rhs`` and ``output`` inlined."""

from __future__ import annotations

import numpy as np

from rzda_compare.compiled.codegen import (
    _Compiled,
    _consts,
    _each,
    _emit,
    _module,
    _rk4_block,
    available,
    fallback_warning,
)
from rzda_compare.compiled.trace import TraceError, trace
from rzda_compare.detectors.ukf_kernel_batch import _ukf_batch_source

_UKF = """
@njit(cache=True, nogil=True, inline="always")
def _chol(A, L, n):
    # lower Cholesky factor of the symmetric positive definite A (False when it is not)
    for i in range(n):
        for j in range(i + 1):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            if i == j:
                if not v > 0.0:
                    return False
                L[i, i] = np.sqrt(v)
            else:
                L[i, j] = v / L[j, j]
        for j in range(i + 1, n):
            L[i, j] = 0.0
    return True


@njit(cache=True, nogil=True, inline="always")
def _lower_solve(L, b, out, n):
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * out[k]
        out[i] = v / L[i, i]


@njit(cache=True, nogil=True, inline="always")
def _upper_solve(L, b, out, n):
    # solves L^T out = b
    for i in range(n - 1, -1, -1):
        v = b[i]
        for k in range(i + 1, n):
            v -= L[k, i] * out[k]
        out[i] = v / L[i, i]


@njit(cache=True, nogil=True)
def ukf_run(X, P, SF, started, u_p, y, Wm, Wc, Q, R, scale, normalize, h, n_sub, c_rhs, c_out, res):
    # X (B, n), P (B, n, n), SF (B, 2n+1, n): the filters' state, updated in place; started (B,) bool;
    # residual res (B, N, p).  Returns -1, or the sample at which a covariance is not positive definite.
    B, N, m = u_p.shape
    n = N_STATES
    p = N_OUTPUTS
    ns = 2 * n + 1
    SH = np.empty((ns, p))
    zp = np.empty(p)
    S = np.empty((p, p))
    Ls = np.empty((p, p))
    Pxz = np.empty((n, p))
    K = np.empty((n, p))
    col = np.empty(p)
    tmp = np.empty(p)
    nu = np.empty(p)
    Ps = np.empty((n, n))
    L = np.empty((n, n))
    pts = np.empty((ns, n))
CONSTS
    for b in range(B):
        for k in range(N):
            if not started[b]:
                for j in range(p):
                    res[b, k, j] = 0.0
                started[b] = True
            else:
                for q in range(ns):
                    OUT_SIGMA
                for j in range(p):
                    v = 0.0
                    for q in range(ns):
                        v += Wm[q] * SH[q, j]
                    zp[j] = v
                for i in range(p):
                    for j in range(i, p):
                        v = 0.0
                        for q in range(ns):
                            v += Wc[q] * (SH[q, i] - zp[i]) * (SH[q, j] - zp[j])
                        S[i, j] = v + R[i, j]
                        S[j, i] = v + R[j, i]
                for i in range(n):
                    for j in range(p):
                        v = 0.0
                        for q in range(ns):
                            v += Wc[q] * (SF[b, q, i] - X[b, i]) * (SH[q, j] - zp[j])
                        Pxz[i, j] = v
                if not _chol(S, Ls, p):
                    return k
                for i in range(n):  # K = Pxz S^-1: S K_i^T = Pxz_i^T
                    _lower_solve(Ls, Pxz[i], tmp, p)
                    _upper_solve(Ls, tmp, col, p)
                    for j in range(p):
                        K[i, j] = col[j]
                for j in range(p):
                    nu[j] = y[b, k, j] - zp[j]
                for i in range(n):
                    v = 0.0
                    for j in range(p):
                        v += K[i, j] * nu[j]
                    X[b, i] += v
                for i in range(n):  # P -= K S K^T, which is K Pxz^T (K = Pxz S^-1)
                    for j in range(n):
                        v = 0.0
                        for a in range(p):
                            v += K[i, a] * Pxz[j, a]
                        P[b, i, j] -= v
                if normalize:
                    _lower_solve(Ls, nu, tmp, p)
                    for j in range(p):
                        res[b, k, j] = tmp[j]
                else:
                    for j in range(p):
                        res[b, k, j] = nu[j]
            # predict k+1 with u_p[k] from sigma points of the posterior
            if not _points(X[b], P[b], scale, Ps, L, pts, n):
                return k
            UNPACK_U
            for q in range(ns):
                PROPAGATE
            for i in range(n):
                v = 0.0
                for q in range(ns):
                    v += Wm[q] * SF[b, q, i]
                X[b, i] = v
            for i in range(n):  # symmetric: each product is formed once
                for j in range(i, n):
                    v = 0.0
                    for q in range(ns):
                        v += Wc[q] * (SF[b, q, i] - X[b, i]) * (SF[b, q, j] - X[b, j])
                    P[b, i, j] = v + Q[i, j]
                    P[b, j, i] = v + Q[j, i]
            if not _points(X[b], P[b], scale, Ps, L, pts, n):
                return k
            for q in range(ns):
                for i in range(n):
                    SF[b, q, i] = pts[q, i]
    return -1


@njit(cache=True, nogil=True, inline="always")
def _points(x, P, scale, Ps, L, pts, n):
    # Merwe sigma points of (x, P), ordered as filterpy's: x, x + columns of L, x - columns of L
    for i in range(n):
        for j in range(n):
            Ps[i, j] = scale * (0.5 * (P[i, j] + P[j, i]))
    if not _chol(Ps, L, n):
        return False
    for i in range(n):
        pts[0, i] = x[i]
    for q in range(n):
        for i in range(n):
            pts[1 + q, i] = x[i] + L[i, q]
            pts[1 + n + q, i] = x[i] - L[i, q]
    return True
"""


def _ukf_source(rhs, out, n, m, p):
    """The unscented Kalman filter over a whole record, the model's ``rhs`` and ``output`` inlined."""
    i20, i16 = " " * 20, " " * 16
    out_sigma = (_each(n, "x_{i} = SF[b, q, {i}]", "") +
                 _emit(out, {"x": "x_{}"}, "c_out_{}", "SH[q, {}]", "o", ""))
    propagate = (_each(n, "x_{i} = pts[q, {i}]", "") +
                 "for _ in range(n_sub):\n" + _rk4_block(rhs, None, n, "u_{}", "    ", "r", local=True) +
                 _each(n, "SF[b, q, {i}] = x_{i}", ""))
    src = _UKF.replace(i20 + "OUT_SIGMA\n", "".join(i20 + ln + "\n" for ln in out_sigma.splitlines()))
    src = src.replace(i16 + "PROPAGATE\n", "".join(i16 + ln + "\n" for ln in propagate.splitlines()))
    src = src.replace(" " * 12 + "UNPACK_U\n", _each(m, "u_{i} = u_p[b, k, {i}]", " " * 12))
    src = src.replace("CONSTS\n", _consts({"rhs": rhs, "out": out}, " " * 4))
    src = src.replace("N_STATES", str(n)).replace("N_OUTPUTS", str(p))  # known sizes: loops the compiler unrolls
    return src


class UKFKernel(_Compiled):
    """The unscented Kalman filter of :class:`~rzda_compare.detectors.ukf.UKF` compiled over a whole record: the
    model's ``rhs`` and ``output`` traced and inlined.  Raises :class:`~rzda_compare.compiled.TraceError` when one
    cannot be traced."""

    def __init__(self, model):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        self.parts = {"rhs": trace(model.rhs, (("x", n), ("u", m)), "rhs"), "out": trace(model.output, (("x", n),),
                                                                                          "out")}
        for name, want in (("rhs", n), ("out", p)):
            if self.parts[name].n_out != want:
                raise TraceError(f"{model.name}.{name} returns {self.parts[name].n_out} values, not {want}")
        rhs, out = self.parts["rhs"], self.parts["out"]
        self.source = "\n\n".join([_ukf_source(rhs, out, n, m, p), _ukf_batch_source(rhs, out, n, m, p)])
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def run(self, x, P, sigmas, started, u_p, y, Wm, Wc, Q, R, scale, normalize, h, n_sub):
        """The UKF's innovations ``(B, N, p)`` over a record (``x``, ``P``, ``sigmas``, ``started``: updated in place).

        Raises ``numpy.linalg.LinAlgError`` naming the sample where a covariance is not positive definite.
        """
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        if started.all() or not started.any():  # the batch innermost: every run's operations, in the same order
            soa = lambda a: f64(np.moveaxis(a, 0, -1))  # noqa: E731  the run axis last
            X, Pb, SF, res = soa(x), soa(P), soa(sigmas), np.empty((N, self.p, B))
            k = self.module.ukf_batch(X, Pb, SF, bool(started.all()), soa(u_p), soa(y), f64(Wm), f64(Wc), f64(Q),
                                      f64(R), float(scale), bool(normalize), float(h), int(n_sub),
                                      self.parts["rhs"].consts, self.parts["out"].consts, res)
            if k >= 0:
                raise np.linalg.LinAlgError(f"a covariance of the filter is not positive definite at sample {k}")
            x[...], P[...], sigmas[...] = np.moveaxis(X, -1, 0), np.moveaxis(Pb, -1, 0), np.moveaxis(SF, -1, 0)
            started[...] = True
            return np.ascontiguousarray(np.moveaxis(res, -1, 0))
        res = np.empty((B, N, self.p))
        k = self.module.ukf_run(x, P, sigmas, started, f64(u_p), f64(y), f64(Wm), f64(Wc), f64(Q), f64(R),
                                float(scale), bool(normalize), float(h), int(n_sub), self.parts["rhs"].consts,
                                self.parts["out"].consts, res)
        if k >= 0:
            raise np.linalg.LinAlgError(f"a covariance of the filter is not positive definite at sample {k}")
        return res


def ukf_kernel(model):
    """The :class:`UKFKernel` of ``model``, traced once per model (:func:`~rzda_compare.compiled.cached`), or
    ``None`` (with one warning) when it cannot be compiled."""
    from rzda_compare.compiled import build_kernel, cached
    from rzda_compare.compiled.cache import _code

    def build():
        if not available():
            fallback_warning(model.name, "numba is not installed")
            return None
        return build_kernel(lambda: UKFKernel(model), f"the UKF on {model.name} ({type(model).__name__}.rhs, output)")

    return cached(model, ("ukf",) + _code(model, "rhs", "output"), build)
