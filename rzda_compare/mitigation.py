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

from .base import Hyperparameters
from .plant import Plant

__all__ = ["Mitigator", "MitigatorSetup", "VARIANTS", "SWITCHES"]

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
        if not np.isfinite(y).all():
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


