"""rzda-compare: detection and mitigation of robust zero-dynamics attacks, compared.

Flat public API::

    import rzda_compare as rc
    plant = rc.four_tank(rc.TRUE)
    trace = rc.simulate(plant, rc.paper_pi(), rc.Constant(10.0), attack=rc.RobustZDA())
"""

from .attacks import DisclosureZDA, RobustZDA
from .control import PIController, paper_pi
from .detector import Detector, DetectorSetup, NotResetError
from .engine import DEFAULT_N_SUB, DEFAULT_TS, MeasurementNoise, Trace, simulate
from .metrics import (
    AlarmRule,
    CommissionedAlarm,
    Evaluation,
    alarm_index,
    attack_success_rate,
    auc,
    calibrate_threshold,
    detection_time,
    emptied_time,
    false_alarm,
    max_tracking_error,
    roc_curve,
)
from .mitigation import AdaptiveCompensator, Mitigator, MitigatorSetup, NNRecovery
from .plants import NOMINAL, TRUE, FourTank, FourTankParams, four_tank, interpolate_params
from .references import Constant, Ramp, Sine, Steps, reference_from_spec
from .registry import available_detectors, get_detector, make_detector
from .spec import SpecError, load_spec, validate_spec

__version__ = "0.1.0"

__all__ = [
    "RobustZDA", "DisclosureZDA", "AdaptiveCompensator", "Mitigator", "MitigatorSetup",
    "PIController", "paper_pi", "Detector", "DetectorSetup", "NotResetError",
    "DEFAULT_N_SUB", "DEFAULT_TS", "MeasurementNoise", "Trace", "simulate",
    "AlarmRule", "CommissionedAlarm", "alarm_index", "attack_success_rate", "detection_time",
    "emptied_time", "false_alarm", "max_tracking_error", "Evaluation", "auc", "calibrate_threshold", "roc_curve",
    "NNRecovery",
    "NOMINAL", "TRUE", "FourTank", "FourTankParams", "four_tank", "interpolate_params",
    "Constant", "Ramp", "Sine", "Steps", "reference_from_spec",
    "available_detectors", "get_detector", "make_detector", "SpecError", "load_spec", "validate_spec",
]
