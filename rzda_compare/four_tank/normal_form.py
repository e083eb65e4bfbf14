"""The four-tank's normal form in closed form (the zero dynamics of tanks 3 and 4)."""

from __future__ import annotations

import numpy as np

from ..normal_form import NormalForm


class FourTankNormalForm(NormalForm):
    """Closed forms of the four-tank's normal form (paper eqs. nonsys, nonsys2).

    ``z' = H(z, x)`` does not depend on the input; ``u*(z, x) = -G^{-1} F(z, x)``;
    ``d u*/d z`` is diagonal (``F1`` depends on ``z1`` only, ``F2`` on ``z2``).
    """

    separable = True

    def H(self, z, y):
        return self.plant.H(z, y)

    def u_star(self, z, y):
        return -self.plant.F(z, y) / self.plant.g_diag

    def du_star(self, z, z0, y):
        m = self.plant
        return -(m.F(z, y) - m.F(z0, y)) / m.g_diag

    def du_star_dz_diag(self, z, y, margin=0.0):
        """Diagonal of ``d u*/d z``, with the upper levels floored at ``margin`` [cm] (``>= 1e-6``)."""
        return -self.plant.dF_dz(z, y, h_min=max(margin, 1e-6)) / self.plant.g_diag

    def du_star_dz(self, z, y, margin=0.0):
        d = self.du_star_dz_diag(z, y, margin)
        return d[..., :, None] * np.eye(2)

    def z_star(self, y_star):
        return self.plant.zero_steady_state(y_star)[0]

    def state(self, z, y):
        z, y = np.broadcast_arrays(np.asarray(z, float), np.asarray(y, float))
        return np.concatenate([z, y], axis=-1)

    def zero_coordinates(self, x):
        return np.asarray(x)[..., :2]

    def jacobian(self, z, y):
        return self.plant.zero_dynamics_jacobian(z, y)
