"""Recovery: the paper's online-adapted neural network (paper Section IV).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eqs. (updateart), (zr), (upattack).
"""

from __future__ import annotations

import numpy as np

from .attacks import rk4_autonomous

__all__ = ["NNRecovery", "VARIANTS"]

VARIANTS = ("literal", "bias_aware")


class NNRecovery:
    """Online NN estimate ``z_r`` of the attack, subtracted from the plant input.

    Hidden layer ``F_n(w + z*_n, x*)``, output layer ``-G_n^{-1}(. - F_n(z*_n, x*))``:

    ``z_r = phi(w) = -G_n^{-1} (F_n(w + z*_n, x*) - F_n(z*_n, x*))``

    (the same map as the attack, DESIGN.md errata), weights

    ``w' = lambda * J^T e / (||J||^2 + eps) + H_n(w + z*_n, x*)``, ``J = d phi / d w``,

    For this plant ``phi`` is separable (``z_r1`` depends on ``w1`` only,
    ``z_r2`` on ``w2``), so the network is two single-output networks and the
    printed scalar normalisation ``J / |J|^2`` applies per channel
    (``norm="channel"``, default: ``w_i' = lam e_i / J_ii + H_n,i``).
    ``norm="frobenius"`` divides both channels by ``J11^2 + J22^2``; at the
    paper's nominal model (``h4 = 0.2 cm``, so ``J22 >> J11``) this starves
    channel 1 and the weights follow the unstable nominal zero dynamics
    once the attack stops.
    ``w = 0`` until the paired alarm goes off; from then on (per run) the
    weights adapt and ``z_r`` is subtracted from the plant input.

    Parameters
    ----------
    lam : float
        Learning rate lambda [1/s].
    variant : {"literal", "bias_aware"}
        ``literal``: ``e = u_p - u_mc`` exactly as printed
        (``alpha - z_r + u_c - u_mc``).  ``bias_aware``: ``e = u_p - u_mc - b``
        with ``b`` the residual's commissioning baseline (the alarm's), so the
        model-mismatch bias of the residual is not learned as attack.
    x_star_window : float
        The defender's operating point ``x*`` is the mean measured output over
        this many seconds before the alarm [s].
    h_min : float
        Smallest nominal upper-tank level used in ``J`` [cm].  Where the NN's
        nominal tank is empty ``phi`` is flat and ``1/J`` vanishes, which
        would freeze the weights; evaluating ``J`` no lower than ``h_min``
        keeps them moving.
    eps : float
        Regulariser of the normalisation.
    """

    def __init__(self, lam=1.0, variant="bias_aware", norm="channel", x_star_window=20.0, h_min=0.05, eps=1e-9):
        if variant not in VARIANTS:
            raise ValueError(f"mitigation.variant must be one of {list(VARIANTS)} (got {variant!r})")
        if not lam > 0:
            raise ValueError(f"mitigation.lam must be > 0 (got {lam!r})")
        if norm not in ("channel", "frobenius"):
            raise ValueError(f"mitigation.norm must be 'channel' or 'frobenius' (got {norm!r})")
        self.lam = lam
        self.variant = variant
        self.norm = norm
        self.h_min = h_min
        self.x_star_window = x_star_window
        self.eps = eps

    def __repr__(self):
        return (f"NNRecovery(lam={self.lam!r}, variant={self.variant!r}, norm={self.norm!r}, "
                f"x_star_window={self.x_star_window!r}, h_min={self.h_min!r})")

    def reset(self, model, Ts, n_runs, n_sub=2):
        self.model_ = model
        self.Ts_ = Ts
        self.n_sub_ = n_sub
        B = n_runs
        self.w_ = np.zeros((B, 2))
        self.active_ = np.zeros(B, dtype=bool)
        self.x_star_ = np.full((B, 2), np.nan)
        self.z_n_ = np.zeros((B, 2))
        self.bias_ = np.zeros((B, 2))
        n_hist = max(1, int(round(self.x_star_window / Ts)))
        self._yhist = np.full((n_hist, B, 2), np.nan)
        self._k = 0
        return self

    def phi(self, w):
        """NN output ``z_r`` for weights ``w`` (per run)."""
        m = self.model_
        dF = m.F(w + self.z_n_, self.x_star_) - m.F(self.z_n_, self.x_star_)
        return np.where(self.active_[:, None], -dF / m.g_diag, 0.0)

    def output(self):
        """Current recovery signal ``z_r`` ``(B, 2)`` (zero where not switched on)."""
        if not self.active_.any():
            return np.zeros_like(self.w_)
        return self.phi(self.w_)

    def switch_on(self, mask, baseline):
        """Switch on the runs in ``mask`` (boolean ``(B,)``) with residual baseline ``baseline``."""
        new = mask & ~self.active_
        if not new.any():
            return
        x_star = np.nanmean(self._yhist[:, new, :], axis=0)
        x_star = np.maximum(x_star, 1e-3)
        self.x_star_[new] = x_star
        z_n, _ = self.model_.steady_state(x_star)
        self.z_n_[new] = z_n
        self.w_[new] = 0.0
        if self.variant == "bias_aware" and baseline is not None:
            self.bias_[new] = baseline[new]
        self.active_ |= new

    def observe(self, y):
        """Record the measured output (for the defender's ``x*``)."""
        self._yhist[self._k % len(self._yhist)] = y
        self._k += 1

    def update(self, residual):
        """Adapt the weights over one sample with the residual ``u_p - u_mc`` held."""
        act = self.active_
        if not act.any():
            return
        m = self.model_
        e = residual - self.bias_
        xs = self.x_star_[act]
        zn = self.z_n_[act]
        ea = e[act]
        lam, eps = self.lam, self.eps
        per_channel = self.norm == "channel"

        def f(w):
            J = -m.dF_dz(w + zn, xs, h_min=self.h_min) / m.g_diag  # diagonal of d phi / d w
            norm2 = J * J if per_channel else np.sum(J * J, axis=1, keepdims=True)
            return lam * J * ea / (norm2 + eps) + m.H(w + zn, xs)

        self.w_[act] = rk4_autonomous(f, self.w_[act], self.Ts_ / self.n_sub_, self.n_sub_)
