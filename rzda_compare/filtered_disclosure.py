"""The filtered disclosure form of the robust zero-dynamics attack (Park et al., IEEE TAC 2019): the attack is the
state of a filter towards the input that makes the output follow the nominal model with the attacker's zero state;
at relative degree one on closed forms, at any relative degree on a linear model."""

from __future__ import annotations

import numpy as np

from .attacks import Attack, RobustZDA, rk4_autonomous
from .base import Param
from .disclosure_attack import DisclosureZDA
from .disclosure_kernel import filtered_disclosure_kernel
from .numerical_normal_form import _jvp

__all__ = ["FilteredDisclosureZDA"]


class FilteredDisclosureZDA(DisclosureZDA):
    """The filtered disclosure form of the robust ZDA (Park et al., IEEE TAC 2019), at relative degree one.

    In Park et al.'s construction (``Power_system_RZA.slx`` of their simulation, blocks ``zna-dynamics`` and
    ``pa-dynamics``) the attack itself is the state of a filter, not a zero-dynamics input plus a correction.
    At relative degree one, per output channel, with ``K = (alpha0 / tau) G_n^{-1}`` (``G_n = L_g h``, constant
    and diagonal):

        ``z_a' = H_n(z_a, y)``                                  (the nominal zero dynamics, driven by ``y``)
        ``q'   = -(alpha0 / tau) (q - K y - u_p) + K (F_n(z_a, y) + d_0)``
        ``alpha = q - K y``

    so that ``alpha' = -(alpha0 / tau) (alpha - u_p + G_n^{-1} (y' - F_n(z_a, y) - d_0))``: a first-order
    low-pass (time constant ``tau / alpha0``) towards the input that makes the true output follow the nominal
    model with the attacker's zero state ``z_a`` in place of the plant's.  Its linear case is Park et al.'s
    ``pa-dynamics`` with ``r = 1`` (``A2 = 0``, ``C2 = 1``, ``Delta = tau``).  ``d_0`` is the discrepancy of the
    loop at rest, as in :class:`DisclosureZDA` (Park et al. work in deviation coordinates, where it is zero;
    in the absolute coordinates of a nonlinear plant under mismatch it is not); the filter starts at
    ``alpha = 0``.  Park et al.'s smooth saturation at ``±20000`` never acts at these input levels and is
    left out.  ``z_a`` starts at ``z*_n - delta0``: the attack is a feedback on ``z_a - z``, whose unstable
    part grows from ``-delta0``, so the plant leaves ``z*`` the way the robust ZDA with the same ``delta0``
    sends it (Park et al. likewise start the copy at ``zna0 = -za0``).

    **Any relative degree, on a linear model.**  On a model without closed forms that is linear
    (:attr:`~rzda_compare.plant.Plant.linear`) with the same relative degree ``r`` on every output, the attack
    is Park et al.'s construction itself, derived from the generic normal form: with the nominal output
    dynamics ``y^(r) = Psi z + sum_k Phi_k y^(k) + A_n u`` (``k < r``) and the zero dynamics
    ``z' = S z + G y``,

        ``z_a' = S z_a + G y``,
        ``alpha = Q(s) [u_p + A_n^-1 (Psi z_a + Phi_0 y + d_0)] - A_n^-1 Q(s) [(s^r - sum_(k>=1) Phi_k s^k) y]``,

    ``Q(s) = alpha_0 / ((tau s)^r + alpha_(r-1) (tau s)^(r-1) + ... + alpha_0)``: the low-pass of order ``r``
    towards ``u_p - A_n^-1 (y^(r) - Psi z_a - sum_k Phi_k y^(k))``, the input that makes the output follow
    the nominal model with the attacker's zero state in place of the plant's.  At ``r = 2`` this is
    ``zna-dynamics`` and ``pa-dynamics`` of Park et al.'s ``Power_system_RZA.slx`` (their ``phin1``,
    ``phin2``, ``psin``, ``gn``).  The filters and the copy are linear; they run at the sample period by
    their exact discretisation with ``u_p`` held over the sample, as it is, and ``y`` linear between its
    samples: the attacker reads both at the samples and steps its filters when the next ``y`` arrives (``alpha``
    is the small difference of two filtered signals of the size of the input, so holding ``y`` over the
    sample instead costs most of its accuracy at millisecond filter constants).  The filters start at rest for
    the inputs at the onset with the copy at ``z*_n``, from where the copy moves to ``z*_n - delta0`` (Park
    et al.'s zero initial states and ``zna0``).  A model whose zero dynamics depend on the output's
    derivatives, or a nonlinear model without closed forms, is refused with the reason.

    Parameters
    ----------
    tau : float
        Filter constant [s]; at relative degree one in a loop sampled at ``Ts`` it must stay well above ``Ts``
        (Park et al.'s 0.001–0.05 s go with their continuous-time simulation).
    alpha0 : float
        The filter polynomial's coefficient at relative degree one (``s + alpha0``; Park et al.: 1).
    alpha : sequence of floats, optional
        The coefficients ``alpha_(r-1), ..., alpha_0`` of the filter polynomial at relative degree ``r`` (a
        Hurwitz polynomial); default those of ``(s + 1)^(r - 1) (s + alpha0)`` (Park et al.: ``[2, 1]``).
    tau_gain : float, optional
        Linear form only: the filter constant in the output's direct feedthrough ``alpha_0 / (A_n tau^r)``
        (their block ``Gain``); default ``tau``.  Park et al.'s ``Power_system_RZA_tau.slx`` wires the global
        ``tau = 1 ms`` there for each of its three filter constants, so its ``tau = 5 ms`` curve is this
        attack with ``tau_gain = 0.001``; with a consistent gain the attack holds the output much longer.
    onset, end, delta0, x_star, observe_window
        As :class:`DisclosureZDA` (``drive`` is the measured output).
    """

    parameters = {**{k: v for k, v in DisclosureZDA.parameters.items() if k != "drive"},
                  "alpha0": Param(1.0, "coefficient of the filter polynomial s + alpha0", low=0, low_open=True),
                  "alpha": Param(None, "coefficients alpha_(r-1), ..., alpha_0 of the filter polynomial at "
                                 "relative degree r (default: (s + 1)^(r-1) (s + alpha0))", type="numbers",
                                 nullable=True),
                  "tau_gain": Param(None, "linear form: the filter constant in the output's feedthrough "
                                    "alpha_0 / (A_n tau^r) (default tau; Park et al.'s tau-sweep model wires 1 ms "
                                    "there for every tau)", unit="s", type="number", low=0, low_open=True,
                                    nullable=True)}
    drive = "output"

    @staticmethod
    def _missing(model):
        if model.F is not None and model.H is not None and model.g_diag is not None:
            return None
        rd = tuple(model.relative_degree or (1,) * model.n_outputs)
        if not getattr(model, "linear", False):
            return (f"FilteredDisclosureZDA needs the output dynamics F and a constant diagonal L_g h (g_diag) of "
                    f"the model in closed form (Plant.F, Plant.H, Plant.g_diag), or a linear model "
                    f"(Plant.linear); {model.name} has neither")
        if len(set(rd)) != 1:
            return (f"FilteredDisclosureZDA on a linear model needs the same relative degree on every output "
                    f"({model.name} has {rd})")
        return None

    def _linear(self):
        return self.setup_.model.F is None

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        if not (np.isfinite(self.alpha0) and self.alpha0 > 0):
            raise ValueError(f"attack.alpha0 must be > 0 (got {self.alpha0!r})")
        self.q_ = None
        self.lin_ = None
        self.pending_ = None
        if self._linear():
            r = self.nf_.relative_degree[0]
            coef = self._coefficients(r)
            roots = np.roots(np.concatenate([[1.0], coef]))
            if not np.all(roots.real < 0):
                raise ValueError(f"attack.alpha = {list(coef)} is not a Hurwitz polynomial's coefficients (roots "
                                 f"{np.round(roots, 4).tolist()})")

    def _coefficients(self, r):
        if self.alpha is None:
            return np.polymul(np.poly(-np.ones(r - 1)) if r > 1 else [1.0], [1.0, float(self.alpha0)])[1:]
        coef = np.asarray(self.alpha, float)
        if coef.shape != (r,) or not np.all(np.isfinite(coef)):
            raise ValueError(f"attack.alpha must be {r} finite numbers at relative degree {r} (got {self.alpha!r})")
        return coef

    # --- the linear form at any relative degree (Park et al.'s zna- and pa-dynamics) ------------------------------
    def _build_linear(self, x_star, u_bar):
        """The discrete linear system of the copy and the filters, state ``(z_a, filter states)``, inputs
        ``(u_p, y)``, output ``alpha``; and its state at rest for the inputs at the onset."""
        import control as ct
        from scipy.linalg import expm

        nf, st = self.nf_, self.setup_
        m = st.model
        n_z, p = nf.n_z, m.n_outputs
        r = nf.relative_degree[0]
        xs = np.asarray(x_star, float)
        z_n = nf.z_star(xs)
        held = nf._held(xs)
        x0 = nf.state_of(z_n, held)
        A_n = nf.decoupling(x0)
        A_inv = np.linalg.inv(A_n)

        def b(z, xi):
            return nf.drift(nf.state_of(z, xi))

        b0 = b(z_n, held)
        Psi = np.stack([b(z_n + e, held) - b0 for e in np.eye(n_z)], axis=-1) if n_z else np.zeros((p, 0))
        # Phi_k: the output dynamics' coefficient of the k-th derivative of each output
        Phi = np.zeros((r, p, p))
        for i in range(p):
            for k in range(r):
                d = np.zeros_like(held)
                d[i * r + k] = 1.0
                Phi[k][:, i] = b(z_n, held + d) - b0
        H0 = nf._H_general(z_n, xs)
        S = np.stack([nf._H_general(z_n + e, xs) - H0 for e in np.eye(n_z)], axis=-1) if n_z else np.zeros((0, 0))
        G = np.stack([nf._H_general(z_n, xs + e) - H0 for e in np.eye(p)], axis=-1) if n_z else np.zeros((0, p))
        for k in range(1, r):  # the copy is driven by y alone: the zero dynamics must not read its derivatives
            for i in range(p):
                d = np.zeros_like(held)
                d[i * r + k] = 1.0
                zdot = _zero_rate(nf, nf.state_of(z_n, held + d), A_inv)
                if np.max(np.abs(zdot - H0)) > 1e-8 * (1.0 + np.max(np.abs(S)) + np.max(np.abs(G))):
                    raise ValueError(f"FilteredDisclosureZDA: the zero dynamics of {m.name} in its zero coordinates "
                                     f"depend on derivative {k} of output {m.outputs[i].name}; the attacker's copy is "
                                     "driven by the output alone (choose Byrnes–Isidori zero coordinates)")
        tau, coef = float(self.tau), self._coefficients(r)
        den = np.concatenate([[tau ** r], coef * tau ** np.arange(r - 1, -1, -1)])
        a0 = coef[-1]
        Qss = ct.ss(ct.tf([a0], den))
        Aq, Bq, Cq = (np.atleast_2d(np.asarray(M, float)) for M in (Qss.A, Qss.B, Qss.C))
        # Q(s) (s^r - sum_k Phi_k s^k) y, one p x p transfer matrix
        nums = [[np.polymul([a0], np.concatenate([[1.0 if i == j else 0.0],
                                                   [-Phi[k][i, j] for k in range(r - 1, 0, -1)], [0.0]]))
                 for j in range(p)] for i in range(p)]
        Nss = ct.ss(ct.tf(nums, [[den] * p for _ in range(p)]))
        An_, Bn_, Cn_, Dn_ = (np.atleast_2d(np.asarray(M, float)) for M in (Nss.A, Nss.B, Nss.C, Nss.D))
        if self.tau_gain is not None:  # the feedthrough a0 / tau^r with another filter constant (as wired)
            Dn_ = Dn_ * (tau / float(self.tau_gain)) ** r
        eye = np.eye(p)
        AQ, BQ, CQ = np.kron(eye, Aq), np.kron(eye, Bq), np.kron(eye, Cq)
        n1 = AQ.shape[0]
        # the rest discrepancy d0 = -b(z*_n, x*) - A_n u_bar, one per run (each run's own average of u_p)
        u_bar = np.zeros((st.n_runs, p)) if u_bar is None else np.broadcast_to(np.asarray(u_bar, float),
                                                                                (st.n_runs, p))
        self.d0_ = -b0 - u_bar @ A_n.T
        nN = An_.shape[0]
        # state s = (z_a, q1, q2); inputs v = (u_p, y, d0, 1); w1 = u_p + A_n^-1 (Psi z_a + Phi_0 y + d0)
        n = n_z + n1 + nN
        A = np.zeros((n, n))
        Bv = np.zeros((n, 3 * p + 1))
        A[:n_z, :n_z] = S
        Bv[:n_z, p:2 * p] = G
        Bv[:n_z, -1] = H0 - S @ z_n - G @ xs  # the affine offset of the zero dynamics
        A[n_z:n_z + n1, :n_z] = BQ @ A_inv @ Psi
        A[n_z:n_z + n1, n_z:n_z + n1] = AQ
        Bv[n_z:n_z + n1, :p] = BQ
        Bv[n_z:n_z + n1, p:2 * p] = BQ @ A_inv @ Phi[0]
        Bv[n_z:n_z + n1, 2 * p:3 * p] = BQ @ A_inv
        Bv[n_z:n_z + n1, -1] = BQ @ A_inv @ (b0 - Psi @ z_n - Phi[0] @ xs)
        A[n_z + n1:, n_z + n1:] = An_
        Bv[n_z + n1:, p:2 * p] = Bn_
        C = np.zeros((p, n))
        C[:, n_z:n_z + n1] = CQ
        C[:, n_z + n1:] = -A_inv @ Cn_
        Dy = -A_inv @ Dn_
        # exact discretisation with u_p (and d0) held over the sample, as they are, and y linear between its
        # samples: the augmented state (s, u_p, y, y', d0, 1) with y'' = 0
        Ts = st.Ts
        k = n + 4 * p + 1
        M = np.zeros((k, k))
        M[:n, :n] = A
        M[:n, n:n + p] = Bv[:, :p]
        M[:n, n + p:n + 2 * p] = Bv[:, p:2 * p]
        M[:n, n + 3 * p:n + 4 * p] = Bv[:, 2 * p:3 * p]
        M[:n, -1] = Bv[:, -1]
        M[n + p:n + 2 * p, n + 2 * p:n + 3 * p] = np.eye(p)
        E = expm(M * Ts)
        self.lin_ = {"Ad": E[:n, :n], "Bu": E[:n, n:n + p], "By": E[:n, n + p:n + 2 * p],
                     "Bs": E[:n, n + 2 * p:n + 3 * p] / Ts, "Bd": E[:n, n + 3 * p:n + 4 * p], "B1": E[:n, -1],
                     "C": C, "Dy": Dy, "A": A, "B": Bv, "n_z": n_z, "z_n": z_n, "b0": b0, "A_n": A_n}
        return self.lin_

    def kernel(self, ctx):
        """The linear form compiled (:func:`~rzda_compare.disclosure_kernel.filtered_disclosure_kernel`): the
        average before the onset, the filters at rest at the onset, their exact steps after; ``None`` for the
        closed-form (nonlinear) form or a subclass that changes a step."""
        own = {"_alpha": FilteredDisclosureZDA, "_advance": FilteredDisclosureZDA,
               "_advance_linear": FilteredDisclosureZDA, "_build_linear": FilteredDisclosureZDA,
               "_linear_rest": FilteredDisclosureZDA, "_observe": DisclosureZDA, "_start": DisclosureZDA,
               "_watch": Attack, "signal": Attack, "advance": Attack, "active": Attack, "sensor_signal": Attack,
               "_delta0": RobustZDA, "kernel": FilteredDisclosureZDA}
        if any(getattr(type(self), n) is not getattr(cls, n) for n, cls in own.items()):
            return None
        return filtered_disclosure_kernel(self, ctx)

    def _linear_rest(self, u_p, y, z_a):
        """Filter states at rest for inputs ``(u_p, y)`` held, with the copy at ``z_a``."""
        L = self.lin_
        n_z, A, Bv = L["n_z"], L["A"], L["B"]
        v = np.concatenate([u_p, y, self.d0_, np.ones((u_p.shape[0], 1))], axis=1)
        rhs = -(v @ Bv[n_z:].T + z_a @ A[n_z:, :n_z].T)
        sol = np.linalg.solve(A[n_z:, n_z:], rhs.T).T
        return np.concatenate([z_a, sol], axis=1)

    def _gain(self):
        return (float(self.alpha0) / float(self.tau)) / self.setup_.model.g_diag

    def _alpha(self, y):
        if self.q_ is None:  # the onset sample: the filter starts at alpha = 0
            return np.zeros_like(np.asarray(y, float))
        if self.lin_ is not None:
            L, y = self.lin_, np.asarray(y, float)
            if self.pending_ is not None:  # finish the last sample's step now that y at its end is known
                u_p, y0 = self.pending_
                self.pending_ = None
                self.q_ = (self.q_ @ L["Ad"].T + u_p @ L["Bu"].T + y0 @ L["By"].T + (y - y0) @ L["Bs"].T
                           + self.d0_ @ L["Bd"].T + L["B1"])
                self.delta_ = self.q_[:, :L["n_z"]] - self.z_n_
            # alpha reads y (and the state); u_p enters the state only, so there is no algebraic loop
            return self.q_ @ L["C"].T + y @ L["Dy"].T
        return self.q_ - self._gain() * y

    def _advance(self, y, u_p):
        if self._linear():
            return self._advance_linear(np.asarray(y, float), np.asarray(u_p, float))
        m, st = self.setup_.model, self.setup_
        z_n, xs = self.z_n_, self.x_star_
        y, u_p = np.asarray(y, float), np.asarray(u_p, float)
        K, a0 = self._gain(), float(self.alpha0) / float(self.tau)
        if self.d0_ is None:  # the discrepancy at rest, from what the attacker saw before the onset
            u_bar = u_p if self.u_bar_ is None else self.u_bar_
            self.d0_ = -m.F(z_n, np.broadcast_to(xs, y.shape)) - m.g_diag * u_bar
            self.q_ = K * y  # alpha = 0 at the onset
            # the copy starts on the other side of z*_n (Park et al.: zna0 = -za0): the plant's zero state then
            # leaves z* the way the robust ZDA with the same delta0 sends it
            self.delta_ = -self.delta_
        n = self.delta_.shape[1]
        d0 = self.d0_

        def f(s):
            d, q = s[:, :n], s[:, n:]
            return np.concatenate([m.H(d + z_n, y), -a0 * (q - K * y - u_p) + K * (m.F(d + z_n, y) + d0)], axis=1)

        s = rk4_autonomous(f, np.concatenate([self.delta_, self.q_], axis=1), st.Ts / st.n_sub, st.n_sub)
        self.delta_, self.q_ = s[:, :n], s[:, n:]

    def _advance_linear(self, y, u_p):
        if self.q_ is None:
            # the onset: the filters at rest for what the attacker sees with its copy at z*_n (Park et al.'s zero
            # initial states in deviation coordinates), then the copy moves to z*_n - delta0
            u_bar = u_p if self.u_bar_ is None else self.u_bar_
            self._build_linear(self.x_star_, u_bar)
            at_z_n = np.broadcast_to(self.z_n_, self.delta_.shape)
            rest = self._linear_rest(np.broadcast_to(u_bar, u_p.shape), y, at_z_n)
            rest[:, :self.delta_.shape[1]] = self.z_n_ - self.delta_
            self.q_ = rest
        self.pending_ = (u_p.copy(), y.copy())  # stepped at the next sample, with y linear in between


def _zero_rate(nf, x, A_inv):
    """``z'`` at state ``x`` under the input that holds the output's ``r``-th derivative at zero."""
    u = -A_inv @ nf.drift(x)
    return np.asarray(_jvp(nf.zero_coordinates, x, nf.plant.dynamics(x, u)))
