"""The compiled back end: a model's numpy code traced once and compiled with numba.

Nothing here is written per plant or per component.  :func:`flow` traces a vector field
``f(x, u)`` (a plant's :meth:`~rzda_compare.plant.Plant.rhs`, a component's model...) and the
projection on the physical set into straight-line scalar code (:mod:`rzda_compare.compiled.trace`),
appends a generic kernel (RK4 over a batch of runs; the whole loop of a PI and a known input) and
compiles the module with numba.  A component's own kernel lives beside its numpy code and uses the
same tools (:mod:`rzda_compare.compiled.codegen`: :func:`~rzda_compare.compiled.cached`,
:func:`~rzda_compare.compiled.build_kernel`).

Caching: the generated module is a file named by the hash of its source
in :func:`cache_dir`, compiled with ``cache=True``, so every process (a
joblib or Dask worker) loads the machine code from disk after the first
compilation; in one process a module is loaded once.  Parameters are not
part of the source (they are the constant vector ``c``), so the plants of
one class share their compiled code whatever their parameters.

The numpy path stays the reference (``backend="numpy"``); where a function
cannot be traced (:class:`TraceError`), the compiled back end falls back
to it with a warning naming the reason.
"""

from __future__ import annotations

import numpy as np

from .cache import _code, cached
from .cache import build_kernel as build_kernel
from .codegen import BACKENDS as BACKENDS
from .codegen import DEFAULT_BACKEND as DEFAULT_BACKEND
from .codegen import CompiledFallbackWarning as CompiledFallbackWarning
from .codegen import _Compiled, _each, _emit, _module, _rk4_block, _rk4_source
from .codegen import available as available
from .codegen import cache_dir as cache_dir
from .codegen import check_backend as check_backend
from .codegen import fallback_warning as fallback_warning
from .loop import DisturbedLoop as DisturbedLoop
from .loop import PlantKernels as PlantKernels
from .loop import disturbed_loop as disturbed_loop
from .loop import plant_kernels as plant_kernels
from .trace import TraceError, trace

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "check_backend", "available", "cache_dir", "Flow", "flow", "TraceError",
           "CompiledFallbackWarning", "plant_flow", "model_flow", "PlantKernels", "plant_kernels",
           "DisturbedLoop", "disturbed_loop", "fallback_warning", "OutputFlow",
           "output_flow", "cached",
           "build_kernel"]


class Flow(_Compiled):
    """``x' = f(x, u)`` with ``u`` held, integrated by RK4 (and projected) for a batch of runs, compiled.

    ``f(x, u) -> (n,)`` and ``project(x) -> (n,)`` are traced on one run
    (1-d ``x`` of ``n``, ``u`` of ``m``); :meth:`step` runs them for all
    runs.  Raises :class:`TraceError` when ``f`` cannot be traced.
    """

    def __init__(self, f, n, m, project=None):
        tf = trace(f, (("x", n), ("u", m)), "f")
        if tf.n_out != n:
            raise TraceError(f"the vector field returns {tf.n_out} values for a state of {n}")
        tp = trace(project, (("x", n),), "proj") if project is not None else None
        self.source = _rk4_source(tf, tp, n, m)
        self.n, self.m = n, m
        self.c = tf.consts
        self.cp = tp.consts if tp is not None else np.zeros(0)
        self.module = _module(self.source)

    def step(self, state, u, h, n_sub):
        """``state`` ``(B, n)`` after ``n_sub`` RK4 steps of ``h`` with ``u`` ``(B, m)`` (or ``None``) held."""
        state = np.ascontiguousarray(state, dtype=float)
        B = state.shape[0]
        if u is None:
            u = np.zeros((B, 0))
        # a sample-by-sample loop's input is mostly (B, m) already, and broadcasting it costs more than the step
        elif not (isinstance(u, np.ndarray) and u.shape == (B, self.m) and u.dtype == float and u.flags.c_contiguous):
            u = np.ascontiguousarray(np.broadcast_to(u, (B, self.m)), dtype=float)
        out = np.empty_like(state)
        self.module.rk4(state, u, self.c, self.cp, float(h), int(n_sub), out)
        return out


def flow(f, n, m, project=None, *, what="a model"):
    """A :class:`Flow`, or ``None`` when it cannot be built: with one :class:`CompiledFallbackWarning` per
    reason naming ``what``, or silently with ``what=None`` (an inner part whose numpy path is cheap)."""
    reason = None
    if not available():
        reason = "numba is not installed"
    else:
        try:
            return Flow(f, n, m, project)
        except TraceError as exc:
            reason = str(exc)
    if what is not None:
        fallback_warning(what, reason)
    return None


def plant_flow(plant, *, saturate=True, project=True):
    """The compiled flow of a plant's ``rhs`` (``saturate=False``: ``dynamics``), projected after every step
    when ``project`` (``None`` when it cannot be compiled).  Traced once per plant instance (:func:`cached`)."""
    name = "rhs" if saturate else "dynamics"
    names = (name, "project") if project else (name,)
    return cached(plant, ("flow",) + names + _code(plant, *names),
                  lambda: flow(getattr(plant, name), plant.n_states, plant.n_inputs,
                               plant.project if project else None,
                               what=f"{plant.name} ({type(plant).__name__}.{', '.join(names)})"))


def model_flow(setup, *, saturate=True, project=False):
    """:func:`plant_flow` of a setup's model when its ``backend`` is ``"compiled"``, else ``None``."""
    if getattr(setup, "backend", DEFAULT_BACKEND) != "compiled":
        return None
    return plant_flow(setup.model, saturate=saturate, project=project)


class OutputFlow(_Compiled):
    """An autonomous flow ``d' = f(d)`` sampled with an output ``g(d)``: ``out_k = g(d_k)``, then ``d_{k+1}`` after
    ``n_sub`` RK4 steps of ``h`` (a signal known before the run, for one run).

    ``f(d) -> (n,)`` and ``g(d) -> (q,)`` are traced on one state ``d`` of ``n``; raises :class:`TraceError`.
    """

    def __init__(self, f, g, n):
        tf, tg = trace(f, (("x", n),), "f"), trace(g, (("x", n),), "g")
        if tf.n_out != n:
            raise TraceError(f"the vector field returns {tf.n_out} values for a state of {n}")
        i4, i8, i12 = " " * 4, " " * 8, " " * 12
        self.source = ("@njit(cache=True, nogil=True)\n"
                       "def sequence(d0, c_rhs, c_g, h, n_sub, out, last):\n"
                       '    """out[k] = g(d_k) for every sample k, d_{k+1} = n_sub RK4 steps of d_k; last = d_N."""\n' +
                       _each(n, "x_{i} = d0[{i}]", i4) + "    for k in range(out.shape[0]):\n" +
                       _emit(tg, {"x": "x_{}"}, "c_g", "out[k, {}]", "g", i8) +
                       "        for _ in range(n_sub):\n" + _rk4_block(tf, None, n, "", i12, "r") +
                       _each(n, "last[{i}] = x_{i}", i4))
        self.n, self.q = n, tg.n_out
        self.c, self.cg = tf.consts, tg.consts
        self.module = _module(self.source)

    def run(self, d0, n_samples, h, n_sub):
        """``(out (n_samples, q), d after the last sample (n,))`` from ``d0`` ``(n,)``."""
        out, last = np.empty((int(n_samples), self.q)), np.empty(self.n)
        self.module.sequence(np.ascontiguousarray(d0, dtype=float), self.c, self.cg, float(h), int(n_sub), out, last)
        return out, last


def output_flow(f, g, n, *, what=None):
    """An :class:`OutputFlow`, or ``None`` when numba is missing or ``f`` or ``g`` cannot be traced (with one
    :class:`CompiledFallbackWarning` naming ``what``, unless it is ``None``)."""
    reason = "numba is not installed"
    if available():
        try:
            return OutputFlow(f, g, n)
        except TraceError as exc:
            reason = str(exc)
    if what is not None:
        fallback_warning(what, reason)
    return None


#: Names this module had before each component's kernel moved beside its numpy code: ``{name: (module, name)}``.
_MOVED = {"NominalLoopKernel": ("rzda_compare.detectors.nominal_residual_kernel", "NominalLoopKernel"),
          "replica_run": ("rzda_compare.detectors.controller_replica_kernel", "replica_run")}


def __getattr__(name):
    """The moved names, for one release, with a :class:`DeprecationWarning` naming where they are now."""
    if name in _MOVED:
        import importlib
        import warnings

        module, attr = _MOVED[name]
        warnings.warn(f"rzda_compare.compiled.{name} moved to {module}.{attr}; this name goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'rzda_compare.compiled' has no attribute {name!r}")

