"""The statistic-matching attack: actuators and sensors together, with a copy of the detector the attacker knows,
so that the detector's residual stays at its attack-free level while the plant is driven to the attacker's input.

The attacker knows the controller and one detector's structure and model (it runs a copy of each, fed with exactly
what the defender's detector is fed) and reads the measured output, the plant input and the reference.  Before the
onset it learns the copy's residual level, the mean over the ``observe`` seconds before it.  From the onset it
applies its target input ``u_t`` on the actuators (cancelling the controller's command with its copy of the
controller) and, at every sample, chooses the reading ``y_seen`` the controller and the detectors see so that the
copy's residual for ``(u_t, y_seen)`` equals that level: Newton steps on the copy, its Jacobian by differences
on forks of it.  A detector whose residual does not depend on the readings (one that reads the input only) cannot
be matched this way: the readings then stay as measured.

For a detector affine in its inputs the match is exact; the defender's detector, fed the same signals, then
computes the attacker's residual: a constant where the attack-free residual moves with the noise.  A test of the
residual's variance would see that; the package's statistics look at its level.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (an attacker with knowledge of the anomaly detector).
.. [2] C. Murguia, J. Ruths, "On model-based detectors for linear time-invariant stochastic systems under
   sensor attacks", IET Control Theory & Applications 13(8), 2019 (attacks that keep a detector's statistic
   below its threshold).
"""

from __future__ import annotations

import copy

import numpy as np

from .attacks import WINDOW
from .base import Param
from .resources import Resources
from .steering import BAND, TARGET, SteeringAttack

__all__ = ["StatisticMatching", "fork"]

#: Newton steps per sample on the detector's copy, and the difference step [output unit].
NEWTON_STEPS = 3
STEP = 1e-4


def fork(detector):
    """A copy of ``detector``'s run state that can be updated without moving the original: its run-state attributes
    (names ending in ``_``, but its setup) copied, everything else shared."""
    new = copy.copy(detector)
    new.__dict__ = {k: (copy.deepcopy(v) if k.endswith("_") and k != "setup_" else v)
                    for k, v in detector.__dict__.items()}
    return new


class StatisticMatching(SteeringAttack):
    """Target input on the actuators, readings chosen so that a known detector's residual keeps its level.

    Parameters
    ----------
    onset, end : float
        Attack window [s] (default: the plant's ``study_defaults``).
    detector : str
        Registry name of the detector the attacker copies (``rzda list``); one that needs no commissioning record
        and no extra sensor (default ``nominal_residual``, the paper's).
    amplitude, direction, orthogonal_to, shape, ramp_end, observe
        The target input (:class:`~rzda_compare.input_override.InputOverride`).
    band : (float, float), optional
        Readings kept within ``[r - band[0], r + band[1]]`` on every output (the match is then only as good as
        the band allows).
    """

    parameters = {**WINDOW, **TARGET, **BAND,
                  "detector": Param("nominal_residual", "registry name of the detector the attacker copies (one "
                                    "with no commissioning record and no extra sensor)", type="string")}

    def resources(self):
        """The nominal model (its copy of the detector runs it); reads ``y``, ``u_p`` and the reference; writes the
        actuators and the sensors; knows the controller and the detector."""
        return Resources(model="nominal", reads=("y", "u_p", "reference"), writes=("actuators", "sensors"),
                         knows=("controller", "detector"))

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        from .detector import DetectorSetup
        from .registry import resolve

        det = resolve("detector", str(self.detector))()
        name = f"{type(self).__name__}.detector"
        if getattr(det, "needs_commissioning", False):
            raise ValueError(f"{name}: {self.detector} learns from a commissioning record, which the attacker's copy "
                             "does not have; copy a detector that needs none")
        if det.extra_measurements(setup.model):
            raise ValueError(f"{name}: {self.detector} reads extra sensors, which the attacker does not read")
        reason = det.skip(setup.model)
        if reason:
            raise ValueError(f"{name}: {self.detector} cannot run on {setup.model.name}: {reason}")
        det.reset(DetectorSetup(model=setup.model, controller=setup.controller, Ts=setup.Ts, n_runs=setup.n_runs,
                                n_sub=setup.n_sub, reference=setup.reference, backend="numpy"), seed=0)
        self.copy_det_ = det
        self.res_sum_, self.n_res_ = None, 0

    def _watch(self, t, y, u_p):
        res = self.copy_det_.update(np.asarray(u_p, float), np.asarray(y, float))
        if t >= float(self.onset) - float(self.observe) - 1e-9:
            self.res_sum_ = res.copy() if self.res_sum_ is None else self.res_sum_ + res
            self.n_res_ += 1
        super()._watch(t, y, u_p)

    def _start(self, x_star, y):
        super()._start(x_star, y)
        self.level_ = self.res_sum_ / self.n_res_  # (B, n_r) the residual's attack-free level
        self.last_seen_ = np.asarray(y, float)

    def _residual(self, u, y):
        return fork(self.copy_det_).update(u, y)

    def _steer(self, y, u_t):
        seen = self.last_seen_.copy()
        for _ in range(NEWTON_STEPS):
            base = self._residual(u_t, seen)
            miss = base - self.level_
            if np.all(np.abs(miss) <= 1e-9 * (1.0 + np.abs(self.level_))):
                break
            cols = []
            for j in range(seen.shape[1]):
                e = np.zeros(seen.shape[1])
                e[j] = STEP
                cols.append((self._residual(u_t, seen + e) - base) / STEP)
            J = np.stack(cols, axis=-1)  # (B, n_r, p)
            seen = self._band(seen - np.einsum("bpr,br->bp", np.linalg.pinv(J), miss))
        alpha = u_t - self.copy_.command(self.r_, seen)
        return alpha, seen

    def _advance(self, y, u_p):
        self.copy_det_.update(np.asarray(u_p, float), self.seen_)
        self.last_seen_ = self.seen_
        super()._advance(y, u_p)
