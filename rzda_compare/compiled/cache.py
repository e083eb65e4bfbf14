"""What is traced and compiled once per process: kernels keyed by the code and the values of what they were
traced from (:func:`cached`), and the fallback of a kernel that cannot be built (:func:`build_kernel`)."""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict

import numpy as np

from .codegen import fallback_warning
from .trace import TraceError

__all__ = ["cached", "build_kernel"]


def cached(owner, key, build):
    """``build()`` once per ``key``, class and state of ``owner`` (a plant, a controller) in this process.

    Tracing and code generation cost milliseconds; a single run must not pay them at every call.  What is
    traced from an object depends on its code (``key`` names the functions, :func:`_code`) and on its
    attributes' values (:func:`_state`): an object whose parameters or methods are changed is traced again;
    another object of the same class and values reuses the first one's kernels.  ``None`` (cannot be
    compiled, its warning given once) is not kept: the reason may pass (a kernel cache that could not be
    written).  The last :data:`_KEEP` entries are kept.
    """
    held = []
    k = (key, type(owner), _state(owner, held))
    with _CACHE_LOCK:
        hit = _CACHE.get(k)
        if hit is not None:
            _CACHE.move_to_end(k)
            return hit[0]
    value = build()
    if value is None:
        return None
    with _CACHE_LOCK:
        _CACHE[k] = (value, held)  # held: the objects known by identity stay alive, so no id is reused
        while len(_CACHE) > _KEEP:
            _CACHE.popitem(last=False)
    return value


_CACHE: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()
#: how many traced objects :func:`cached` keeps
_KEEP = 256
#: attributes that are caches, not parameters: they are left out of an owner's state
_CACHES = frozenset({"_normal_form", "_held"})


def _fingerprint(v, held):
    """A comparable value standing for ``v``: numbers and strings themselves, arrays by their bytes,
    containers and dataclasses element by element, any other object by its identity (kept in ``held``)."""
    if v is None or isinstance(v, (bool, int, float, complex, str, bytes)):
        return v
    if isinstance(v, np.ndarray):
        return ("array", v.shape, v.dtype.str, v.tobytes())
    if isinstance(v, (tuple, list)):
        return (type(v).__name__,) + tuple(_fingerprint(a, held) for a in v)
    if isinstance(v, dict):
        return ("dict",) + tuple((k, _fingerprint(a, held)) for k, a in v.items())
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return (type(v),) + tuple(_fingerprint(getattr(v, f.name), held) for f in dataclasses.fields(v))
    held.append(v)
    return ("id", id(v))


def _state(owner, held):
    """The values of ``owner``'s attributes (:func:`_fingerprint`), caches left out."""
    return tuple((k, _fingerprint(v, held)) for k, v in vars(owner).items() if k not in _CACHES)


def build_kernel(build, what):
    """``build()`` (a component's kernel), or ``None`` with one :class:`CompiledFallbackWarning` naming ``what``
    and the reason when a part cannot be traced."""
    try:
        return build()
    except TraceError as exc:
        fallback_warning(what, str(exc))
        return None


def _code(owner, *names):
    """The functions behind ``owner``'s methods ``names`` (what a trace of them depends on, besides values)."""
    return tuple(getattr(getattr(owner, n), "__func__", getattr(owner, n)) for n in names)
