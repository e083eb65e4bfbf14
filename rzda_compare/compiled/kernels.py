"""The detectors' compiled kernels: the unscented Kalman filter's step, the nominal loop of the nominal-residual
detector, the controller replica."""

from __future__ import annotations

import numpy as np

from .codegen import _Compiled, _consts, _each, _emit, _module, _rk4_block, available, fallback_warning
from .trace import TraceError, trace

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


_UKF_BATCH = """
@njit(cache=True, nogil=True, error_model="numpy")
def _chol_b(A, L, n, acc, bad):
    # lower Cholesky factors of every run's A[:, :, b] (the same operations as _chol, run by run); bad[b] > 0
    # where one is not positive definite (its factor is then NaN)
    B = acc.shape[0]
    for i in range(n):
        for j in range(i + 1):
            for b in range(B):
                acc[b] = A[i, j, b]
            for k in range(j):
                for b in range(B):
                    acc[b] -= L[i, k, b] * L[j, k, b]
            if i == j:
                for b in range(B):
                    v = acc[b]
                    bad[b] += 0.0 if v > 0.0 else 1.0
                    L[i, i, b] = np.sqrt(v)
            else:
                for b in range(B):
                    L[i, j, b] = acc[b] / L[j, j, b]
        for j in range(i + 1, n):
            for b in range(B):
                L[i, j, b] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _lower_solve_b(L, rhs, out, n, acc):
    B = acc.shape[0]
    for i in range(n):
        for b in range(B):
            acc[b] = rhs[i, b]
        for k in range(i):
            for b in range(B):
                acc[b] -= L[i, k, b] * out[k, b]
        for b in range(B):
            out[i, b] = acc[b] / L[i, i, b]


@njit(cache=True, nogil=True, error_model="numpy")
def _upper_solve_b(L, rhs, out, n, acc):
    # solves L^T out = rhs
    B = acc.shape[0]
    for i in range(n - 1, -1, -1):
        for b in range(B):
            acc[b] = rhs[i, b]
        for k in range(i + 1, n):
            for b in range(B):
                acc[b] -= L[k, i, b] * out[k, b]
        for b in range(B):
            out[i, b] = acc[b] / L[i, i, b]


@njit(cache=True, nogil=True, error_model="numpy")
def _points_b(X, P, scale, Ps, L, pts, n, acc, bad):
    # Merwe sigma points of every run's (x, P), ordered as filterpy's: x, x + columns of L, x - columns of L
    B = acc.shape[0]
    for i in range(n):
        for j in range(n):
            for b in range(B):
                Ps[i, j, b] = scale * (0.5 * (P[i, j, b] + P[j, i, b]))
    _chol_b(Ps, L, n, acc, bad)
    for i in range(n):
        for b in range(B):
            pts[0, i, b] = X[i, b]
    for q in range(n):
        for i in range(n):
            for b in range(B):
                pts[1 + q, i, b] = X[i, b] + L[i, q, b]
                pts[1 + n + q, i, b] = X[i, b] - L[i, q, b]


@njit(cache=True, nogil=True, error_model="numpy")
def ukf_batch(X, P, SF, started, u_p, y, Wm, Wc, Q, R, scale, normalize, h, n_sub, c_rhs, c_out, res):
    # ukf_run with the batch innermost: every operation of one sample runs over the runs in turn (the same
    # operations, in the same order, for every run).  X (n, B), P (n, n, B), SF (2n+1, n, B): the filters'
    # state, updated in place; started: every run has had its first sample; u_p (N, m, B), y (N, p, B);
    # res (N, p, B).  Returns -1, or the first sample at which a covariance is not positive definite.
    n = N_STATES
    p = N_OUTPUTS
    ns = 2 * n + 1
    B = X.shape[1]
    N = u_p.shape[0]
    SH = np.empty((ns, p, B))
    zp = np.empty((p, B))
    S = np.empty((p, p, B))
    Ls = np.empty((p, p, B))
    Pxz = np.empty((n, p, B))
    K = np.empty((n, p, B))
    col = np.empty((p, B))
    tmp = np.empty((p, B))
    nu = np.empty((p, B))
    Ps = np.empty((n, n, B))
    L = np.empty((n, n, B))
    pts = np.empty((ns, n, B))
    acc = np.empty(B)
    bad = np.zeros(B)
    row = np.empty((p, B))
CONSTS
    for k in range(N):
        if not started:
            for j in range(p):
                for b in range(B):
                    res[k, j, b] = 0.0
            started = True
        else:
            for q in range(ns):
                for b in range(B):
OUT_SIGMA
            for j in range(p):  # each sum over the sigma points in order, the runs innermost (vectorised)
                for b in range(B):
                    acc[b] = 0.0
                for q in range(ns):
                    for b in range(B):
                        acc[b] += Wm[q] * SH[q, j, b]
                for b in range(B):
                    zp[j, b] = acc[b]
            for i in range(p):
                for j in range(i, p):
                    for b in range(B):
                        acc[b] = 0.0
                    for q in range(ns):
                        for b in range(B):
                            acc[b] += Wc[q] * (SH[q, i, b] - zp[i, b]) * (SH[q, j, b] - zp[j, b])
                    for b in range(B):
                        S[i, j, b] = acc[b] + R[i, j]
                        S[j, i, b] = acc[b] + R[j, i]
            for i in range(n):
                for j in range(p):
                    for b in range(B):
                        acc[b] = 0.0
                    for q in range(ns):
                        for b in range(B):
                            acc[b] += Wc[q] * (SF[q, i, b] - X[i, b]) * (SH[q, j, b] - zp[j, b])
                    for b in range(B):
                        Pxz[i, j, b] = acc[b]
            _chol_b(S, Ls, p, acc, bad)
            if bad.sum() > 0.0:
                return k
            for i in range(n):  # K = Pxz S^-1: S K_i^T = Pxz_i^T
                for j in range(p):
                    for b in range(B):
                        row[j, b] = Pxz[i, j, b]
                _lower_solve_b(Ls, row, tmp, p, acc)
                _upper_solve_b(Ls, tmp, col, p, acc)
                for j in range(p):
                    for b in range(B):
                        K[i, j, b] = col[j, b]
            for j in range(p):
                for b in range(B):
                    nu[j, b] = y[k, j, b] - zp[j, b]
            for i in range(n):
                for b in range(B):
                    v = 0.0
                    for j in range(p):
                        v += K[i, j, b] * nu[j, b]
                    X[i, b] += v
            for i in range(n):  # P -= K S K^T, which is K Pxz^T (K = Pxz S^-1)
                for j in range(n):
                    for b in range(B):
                        v = 0.0
                        for a in range(p):
                            v += K[i, a, b] * Pxz[j, a, b]
                        P[i, j, b] -= v
            if normalize:
                _lower_solve_b(Ls, nu, tmp, p, acc)
                for j in range(p):
                    for b in range(B):
                        res[k, j, b] = tmp[j, b]
            else:
                for j in range(p):
                    for b in range(B):
                        res[k, j, b] = nu[j, b]
        # predict k+1 with u_p[k] from sigma points of the posterior
        _points_b(X, P, scale, Ps, L, pts, n, acc, bad)
        if bad.sum() > 0.0:
            return k
        for q in range(ns):  # each sub-step over every run in turn (the runs' loop innermost, as the compiler wants)
            for i in range(n):
                for b in range(B):
                    SF[q, i, b] = pts[q, i, b]
            for _ in range(n_sub):
                for b in range(B):
PROPAGATE
        for i in range(n):
            for b in range(B):
                acc[b] = 0.0
            for q in range(ns):
                for b in range(B):
                    acc[b] += Wm[q] * SF[q, i, b]
            for b in range(B):
                X[i, b] = acc[b]
        for i in range(n):  # symmetric: each product is formed once
            for j in range(i, n):
                for b in range(B):
                    acc[b] = 0.0
                for q in range(ns):
                    for b in range(B):
                        acc[b] += Wc[q] * (SF[q, i, b] - X[i, b]) * (SF[q, j, b] - X[j, b])
                for b in range(B):
                    P[i, j, b] = acc[b] + Q[i, j]
                    P[j, i, b] = acc[b] + Q[j, i]
        _points_b(X, P, scale, Ps, L, pts, n, acc, bad)
        if bad.sum() > 0.0:
            return k
        for q in range(ns):
            for i in range(n):
                for b in range(B):
                    SF[q, i, b] = pts[q, i, b]
    return -1
"""


def _ukf_batch_source(rhs, out, n, m, p):
    """The batch-innermost unscented Kalman filter over a whole record, the model's ``rhs`` and ``output`` inlined."""
    i20 = " " * 20
    out_sigma = (_each(n, "x_{i} = SF[q, {i}, b]", "") +
                 _emit(out, {"x": "x_{}"}, "c_out_{}", "SH[q, {}, b]", "o", ""))
    propagate = (_each(n, "x_{i} = SF[q, {i}, b]", "") + _each(m, "u_{i} = u_p[k, {i}, b]", "") +
                 _rk4_block(rhs, None, n, "u_{}", "", "r", local=True) + _each(n, "SF[q, {i}, b] = x_{i}", ""))
    src = _UKF_BATCH.replace("OUT_SIGMA\n", "".join(i20 + ln + "\n" for ln in out_sigma.splitlines()))
    src = src.replace("PROPAGATE\n", "".join(i20 + ln + "\n" for ln in propagate.splitlines()))
    src = src.replace("CONSTS\n", _consts({"rhs": rhs, "out": out}, " " * 4))
    return src.replace("N_STATES", str(n)).replace("N_OUTPUTS", str(p))


def _nominal_source(parts, n, m, p):
    """The paper's detector over a whole record: the nominal model closed with the PI, driven by ``y``.

    The batch innermost (each phase of a sample over every run in turn, as the engine's loop): the same
    operations, in the same order, for every run.
    """
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "um_{}", "v", i12) if "sat" in parts
           else _each(m, "um_{i} = uc_{i}", i12))
    return ("@njit(cache=True, nogil=True)\n"
            "def nominal_run(X, C, u_p, y, kp, ki, Ts, h, n_sub, c_rhs, c_out, c_uff, c_sat, res, UM, XM, UMr, XMr):\n"
            '    """X (n, B), C (m, B): the model\'s state and integrator (updated in place); y (B or 1, N, p): what\n'
            '    the loop is referenced to; res (B, N, m) = u_p - u_mc; UM (m, B), XM (p, B): u_mc and the model\n'
            '    output of the last sample; UMr (B, N, m), XMr (B, N, p): of every sample (when they have N)."""\n'
            "    B = X.shape[1]\n"
            "    by = 1 if y.shape[0] > 1 else 0\n"
            "    rec = UMr.shape[1] == y.shape[1]\n"
            + _consts(parts, " " * 4) + _each(m, "kp_{i} = kp[{i}]", " " * 4) + _each(m, "ki_{i} = ki[{i}]", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i12) +
            _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "o", i12) +
            _each(p, "yk_{i} = y[b * by, k, {i}]", i12) + _each(m, "ci_{i} = C[{i}, b]", i12) +
            _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
            _each(m, "uc_{i} = ff_{i} + kp_{i} * (yk_{i} - xm_{i}) + ki_{i} * ci_{i}", i12) + sat +
            _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - um_{i}", i12) +
            _each(m, "C[{i}, b] = ci_{i} + Ts * (yk_{i} - xm_{i})", i12) +
            _each(m, "UM[{i}, b] = um_{i}", i12) + _each(p, "XM[{i}, b] = xm_{i}", i12) +
            "            if rec:\n" + _each(m, "UMr[b, k, {i}] = um_{i}", i16) +
            _each(p, "XMr[b, k, {i}] = xm_{i}", i16) +
            "        for _ in range(n_sub):\n"
            "            for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i16) +
            _each(m, "um_{i} = UM[{i}, b]", i16) +
            _rk4_block(parts["rhs"], None, n, "um_{}", i16, "r", local=True) +
            _each(n, "X[{i}, b] = x_{i}", i16))


def _replica_source(sat, m, saturate):
    """The oracle's replica of the loop's PI, driven by the true reference, over a whole record."""
    i8, i12 = " " * 8, " " * 12
    clip = (_emit(sat, {"u": "uc_{}"}, "c_sat", "us_{}", "v", i12) if saturate else _each(m, "us_{i} = uc_{i}", i12))
    return ("@njit(cache=True, nogil=True)\n"
            "def replica_run(C, r, uff, u_p, y, kp, ki, Ts, c_sat, res):\n"
            '    """res = u_p - sat(u_ff(r) + kp (r - y) + ki c), c += Ts (r - y); C (B, m) updated in place."""\n'
            "    for b in range(y.shape[0]):\n" + _each(m, "ci_{i} = C[b, {i}]", i8) +
            "        for k in range(y.shape[1]):\n" +
            _each(m, "e_{i} = r[k, {i}] - y[b, k, {i}]", i12) +
            _each(m, "uc_{i} = uff[k, {i}] + kp[{i}] * e_{i} + ki[{i}] * ci_{i}", i12) +
            _each(m, "ci_{i} = ci_{i} + Ts * e_{i}", i12) + clip +
            _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - us_{i}", i12) +
            _each(m, "C[b, {i}] = ci_{i}", i8))


def replica_run(model, controller, C, r, u_p, y, Ts, saturate):
    """The controller replica's residuals ``(B, N, m)`` (``C`` advanced in place), or ``None`` when not compiled."""
    if not available():
        return None
    try:
        sat = trace(model.saturate, (("u", model.n_inputs),), "sat")
        mod = _module(_replica_source(sat, model.n_inputs, saturate))
    except TraceError as exc:
        fallback_warning(f"the controller replica on {model.name}", str(exc))
        return None
    f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    res = np.empty(np.shape(u_p))
    kp, ki = controller.pi_form()
    mod.replica_run(C, f64(r), f64(controller.u_ff_sequence(r)), f64(u_p), f64(y), kp, ki, float(Ts), sat.consts, res)
    return res


class NominalLoopKernel(_Compiled):
    """The paper's detector (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`) compiled:
    the model's ``rhs`` (or ``dynamics``), ``output``, ``saturate`` and the PI's feedforward traced.

    Needs a decentralised PI (``u_ff(r) + kp (r - y) + ki c``) with as many inputs as outputs; raises
    :class:`TraceError` otherwise or when a part cannot be traced.
    """

    def __init__(self, model, controller, saturate=True):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        if getattr(controller, "pi_form", lambda: None)() is None or m != p:  # Controller.pi_form: a plain PI
            raise TraceError("the compiled nominal loop needs a decentralised PI with as many inputs as outputs")
        self.parts = {"rhs": trace(model.rhs if saturate else model.dynamics, (("x", n), ("u", m)), "rhs"),
                      "out": trace(model.output, (("x", n),), "out"),
                      "uff": trace(controller.u_ff, (("r", p),), "uff")}
        if saturate:
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        for name, want in (("rhs", n), ("out", p), ("uff", m), ("sat", m)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        self.kp, self.ki = controller.pi_form()
        self.source = _nominal_source(self.parts, n, m, p)
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def run(self, X, C, u_p, y, Ts, h, n_sub, *, record=False):
        """Residuals ``(B, N, m)``, the last ``u_mc`` and model output; ``X``, ``C`` are advanced in place.

        ``y`` ``(B, N, p)`` is what the nominal loop is referenced to: the measured output (the paper's), or a
        known reference ``(1, N, p)`` shared by every run.  ``record``: ``u_mc`` ``(B, N, m)`` and the model
        output ``(B, N, p)`` of every sample instead of the last.
        """
        f64 = np.ascontiguousarray
        B, N = u_p.shape[:2]
        res = np.empty((B, N, self.m))
        UM, XM = np.zeros((self.m, B)), np.zeros((self.p, B))
        UMr, XMr = (np.empty((B, N, self.m)), np.empty((B, N, self.p))) if record else self.__dict__.setdefault(
            "_no_record", (np.zeros((1, 0, self.m)), np.zeros((1, 0, self.p))))
        Xb, Cb = f64(X.T, dtype=float), f64(C.T, dtype=float)  # the run axis last (one run: views)
        consts = self.__dict__.get("_consts")
        if consts is None:  # read once: an in-loop detector calls this every sample
            consts = self._consts = tuple(self.parts[k].consts if k in self.parts else np.zeros(0)
                                          for k in ("rhs", "out", "uff", "sat"))
        self.module.nominal_run(Xb, Cb, f64(u_p, dtype=float), f64(y, dtype=float), self.kp, self.ki, float(Ts),
                                float(h), int(n_sub), *consts, res, UM, XM, UMr, XMr)
        X[...], C[...] = Xb.T, Cb.T
        if record:
            return res, UMr, XMr
        return res, UM.T.copy(), XM.T.copy()


def _observer_source(parts, n, m, p, saturate):
    """The disturbance observer over a whole record, the batch innermost (see
    :class:`~rzda_compare.detectors.disturbance_observer.DisturbanceObserver`): per sample, the filter's
    correction and the loop's controller; then an RK4 sub-step of the filter and of the loop over every run."""
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "um_{}", "v", i12) if saturate
           else _each(m, "um_{i} = uc_{i}", i12))

    def dot(terms):
        return " + ".join(terms) if terms else "0.0"

    phase1 = (_each(n, "x_{i} = SH[{i}, b]", i12) +
              _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xh_{}", "oa", i12) +
              _each(p, "nu_{i} = y[b, k, {i}] - xh_{i}", i12) +
              "".join(f"{i12}k_{i} = {dot([f'nu_{j} * L[{i}, {j}]' for j in range(p)])}\n" for i in range(n + p)) +
              _each(n, "x_{i} = x_{i} + k_{i}", i12) +
              _emit(parts["proj"], {"x": "x_{}"}, "c_proj_{}", "SH[{}, b]", "pa", i12) +
              "".join(f"{i12}d_{j} = DH[{j}, b] + k_{n + j}\n{i12}DH[{j}, b] = d_{j}\n" for j in range(p)) +
              "".join(f"{i12}PU[{i}, b] = {dot([f'd_{j} * E[{i}, {j}]' for j in range(p)])}\n" for i in range(n)) +
              _each(n, "x_{i} = ST[{i}, b]", i12) +
              _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "ob", i12) +
              _each(p, "yk_{i} = y[b, k, {i}]", i12) + _each(m, "ci_{i} = C[{i}, b]", i12) +
              _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
              _each(m, "uc_{i} = ff_{i} + kp_{i} * (yk_{i} - xm_{i}) + ki_{i} * ci_{i}", i12) +
              _each(m, "C[{i}, b] = ci_{i} + Ts * (yk_{i} - xm_{i})", i12) + sat +
              _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - um_{i}", i12) + _each(m, "UM[{i}, b] = um_{i}", i12))

    def advance(arr, u):
        return ("        for _ in range(n_sub):\n"
                "            for b in range(B):\n" + _each(n, f"x_{{i}} = {arr}[{{i}}, b]", i16) +
                _each(m, f"w_{{i}} = {u}", i16) + "".join(f"{i16}w_{m + i} = PU[{i}, b]\n" for i in range(n)) +
                _rk4_block(parts["rhs"], parts["proj"], n, "w_{}", i16, "r", local=True) +
                _each(n, f"{arr}[{{i}}, b] = x_{{i}}", i16))

    return ("@njit(cache=True, nogil=True)\n"
            "def observer_run(SH, DH, ST, C, u_p, y, L, E, kp, ki, Ts, h, n_sub, c_rhs, c_out, c_proj, c_sat, c_uff,\n"
            "                 res, UM):\n"
            '    """SH (n, B), DH (p, B): the filter\'s state and unknown-input estimate; ST (n, B), C (m, B): the\n'
            '    loop\'s model state and integrator (all advanced in place); res (B, N, m) = u_p - u_mc; UM (m, B):\n'
            '    u_mc of the last sample."""\n'
            "    B = SH.shape[1]\n"
            f"    PU = np.empty(({n}, B))\n" + _consts(parts, " " * 4) +
            _each(m, "kp_{i} = kp[{i}]", " " * 4) + _each(m, "ki_{i} = ki[{i}]", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + phase1 +
            advance("SH", "u_p[b, k, {i}]") + advance("ST", "UM[{i}, b]"))


class ObserverKernel(_Compiled):
    """The disturbance observer's record compiled: the model's ``rhs`` (or ``dynamics``) with the estimated
    unknown input added, its ``output``, ``project`` and ``saturate``, and the PI's feedforward traced.

    Needs a decentralised PI with as many inputs as outputs; raises :class:`TraceError` otherwise or when a
    part cannot be traced.
    """

    def __init__(self, model, controller, saturate=True):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        if getattr(controller, "pi_form", lambda: None)() is None or m != p:
            raise TraceError("the compiled disturbance observer needs a decentralised PI with as many inputs as "
                             "outputs")
        f = model.rhs if saturate else model.dynamics

        def g(x, w):  # the filter's and the loop's vector field: f(x, u) plus the unknown input's push
            return f(x, w[:m]) + w[m:]

        self.parts = {"rhs": trace(g, (("x", n), ("u", m + n)), "rhs"), "out": trace(model.output, (("x", n),), "out"),
                      "proj": trace(model.project, (("x", n),), "proj"),
                      "uff": trace(controller.u_ff, (("r", p),), "uff")}
        if saturate:
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        for name, want in (("rhs", n), ("out", p), ("proj", n), ("uff", m), ("sat", m)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        self.kp, self.ki = controller.pi_form()
        self.source = _observer_source(self.parts, n, m, p, saturate)
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def run(self, s_hat, d_hat, state, c, u_p, y, L, E, Ts, h, n_sub):
        """Residuals ``(B, N, m)`` and the last ``u_mc`` ``(B, m)``; the four states ``(B, .)`` are advanced in
        place."""
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        res, UM = np.empty((B, N, self.m)), np.zeros((self.m, B))
        arrays = [f64(a.T) for a in (s_hat, d_hat, state, c)]  # the run axis last
        cs = {k: self.parts[k].consts if k in self.parts else np.zeros(0) for k in ("rhs", "out", "proj", "sat", "uff")}
        self.module.observer_run(*arrays, f64(u_p), f64(y), f64(L), f64(E), self.kp, self.ki, float(Ts), float(h),
                                 int(n_sub), cs["rhs"], cs["out"], cs["proj"], cs["sat"], cs["uff"], res, UM)
        for target, a in zip((s_hat, d_hat, state, c), arrays, strict=True):
            target[...] = a.T
        return res, UM.T.copy()


def _augmented_source(parts, n, m, p, q, drive, saturate):
    """The augmented observer over a whole record, the batch innermost (see
    :class:`~rzda_compare.detectors.augmented_observer.AugmentedObserver`): per sample the innovation on every
    measured channel and the model's input (its loop, ``u_p`` or the rebuilt command, with the correction),
    then the RK4 sub-steps over every run."""
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "u_{}", "v", i12) if "sat" in parts
           else _each(m, "u_{i} = uc_{i}", i12))
    body = (_each(n, "x_{i} = S[{i}, b]", i12) +
            _emit(parts["meas"], {"x": "x_{}"}, "c_meas_{}", "h_{}", "ma", i12) +
            _each(q, "nu_{i} = y[b, k, {i}] - h_{i}", i12) + _each(q, "res[b, k, {i}] = nu_{i}", i12))
    if drive == "loop":  # the nominal loop referenced to the measured output
        body += (_emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "ob", i12) +
                 _each(p, "yk_{i} = y[b, k, {i}]", i12) + _each(m, "ci_{i} = C[{i}, b]", i12) +
                 _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
                 _each(m, "uc_{i} = ff_{i} + kp_{i} * (yk_{i} - xm_{i}) + ki_{i} * ci_{i}", i12) +
                 _each(m, "C[{i}, b] = ci_{i} + Ts * (yk_{i} - xm_{i})", i12) + sat)
    else:
        if drive == "u_p":
            body += _each(m, "u_{i} = u_p[b, k, {i}]", i12)
        else:  # the command rebuilt around the commissioning set-point r0 (its feedforward ff0)
            body += (_each(m, "e_{i} = r0[{i}] - y[b, k, {i}]", i12) + _each(m, "ci_{i} = C[{i}, b]", i12) +
                     _each(m, "uc_{i} = ff0[{i}] + kp_{i} * e_{i} + ki_{i} * ci_{i}", i12) +
                     _each(m, "C[{i}, b] = ci_{i} + Ts * e_{i}", i12) + sat)
        body += "".join(f"{i12}S[{i}, b] = x_{i} + ({' + '.join(f'nu_{j} * L[{i}, {j}]' for j in range(q))})\n"
                        for i in range(n))
    body += _each(m, "U[{i}, b] = u_{i}", i12)
    return ("@njit(cache=True, nogil=True)\n"
            "def augmented_run(S, C, u_p, y, L, r0, ff0, kp, ki, Ts, h, n_sub, c_meas, c_out, c_uff, c_sat, c_rhs,\n"
            "                  c_proj, res):\n"
            '    """S (n, B): the model\'s state, C (m, B): its controller\'s integrator (advanced in place);\n'
            '    y (B, N, q): the measured channels; res (B, N, q): the innovations."""\n'
            "    B = S.shape[1]\n"
            f"    U = np.empty(({m}, B))\n" + _consts(parts, " " * 4) +
            _each(m, "kp_{i} = kp[{i}]", " " * 4) + _each(m, "ki_{i} = ki[{i}]", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + body +
            "        for _ in range(n_sub):\n"
            "            for b in range(B):\n" + _each(n, "x_{i} = S[{i}, b]", i16) +
            _each(m, "u_{i} = U[{i}, b]", i16) +
            _rk4_block(parts["rhs"], parts.get("proj"), n, "u_{}", i16, "r", local=True) +
            _each(n, "S[{i}, b] = x_{i}", i16))


class AugmentedKernel(_Compiled):
    """The augmented observer's record compiled (``drive`` ``"loop"``, ``"u_p"`` or ``"command"``): the model's
    measurement map, vector field, projection, saturation and the PI's feedforward traced.

    Needs a decentralised PI with as many inputs as outputs for the loop and the command; raises
    :class:`TraceError` otherwise or when a part cannot be traced.
    """

    def __init__(self, model, controller, measure, drive, saturate=True):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        if drive != "u_p" and (getattr(controller, "pi_form", lambda: None)() is None or m != p):
            raise TraceError("the compiled augmented observer needs a decentralised PI with as many inputs as "
                             "outputs")
        self.parts = {"meas": trace(measure, (("x", n),), "meas")}
        if drive == "loop":
            self.parts["rhs"] = trace(model.rhs if saturate else model.dynamics, (("x", n), ("u", m)), "rhs")
            self.parts["out"] = trace(model.output, (("x", n),), "out")
            self.parts["uff"] = trace(controller.u_ff, (("r", p),), "uff")
        else:
            self.parts["rhs"] = trace(model.rhs, (("x", n), ("u", m)), "rhs")
            self.parts["proj"] = trace(model.project, (("x", n),), "proj")
        if (drive == "loop" and saturate) or drive == "command":
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        q = self.parts["meas"].n_out
        for name, want in (("rhs", n), ("out", p), ("uff", m), ("sat", m), ("proj", n)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        pi = controller.pi_form() if drive != "u_p" else None
        self.kp, self.ki = pi if pi is not None else (np.zeros(m), np.zeros(m))
        self.source = _augmented_source(self.parts, n, m, p, q, drive, "sat" in self.parts)
        self.module = _module(self.source)
        self.n, self.m, self.q = n, m, q

    def run(self, s_hat, c, u_p, y, L, r0, ff0, Ts, h, n_sub):
        """The innovations ``(B, N, q)``; ``s_hat`` ``(B, n)`` and ``c`` ``(B, m)`` are advanced in place."""
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        res = np.empty((B, N, self.q))
        S, C = f64(s_hat.T), f64(c.T)  # the run axis last
        cs = {k: self.parts[k].consts if k in self.parts else np.zeros(0)
              for k in ("meas", "out", "uff", "sat", "rhs", "proj")}
        self.module.augmented_run(S, C, f64(u_p), f64(y), f64(L), f64(r0), f64(ff0), f64(self.kp), f64(self.ki),
                                  float(Ts), float(h), int(n_sub), cs["meas"], cs["out"], cs["uff"], cs["sat"],
                                  cs["rhs"], cs["proj"], res)
        s_hat[...], c[...] = S.T, C.T
        return res
