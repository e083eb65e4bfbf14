"""Component registries: one entry-point group per kind, or ``module:Class``.

======================  ==================================  =====================================
kind                    entry-point group                   base class (contract)
======================  ==================================  =====================================
plant                   ``rzda_compare.plants``             :class:`rzda_compare.plant.Plant`
controller              ``rzda_compare.controllers``        :class:`rzda_compare.control.Controller`
attack                  ``rzda_compare.attacks``            :class:`rzda_compare.attacks.Attack`
detector                ``rzda_compare.detectors``          :class:`rzda_compare.detector.Detector`
mitigator               ``rzda_compare.mitigators``         :class:`rzda_compare.mitigation.Mitigator`
disturbance             ``rzda_compare.disturbances``       :class:`rzda_compare.disturbances.Disturbance`
component               ``rzda_compare.components``         :class:`rzda_compare.components.LoopComponent`
metric                  ``rzda_compare.metrics``            :class:`rzda_compare.metrics.Metric`
======================  ==================================  =====================================

A spec names a component by its registry name: an entry point of an installed
package.  A spec is data, and naming ``module:Class`` in it would import that
module, which runs the module's top-level code; so a spec may name
``module:Class`` only when the user opts in, for one run:

- ``rzda run --allow-imports`` (and ``rzda report --allow-imports``);
- ``RZDA_ALLOW_IMPORTS=1`` in the environment;
- in Python, ``with rzda_compare.registry.allow_imports(): ...`` or the
  ``allow_imports=True`` keyword of :func:`rzda_compare.study.run_study`.

Without it, such a spec is refused before anything is imported.  With it, the
module is imported, then the object is checked to be a subclass of the kind's
base class *before* anything of it is called, so the study only runs classes
of the right contract.  A ``module:Class`` is looked up on ``sys.path`` and,
when not found there, in the current working directory (a detector in the
folder you run from plugs in without setting ``PYTHONPATH``).  Code that calls
:func:`resolve` itself (a script, a test) is code the user wrote: it may name
``module:Class`` without opting in.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

__all__ = ["GROUPS", "available", "resolve", "available_detectors", "get_detector", "make_detector",
           "RegistryError", "allow_imports", "imports_allowed", "ALLOW_IMPORTS_ENV"]

#: kind -> entry-point group
GROUPS = {
    "plant": "rzda_compare.plants",
    "controller": "rzda_compare.controllers",
    "attack": "rzda_compare.attacks",
    "detector": "rzda_compare.detectors",
    "mitigator": "rzda_compare.mitigators",
    "disturbance": "rzda_compare.disturbances",
    "component": "rzda_compare.components",
    "metric": "rzda_compare.metrics",
}
GROUP = GROUPS["detector"]


class RegistryError(ValueError):
    """A component name that does not resolve to a class of the right contract."""


def _base(kind):
    if kind == "plant":
        from .plant import Plant
        return Plant
    if kind == "controller":
        from .control import Controller
        return Controller
    if kind == "attack":
        from .attacks import Attack
        return Attack
    if kind == "detector":
        from .detector import Detector
        return Detector
    if kind == "mitigator":
        from .mitigation import Mitigator
        return Mitigator
    if kind == "disturbance":
        from .disturbances import Disturbance
        return Disturbance
    if kind == "component":
        from .components import LoopComponent
        return LoopComponent
    if kind == "metric":  # a score of the runs, or of a detector
        from .metrics.detection import DetectionMetric
        from .metrics.plugins import Metric
        return (Metric, DetectionMetric)
    raise KeyError(kind)


_AVAILABLE: dict = {}

#: The environment variable that lets specs name ``module:Class`` (``1``, ``true`` or ``yes``).
ALLOW_IMPORTS_ENV = "RZDA_ALLOW_IMPORTS"
_ALLOWED = [False]


def imports_allowed() -> bool:
    """Whether a spec may name ``module:Class`` now (:func:`allow_imports` or ``RZDA_ALLOW_IMPORTS``)."""
    return _ALLOWED[-1] or os.environ.get(ALLOW_IMPORTS_ENV, "").strip().lower() in ("1", "true", "yes")


@contextlib.contextmanager
def allow_imports(allowed: bool = True):
    """Let specs validated inside the ``with`` block name ``module:Class`` (``allowed=False``: refuse them).

    Examples
    --------
    >>> from rzda_compare.registry import allow_imports, imports_allowed
    >>> with allow_imports():
    ...     imports_allowed()
    True
    """
    _ALLOWED.append(bool(allowed))
    try:
        yield
    finally:
        _ALLOWED.pop()


def available(kind: str, *, refresh=False) -> dict:
    """Registry name -> ``"module:Class"`` for every registered component of ``kind``.

    Read from the installed entry points once per process (reading them
    takes milliseconds, and a sweep resolves every component of every case);
    ``refresh=True`` reads them again, e.g. after installing a plugin.
    """
    if refresh or kind not in _AVAILABLE:
        _AVAILABLE[kind] = dict(sorted((ep.name, ep.value) for ep in entry_points(group=GROUPS[kind])))
    return dict(_AVAILABLE[kind])


def _import(target, kind):
    mod, _, attr = target.partition(":")
    if not mod or not attr:
        raise RegistryError(f"{kind} {target!r}: expected a registry name or 'module:Class'")
    try:
        obj = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name != mod.split(".")[0]:
            raise RegistryError(f"{kind} {target!r}: cannot import module {mod!r} ({exc})") from None
        obj = _import_beside(mod, kind, target, exc)
    except ImportError as exc:
        raise RegistryError(f"{kind} {target!r}: cannot import module {mod!r} ({exc})") from None
    _check_clash(mod, kind, target)
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise RegistryError(f"{kind} {target!r}: module {mod!r} has no attribute {attr!r}") from None
    return obj


#: Folders a ``module:Class`` is looked for in after ``sys.path``: the spec's own (:func:`modules_beside`).
_BESIDE: list = []
#: Top-level module name -> the folder it was imported from by :func:`_import_beside`.
_FROM_FOLDER: dict = {}


def _check_clash(mod, kind, target):
    """Refuse a module already imported from another spec's folder where this spec's folder has its own of the
    same name: one process holds one module of a name, so the second spec would run the first's code."""
    top = mod.split(".")[0]
    was = _FROM_FOLDER.get(top)
    here = next((f for f in reversed(_BESIDE) if f), None)
    if was is None or here is None or here == was or str(Path.cwd()) == was:
        return
    if (Path(here) / f"{top}.py").is_file() or (Path(here) / top / "__init__.py").is_file():
        raise RegistryError(f"{kind} {target!r}: module {top!r} is already imported from {was}, and {here} has "
                            "another of the same name; one process imports one module of a name: rename one, "
                            "or run the two specs in separate commands")


@contextlib.contextmanager
def modules_beside(folder):
    """Look for ``module:Class`` modules in ``folder`` too (the spec file's folder), inside the ``with`` block;
    ``None``: nothing added."""
    _BESIDE.append(None if folder is None else str(Path(folder).resolve()))
    try:
        yield
    finally:
        _BESIDE.pop()


def _import_beside(mod, kind, target, exc):
    """``mod`` from the folder the user runs from, else from the spec's folder (:func:`modules_beside`)."""
    tried = []
    for folder in [str(Path.cwd()), *reversed([f for f in _BESIDE if f])]:
        if folder in sys.path or folder in tried:
            continue
        tried.append(folder)
        sys.path.append(folder)
        try:
            found = importlib.import_module(mod)
            _FROM_FOLDER.setdefault(mod.split(".")[0], folder)
            return found
        except ModuleNotFoundError as exc2:
            if exc2.name != mod.split(".")[0]:
                raise RegistryError(f"{kind} {target!r}: cannot import module {mod!r} ({exc2})") from None
        except ImportError as exc2:
            raise RegistryError(f"{kind} {target!r}: cannot import module {mod!r} ({exc2})") from None
        finally:
            sys.path.remove(folder)
    where = f"; looked on sys.path and in {', '.join(tried)}" if tried else ""
    raise RegistryError(f"{kind} {target!r}: cannot import module {mod!r} ({exc}{where})") from None


def resolve(kind: str, name: str, *, spec: bool = True):
    """The class of ``kind`` for a registry name or ``module:Class``; nothing of it is called.

    The one gate between data and code: every reader of a spec or a results folder resolves its kinds
    here, and ``module:Class``, which imports the module and so runs its code, is refused before any
    import unless imports are allowed (:func:`allow_imports`, ``--allow-imports``,
    ``RZDA_ALLOW_IMPORTS=1``).

    Parameters
    ----------
    kind : str
        One of :data:`GROUPS` (``"plant"``, ``"detector"``, ...).
    name : str
        A registry name, or ``"module:Class"``.
    spec : bool, default True
        The name may come from data (a spec, a folder's files): ``module:Class`` is
        refused, before any import, unless :func:`imports_allowed`.  ``False`` only
        where the name is the caller's own code (an argument written in Python).

    Returns
    -------
    type
        A subclass of the kind's base class.

    Raises
    ------
    RegistryError
        For an unknown name, a ``module:Class`` in a spec without the opt-in, a
        module that cannot be imported, or an object that is not a subclass of
        the kind's base class.
    """
    if not isinstance(name, str) or not name:
        raise RegistryError(f"{kind}: expected a registry name or 'module:Class' (got {name!r})")
    reg = available(kind)
    if name in reg:
        obj = _import(reg[name], kind)
    elif ":" in name:
        if spec and not imports_allowed():
            raise RegistryError(f"{kind} {name!r} is not registered (registered: {', '.join(reg) or 'none'}); a spec "
                                f"may name 'module:Class' only with --allow-imports or {ALLOW_IMPORTS_ENV}=1 "
                                "(that imports the module and runs its code)")
        obj = _import(name, kind)
    else:
        raise RegistryError(f"unknown {kind} {name!r} (registered: {', '.join(reg) or 'none'}; "
                            "or give 'module:Class')")
    base = _base(kind)
    if not (isinstance(obj, type) and issubclass(obj, base)):
        what = type(obj).__name__ if not isinstance(obj, type) else f"class {obj.__name__}"
        bases = " or ".join(f"{b.__module__}.{b.__name__}" for b in (base if isinstance(base, tuple) else (base,)))
        raise RegistryError(f"{kind} {name!r} is a {what}, not a subclass of {bases}; "
                            f"a spec may name only {kind} classes")
    return obj


# --- detectors (the first plugin kind; kept for users of 0.1) -------------------------------------------

def available_detectors() -> dict:
    """Registry name -> ``"module:Class"`` for every registered detector.

    Returns
    -------
    dict
        Registry name -> ``"module:Class"``.
    """
    return available("detector")


def get_detector(name: str):
    """The detector class for a registry name or ``module:Class``, named in the caller's own code.

    A name read from data (a spec, a folder) goes through :func:`resolve`, which refuses ``module:Class``
    without the opt-in.

    Parameters
    ----------
    name : str
        A registry name or ``"module:Class"``.

    Returns
    -------
    type
        The detector class.

    Raises
    ------
    ValueError
        ``"detector.kind: ..."`` for a name that does not resolve to a Detector.
    """
    try:
        return resolve("detector", name, spec=False)
    except RegistryError as exc:
        raise ValueError(f"detector.kind: {exc}") from None


def make_detector(name: str, **params):
    """Instantiate a detector by name with hyperparameters (validated against its declaration).

    Parameters
    ----------
    name : str
        A registry name or ``"module:Class"``.
    **params
        Its hyperparameters.

    Returns
    -------
    Detector
        The detector, not reset.
    """
    cls = get_detector(name)
    cls.validate_params(params, "detector.params")
    return cls(**params)
