"""What the report's pages share: the page plan, names of run kinds and studies, the plant's limits and
the plugins' report hooks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _plant_kinds(studies):
    return [(st["spec"].get("plant") or {}).get("kind", "four_tank") if isinstance(st["spec"].get("plant"), dict)
            else "four_tank" for st in studies]


def errata_rows(plant_kinds=("four_tank",)):
    """Notes with evidence from the plants' plugins (``Plant.report_notes``): the errata of the paper.

    Each row is ``(printed, what goes wrong, implemented, key)``; ``key`` is ``None`` where a plugin gives none.
    """
    from ..registry import resolve

    rows = []
    for kind in dict.fromkeys(plant_kinds):
        for row in resolve("plant", kind, spec=True).report_notes():
            rows.append(tuple(row) if len(row) == 4 else (*row, None))
    return rows


def _plugin(kinds, name):
    """What the plants' plugins give for hook ``name`` (``report_reasons`` or ``report_figures``), merged."""
    from ..registry import resolve

    out = {} if name == "report_reasons" else []
    for kind in dict.fromkeys(kinds):
        got = getattr(resolve("plant", kind, spec=True), name)()
        if isinstance(out, dict):
            out.update(got)
        else:
            out.extend(got)
    return out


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
    attack = spec.get("attack", {}) if isinstance(spec.get("attack", {}), dict) else {}
    return float(attack["onset"]), float(attack["end"])  # given, or filled from the plant (_first_case)


def _run_names(spec):
    """``{run kind: display name}`` for the spec's mitigators (their labels and kinds)."""
    from ..style import run_kind_name

    kinds = {m.get("label") or m.get("kind"): m.get("kind") for m in spec.get("mitigators") or []
             if isinstance(m, dict)}
    out = {k: run_kind_name(k) for k in ("normal", "attacked")}
    out.update({f"recovery_{label}": run_kind_name(f"recovery_{label}", kinds) for label in kinds})
    return out


def _output_unit(spec):
    try:
        from ..registry import resolve

        cls = resolve("plant", (spec.get("plant") or {}).get("kind", "four_tank"), spec=True)
        return cls.outputs[0].unit if cls.outputs else ""
    except Exception:  # noqa: BLE001 - a spec from an older version: no unit, still a report
        return ""


def _u_limits(spec):
    try:
        from ..registry import resolve
        from ..spec import _validate_plant

        pl = _validate_plant(dict(spec.get("plant") or {}))
        true = resolve("plant", pl["kind"], spec=True).from_spec(pl["true"]["preset"], **pl["true"]["params"])
        return np.asarray(true.u_min, float), np.asarray(true.u_max, float), type(true).failure_event
    except Exception:  # noqa: BLE001 - limits are a decoration: a report without them is still a report
        return None, None, None


def _y_limit(spec):
    """The top of the true plant's output range (four-tank: the tank height), or ``None``."""
    try:
        from ..registry import resolve
        from ..spec import _validate_plant

        pl = _validate_plant(dict(spec.get("plant") or {}))
        true = resolve("plant", pl["kind"], spec=True).from_spec(pl["true"]["preset"], **pl["true"]["params"])
        top = float(np.max(np.asarray(getattr(true, "y_max", np.inf), float)))
        return top if np.isfinite(top) else None
    except Exception:  # noqa: BLE001 - a decoration, as the input limits
        return None


def _event_words(event):
    return (event or "").removesuffix("_time").replace("_", " ")
