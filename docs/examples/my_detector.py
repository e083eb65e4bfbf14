"""A detector plugin in 15 lines: the plant input's change since the first sample (reads u_p only)."""

import numpy as np

from rzda_compare import Detector


class InputStep(Detector):
    parameters = {}
    knows = ()  # reads u_p and y, knows nothing else

    def _reset(self, setup, rng):
        self.u0_ = None

    def _update(self, u_p, y):
        if self.u0_ is None:
            self.u0_ = np.array(u_p, copy=True)
        return u_p - self.u0_
