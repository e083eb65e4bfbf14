"""Mitigation: the mitigator contract, the paper's online-adapted NN recovery, and a resilient baseline.

A mitigator follows the detector contract's shape: hyperparameters in
``__init__`` (``get_params``, ``clone``, ``repr``), ``reset(setup, *,
seed=None)`` builds the run state from a :class:`MitigatorSetup`, and
``update(y, residual, alarm, baseline)`` takes one sample for the batch and
returns the correction ``(B, m)`` (input units) subtracted from the plant input at the
next sample.  It is switched on per run by the paired detector's alarm
(``switch="alarm"``), at the attack's onset (``switch="onset"``: an oracle,
labelled ``oracle = True``), or is always on (``switch="always"``).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eqs. (updateart), (zr), (upattack).
.. [2] X. Jin, W.M. Haddad, T. Yucelen, "An adaptive control architecture for
   mitigating sensor and actuator attacks in cyber-physical systems", IEEE TAC
   62(11), 2017.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attacks import rk4_autonomous
from .base import Hyperparameters, Param
from .plant import Plant

__all__ = ["NNRecovery", "AdaptiveCompensator", "Mitigator", "MitigatorSetup", "VARIANTS", "SWITCHES"]

VARIANTS = ("literal", "bias_aware", "pi_aware")
SWITCHES = ("alarm", "onset", "always")


@dataclass(frozen=True)
class MitigatorSetup:
    """What a mitigator may know: the nominal model, the controller, ``Ts``, the batch size.

    ``reference`` is the loop's reference (the controller's own signal, so
    any mitigator may use it); ``onset`` is the attack's onset time and is
    oracle information, used only with ``switch="onset"``.

    Parameters
    ----------
    model : Plant
        The defender's nominal model.
    controller : Controller
        The loop's controller.
    Ts : float
        Sample period [s].
    n_runs : int
        Runs in the batch.
    n_sub : int
        Integration sub-steps per sample.
    reference : callable, optional
        The loop's reference ``r(t)``.
    onset : float, optional
        The attack's onset [s] (oracle information; ``switch="onset"`` only).
    backend : {"compiled", "numpy"}
        Where the mitigator's model is integrated.
    """

    model: Plant
    controller: object
    Ts: float = 0.25
    n_runs: int = 1
    n_sub: int = 1
    reference: object = None
    onset: float | None = None
    #: ``"compiled"`` or ``"numpy"`` (:mod:`rzda_compare.compiled`)
    backend: str = "compiled"

    def replace(self, **changes):
        import dataclasses

        return dataclasses.replace(self, **changes)

    def __post_init__(self):
        if not isinstance(self.model, Plant):
            raise TypeError(f"MitigatorSetup.model must be a Plant (got {type(self.model).__name__})")
        from .compiled import check_backend

        check_backend(self.backend, "MitigatorSetup.backend")
        if self.reference is not None:
            from .references import reference_for

            object.__setattr__(self, "reference", reference_for(self.reference, self.model.n_outputs))


class Mitigator(Hyperparameters):
    """Base class of mitigators: switching, sample counter and input checks.

    Subclasses implement ``_reset(setup, rng)``, ``_switch_on(mask, baseline)``
    (new runs switched on) and ``_update(y, residual)`` returning the
    correction for the next sample (zero where not switched on).

    Parameters
    ----------
    switch : {"alarm", "onset", "always"}
        When the correction starts: at the in-loop alarm, at the attack's onset (an oracle), or from
        the first sample.
    """

    def __init__(self, switch="alarm"):
        self.switch = switch

    @property
    def oracle(self):
        return self.switch == "onset"

    def run_info(self) -> dict:
        """Arrays the engine records in the trace's ``info`` after a run (default: none), e.g. the NN
        recovery's operating point ``{"nn_x_star": (B, p)}``."""
        return {}

    def reset(self, setup: MitigatorSetup, *, seed=None):
        name = type(self).__name__
        if not isinstance(setup, MitigatorSetup):
            raise TypeError(f"{name}.reset() needs a MitigatorSetup (got {type(setup).__name__})")
        if self.switch not in SWITCHES:
            raise ValueError(f"{name}.switch must be one of {list(SWITCHES)} (got {self.switch!r})")
        if self.switch == "onset" and setup.onset is None:
            raise ValueError(f"{name} with switch='onset' is an oracle: it needs MitigatorSetup.onset")
        for pname, p in type(self).declared_parameters().items():  # not given: the plant's
            if p.default is None and not p.nullable and getattr(self, pname, None) is None:
                setattr(self, pname, type(setup.model).study_default(f"mitigators.{pname}", f"{name}.{pname}"))
        self.setup_ = setup
        self.n_samples_ = 0
        self.active_ = np.zeros(setup.n_runs, dtype=bool)
        self._reset(setup, np.random.default_rng(seed))
        return self

    def update(self, y, residual=None, alarm=None, baseline=None, u_c=None):
        """One sample: measured ``y`` ``(B, p)``, the paired detector's ``residual`` and ``alarm`` ``(B,)``.

        ``u_c`` is the loop's own controller output at this sample (the
        defender's signal; a mitigator may use it).

        Returns the correction ``(B, m)`` to subtract from the plant input at the next sample.
        """
        name = type(self).__name__
        if not hasattr(self, "setup_"):
            from .detector import NotResetError

            raise NotResetError(f"{name}.update() called before reset(); call reset(setup) first")
        B, k = self.setup_.n_runs, self.n_samples_
        p, m = self.setup_.model.n_outputs, self.setup_.model.n_inputs
        y = np.asarray(y, dtype=float)
        if y.shape != (B, p):
            raise ValueError(f"{name}.update() at sample {k}: expected y of shape ({B}, {p}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ValueError(f"{name}.update() at sample {k}: non-finite value in y")
        residual = np.zeros((B, m)) if residual is None else np.asarray(residual, dtype=float)
        t = k * self.setup_.Ts
        if self.switch == "always":
            on = np.ones(B, dtype=bool)
        elif self.switch == "onset":
            on = np.full(B, t >= self.setup_.onset - 1e-9)
        else:
            on = np.zeros(B, dtype=bool) if alarm is None else np.asarray(alarm, dtype=bool)
        self.u_c_ = None if u_c is None else np.asarray(u_c, dtype=float)
        self._observe(y)
        new = on & ~self.active_
        if new.any():
            self._switch_on(new, None if baseline is None else np.asarray(baseline, float))
            self.active_ |= new
        out = self._update(y, residual)
        self.n_samples_ = k + 1
        return np.where(self.active_[:, None], out, 0.0)

    def _observe(self, y):
        """Called every sample before switching (default: nothing)."""

    def _reset(self, setup, rng):  # pragma: no cover - abstract
        raise NotImplementedError

    def _switch_on(self, mask, baseline):  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, y, residual):  # pragma: no cover - abstract
        raise NotImplementedError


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
                from .compiled import flow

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


class AdaptiveCompensator(Mitigator):
    """Output-driven adaptive actuator-attack compensator: the resilient baseline of Scenario D.

    A stand-in for the paper's unnamed comparison method ("a resilient
    control strategy ... to recover nonlinear affine systems under actuator
    attack"), in the style of Jin, Haddad and Yucelen (IEEE TAC 2017),
    adapted to the affine plant ``x' = F(z, x) + G (u + alpha)``.  A
    reference model gives the output the loop should have,
    ``x_m' = (r - x_m) / tau_m``; the tracking error ``e = y - x_m`` drives
    an estimate of the actuator attack,

        ``theta' = gamma J e - sigma theta``,   ``J = du*/dx`` at ``r(0)``,

    and ``theta`` is subtracted from the plant input.  ``J``, the nominal
    model's steady input per cm of level, maps an output error to the input
    error that would hold it; with the diagonal ``G_n`` in its place (the
    textbook ``B^T P e``) channel 2 of this non-minimum-phase plant, whose
    static gain is reversed, runs away even without an attack.  ``sigma``
    is the leakage (sigma-modification).  It needs no detector
    (``switch="always"`` by default) and uses only ``y`` and the reference,
    which the controller has.

    Against a robust ZDA the output hardly moves (that is the attack's
    design), so ``e`` and hence ``theta`` stay small.

    Parameters
    ----------
    gamma : float
        Adaptation rate [1/s].  Together with the loop's PI, rates above
        about 0.01 1/s destabilise the loop even without an attack
        (measured: 0.07 cm drift at 0.01, 1.3 cm at 0.02 with 0.05 cm noise).
    tau_m : float
        Reference-model time constant [s].
    sigma : float
        Leakage of the estimate [1/s].
    switch : {"always", "alarm", "onset"}
    """

    parameters = {
        "gamma": Param(0.003, "adaptation rate", unit="1/s", low=0, low_open=True),
        "tau_m": Param(50.0, "reference-model time constant", unit="s", low=0, low_open=True),
        "sigma": Param(0.001, "leakage of the estimate (sigma-modification)", unit="1/s", low=0),
        "switch": Param("always", "when the compensation starts (onset: an oracle switch)", choices=SWITCHES),
    }

    def _reset(self, setup, rng):
        for name in ("gamma", "tau_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"AdaptiveCompensator.{name} must be > 0 (got {getattr(self, name)!r})")
        if not self.sigma >= 0:
            raise ValueError(f"AdaptiveCompensator.sigma must be >= 0 (got {self.sigma!r})")
        if setup.reference is None:
            raise ValueError("AdaptiveCompensator needs MitigatorSetup.reference (the loop's reference)")
        B = setup.n_runs
        r0 = np.asarray(setup.reference(np.array([0.0])), float)[0]
        eps = 1e-5 * r0
        m = setup.model
        self.J_ = np.column_stack([(m.steady_input(r0 + e, check=False) - m.steady_input(r0 - e, check=False))
                                   / (2 * eps[j]) for j, e in enumerate(np.diag(eps))])
        self.theta_ = np.zeros((B, m.n_inputs))
        self.x_m_ = None

    def _switch_on(self, new, baseline):
        self.theta_[new] = 0.0

    def _update(self, y, residual):
        st = self.setup_
        r = np.asarray(st.reference(np.array([self.n_samples_ * st.Ts])), float)[0]
        if self.x_m_ is None:
            self.x_m_ = y.copy()
        e = y - self.x_m_
        a = np.exp(-st.Ts / self.tau_m)
        self.x_m_ = a * self.x_m_ + (1 - a) * r  # exact discretisation of x_m' = (r - x_m) / tau_m
        act = self.active_[:, None]
        step = self.gamma * e @ self.J_.T - self.sigma * self.theta_
        self.theta_ = np.where(act, self.theta_ + st.Ts * step, 0.0)
        return self.theta_.copy()
