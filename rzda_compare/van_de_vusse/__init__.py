"""The isothermal van de Vusse CSTR: a SISO plant whose zero dynamics are unstable left of the peak of cB(D).

A plugin of the framework: nothing in :mod:`rzda_compare` outside this
subpackage imports it.  The framework's time is seconds; the input ``D`` and
the rate constants stay in 1/h (see :mod:`rzda_compare.van_de_vusse.plant`).
"""

from .controllers import VDV_KI, VDV_KP, vdv_pi
from .plant import (
    SECONDS_PER_HOUR,
    VDV_NOMINAL,
    VDV_TRUE,
    VanDeVusse,
    VanDeVusseParams,
    left_branch_ca,
    operating_curve,
    peak,
    van_de_vusse,
)

__all__ = ["VanDeVusse", "VanDeVusseParams", "VDV_TRUE", "VDV_NOMINAL", "VDV_KP", "VDV_KI", "SECONDS_PER_HOUR",
           "van_de_vusse", "vdv_pi", "peak", "operating_curve", "left_branch_ca"]
