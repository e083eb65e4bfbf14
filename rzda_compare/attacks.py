"""Attack generators: the robust zero-dynamics attack of paper eq. (2).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (nonlinearattack).
.. [2] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries
   against uncertain cyber-physical systems: threat of robust zero-dynamics
   attack", IEEE TAC 64(12), 2019.
"""

from __future__ import annotations

import numpy as np

from .plants.four_tank import NOMINAL, FourTank, FourTankParams

__all__ = ["RobustZDA", "rk4_autonomous"]


def rk4_autonomous(f, y, h, n, project=None):
    """``n`` classical RK4 steps of size ``h`` for ``y' = f(y)``, each followed by ``project`` if given."""
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if project is not None:
            y = project(y)
    return y


class RobustZDA:
    """Open-loop robust zero-dynamics attack (paper eq. 2, corrected).

    ``delta' = H_n(delta + z*_n, x*)``,
    ``alpha = -G_n^{-1} (F_n(delta + z*_n, x*) - F_n(z*_n, x*))``,
    active on ``onset <= t < end``.

    The printed second term is ``F_n(z*, x*)``; at ``delta = 0`` that makes
    ``alpha`` jump by ``F_n(z*_n, x*) - F_n(z*, x*)`` at onset, visible at
    once in the output.  With ``F_n(z*_n, x*)`` (DESIGN.md errata) ``alpha``
    starts at 0 and grows along the unstable nominal zero dynamics.

    Parameters
    ----------
    onset, end : float
        Attack window [s].
    delta0 : float or sequence of 2 floats
        Initial offset ``delta(onset)`` [cm, z coordinates].  A float is a
        signed length along the unstable eigenvector of the nominal zero
        dynamics at ``(z*_n, x*)``, normalised so that a positive value
        lowers upper tank 3 (``h3``) of the nominal model.  The default
        ``0.05`` empties tank 3 of the paper's plant at t = 922 s in scenario
        A (Ts = 0.25 s: 921.5 s), while ``max|x - r|`` is 0.14 cm up to 800 s and
        0.81 cm up to the moment the tank is empty: the robust ZDA is not
        exactly invisible on the mismatched plant, and its output trace grows
        with the attack.
    x_star : None or sequence of 2 floats
        The attacker's operating point; ``None`` takes the reference at onset.
    model : FourTank or FourTankParams
        The attacker's nominal model (``NOMINAL`` by default).
    """

    def __init__(self, onset=700.0, end=1000.0, delta0=0.05, x_star=None, model=None):
        onset = float(onset)
        end = float(end)
        if not (np.isfinite(onset) and onset >= 0):
            raise ValueError(f"attack.onset must be a finite time >= 0 (got {onset!r})")
        if not end > onset:
            raise ValueError(f"attack.onset must be < attack.end (got {onset:g} >= {end:g})")
        self.onset = onset
        self.end = end
        self.delta0 = delta0
        self.x_star = x_star
        if model is None:
            model = NOMINAL
        if isinstance(model, FourTankParams):
            model = FourTank(model)
        self.model = model

    def __repr__(self):
        return (f"RobustZDA(onset={self.onset:g}, end={self.end:g}, delta0={self.delta0!r}, "
                f"x_star={self.x_star!r})")

    def unstable_direction(self, x_star):
        """Unit unstable eigenvector of ``dH_n/dz`` at ``(z*_n, x*)``, sign: lowers ``h3``."""
        z_n, _ = self.model.steady_state(x_star)
        J = self.model.zero_dynamics_jacobian(z_n, x_star)
        ev, V = np.linalg.eig(J)
        k = int(np.argmax(ev.real))
        if ev[k].real <= 0:
            raise ValueError(f"the nominal zero dynamics at x*={list(x_star)} have no unstable mode; "
                             "a zero-dynamics attack needs a non-minimum-phase model")
        v = V[:, k].real
        v = v / np.linalg.norm(v)
        return -v if v[0] > 0 else v

    def start(self, x_star, n_runs):
        """Attack state at onset for ``n_runs`` runs: ``(delta, x_star, z_star_n)``."""
        x_star = np.asarray(x_star, float)
        z_n, _ = self.model.steady_state(x_star)
        if np.ndim(self.delta0) == 0:
            d0 = float(self.delta0) * self.unstable_direction(x_star)
        else:
            d0 = np.asarray(self.delta0, float)
            if d0.shape != (2,):
                raise ValueError(f"attack.delta0 must be a number or 2 numbers (got {self.delta0!r})")
        return np.tile(d0, (n_runs, 1)), x_star, z_n

    def alpha(self, delta, x_star, z_n):
        """Attack signal for attack state ``delta`` (paper eq. 2, corrected second term)."""
        m = self.model
        dF = m.F(delta + z_n, x_star) - m.F(z_n, x_star)
        return -dF / m.g_diag

    def advance(self, delta, x_star, z_n, h, n):
        """Integrate the attacker's copy of the nominal zero dynamics over ``n`` RK4 steps of ``h``."""
        return rk4_autonomous(lambda d: self.model.H(d + z_n, x_star), delta, h, n)
