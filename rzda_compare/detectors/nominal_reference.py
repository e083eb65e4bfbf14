"""The paper's nominal loop driven by the known reference instead of the measured output (an oracle).

The paper's detector (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`) closes the
nominal model with the loop's controller referenced to the measured output ``y``.  This variant
references it to the reference signal ``r(t)`` itself, as the plant's own controller is: the nominal
loop then follows every legitimate change of the reference as the plant does, and the residual
``u_p - u_mc`` moves only with the attack and the model's mismatch.  It knows the reference, which a
defender does not have, so it is an oracle; beside the paper's detector it separates what the model
buys from what the reference buys.
"""

from __future__ import annotations

from rzda_compare.detectors.nominal_residual import NominalResidual

__all__ = ["NominalReferenceLoop"]


class NominalReferenceLoop(NominalResidual):
    """Nominal-model input residual with the nominal loop referenced to the known ``r(t)`` (an oracle).

    ``u_mc = u_ff(r) + kp (r - x_mp) + ki s_mc``, ``s_mc' = r - x_mp``; otherwise as
    :class:`~rzda_compare.detectors.nominal_residual.NominalResidual` (runs on the numpy path).

    Parameters
    ----------
    saturate : bool
        Apply the model's input saturation to ``u_mc`` and to the model's input (default True).
    """

    #: the name tables and figures show
    display_name = "nominal loop, known reference"

    knows = ("controller", "nominal_model")
    oracle = True
    _drive = "reference"
