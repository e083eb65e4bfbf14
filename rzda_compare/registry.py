"""Detector registry: entry-point group ``rzda_compare.detectors`` or ``module:Class``."""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

__all__ = ["GROUP", "available_detectors", "get_detector", "make_detector"]

GROUP = "rzda_compare.detectors"

# Fallback when the distribution's metadata is not installed (running from a source tree).
_BUILTIN = {
    "nominal_residual": "detectors.nominal_residual:NominalResidual",
    "luenberger": "detectors.luenberger:Luenberger",
    "ukf": "detectors.ukf:UKF",
    "linear_zda_filter": "detectors.linear_zda_filter:LinearZDAFilter",
    "controller_replica": "detectors.controller_replica:ControllerReplica",
}


def available_detectors() -> dict:
    """Registry name -> ``"module:Class"`` for every registered detector."""
    found = dict(_BUILTIN)
    for ep in entry_points(group=GROUP):
        found[ep.name] = ep.value
    return dict(sorted(found.items()))


def _load(target):
    mod, _, attr = target.partition(":")
    if not attr:
        raise ValueError(f"detector {target!r}: expected a registry name or 'module:Class'")
    try:
        obj = importlib.import_module(mod)
    except ImportError as exc:
        raise ValueError(f"detector {target!r}: cannot import module {mod!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f"detector {target!r}: module {mod!r} has no attribute {attr!r}") from None
    return obj


def get_detector(name: str):
    """The detector class for a registry name or ``module:Class``."""
    reg = available_detectors()
    if name in reg:
        return _load(reg[name])
    if ":" in name:
        return _load(name)
    raise ValueError(f"detector.name: unknown detector {name!r} (registered: {', '.join(reg)})")


def make_detector(name: str, **params):
    """Instantiate a detector by name with hyperparameters (unknown ones are a ``TypeError``)."""
    cls = get_detector(name)
    try:
        return cls(**params)
    except TypeError as exc:
        raise TypeError(f"detector.params: {exc}") from None
