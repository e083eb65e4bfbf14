"""The reproduction of Behnia et al. (2025) on the four-tank: its studies, errata with evidence, figures.

``rzda reproduce`` runs :data:`BEHNIA2025` (registered as the ``behnia2025`` reproduction).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section V.
"""

from __future__ import annotations

import numpy as np

from .. import style
from ..control import closed_loop_poles
from ..reproduction import Reproduction
from .controllers import paper_pi
from .params import NOMINAL, TRUE
from .plant import FourTank

__all__ = ["errata_rows", "ERRATA_KEYS", "REASONS", "FIGURES", "Behnia2025", "BEHNIA2025"]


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
    printed = RobustZDA(form="printed").reset(AttackSetup(model=nominal, plant=true))
    p0 = printed.signal(700.0, r, r[None, :])[0]
    return [
        ("g = 9.81", "levels are in cm", "g = 981 cm/s^2"),
        ("PI on y - r", f"linearised loop at 10 cm has a pole at {bad:+.4f} 1/s (diverges)",
         f"e = r - y; slowest pole {good:+.5f} 1/s"),
        ("sqrt(2) g in H_sigma1", "typo", "sqrt(2 g)"),
        ("alpha = -G^-1 (F_n(d + z*_n, x*) - F_n(z*, x*))",
         f"a step of ({p0[0]:.3f}, {p0[1]:.3f}) V at onset, visible in the output (run as paper_a_printed)",
         f"second term F_n(z*_n, x*): alpha(onset) = ({a0[0]:.3f}, {a0[1]:.3f}) V at delta0 = 0.05 cm, "
         "growing from there"),
        ("z_r = G^-1 F_n(w, x*)", "not the attack's map", "z_r = -G^-1 (F_n(w + z*_n, x*) - F_n(z*_n, x*))"),
        ("dphi/dw / ||dphi/dw||^2 (2x2)", "Frobenius norm starves channel 1", "per-channel rule (phi is separable)"),
        ("noise power 0.01", "a spectral density", "sigma = sqrt(P / T), T = 0.1 s"),
        ("Theorem 1: residual -> 0 without attack",
         f"residual settles at u*_true - u*_nominal = ({gap[0]:.2f}, {gap[1]:.2f}) V at 10 cm",
         "alarms on the deviation from a commissioning baseline"),
    ]


#: a short key per row of :func:`errata_rows`, in order (reasons point to errata by these)
ERRATA_KEYS = ("g", "pi_sign", "h_sigma1", "attack", "nn_map", "nn_norm", "noise", "theorem1")

#: why a measured index differs from the paper's: ``(study, index) -> (reason, errata keys)``; ``index`` is
#: ``detection_time``, ``false_alarms`` or ``gamma:<mitigator label>`` (``gamma:*``: every other label)
REASONS = {
    ("paper_a", "detection_time"): ("the corrected attack starts small and grows; the alarm tests its change",
                                    ("attack", "theorem1")),
    ("paper_b", "detection_time"): ("noise read as a spectral density: a high threshold at these low levels",
                                    ("noise", "theorem1")),
    ("paper_b", "false_alarms"): ("the reference steps after commissioning move the residual's bias", ("theorem1",)),
    ("paper_c", "detection_time"): ("the sinusoidal reference moves the residual's bias: a high threshold",
                                    ("theorem1",)),
    ("*", "gamma:literal"): ("the printed error is the raw residual: the NN learns the mismatch bias",
                             ("theorem1",)),
    ("paper_a", "gamma:*"): ("the NN unlearns its output after the attack, while the plant sees it", ()),
    ("paper_b", "gamma:*"): ("tank 3 empties before the alarm at these low levels", ("noise",)),
    ("paper_c", "gamma:*"): ("as in A, plus the bias moving with the reference", ("theorem1",)),
    ("paper_d", "detection_time"): ("as in A", ("attack", "theorem1")),
    ("paper_d", "gamma:*"): ("as in A", ()),
}

#: the paper's figures: ``(figure, what it shows, study, page key)``; a page key of ``None``: not a plot of data
FIGURES = (
    ("Fig. 1", "structure of the detection strategy (diagram)", None, None),
    ("Fig. 2", "structure of the recovery algorithm (diagram)", None, None),
    ("Fig. 3", "scenario A: outputs of the closed loop", "paper_a", "outputs"),
    ("Fig. 4", "scenario A: output of the nominal model", "paper_a", "outputs"),
    ("Fig. 5", "scenario A: residuals", "paper_a", "residuals"),
    ("Fig. 6", "scenario A: residual minus attack", "paper_a", "residuals"),
    ("Fig. 7", "scenario A: zero dynamics under the recovery", "paper_a", "zero"),
    ("Fig. 8", "scenario A: zero dynamics without recovery", "paper_a", "zero"),
    ("Fig. 9", "scenario A: NN output", "paper_a", "recovery"),
    ("Fig. 10", "scenario B: outputs with noisy measurements", "paper_b", "outputs"),
    ("Fig. 11", "scenario B: zero dynamics under the recovery", "paper_b", "zero"),
    ("Fig. 12", "scenario B: residuals", "paper_b", "residuals"),
    ("Fig. 13", "scenario B: NN output", "paper_b", "recovery"),
    ("Fig. 14", "scenario C: outputs, sinusoidal reference", "paper_c", "outputs"),
    ("Fig. 15", "scenario C: zero dynamics under the recovery", "paper_c", "zero"),
    ("Fig. 16", "scenario C: NN output", "paper_c", "recovery"),
    ("Fig. 17", "scenario D: zero dynamics under the comparison method", "paper_d", "cases"),
    ("Section V", "indices: detection time and attack success rate gamma", "*", "gamma"),
)


class Behnia2025(Reproduction):
    """The paper's reproduction: its errata, the reasons its indices differ, its figures."""

    def notes(self):
        """``[(printed, what goes wrong, implemented, key)]`` (see :data:`ERRATA_KEYS`).

        Returns
        -------
        list of tuple
        """
        return [(*row, key) for row, key in zip(errata_rows(), ERRATA_KEYS, strict=True)]

    def reasons(self):
        """:data:`REASONS`.

        Returns
        -------
        dict
        """
        return dict(REASONS)

    def figures(self):
        """:data:`FIGURES`.

        Returns
        -------
        tuple
        """
        return tuple(FIGURES)


_SCENARIOS = ("paper_a", "paper_b", "paper_c", "paper_d")
#: the printed attack (erratum E4) beside the corrected one, as the literal recovery is beside the corrected ones
_VARIANTS = ("paper_a_printed",)
#: What ``rzda reproduce`` runs, in order: the paper's scenarios, the detectors at the design point, moderate
#: versions of three sweeps, and the fair test whose verdict the report's summary states.
BEHNIA2025 = Behnia2025(
    name="behnia2025", title="rzda-compare: reproduction of Behnia et al. (2025)",
    studies=_SCENARIOS + _VARIANTS + ("detectors_at_design_point", "operating_points", "references", "noise",
                          "where_linear_fails"),
    as_shipped=_SCENARIOS + _VARIANTS + ("detectors_at_design_point", "where_linear_fails"),
    moderate={"sim.n_runs": 30, "calibration.n_runs": 100, "sequential.max_runs": None,
              "sequential.stage_runs": None},
    quick={"sim.Ts": 1.0, "sim.n_runs": 2, "sim.block_runs": 10, "calibration.n_runs": 20,
           "calibration.target_far": 0.05, "sequential.max_runs": None, "sequential.stage_runs": None},
    # the fair test keeps its policies and variations under --quick: 8 of 32 cases
    quick_sweeps={"where_linear_fails": {"plant.mismatch": 1.0, "design.point": [7.0, 7.0]}},
    labels={**{name: name.removeprefix("paper_").upper() for name in _SCENARIOS},
            "paper_a_printed": "A, printed attack"},
    detector="nominal_residual",
    default=True,
)

#: the mitigator labels of the paper's scenario studies, drawn alike on every page
style.register_run_kinds({
    "bias_aware": {"color": "#2a6fb0", "ls": "-", "name": "NN recovery, bias-aware"},
    "literal": {"color": "#e08a1e", "ls": "--", "name": "NN recovery, literal (as printed)"},
    "pi_aware": {"color": "#3d9a50", "ls": "-.", "name": "NN recovery, PI-aware"},
    "adaptive": {"color": "#8e3b8a", "ls": ":", "name": "adaptive compensator"},
})
