"""A metric in one class: how far the attack moves the plant input away from its attack-free twin.

Register it as an entry point of your package (``[project.entry-points."rzda_compare.metrics"]``,
``input_deviation = "my_metric:InputDeviation"``) or name it ``my_metric:InputDeviation`` with
``--allow-imports``.
"""

import numpy as np

from rzda_compare.metrics import Metric


class InputDeviation(Metric):
    """RMS over the attack window of the applied input minus its attack-free twin's."""

    unit = "V"
    reads = ("u_p",)  # recorded for it (the state and what derives from it always are)

    def evaluate(self, group):
        w = group.window
        d = group.attacked["u_p"][:, w] - group.normal["u_p"][:, w]  # (B, N_window, m)
        return np.sqrt(np.mean(d ** 2, axis=(1, 2)))
