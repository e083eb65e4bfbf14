"""Model-free baseline: a moving average of the plant input, watched for change.

References
----------
.. [1] M. Basseville, I.V. Nikiforov, *Detection of Abrupt Changes: Theory
   and Application*, Prentice Hall, 1993 (Ch. 2: detecting a change in the
   mean of a sequence, from moving averages to the CUSUM).
.. [2] E.S. Page, "Continuous inspection schemes", Biometrika 41, 100-114,
   1954 (the CUSUM).
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param
from rzda_compare.compiled.linear import LONG_WINDOW
from rzda_compare.detector import Detector

__all__ = ["InputDrift"]


class InputDrift(Detector):
    """Residual: the causal moving average of the plant input ``u_p`` over ``window`` seconds, minus its
    commissioning mean.

    ``r[k] = mean(u_p[k-w+1], ..., u_p[k]) - u_c`` per input channel
    (``n_r = m``), with ``w = max(1, round(window / Ts))`` samples (the
    first ``w - 1`` samples average what has been seen) and ``u_c`` the mean
    plant input of the attack-free commissioning record
    (``DetectorSetup.commissioning``).  The detector uses ``u_p`` only: no
    model, no controller, no measured output ``y``.  Under the
    ``commissioned`` calibration policy the record is made at the design
    conditions, so a plant that has moved since shows as a change; per case
    the evaluation's per-run centring removes ``u_c`` again.

    It is the naive baseline every model-based detector must beat: the
    :class:`~rzda_compare.metrics.Evaluation` centres each run's residual
    on its attack-free commissioning window, so what is judged is the
    input's change from its commissioning baseline, the classical
    change-in-the-mean problem (Basseville & Nikiforov 1993, Ch. 2); a
    spec's ``evaluation.statistic = "cusum"`` makes it Page's (1954) CUSUM
    on that change.

    Parameters
    ----------
    window : float
        Averaging window [s] (default 20 s).

    Notes
    -----
    Any legitimate change of the operating point (a reference step, a
    disturbance the controller rejects, drift) moves ``u_p`` as an attack
    does; this detector cannot tell them apart.  Under a constant
    reference and stationary noise it sees every attack that shifts the
    plant input's mean, stealthy in the output or not.
    """

    uses_design_point = False

    #: the name tables and figures show
    display_name = "input drift"

    knows = ()
    reads = ("u_p",)
    needs_commissioning = True

    parameters = {"window": Param(20.0, "moving-average window", unit="s", low=0, low_open=True)}

    def _reset(self, setup, rng):
        window = float(self.window)
        if not (np.isfinite(window) and window > 0):
            raise ValueError(f"InputDrift.window must be > 0 s (got {self.window!r})")
        self.n_window_ = max(1, int(round(window / setup.Ts)))
        # the window's memory between calls: the last n_window_ - 1 inputs, oldest first (zeros before the run)
        self.history_ = np.zeros((setup.n_runs, self.n_window_ - 1, setup.n_u))
        self.u_ref_ = np.asarray(setup.commissioning["u_p"], float).mean(axis=0)  # (m,) commissioning mean
        self._long = None
        if setup.backend == "compiled" and self.n_window_ > LONG_WINDOW:
            # a long window (Park's 20 s at 1 ms: 20,000 samples): the moving sum carried in compiled code, one
            # pass over the record, compensated (numpy's sum of every window costs N w additions); it agrees with
            # numpy's to round-off, not to the bit
            from rzda_compare.compiled import build_kernel
            from rzda_compare.detectors.input_drift_kernel import MovingSum

            self._long = build_kernel(lambda: MovingSum(setup.n_runs, self.n_window_, setup.n_u),
                                      "InputDrift's moving sum")

    def _run(self, u_p, y):
        w = self.n_window_
        count = np.minimum(self.n_samples_ + np.arange(1, u_p.shape[1] + 1), w)
        if self._long is not None:
            return self._long(u_p) / count[None, :, None] - self.u_ref_
        seq = np.concatenate([self.history_, u_p], axis=1)
        # one window per new sample, summed the same way whatever the length of the call: numpy's sum over the
        # window axis of the view, which adds sequentially (oldest first) when there are several inputs and
        # pairwise when there is one; the sequential sum as one vector addition per window position is the
        # same numbers, 20x faster
        windows = np.lib.stride_tricks.sliding_window_view(seq, w, axis=1)
        if seq.shape[2] == 1 or w > 256:
            sums = windows.sum(axis=-1)
        else:
            sums = windows[..., 0].copy()
            for j in range(1, w):
                sums += windows[..., j]
        self.history_ = seq[:, seq.shape[1] - (w - 1):]
        return sums / count[None, :, None] - self.u_ref_

    def _update(self, u_p, y):
        return self._run(u_p[:, None], y[:, None])[:, 0]

    def describe(self):
        return {"window_samples": int(self.n_window_)}
