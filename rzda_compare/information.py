"""What a detector reads and knows (its information set): the declaration tables and the report group by."""

from __future__ import annotations

from dataclasses import dataclass

#: What a defender may know besides the signals it reads, in the order tables list them.
KNOWLEDGE = {
    "controller": "the loop's controller law and gains",
    "nominal_model": "the nominal plant model (and the design point it is linearised at)",
    "reference": "the set-point the controller is given (a detector placed with the controller has it)",
    "commissioning": "an attack-free record of the loop at commissioning",
    "normal_record": "a record of normal operation, legitimate variation included",
}


@dataclass(frozen=True)
class Information:
    """A detector's information set: the run signals it reads and what it knows (:data:`KNOWLEDGE`).

    ``reads`` holds ``"u_p"``, ``"y"`` and the names of extra measured signals (e.g. ``"h3"``);
    ``knows`` a subset of :data:`KNOWLEDGE`.  Sets are compared as sets: two detectors with equal
    ones are in the same information set.  Where the detector sits follows (:attr:`placement`): one that knows
    the reference is placed with the controller, which the defender runs; the others read the plant's signals.
    """

    reads: tuple = ("u_p", "y")
    knows: tuple = ()

    def __post_init__(self):
        unknown = sorted(set(self.knows) - set(KNOWLEDGE))
        if unknown:
            raise ValueError(f"Information.knows: unknown item(s) {unknown} (known: {', '.join(KNOWLEDGE)})")
        order = {k: i for i, k in enumerate(KNOWLEDGE)}
        object.__setattr__(self, "reads", tuple(dict.fromkeys(self.reads)))
        object.__setattr__(self, "knows", tuple(sorted(set(self.knows), key=order.get)))

    @property
    def oracle(self):
        """True when the set includes the reference, which no real defender has."""
        return "reference" in self.knows

    @property
    def placement(self):
        """Where the detector sits: ``"with the controller"`` where it knows the set-point (the reference), which
        the defender's own controller is given, else ``"at the plant"``."""
        return "with the controller" if self.oracle else "at the plant"

    def label(self):
        """``"reads u_p, y; knows controller, nominal model"``: the set in words, for tables."""
        knows = ", ".join(k.replace("_", " ") for k in self.knows) or "nothing else"
        return f"reads {', '.join(self.reads)}; knows {knows}"

    def short(self):
        """``"u_p, y; controller, model"``: the set in a few words, for table cells (``-`` when it knows nothing)."""
        words = {"nominal_model": "model", "normal_record": "normal record"}
        knows = ", ".join(words.get(k, k) for k in self.knows) or "-"
        return f"{', '.join(self.reads)}; {knows}"

    def includes(self, other):
        """True when this set holds everything ``other`` holds."""
        return set(other.reads) <= set(self.reads) and set(other.knows) <= set(self.knows)
