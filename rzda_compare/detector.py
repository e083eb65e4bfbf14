"""The detector contract: ``Detector`` base class and ``DetectorSetup``.

A detector's constructor stores hyperparameters only.  ``reset(setup, *,
seed=None)`` builds all run state (names ending in ``_``) and
``update(u_p, y)`` takes one sample for the whole batch and returns the
residual ``(B, n_r)``.  Scoring and alarms are not the detector's job: they
are pure functions in :mod:`rzda_compare.metrics`.
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass

import numpy as np

from .control import PIController
from .plants.four_tank import FourTank

__all__ = ["Detector", "DetectorSetup", "NotResetError"]


class NotResetError(RuntimeError):
    """Raised when ``update`` is called before ``reset``."""


@dataclass(frozen=True)
class DetectorSetup:
    """What a detector may know about the loop it watches.

    Parameters
    ----------
    model : FourTank
        The defender's nominal plant model.
    controller : PIController
        The loop's controller (its gains and feedforward model).
    x_design : tuple of 2 floats
        Design operating point (levels h1, h2) [cm].
    Ts : float
        Sample period [s].
    n_runs : int
        Batch size B.
    n_sub : int
        RK4 sub-steps per sample for model-based detectors.
    """

    model: FourTank
    controller: PIController
    x_design: tuple = (10.0, 10.0)
    Ts: float = 0.25
    n_runs: int = 1
    n_sub: int = 1

    n_u = 2
    n_y = 2


class Detector:
    """Base class of all detectors.

    Subclasses implement ``_reset(setup, rng)`` and ``_update(u_p, y)``;
    this class checks the inputs once and keeps the sample counter.
    """

    #: number of residual channels (subclasses may set it in ``_reset``)
    n_residuals = 2

    @classmethod
    def _param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

    def get_params(self):
        """Hyperparameters as given to the constructor."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        names = self._param_names()
        bad = sorted(set(params) - set(names))
        if bad:
            raise TypeError(f"unrecognized keyword(s): {bad}")
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def clone(self):
        """A fresh, unreset detector with the same hyperparameters."""
        return type(self)(**copy.deepcopy(self.get_params()))

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def reset(self, setup: DetectorSetup, *, seed=None):
        """Build the run state for ``setup.n_runs`` runs."""
        if not isinstance(setup, DetectorSetup):
            raise TypeError(f"{type(self).__name__}.reset() needs a DetectorSetup (got {type(setup).__name__})")
        self.setup_ = setup
        self.n_samples_ = 0
        self._reset(setup, np.random.default_rng(seed))
        return self

    def update(self, u_p, y):
        """One sample for the batch: ``u_p`` ``(B, 2)``, ``y`` ``(B, 2)`` -> residual ``(B, n_r)``."""
        name = type(self).__name__
        if not hasattr(self, "setup_"):
            raise NotResetError(f"{name}.update() called before reset(); call reset(setup) first")
        u_p = np.asarray(u_p, dtype=float)
        y = np.asarray(y, dtype=float)
        B = self.setup_.n_runs
        k = self.n_samples_
        if u_p.shape != (B, 2) or y.shape != (B, 2):
            raise ValueError(f"{name}.update() at sample {k}: expected u_p and y of shape ({B}, 2), "
                             f"got {u_p.shape} and {y.shape}")
        if not (np.all(np.isfinite(u_p)) and np.all(np.isfinite(y))):
            which = "u_p" if not np.all(np.isfinite(u_p)) else "y"
            raise ValueError(f"{name}.update() at sample {k}: non-finite value in {which}")
        r = self._update(u_p, y)
        self.n_samples_ = k + 1
        return r

    def _reset(self, setup, rng):  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, u_p, y):  # pragma: no cover - abstract
        raise NotImplementedError

