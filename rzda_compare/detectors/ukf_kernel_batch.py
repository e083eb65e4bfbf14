"""The batch-innermost form of the unscented Kalman filter's compiled kernel
(:mod:`rzda_compare.detectors.ukf_kernel`): each phase of a sample over every run in turn, the runs' loop
innermost so that the compiler vectorises it; every run's operations those of the run-by-run kernel, in the same
order (the two are equal bit for bit, tested)."""

from __future__ import annotations

from rzda_compare.compiled.codegen import _consts, _each, _emit, _rk4_block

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
