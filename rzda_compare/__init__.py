"""rzda-compare: detection and mitigation of robust zero-dynamics attacks, compared.

Flat public API::

    import rzda_compare as rc
    from rzda_compare import four_tank as ft
    plant = ft.four_tank(ft.TRUE)
    trace = rc.simulate(plant, ft.paper_pi(), rc.Constant(10.0), attack=rc.RobustZDA())

Plants are plugins (:mod:`rzda_compare.four_tank`, :mod:`rzda_compare.van_de_vusse`);
the framework imported here knows only their contract, :class:`Plant`.
"""

from . import (  # noqa: E402, F401  (rc.study.run_study, rc.style.context(): the report's look)
    _worker,  # noqa: F401  (first: a joblib worker importing the package ends with its parent, Linux)
    study,
    style,
)
from .attacks import Attack, AttackSetup, RobustZDA
from .base import Param, ParamError
from .components import ActuatorLag, ClosedLoop, LoopComponent, LoopContext, LoopError, Readback
from .control import Controller, LTIController, PIController, closed_loop_poles
from .controller_steering import ControllerSteering
from .detector import Detector, DetectorSetup, NotResetError
from .detector_aware import ScaledZDA, run_worst_case, worst_case_attack
from .disclosure_attack import DisclosureZDA
from .engine import DEFAULT_N_SUB, DEFAULT_TS, MeasurementNoise, Trace, simulate
from .filtered_disclosure import FilteredDisclosureZDA
from .injection_attacks import BiasInjection, CovertAttack
from .input_override import InputOverride
from .metrics import (
    AlarmRule,
    CommissionedAlarm,
    Evaluation,
    alarm_index,
    attack_success_rate,
    auc,
    calibrate_threshold,
    detection_time,
    false_alarm,
    max_tracking_error,
    roc_curve,
)
from .mitigation import Mitigator, MitigatorSetup
from .mitigators import AdaptiveCompensator, NNRecovery
from .normal_form import NormalForm
from .numerical_normal_form import NumericalNormalForm
from .plant import Plant, PlantError, Signal
from .readback_attack import ReadbackAttack
from .references import Constant, Ramp, Sine, Steps, reference_from_spec
from .registry import available_detectors, get_detector, make_detector
from .replay_attack import ReplayAttack
from .resources import Resources
from .spec import SpecError, load_spec, validate_spec
from .statistic_matching import StatisticMatching
from .stats import (
    auc_interval,
    binomial_interval,
    bootstrap_interval,
    calibration_note,
    certifiable_far,
    median_interval,
    rank_auc,
    runs_to_certify,
)
from .study import run_scenario, run_study  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "Attack", "AttackSetup", "RobustZDA", "DisclosureZDA", "FilteredDisclosureZDA", "ReplayAttack", "BiasInjection",
    "CovertAttack", "ScaledZDA", "InputOverride", "ControllerSteering", "StatisticMatching", "ReadbackAttack",
    "Resources", "worst_case_attack", "run_worst_case", "AdaptiveCompensator", "Mitigator",
    "MitigatorSetup",
    "Controller", "PIController", "LTIController", "closed_loop_poles", "Detector", "DetectorSetup", "NotResetError",
    "Plant", "PlantError", "Signal", "NormalForm", "NumericalNormalForm", "Param", "ParamError",
    "DEFAULT_N_SUB", "DEFAULT_TS", "MeasurementNoise", "Trace", "simulate",
    "ClosedLoop", "LoopComponent", "LoopContext", "LoopError", "Readback", "ActuatorLag",
    "AlarmRule", "CommissionedAlarm", "alarm_index", "attack_success_rate", "detection_time",
    "false_alarm", "max_tracking_error", "Evaluation", "auc", "calibrate_threshold", "roc_curve",
    "NNRecovery",
    "Constant", "Ramp", "Sine", "Steps", "reference_from_spec",
    "available_detectors", "get_detector", "make_detector", "SpecError", "load_spec", "validate_spec",
    "study", "run_study", "run_scenario",
    "binomial_interval", "bootstrap_interval", "median_interval", "auc_interval", "rank_auc", "certifiable_far",
    "runs_to_certify", "calibration_note",
]
