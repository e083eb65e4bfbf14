"""Pure functions that judge runs: alarms, detection time, attack success rate, tracking.

Every detector is judged by the same rules.  Only functions here may use
the attack's onset time; no detector or mitigator sees it.

The alarm rule (paper scenarios): during an attack-free *commissioning
window* ``[t0, t1)`` declared by the spec, the residual's per-channel mean
``b`` and standard deviation ``s`` are learned.  From ``t1`` on, an alarm is
raised at the first sample where any channel satisfies
``|r_j - b_j| > max(n_sigma * s_j, floor_j)``.  The residual's raw size is
not used: under model mismatch the nominal-model residual settles at a bias
of volts without any attack (see the errata in the report and the README).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), Section V (indices).
"""

from __future__ import annotations

from .alarm import (
    AlarmRule,
    CommissionedAlarm,
    alarm_exceedance,
    alarm_index,
    alarm_margin,
    commissioning_baseline,
)
from .evaluation import (
    STATISTICS,
    Evaluation,
    auc,
    calibrate_threshold,
    monitored_max,
    reduce_statistic,
    roc_curve,
    roc_from_maxima,
)
from .indices import (
    GAMMA_MIN_EFFECT,
    attack_success_rate,
    detection_time,
    false_alarm,
    gamma_note,
    max_tracking_error,
)
from .plugins import Metric, RunGroup, RunRecord, evaluate_metrics

__all__ = ["AlarmRule", "CommissionedAlarm", "commissioning_baseline", "alarm_exceedance", "alarm_index",
           "alarm_margin", "detection_time", "attack_success_rate", "max_tracking_error", "false_alarm",
           "gamma_note", "GAMMA_MIN_EFFECT", "Evaluation", "STATISTICS", "monitored_max", "calibrate_threshold",
           "roc_from_maxima", "roc_curve", "reduce_statistic", "auc", "Metric", "RunGroup", "RunRecord",
           "evaluate_metrics"]
