"""The paper's recovery: an online-adapted neural network that learns the attack from the residual and cancels it."""

from __future__ import annotations

import numpy as np

from ..attacks import rk4_autonomous
from ..base import Param
from ..mitigation import SWITCHES, VARIANTS, Mitigator


class NNRecovery(Mitigator):
    """Online NN estimate ``z_r`` of the attack, subtracted from the plant input.

    Hidden layer ``F_n(w + z*_n, x*)``, output layer ``-G_n^{-1}(. - F_n(z*_n, x*))``:

    ``z_r = phi(w) = -G_n^{-1} (F_n(w + z*_n, x*) - F_n(z*_n, x*))``

    (the same map as the attack, see the README's errata; in general
    ``phi(w) = u*_n(w + z*_n, x*) - u*_n(z*_n, x*)`` from the model's
    normal form), weights

    ``w' = lambda * J^T e / (||J||^2 + eps) + H_n(w + z*_n, x*)``, ``J = d phi / d w``,

    For the four-tank ``phi`` is separable (``z_r1`` depends on ``w1`` only,
    ``z_r2`` on ``w2``), so the network is two single-output networks and the
    printed scalar normalisation ``J / |J|^2`` applies per channel
    (``norm="channel"``, default: ``w_i' = lam e_i / J_ii + H_n,i``).  For a
    plant whose ``phi`` is not separable, ``"channel"`` is the damped
    pseudo-inverse ``J^T (J J^T + eps I)^{-1}``, which is the same rule when
    ``J`` is diagonal.  ``norm="frobenius"`` divides both channels by
    ``J11^2 + J22^2``; at the paper's nominal model (``h4 = 0.2 cm``, so
    ``J22 >> J11``) this starves channel 1 and the weights follow the
    unstable nominal zero dynamics once the attack stops.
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
        ``pi_aware``: ``e = u_p - u_mc - b - (u_c - u_c(switch-on))``: the
        loop's own controller output is the defender's signal, and removing
        its change since the switch-on keeps the NN from cancelling the PI's
        integral action (which ``bias_aware`` does once the attack stops:
        ``u_c`` and ``z_r`` then drift together).
    norm : {"channel", "frobenius"}
        Normalisation of the weight update: per channel (pseudo-inverse of ``J``) or by its
        Frobenius norm.
    x_star_window : float
        The defender's operating point ``x*`` is the mean measured output over
        this many seconds before the alarm [s].
    h_min : float, optional
        Margin passed to the normal form's Jacobian (default: the plant's
        ``study_defaults["mitigators.h_min"]``): for the four-tank the
        smallest nominal upper-tank level used in ``J`` [cm].  Where the NN's
        nominal tank is empty ``phi`` is flat and ``1/J`` vanishes, which
        would freeze the weights; evaluating ``J`` no lower than ``h_min``
        keeps them moving.
    eps : float
        Regulariser of the normalisation.
    switch : {"alarm", "onset", "always"}
        When the recovery starts (``"onset"`` is an oracle switch).
    """

    #: the name tables and figures show
    display_name = "NN recovery"

    parameters = {
        "lam": Param(1.0, "learning rate lambda", unit="1/s", low=0, low_open=True),
        "variant": Param("bias_aware", "error e = u_p - u_mc as printed, minus the alarm's commissioning baseline, "
                         "or also minus the PI's change since the switch-on", choices=VARIANTS),
        "norm": Param("channel", "normalisation of the weight update: per channel (pseudo-inverse) or Frobenius",
                      choices=("channel", "frobenius")),
        "x_star_window": Param(20.0, "x* is the mean measured output over this long before the alarm", unit="s",
                               low=0, low_open=True),
        "h_min": Param(None, "margin of the Jacobian d phi/d w from the boundary of the plant's region (four-tank: "
                       "smallest upper level used; default: the plant's study_defaults)", unit="state units", low=0,
                       low_open=True, type="number"),
        "eps": Param(1e-9, "regulariser of the normalisation", low=0, low_open=True),
        "switch": Param("alarm", "when the recovery starts (onset: an oracle switch)", choices=SWITCHES),
    }

    def skip(self, model):
        """Without ``h_min`` given, the plant must declare its margin (``study_defaults["mitigators.h_min"]``)."""
        if self.h_min is None and "mitigators.h_min" not in type(model).study_defaults:
            return (f"NNRecovery needs the margin h_min from the plant; {type(model).__name__} declares none "
                    "(study_defaults['mitigators.h_min'])")
        return None

    def run_info(self):
        """The operating point ``x*`` each run's recovery took at its alarm, ``{"nn_x_star": (B, p)}``."""
        x = getattr(self, "x_star_", None)
        return {} if x is None else {"nn_x_star": np.array(x, copy=True)}

    def _reset(self, setup, rng):
        if self.variant not in VARIANTS:
            raise ValueError(f"mitigation.variant must be one of {list(VARIANTS)} (got {self.variant!r})")
        if not self.lam > 0:
            raise ValueError(f"mitigation.lam must be > 0 (got {self.lam!r})")
        if self.norm not in ("channel", "frobenius"):
            raise ValueError(f"mitigation.norm must be 'channel' or 'frobenius' (got {self.norm!r})")
        from rzda_compare.control import PIController

        if not isinstance(setup.controller, PIController):
            raise ValueError(f"NNRecovery learns the attack from the nominal residual u_p - u_mc, which tends to the "
                             f"attack in the paper's PI loop; with {type(setup.controller).__name__} it need not (on "
                             "Park et al.'s hydro turbine the residual takes the opposite sign and the recovery "
                             "diverges), so it is refused")
        self.model_ = setup.model
        self.nf_ = setup.model.normal_form()
        self.Ts_ = setup.Ts
        self.n_sub_ = setup.n_sub
        B = setup.n_runs
        Ts = setup.Ts
        nz, p, m = self.nf_.n_z, setup.model.n_outputs, setup.model.n_inputs
        self.w_ = np.zeros((B, nz))
        self.x_star_ = np.full((B, p), np.nan)
        self.z_n_ = np.zeros((B, nz))
        self.bias_ = np.zeros((B, m))
        self.u_c0_ = np.zeros((B, m))
        n_hist = max(1, int(round(self.x_star_window / Ts)))
        self._yhist = np.full((n_hist, B, p), np.nan)
        self._k = 0
        self._flow = None  # the weights' flow compiled at the first update (False: it cannot be)
        self._backend = setup.backend

    def _weight_rate(self, w, ea, zn, xs):
        """``w'`` of a separable network: ``lam J e / (|J|^2 + eps) + H_n(w + z*_n, x*)`` (runs on the last axis)."""
        nf = self.nf_
        J = nf.du_star_dz_diag(w + zn, xs, margin=self.h_min)  # diagonal of d phi / d w
        norm2 = J * J if self.norm == "channel" else np.sum(J * J, axis=-1, keepdims=True)
        return self.lam * J * ea / (norm2 + self.eps) + nf.H(w + zn, xs)

    def _compiled_step(self, w, ea, zn, xs):
        """The weights after one sample on the compiled back end, or ``None`` where it does not apply."""
        if self._flow is None:
            self._flow = False
            if self._backend == "compiled" and self.nf_.separable:
                from ..compiled import flow

                m, nz = ea.shape[1], zn.shape[1]

                def rate(w, v):
                    return self._weight_rate(w, v[:m], v[m:m + nz], v[m + nz:])

                self._flow = flow(rate, nz, m + nz + xs.shape[1], what=None) or False
        if self._flow is False:
            return None
        return self._flow.step(w, np.concatenate([ea, zn, xs], axis=1), self.Ts_ / self.n_sub_, self.n_sub_)

    def phi(self, w):
        """NN output ``z_r`` for weights ``w`` (per run)."""
        zr = self.nf_.du_star(w + self.z_n_, self.z_n_, self.x_star_)
        return np.where(self.active_[:, None], zr, 0.0)

    def _switch_on(self, new, baseline):
        """Switch on the runs in ``new`` with the alarm's residual baseline."""
        x_star = np.nanmean(self._yhist[:, new, :], axis=0)
        x_star = np.maximum(x_star, self.model_.y_min + 1e-3)
        self.x_star_[new] = x_star
        self.z_n_[new] = self.nf_.z_star(x_star)
        self.w_[new] = 0.0
        if self.variant in ("bias_aware", "pi_aware") and baseline is not None:
            self.bias_[new] = baseline[new]
        if self.variant == "pi_aware":
            if self.u_c_ is None:
                raise ValueError("NNRecovery(variant='pi_aware') needs the controller output u_c in update()")
            self.u_c0_[new] = self.u_c_[new]

    def _observe(self, y):
        """Record the measured output (for the defender's ``x*``)."""
        self._yhist[self._k % len(self._yhist)] = y
        self._k += 1

    def _update(self, y, residual):
        """Adapt the weights over one sample with the residual ``u_p - u_mc`` held; the next output."""
        act = self.active_
        if not act.any():
            return np.zeros((self.w_.shape[0], self.model_.n_inputs))
        nf = self.nf_
        e = residual - self.bias_
        if self.variant == "pi_aware":
            e = e - (self.u_c_ - self.u_c0_)
        xs = self.x_star_[act]
        zn = self.z_n_[act]
        ea = e[act]
        lam, eps = self.lam, self.eps
        per_channel = self.norm == "channel"

        if nf.separable:
            w_next = self._compiled_step(self.w_[act], ea, zn, xs)
            if w_next is not None:
                self.w_[act] = w_next
                return self.phi(self.w_)

            def f(w):
                return self._weight_rate(w, ea, zn, xs)
        else:
            def f(w):
                J = nf.du_star_dz(w + zn, xs, margin=self.h_min)  # (b, m, n_z)
                Jt = np.swapaxes(J, 1, 2)
                if per_channel:  # damped pseudo-inverse
                    JJ = J @ Jt + eps * np.eye(J.shape[1])
                    step = (Jt @ np.linalg.solve(JJ, ea[..., None]))[..., 0]
                else:
                    step = (Jt @ ea[..., None])[..., 0] / (np.sum(J * J, axis=(1, 2))[:, None] + eps)
                return lam * step + nf.H(w + zn, xs)

        self.w_[act] = rk4_autonomous(f, self.w_[act], self.Ts_ / self.n_sub_, self.n_sub_)
        return self.phi(self.w_)
