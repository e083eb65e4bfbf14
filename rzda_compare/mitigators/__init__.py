"""The shipped mitigators (recoveries), each a plugin of the :class:`~rzda_compare.mitigation.Mitigator` contract."""

from .adaptive_compensator import AdaptiveCompensator
from .nn_recovery import NNRecovery

__all__ = ["NNRecovery", "AdaptiveCompensator"]
