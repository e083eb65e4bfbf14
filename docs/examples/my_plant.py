"""A plant plugin in 30 lines: a tank whose level y is measured, beside an unmeasured store z.

``y' = -sqrt(y) + z + u`` and ``z' = 0.02 z - 0.01 y``: relative degree one, and with y held at y* the
zero dynamics ``z' = 0.02 z - 0.01 y*`` grow, so a robust zero-dynamics attack exists.
"""

import numpy as np

from rzda_compare import Plant, Signal


class TankAndStore(Plant):
    states = (Signal("y", "cm", "tank level"), Signal("z", "cm", "store"))
    inputs = (Signal("u", "V", "pump"),)
    outputs = (Signal("y", "cm", "tank level"),)
    output_index = (0,)
    controller_of = {None: {"kind": "pi", "kp": [-0.1], "ki": [-0.005]}}  # a PI that holds y (DC gain < 0)
    study_defaults = {"sim.horizon": 600.0, "evaluation.commissioning": [100.0, 300.0],
                      "alarm.window": [100.0, 300.0], "alarm.floor": 0.01, "reference.level": 4.0,
                      "attack.onset": 300.0, "attack.end": 500.0, "attack.delta0": 0.05,
                      "evaluation.early": 60.0, "requirements.deadline": 60.0}

    def __init__(self):
        self.u_min, self.u_max = np.array([-10.0]), np.array([10.0])
        self.y_min, self.y_max = np.array([0.0]), np.array([20.0])

    def f(self, x):
        y, z = x[..., 0], x[..., 1]
        return np.stack([-np.sqrt(np.maximum(y, 0.0)) + z, 0.02 * z - 0.01 * y], axis=-1)

    def g(self, x):
        return np.broadcast_to(np.array([[1.0], [0.0]]), np.shape(x)[:-1] + (2, 1))

    def steady_state(self, y_star):
        y = np.asarray(y_star, float)[..., 0]
        z = 0.5 * y
        return np.stack([y, z], axis=-1), (np.sqrt(y) - z)[..., None]
