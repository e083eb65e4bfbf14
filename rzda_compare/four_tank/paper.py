"""The paper's errata on the four-tank, with evidence computed when a report is built.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section V.
"""

from __future__ import annotations

import numpy as np

from ..control import closed_loop_poles
from .controllers import paper_pi
from .plant import NOMINAL, TRUE, FourTank

__all__ = ["errata_rows"]


def errata_rows():
    """Each correction of the printed equations with evidence computed here (cheap numbers only)."""
    from ..attacks import AttackSetup, RobustZDA

    true, nominal = FourTank(TRUE), FourTank(NOMINAL)
    r = np.array([10.0, 10.0])
    good = closed_loop_poles(true, paper_pi(nominal), r, sign=+1).real.max()
    bad = closed_loop_poles(true, paper_pi(nominal), r, sign=-1).real.max()
    gap = true.steady_input(r) - nominal.steady_input(r)
    att = RobustZDA().reset(AttackSetup(model=nominal))
    a0 = att.signal(700.0, r, r[None, :])[0]
    return [
        ("g = 9.81", "levels are in cm", "g = 981 cm/s^2"),
        ("PI on y - r", f"linearised loop at 10 cm has a pole at {bad:+.4f} 1/s (diverges)",
         f"e = r - y; slowest pole {good:+.5f} 1/s"),
        ("sqrt(2) g in H_sigma1", "typo", "sqrt(2 g)"),
        ("alpha = -G^-1 (F_n(d + z*_n, x*) - F_n(z*, x*))", "a step at onset, visible in the output",
         f"second term F_n(z*_n, x*): alpha(onset) = ({a0[0]:.3f}, {a0[1]:.3f}) V at delta0 = 0.05 cm, "
         "growing from there"),
        ("z_r = G^-1 F_n(w, x*)", "not the attack's map", "z_r = -G^-1 (F_n(w + z*_n, x*) - F_n(z*_n, x*))"),
        ("dphi/dw / ||dphi/dw||^2 (2x2)", "Frobenius norm starves channel 1", "per-channel rule (phi is separable)"),
        ("noise power 0.01", "a spectral density", "sigma = sqrt(P / T), T = 0.1 s"),
        ("Theorem 1: residual -> 0 without attack",
         f"residual settles at u*_true - u*_nominal = ({gap[0]:.2f}, {gap[1]:.2f}) V at 10 cm",
         "alarms on the deviation from a commissioning baseline"),
    ]


FourTank.report_notes = classmethod(lambda cls: errata_rows())
