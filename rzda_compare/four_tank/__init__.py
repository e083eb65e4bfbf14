"""The quadruple-tank process: plant, Johansson's P+ and P- parameter sets, their PI controllers.

A plugin of the framework: nothing in :mod:`rzda_compare` outside this
subpackage imports it.
"""

from . import paper  # noqa: F401  (the errata notes of reports)
from .controllers import P_MINUS_KI, P_MINUS_KP, PAPER_KI, PAPER_KP, p_minus_pi, paper_pi
from .events import emptied_time, levels
from .normal_form import FourTankNormalForm
from .params import NOMINAL, P_MINUS, P_MINUS_NOMINAL, TRUE, FourTankParams, interpolate_params
from .plant import FourTank, four_tank

__all__ = ["FourTank", "FourTankParams", "FourTankNormalForm", "TRUE", "NOMINAL", "P_MINUS", "P_MINUS_NOMINAL",
           "four_tank", "interpolate_params", "emptied_time", "levels", "PAPER_KP", "PAPER_KI", "P_MINUS_KP",
           "P_MINUS_KI", "paper_pi", "p_minus_pi"]
