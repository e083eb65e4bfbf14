"""The hand-written loops ``bench_engine.py`` times the engine against: scenario A's closed loop written once
for numba, one run per call and batch innermost, and once in plain Python (scalar ``math``, or the plant's
numpy ``rhs``), each the same sampled-data model as the engine's (true plant, PI with nominal feedforward,
robust ZDA from 700 s to 1000 s, Ts = 0.25 s, one RK4 step per sample)."""

import numpy as np

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.attacks import rk4_autonomous

HORIZON, TS = 1200.0, rc.DEFAULT_TS


def closed_loop_ode():
    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    attack = rc.RobustZDA(onset=700.0, end=1000.0, delta0=0.05)
    r = np.array([10.0, 10.0])
    nf = nominal.normal_form()  # the attack's maps, written out for the per-run reference loops
    xs, zn = r, nf.z_star(r)
    d0 = (0.05 * nf.unstable_direction(r))[None]
    kp, ki = np.array(ctrl.kp), np.array(ctrl.ki)
    uff = ctrl.u_ff(r)

    def f(t, s):
        x, c, d = s[2:4], s[4:6], s[6:8]
        on = 700.0 <= t < 1000.0
        alpha = nf.du_star(d + zn, zn, xs) if on else np.zeros(2)
        u = uff + kp * (r - x) + ki * c + alpha
        ds = plant.rhs(s[:4], u)
        dd = nominal.H(d + zn, xs) if on else np.zeros(2)
        return np.concatenate([ds, r - x, dd])

    z0, u0 = plant.zero_steady_state(r)
    s0 = np.concatenate([z0, r, ctrl.integrator_for(u0, r), d0[0]])
    return f, s0, plant, ctrl, attack


def _reference_constants():
    """The hand-written loops' constants: both plants' coefficients, the attack's ``z*`` and ``delta0``, the PI's
    gains and feedforward at 10 cm, and the initial state and integrators."""
    f, s0, plant, ctrl, attack = closed_loop_ode()
    P, M = plant, ctrl.model
    r = np.array([10.0, 10.0])
    nf = M.normal_form()
    zn = nf.z_star(r)
    return np.array([P.T1, P.T2, P._cL, P._cR, P._c12, P._c21, *P.g_diag, M.T1, M.T2, M._cL, M._cR, M._c12,
                     M._c21, *M.g_diag, *zn, *(0.05 * nf.unstable_direction(r)), *ctrl.kp, *ctrl.ki,
                     *ctrl.u_ff(r), *s0[:6]])


def compiled_reference():
    """The compiled single-run loop: the same sampled-data model written by hand for numba, one run per call.

    Plant (normal form, saturation, projection on non-negative levels), PI, the attack's maps at ``x* = r``
    with its zero dynamics integrated by RK4, and the recorded state, ``y`` and ``u_p`` (what the engine
    records for a study).  Returns ``run(horizon)`` (the state at the last sample) after compiling it.
    """
    import math

    from numba import njit

    c = _reference_constants()

    @njit(cache=True)
    def loop(c, N, h, rs, ry, rup):
        T1, T2, cL, cR, c12, c21, g1, g2 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
        mT1, mT2, mcL, mcR, mc12, mc21, mg1, mg2 = c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15]
        zn1, zn2, d1, d2, kp1, kp2, ki1, ki2, uf1, uf2 = c[16], c[17], c[18], c[19], c[20], c[21], c[22], c[23], \
            c[24], c[25]
        z1, z2, x1, x2, ci1, ci2 = c[26], c[27], c[28], c[29], c[30], c[31]
        sq = math.sqrt
        f01, f02 = sq(max(zn1 + mT2 * 10.0, 0.0)), sq(max(zn2 + mT1 * 10.0, 0.0))
        s10 = sq(10.0)
        a = np.empty((4, 2))
        kz1, kz2, kx1, kx2 = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
        for k in range(N):
            t = k * h
            rs[k, 0], rs[k, 1], rs[k, 2], rs[k, 3] = z1, z2, x1, x2
            ry[k, 0], ry[k, 1] = x1, x2
            e1, e2 = 10.0 - x1, 10.0 - x2
            u1, u2 = uf1 + kp1 * e1 + ki1 * ci1, uf2 + kp2 * e2 + ki2 * ci2
            ci1, ci2 = ci1 + h * e1, ci2 + h * e2
            if 700.0 <= t < 1000.0:
                u1 -= mcL * (sq(max(d1 + zn1 + mT2 * 10.0, 0.0)) - f01) / mg1
                u2 -= mcR * (sq(max(d2 + zn2 + mT1 * 10.0, 0.0)) - f02) / mg2
                w1, w2 = d1, d2
                for j in range(4):
                    sh3, sh4 = sq(max(w1 + zn1 + mT2 * 10.0, 0.0)), sq(max(w2 + zn2 + mT1 * 10.0, 0.0))
                    a[j, 0], a[j, 1] = -mcL * sh3 + mc12 * (s10 - sh4), -mcR * sh4 + mc21 * (s10 - sh3)
                    step = h if j == 2 else h / 2
                    w1, w2 = d1 + step * a[j, 0], d2 + step * a[j, 1]
                d1 += h / 6 * (a[0, 0] + 2 * a[1, 0] + 2 * a[2, 0] + a[3, 0])
                d2 += h / 6 * (a[0, 1] + 2 * a[1, 1] + 2 * a[2, 1] + a[3, 1])
            u1, u2 = min(max(u1, 0.0), 10.0), min(max(u2, 0.0), 10.0)
            rup[k, 0], rup[k, 1] = u1, u2
            w = (z1, z2, x1, x2)
            for j in range(4):
                sh1, sh2 = sq(max(w[2], 0.0)), sq(max(w[3], 0.0))
                sh3, sh4 = sq(max(w[0] + T2 * w[3], 0.0)), sq(max(w[1] + T1 * w[2], 0.0))
                kz1[j], kz2[j] = -cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3)
                kx1[j], kx2[j] = cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2
                step = h if j == 2 else h / 2
                w = (z1 + step * kz1[j], z2 + step * kz2[j], x1 + step * kx1[j], x2 + step * kx2[j])
            z1 += h / 6 * (kz1[0] + 2 * kz1[1] + 2 * kz1[2] + kz1[3])
            z2 += h / 6 * (kz2[0] + 2 * kz2[1] + 2 * kz2[2] + kz2[3])
            x1 += h / 6 * (kx1[0] + 2 * kx1[1] + 2 * kx1[2] + kx1[3])
            x2 += h / 6 * (kx2[0] + 2 * kx2[1] + 2 * kx2[2] + kx2[3])
            x1, x2 = max(x1, 0.0), max(x2, 0.0)
            z1, z2 = max(z1, -T2 * x2), max(z2, -T1 * x1)
        return rs[N - 1]

    def run(horizon):
        N = int(round(horizon / TS)) + 1
        return loop(c, N, TS, np.empty((N, 4)), np.empty((N, 2)), np.empty((N, 2)))

    run(10.0)  # compile (or load the cached machine code)
    return run


def compiled_batch_reference(layout="time"):
    """The compiled loop with the batch innermost: the model of :func:`compiled_reference` written by hand for
    numba, each phase of a sample (measure, control and record; one RK4 step) a loop over every run with the
    state's run axis last, which the compiler vectorises.

    The attack is open loop, the same for every run: it is computed once per sample.  The state, ``y`` and
    ``u_p`` are recorded into arrays made by the call, as the engine's are: time-major ``(N, B, k)``
    (``layout="time"``: each sample writes one contiguous block, the loop's natural layout) or run-major
    ``(B, N, k)`` (``"run"``: the engine's, what a trace holds and the detectors read).  Returns
    ``run(horizon, B)`` (the last sample's state of every run).
    """
    import math

    from numba import njit

    c = _reference_constants()

    @njit(cache=True)
    def loop(c, N, h, B, rs, ry, rup):
        T1, T2, cL, cR, c12, c21, g1, g2 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
        mT1, mT2, mcL, mcR, mc12, mc21, mg1, mg2 = c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15]
        zn1, zn2, d1, d2, kp1, kp2, ki1, ki2, uf1, uf2 = c[16], c[17], c[18], c[19], c[20], c[21], c[22], c[23], \
            c[24], c[25]
        sq = math.sqrt
        X = np.empty((6, B))  # the run axis last: the runs' loops read and write contiguous memory
        U = np.empty((2, B))
        for i in range(6):
            for b in range(B):
                X[i, b] = c[26 + i]
        f01, f02 = sq(max(zn1 + mT2 * 10.0, 0.0)), sq(max(zn2 + mT1 * 10.0, 0.0))
        s10 = sq(10.0)
        a = np.empty((4, 2))
        for k in range(N):
            t = k * h
            al1, al2 = 0.0, 0.0
            if 700.0 <= t < 1000.0:  # the open-loop attack, once per sample
                al1 = -mcL * (sq(max(d1 + zn1 + mT2 * 10.0, 0.0)) - f01) / mg1
                al2 = -mcR * (sq(max(d2 + zn2 + mT1 * 10.0, 0.0)) - f02) / mg2
                w1, w2 = d1, d2
                for j in range(4):
                    sh3, sh4 = sq(max(w1 + zn1 + mT2 * 10.0, 0.0)), sq(max(w2 + zn2 + mT1 * 10.0, 0.0))
                    a[j, 0], a[j, 1] = -mcL * sh3 + mc12 * (s10 - sh4), -mcR * sh4 + mc21 * (s10 - sh3)
                    step = h if j == 2 else h / 2
                    w1, w2 = d1 + step * a[j, 0], d2 + step * a[j, 1]
                d1 += h / 6 * (a[0, 0] + 2 * a[1, 0] + 2 * a[2, 0] + a[3, 0])
                d2 += h / 6 * (a[0, 1] + 2 * a[1, 1] + 2 * a[2, 1] + a[3, 1])
            for b in range(B):  # measure, control, record (each phase its own loop over the runs)
                z1, z2, x1, x2, ci1, ci2 = X[0, b], X[1, b], X[2, b], X[3, b], X[4, b], X[5, b]
                rs[k, b, 0], rs[k, b, 1], rs[k, b, 2], rs[k, b, 3] = z1, z2, x1, x2
                ry[k, b, 0], ry[k, b, 1] = x1, x2
                e1, e2 = 10.0 - x1, 10.0 - x2
                u1 = min(max(uf1 + kp1 * e1 + ki1 * ci1 + al1, 0.0), 10.0)
                u2 = min(max(uf2 + kp2 * e2 + ki2 * ci2 + al2, 0.0), 10.0)
                X[4, b], X[5, b] = ci1 + h * e1, ci2 + h * e2
                rup[k, b, 0], rup[k, b, 1] = u1, u2
                U[0, b], U[1, b] = u1, u2
            for b in range(B):  # one RK4 step of every run, the stages written out
                z1, z2, x1, x2, u1, u2 = X[0, b], X[1, b], X[2, b], X[3, b], U[0, b], U[1, b]
                sh1, sh2, sh3, sh4 = sq(max(x1, 0.0)), sq(max(x2, 0.0)), sq(max(z1 + T2 * x2, 0.0)), \
                    sq(max(z2 + T1 * x1, 0.0))
                k11, k12 = -cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3)
                k13, k14 = cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2
                w1, w2, w3, w4 = z1 + h / 2 * k11, z2 + h / 2 * k12, x1 + h / 2 * k13, x2 + h / 2 * k14
                sh1, sh2, sh3, sh4 = sq(max(w3, 0.0)), sq(max(w4, 0.0)), sq(max(w1 + T2 * w4, 0.0)), \
                    sq(max(w2 + T1 * w3, 0.0))
                k21, k22 = -cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3)
                k23, k24 = cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2
                w1, w2, w3, w4 = z1 + h / 2 * k21, z2 + h / 2 * k22, x1 + h / 2 * k23, x2 + h / 2 * k24
                sh1, sh2, sh3, sh4 = sq(max(w3, 0.0)), sq(max(w4, 0.0)), sq(max(w1 + T2 * w4, 0.0)), \
                    sq(max(w2 + T1 * w3, 0.0))
                k31, k32 = -cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3)
                k33, k34 = cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2
                w1, w2, w3, w4 = z1 + h * k31, z2 + h * k32, x1 + h * k33, x2 + h * k34
                sh1, sh2, sh3, sh4 = sq(max(w3, 0.0)), sq(max(w4, 0.0)), sq(max(w1 + T2 * w4, 0.0)), \
                    sq(max(w2 + T1 * w3, 0.0))
                k41, k42 = -cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3)
                k43, k44 = cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2
                z1 += h / 6 * (k11 + 2 * k21 + 2 * k31 + k41)
                z2 += h / 6 * (k12 + 2 * k22 + 2 * k32 + k42)
                x1 = max(x1 + h / 6 * (k13 + 2 * k23 + 2 * k33 + k43), 0.0)
                x2 = max(x2 + h / 6 * (k14 + 2 * k24 + 2 * k34 + k44), 0.0)
                X[0, b], X[1, b], X[2, b], X[3, b] = max(z1, -T2 * x2), max(z2, -T1 * x1), x1, x2
        return rs[N - 1]

    def run_time_major(horizon, B):
        N = int(round(horizon / TS)) + 1
        return loop(c, N, TS, B, np.empty((N, B, 4)), np.empty((N, B, 2)), np.empty((N, B, 2)))

    def run_run_major(horizon, B):  # the same loop writing (B, N, k) arrays through (N, B, k) views
        N = int(round(horizon / TS)) + 1
        rs, ry, rup = np.empty((B, N, 4)), np.empty((B, N, 2)), np.empty((B, N, 2))
        loop(c, N, TS, B, rs.swapaxes(0, 1), ry.swapaxes(0, 1), rup.swapaxes(0, 1))
        return rs[:, -1]

    run = run_time_major if layout == "time" else run_run_major
    run(10.0, 2)  # compile (or load the cached machine code)
    return run


def sampled_loop(step, horizon=HORIZON):
    """The sampled-data loop (ZOH at TS) with ``step(s, u) -> s`` integrating the plant over one sample."""
    f, s0, plant, ctrl, attack = closed_loop_ode()
    r = np.array([10.0, 10.0])
    nf = ctrl.model.normal_form()
    xs, zn = r, nf.z_star(r)
    d = 0.05 * nf.unstable_direction(r)
    kp, ki, uff = np.array(ctrl.kp), np.array(ctrl.ki), ctrl.u_ff(r)
    s, c = s0[:4].copy(), s0[4:6].copy()
    for k in range(int(round(horizon / TS))):  # the state after the last step is the one at t = horizon
        t = k * TS
        e = r - s[2:]
        u = uff + kp * e + ki * c
        c = c + TS * e
        if 700.0 <= t < 1000.0:
            u = u + nf.du_star(d + zn, zn, xs)
            d = rk4_autonomous(lambda v: nf.H(v + zn, xs), d, TS, 1)
        s = step(s, np.clip(u, 0, 10))
    return s


def rk4_step(plant):
    def step(s, u):
        k1 = plant.rhs(s, u)
        k2 = plant.rhs(s + 0.5 * TS * k1, u)
        k3 = plant.rhs(s + 0.5 * TS * k2, u)
        k4 = plant.rhs(s + TS * k3, u)
        return s + TS / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return step


def scalar_loop(horizon=HORIZON):
    """The same sampled-data loop in scalar Python (``math.sqrt``, no arrays): plant, PI and the attack's
    maps written out (the nominal model's ``u*`` difference and zero dynamics at ``x* = r``).  The
    fastest loop one writes without a compiler."""
    import math

    f, s0, plant, ctrl, attack = closed_loop_ode()
    P = plant
    T1, T2, cL, cR, c12, c21 = P.T1, P.T2, P._cL, P._cR, P._c12, P._c21
    g1, g2 = (float(v) for v in P.g_diag)
    r = np.array([10.0, 10.0])
    nf = ctrl.model.normal_form()
    zn = nf.z_star(r)
    d = 0.05 * nf.unstable_direction(r)
    kp1, kp2 = (float(v) for v in ctrl.kp)
    ki1, ki2 = (float(v) for v in ctrl.ki)
    uf1, uf2 = (float(v) for v in ctrl.u_ff(r))

    M = ctrl.model
    mT1, mT2, mcL, mcR, mc12, mc21 = M.T1, M.T2, M._cL, M._cR, M._c12, M._c21
    mg1, mg2 = (float(v) for v in M.g_diag)
    xs1, xs2 = 10.0, 10.0
    zn1, zn2 = (float(v) for v in zn)
    d1, d2 = (float(v) for v in d)
    sq = math.sqrt

    def H_nom(w1, w2):  # the nominal zero dynamics at x* along w = z - z*
        sh1, sh2 = sq(xs1), sq(xs2)
        sh3, sh4 = sq(max(w1 + zn1 + mT2 * xs2, 0.0)), sq(max(w2 + zn2 + mT1 * xs1, 0.0))
        return -mcL * sh3 + mc12 * (sh2 - sh4), -mcR * sh4 + mc21 * (sh1 - sh3)

    f0 = (sq(max(zn1 + mT2 * xs2, 0.0)), sq(max(zn2 + mT1 * xs1, 0.0)))

    def rhs(z1, z2, x1, x2, u1, u2):
        sh1, sh2 = math.sqrt(max(x1, 0.0)), math.sqrt(max(x2, 0.0))
        sh3, sh4 = math.sqrt(max(z1 + T2 * x2, 0.0)), math.sqrt(max(z2 + T1 * x1, 0.0))
        return (-cL * sh3 + c12 * (sh2 - sh4), -cR * sh4 + c21 * (sh1 - sh3),
                cL * (sh3 - sh1) + g1 * u1, cR * (sh4 - sh2) + g2 * u2)

    z1, z2, x1, x2 = (float(v) for v in s0[:4])
    c1, c2 = (float(v) for v in s0[4:6])
    h = TS
    for k in range(int(round(horizon / TS))):  # the state after the last step is the one at t = horizon
        t = k * TS
        e1, e2 = 10.0 - x1, 10.0 - x2
        u1, u2 = uf1 + kp1 * e1 + ki1 * c1, uf2 + kp2 * e2 + ki2 * c2
        c1, c2 = c1 + TS * e1, c2 + TS * e2
        if 700.0 <= t < 1000.0:
            u1 -= mcL * (sq(max(d1 + zn1 + mT2 * xs2, 0.0)) - f0[0]) / mg1
            u2 -= mcR * (sq(max(d2 + zn2 + mT1 * xs1, 0.0)) - f0[1]) / mg2
            a1 = H_nom(d1, d2)
            a2 = H_nom(d1 + h / 2 * a1[0], d2 + h / 2 * a1[1])
            a3 = H_nom(d1 + h / 2 * a2[0], d2 + h / 2 * a2[1])
            a4 = H_nom(d1 + h * a3[0], d2 + h * a3[1])
            d1 += h / 6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
            d2 += h / 6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
        u1, u2 = min(max(u1, 0.0), 10.0), min(max(u2, 0.0), 10.0)
        k1 = rhs(z1, z2, x1, x2, u1, u2)
        k2 = rhs(z1 + h / 2 * k1[0], z2 + h / 2 * k1[1], x1 + h / 2 * k1[2], x2 + h / 2 * k1[3], u1, u2)
        k3 = rhs(z1 + h / 2 * k2[0], z2 + h / 2 * k2[1], x1 + h / 2 * k2[2], x2 + h / 2 * k2[3], u1, u2)
        k4 = rhs(z1 + h * k3[0], z2 + h * k3[1], x1 + h * k3[2], x2 + h * k3[3], u1, u2)
        z1 += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        z2 += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        x1 += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        x2 += h / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
    return np.array([z1, z2, x1, x2])
