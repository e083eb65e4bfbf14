"""Park et al.'s hydro-turbine power system: the robust zero-dynamics attack's own example (relative degree two).

A plugin of the framework: nothing in :mod:`rzda_compare` outside this subpackage imports it.
"""

from .plant import HYDRO_LU, HYDRO_NU, HYDRO_SU, HydroTurbine, HydroTurbineParams, bi_form

__all__ = ["HydroTurbine", "HydroTurbineParams", "HYDRO_NU", "HYDRO_SU", "HYDRO_LU", "bi_form"]
