"""The compiled back end: a plant's numpy code traced once and compiled with numba.

Nothing here is written per plant.  :func:`flow` traces a vector field
``f(x, u)`` (a plant's :meth:`~rzda_compare.plant.Plant.rhs`, an
attacker's zero dynamics...) and the projection on the physical set into
straight-line scalar code (:mod:`rzda_compare.compiled.trace`), appends a
generic kernel (RK4 over a batch of runs; the unscented Kalman filter's
step) and compiles the module with numba.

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

from .codegen import BACKENDS as BACKENDS
from .codegen import DEFAULT_BACKEND as DEFAULT_BACKEND
from .codegen import CompiledFallbackWarning as CompiledFallbackWarning
from .codegen import _Compiled, _each, _emit, _module, _rk4_block, _rk4_source
from .codegen import available as available
from .codegen import cache_dir as cache_dir
from .codegen import check_backend as check_backend
from .codegen import fallback_warning as fallback_warning
from .kernels import NominalLoopKernel as NominalLoopKernel
from .kernels import _ukf_source
from .kernels import replica_run as replica_run
from .trace import TraceError, trace

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "check_backend", "available", "cache_dir", "Flow", "flow", "TraceError",
           "CompiledFallbackWarning", "plant_flow", "model_flow", "PlantKernels", "plant_kernels",
           "NominalLoopKernel", "fallback_warning", "replica_run"]


def _loop_source(parts, n, m, p):
    """The whole-loop kernel (PI + open-loop attack + plant) with the plant's traced functions inlined."""
    i8, i12, i16 = " " * 8, " " * 12, " " * 16
    return ("@njit(cache=True, nogil=True)\n"
            "def closed_loop(s0, c0, r, uff, alpha, noise, kp, ki, Ts, h, n_sub, c_rhs, c_proj, c_out, c_sat,\n"
            "                rs, ry, ruc, rup):\n"
            '    """Every run over every sample: measure, PI, attack, saturate, RK4 (rs, ry, ruc, rup: the recorded\n'
            '    state, output, controller output and plant input; a record of one sample is scratch, not kept)."""\n'
            "    noisy = noise.shape[1] > 0\n"
            "    kuc = 1 if ruc.shape[1] > 1 else 0\n"
            "    kup = 1 if rup.shape[1] > 1 else 0\n"
            "    for b in range(s0.shape[0]):\n" + _each(n, "x_{i} = s0[b, {i}]", i8) +
            _each(m, "ci_{i} = c0[b, {i}]", i8) +
            "        for k in range(r.shape[0]):\n" + _each(n, "rs[b, k, {i}] = x_{i}", i12) +
            _emit(parts["out"], {"x": "x_{}"}, "c_out", "y_{}", "o", i12) +
            "            if noisy:\n" + _each(p, "y_{i} = y_{i} + noise[b, k, {i}]", i16) +
            _each(p, "ry[b, k, {i}] = y_{i}", i12) +
            _each(m, "e_{i} = r[k, {i}] - y_{i}", i12) +
            _each(m, "uc_{i} = uff[k, {i}] + kp[{i}] * e_{i} + ki[{i}] * ci_{i}", i12) +
            _each(m, "ci_{i} = ci_{i} + Ts * e_{i}", i12) +
            _each(m, "ua_{i} = uc_{i} + alpha[k, {i}]", i12) +
            _each(m, "ruc[b, k * kuc, {i}] = uc_{i}", i12) +
            _emit(parts["sat"], {"u": "ua_{}"}, "c_sat", "up_{}", "v", i12) +
            _each(m, "rup[b, k * kup, {i}] = up_{i}", i12) +
            "            for _ in range(n_sub):\n" + _rk4_block(parts["rhs"], parts["proj"], n, "up_{}", i16, "r"))


class PlantKernels(_Compiled):
    """A plant's ``rhs``, ``project``, ``output`` and ``saturate`` compiled, with the whole-loop kernel.

    :meth:`closed_loop` simulates the loop of a decentralised PI (``p == m``)
    with a precomputed feedforward and attack signal, every run and sample in
    compiled code, in the order of the numpy engine's operations.  Raises
    :class:`TraceError` when one of the four cannot be traced.
    """

    def __init__(self, plant):
        n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
        self.parts = {"rhs": trace(plant.rhs, (("x", n), ("u", m)), "rhs"),
                      "proj": trace(plant.project, (("x", n),), "proj"),
                      "out": trace(plant.output, (("x", n),), "out"),
                      "sat": trace(plant.saturate, (("u", m),), "sat")}
        for name, want in (("rhs", n), ("proj", n), ("out", p), ("sat", m)):
            if self.parts[name].n_out != want:
                raise TraceError(f"{plant.name}.{name} returns {self.parts[name].n_out} values, not {want}")
        self.source = _loop_source(self.parts, n, m, p) + "\n\n" + _ukf_source(self.parts["rhs"], self.parts["out"],
                                                                               n, m, p)
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def closed_loop(self, s0, c0, r, uff, alpha, noise, kp, ki, Ts, h, n_sub, *, keep_uc=True, keep_up=True):
        """``(state, y, u_c, u_p)`` run-major ``(B, N, k)`` (``u_c``/``u_p`` ``None`` when not kept)."""
        B, N = s0.shape[0], r.shape[0]
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        rs = np.empty((B, N, self.n))
        ry = np.empty((B, N, self.p))
        ruc = np.empty((B, N if keep_uc else 1, self.m))
        rup = np.empty((B, N if keep_up else 1, self.m))
        noise = np.zeros((B, 0, self.p)) if noise is None else f64(noise)
        c = {k: t.consts for k, t in self.parts.items()}
        self.module.closed_loop(f64(s0), f64(c0), f64(r), f64(uff), f64(alpha), noise, f64(kp), f64(ki),
                                float(Ts), float(h), int(n_sub), c["rhs"], c["proj"], c["out"], c["sat"],
                                rs, ry, ruc, rup)
        return rs, ry, (ruc if keep_uc else None), (rup if keep_up else None)

    def ukf(self, x, P, sigmas, started, u_p, y, Wm, Wc, Q, R, scale, normalize, h, n_sub):
        """The UKF's innovations ``(B, N, p)`` over a record (``x``, ``P``, ``sigmas``, ``started``: updated in place).

        Raises ``numpy.linalg.LinAlgError`` naming the sample where a covariance is not positive definite.
        """
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        res = np.empty((B, N, self.p))
        k = self.module.ukf_run(x, P, sigmas, started, f64(u_p), f64(y), f64(Wm), f64(Wc), f64(Q), f64(R),
                                float(scale), bool(normalize), float(h), int(n_sub), self.parts["rhs"].consts,
                                self.parts["out"].consts, res)
        if k >= 0:
            raise np.linalg.LinAlgError(f"a covariance of the filter is not positive definite at sample {k}")
        return res


def plant_kernels(plant):
    """:class:`PlantKernels` of a plant, or ``None`` (with one warning per reason) when it cannot be compiled.

    Traced on every call, so a plant changed since is never run with stale constants; the compiled
    module itself is loaded once per process (it is named by its source).
    """
    if not available():
        fallback_warning(plant.name, "numba is not installed")
        return None
    try:
        return PlantKernels(plant)
    except TraceError as exc:
        fallback_warning(plant.name, str(exc))
        return None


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
        u = np.zeros((B, 0)) if u is None else np.ascontiguousarray(np.broadcast_to(u, (B, self.m)), dtype=float)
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
    when ``project`` (``None`` when it cannot be compiled).  Traced on every call (see :func:`plant_kernels`):
    callers keep it for a run."""
    f = plant.rhs if saturate else plant.dynamics
    return flow(f, plant.n_states, plant.n_inputs, plant.project if project else None, what=plant.name)


def model_flow(setup, *, saturate=True, project=False):
    """:func:`plant_flow` of a setup's model when its ``backend`` is ``"compiled"``, else ``None``."""
    if getattr(setup, "backend", DEFAULT_BACKEND) != "compiled":
        return None
    return plant_flow(setup.model, saturate=saturate, project=project)
