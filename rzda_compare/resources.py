"""What an attacker knows, reads and writes (its resources): the declaration tables and the report group by.

The field classifies attacks by the adversary's resources (Teixeira, Shames, Sandberg, Johansson, "A
secure control framework for resource-limited adversaries", Automatica 51, 2015): **model knowledge**
(which model of the plant the attack is computed from), **disclosure** (the loop signals it reads) and
**disruption** (the channels it writes).
"""

from __future__ import annotations

from dataclasses import dataclass

#: The attacker's model of the plant: none, the defender's nominal model, or the true plant.
MODEL_KNOWLEDGE = {
    "none": "no model of the plant",
    "nominal": "the nominal model (the defender's; the true plant differs by the study's mismatch)",
    "true": "the true plant",
    "both": "the nominal model, and the true plant beside it (the printed robust ZDA reads its zero dynamics' "
            "equilibrium)",
}
#: Loop signals an attacker may read (disclosure).
DISCLOSURE = {
    "y": "the measured output",
    "u_p": "the plant input (after the attack)",
    "u_c": "the controller's command (before the attack)",
    "reference": "the reference signal",
}
#: Channels an attacker may write (disruption).
DISRUPTION = {
    "actuators": "the plant input (an injection on u_c)",
    "sensors": "the measured output the controller and the detectors see",
    "readback": "the measured plant input u_m the detectors read (the actuator readback)",
}
#: What an attacker knows of the defence besides the plant model: the controller's law and gains, the structure of a
#: detector (it runs a copy) and that detector's calibrated threshold.
KNOWLEDGE = {
    "controller": "the controller's law and gains",
    "detector": "a detector's structure and model (the attacker runs a copy of it)",
    "threshold": "the detector's calibrated threshold",
}


@dataclass(frozen=True)
class Resources:
    """An attack's resources: the model it is computed from, what it reads and what it writes.

    Two attacks with equal resources are in the same class of adversary.

    Parameters
    ----------
    model : str
        A key of :data:`MODEL_KNOWLEDGE`: ``"none"``, ``"nominal"`` or ``"true"``.
    reads : tuple of str
        A subset of :data:`DISCLOSURE` (the loop signals the attack reads).
    writes : tuple of str
        A non-empty subset of :data:`DISRUPTION` (the channels it writes).
    knows : tuple of str
        A subset of :data:`KNOWLEDGE` (what it knows of the controller and the detectors; default nothing).
    """

    model: str = "nominal"
    reads: tuple = ()
    writes: tuple = ("actuators",)
    knows: tuple = ()

    def __post_init__(self):
        if self.model not in MODEL_KNOWLEDGE:
            raise ValueError(f"Resources.model: must be one of {', '.join(MODEL_KNOWLEDGE)} (got {self.model!r})")
        for name, value, known in (("reads", self.reads, DISCLOSURE), ("writes", self.writes, DISRUPTION),
                                   ("knows", self.knows, KNOWLEDGE)):
            unknown = sorted(set(value) - set(known))
            if unknown:
                raise ValueError(f"Resources.{name}: unknown item(s) {unknown} (known: {', '.join(known)})")
            order = {k: i for i, k in enumerate(known)}
            object.__setattr__(self, name, tuple(sorted(set(value), key=order.get)))
        if not self.writes:
            raise ValueError(f"Resources.writes: an attack writes at least one channel ({', '.join(DISRUPTION)})")

    def label(self):
        """``"model nominal; reads y, u_p; writes actuators"``: the resources in words, for tables (``; knows
        controller`` after them when the attack knows more than the model)."""
        reads = ", ".join(self.reads) or "nothing"
        knows = f"; knows {', '.join(self.knows)}" if self.knows else ""
        return f"model {self.model}; reads {reads}; writes {', '.join(self.writes)}{knows}"

    def includes(self, other):
        """True when these resources hold everything ``other`` holds (a stronger or equal adversary)."""
        rank = list(MODEL_KNOWLEDGE)
        return (rank.index(self.model) >= rank.index(other.model) and set(other.reads) <= set(self.reads)
                and set(other.writes) <= set(self.writes) and set(other.knows) <= set(self.knows))
