"""The detector contract suite, for the package's detectors and for yours.

Run every check on a detector and get one row per check::

    from rzda_compare.testing import check_detector
    rows = check_detector(MyDetector())
    assert all(r["passed"] for r in rows), rows

or let pytest run one test per check (the pattern of scikit-learn's estimator checks [1]_)::

    from rzda_compare.testing import parametrize_with_checks

    @parametrize_with_checks([MyDetector(), MyDetector(gain=2.0)])
    def test_my_detector(detector, check):
        check(detector)

Each ``check_*`` function takes an unreset detector (it is never modified:
checks work on clones) and raises ``AssertionError`` with a message that
starts with the detector's class name.  The test loop is the exact nominal
plant (true plant = nominal model, so no model mismatch) of every registered
plant under its own controller, 600 samples long with a reference step at
sample 200 and measurement noise, designed at its set-point; the quiet check
uses the same loop at rest without noise.  The sample period, the step and the
noise come from the plant's ``contract_scales`` (:func:`contract_scales`): on
the four-tank 0.25 s, 10 -> 11 cm at 50 s and 0.05 cm; on Park's hydro-turbine
10 ms, a 0.005 p.u. step and 0.0005 p.u.  A detector with ``needs_commissioning``
gets, as ``DetectorSetup.commissioning``, one attack-free run of the same loop
with another seed than the checked trace.

References
----------
.. [1] scikit-learn, ``sklearn.utils.estimator_checks.parametrize_with_checks``
   (the pattern followed here).
"""

from __future__ import annotations

from .component_checks import (
    ATTACK_CHECKS,
    MITIGATOR_CHECKS,
    PLANT_CHECKS,
    check_attack,
    check_components,
    check_mitigator,
    check_plant,
)
from .component_checks import check_attack_batch_equals_single as check_attack_batch_equals_single
from .component_checks import check_attack_before_reset as check_attack_before_reset
from .component_checks import check_attack_reuse as check_attack_reuse
from .component_checks import check_attack_window as check_attack_window
from .component_checks import check_mitigator_before_reset as check_mitigator_before_reset
from .component_checks import check_mitigator_output as check_mitigator_output
from .component_checks import check_mitigator_reset_clears_state as check_mitigator_reset_clears_state
from .component_checks import check_plant_dimensions as check_plant_dimensions
from .component_checks import check_plant_signals as check_plant_signals
from .component_checks import check_plant_steady_state as check_plant_steady_state
from .component_checks import check_plant_zero_dynamics as check_plant_zero_dynamics
from .detector_checks import (
    CHECKS,
    check_detector,
    on_plant,
    parametrize_with_checks,
)
from .detector_checks import check_bad_input as check_bad_input
from .detector_checks import check_batch_equals_single as check_batch_equals_single
from .detector_checks import check_clone as check_clone
from .detector_checks import check_design_point_declared as check_design_point_declared
from .detector_checks import check_init_stores_params as check_init_stores_params
from .detector_checks import check_inputs_not_mutated as check_inputs_not_mutated
from .detector_checks import check_output_shape as check_output_shape
from .detector_checks import check_pickle as check_pickle
from .detector_checks import check_quiet_on_nominal_plant as check_quiet_on_nominal_plant
from .detector_checks import check_reset_clears_state as check_reset_clears_state
from .detector_checks import check_run_matches_update as check_run_matches_update
from .detector_checks import check_seed_determinism as check_seed_determinism
from .detector_checks import check_update_before_reset as check_update_before_reset
from .loop import (
    QUIET_BOUND,
    contract_commissioning,
    contract_plants,
    contract_scales,
    contract_setup,
    contract_trace,
    current_plant,
    using_plant,
)
from .loop import contract_loop as contract_loop

__all__ = ["CHECKS", "check_detector", "parametrize_with_checks", "contract_setup", "contract_trace",
           "contract_commissioning", "QUIET_BOUND", "contract_plants", "contract_scales", "current_plant",
           "using_plant", "on_plant",
           "ATTACK_CHECKS", "MITIGATOR_CHECKS",
           "PLANT_CHECKS", "check_attack", "check_mitigator", "check_plant", "check_components"]
