"""What the report's pages share: the page plan, names of run kinds and studies, the plant's limits and
the plugins' report hooks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..registry import resolve
from ..spec import build_plants
from ..style import run_kind_name


def errata_rows(reproduction=None):
    """The errata of a reproduction's paper, with evidence (:meth:`~rzda_compare.reproduction.Reproduction.notes`).

    Parameters
    ----------
    reproduction : Reproduction, optional
        The reproduction (none: no rows).

    Returns
    -------
    list of tuple
        ``(printed, what goes wrong, implemented, key)``; ``key`` is ``None`` where the plugin gives none.
    """
    if reproduction is None:
        return []
    return [tuple(row) if len(row) == 4 else (*row, None) for row in reproduction.notes()]


@dataclass
class _Page:
    """One planned page: made only when its number is known (the front matter refers to later pages)."""

    key: str
    contents: str
    make: object
    caption: str = ""
    section: str = ""


def _name(st):
    return st["manifest"].get("spec_name") or st["folder"].name


def _attack_window(spec):
    """``(onset, end)`` of a validated spec's attack."""
    return float(spec.attack.onset), float(spec.attack.end)


def _run_names(spec):
    """``{run kind: display name}`` for a validated spec's mitigators (their labels and kinds)."""

    kinds = {m.label: m.kind for m in spec.mitigators}
    out = {k: run_kind_name(k) for k in ("normal", "attacked")}
    out.update({f"recovery_{label}": run_kind_name(f"recovery_{label}", kinds) for label in kinds})
    return out


def _true_plant(spec):

    return build_plants(spec)[0]


def _output_unit(spec):
    """The unit of the true plant's outputs when they share one (else ``""``)."""

    units = {o.unit for o in resolve("plant", spec.plant.kind).outputs}
    return units.pop() if len(units) == 1 else ""


def _u_limits(spec):
    """``(u_min, u_max, failure event)`` of a validated spec's true plant."""
    true = _true_plant(spec)
    return np.asarray(true.u_min, float), np.asarray(true.u_max, float), type(true).failure_event


def _y_limit(spec):
    """The top of the true plant's output range (four-tank: the tank height), or ``None``."""
    top = float(np.max(np.asarray(getattr(_true_plant(spec), "y_max", np.inf), float)))
    return top if np.isfinite(top) else None


def _event_words(event):
    return (event or "").removesuffix("_time").replace("_", " ")
