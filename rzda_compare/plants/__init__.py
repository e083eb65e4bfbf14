"""Plant factories and parameter sets."""

from .four_tank import NOMINAL, TRUE, FourTank, FourTankParams, four_tank, interpolate_params

__all__ = ["FourTank", "FourTankParams", "TRUE", "NOMINAL", "four_tank", "interpolate_params"]
