"""The whole loop of a decentralised PI, a known additive input and a plant, compiled: every run and sample in
one call (:class:`PlantKernels`), also under disturbances (:class:`DisturbedLoop`)."""

from __future__ import annotations

import numpy as np

from .cache import _code, cached
from .codegen import _Compiled, _consts, _each, _emit, _module, _rk4_block, available, fallback_warning
from .trace import TraceError, trace

__all__ = ["PlantKernels", "plant_kernels", "DisturbedLoop", "disturbed_loop"]


def _loop_source(parts, law, n, m, p):
    """The whole-loop kernel (the controller's law + a known additive input + plant) with the plant's traced
    functions and the law's lines (:class:`~rzda_compare.control.kernel.LawKernel`) inlined."""
    i8, i12, i16 = " " * 8, " " * 12, " " * 16
    return ("@njit(cache=True, nogil=True)\n"
            "def closed_loop(s0, c0, r, uff, alpha, noise, law, Ts, h, n_sub, c_rhs, c_proj, c_out, c_sat,\n"
            "                rs, ry, ruc, rup):\n"
            '    """Every run over every sample: measure, the controller\'s law, add alpha, saturate, RK4 (rs, ry,\n'
            '    ruc, rup: the recorded state, output, controller output and plant input; a record of one sample is\n'
            '    scratch)."""\n'
            "    noisy = noise.shape[1] > 0\n"
            "    kuc = 1 if ruc.shape[1] > 1 else 0\n"
            "    kup = 1 if rup.shape[1] > 1 else 0\n" + _consts(parts, " " * 4) + law.load("law", " " * 4) +
            "    for b in range(s0.shape[0]):\n" + _each(n, "x_{i} = s0[b, {i}]", i8) +
            _each(law.n_state, "ci_{i} = c0[b, {i}]", i8) +
            "        for k in range(r.shape[0]):\n" + _each(n, "rs[b, k, {i}] = x_{i}", i12) +
            _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "y_{}", "o", i12) +
            "            if noisy:\n" + _each(p, "y_{i} = y_{i} + noise[b, k, {i}]", i16) +
            _each(p, "ry[b, k, {i}] = y_{i}", i12) +
            _each(m, "e_{i} = r[k, {i}] - y_{i}", i12) +
            law.output("uc_{}", "uff[k, {}]", "e_{}", "ci_{}", i12) + law.update("ci_{}", "e_{}", "ci_{}", i12) +
            _each(m, "ua_{i} = uc_{i} + alpha[k, {i}]", i12) +
            _each(m, "ruc[b, k * kuc, {i}] = uc_{i}", i12) +
            _emit(parts["sat"], {"u": "ua_{}"}, "c_sat_{}", "up_{}", "v", i12) +
            _each(m, "rup[b, k * kup, {i}] = up_{i}", i12) +
            "            for _ in range(n_sub):\n" +
            _rk4_block(parts["rhs"], parts["proj"], n, "up_{}", i16, "r", local=True))


def _loop_source_batch(parts, law, n, m, p, q=0, gain=False):
    """The whole-loop kernel with the batch innermost: sample by sample, each phase of a sample (measure and
    control; every RK4 sub-step) over every run in turn, the runs' loop innermost so that the compiler
    vectorises it; the same operations, in the same order, for every run.  Run-major records ``(B, N, k)``,
    as :meth:`PlantKernels.closed_loop`'s (a component's kernel reads them without a copy).

    Disturbed (:class:`DisturbedLoop`): ``parts["rhs"]`` takes ``m + q`` inputs, the plant input (times the
    gains ``G[k, b]`` when ``gain``) and ``q`` further ones held over the sample, ``E[k, b]``."""
    i8, i12, i16 = " " * 8, " " * 12, " " * 16
    plant_in = "U[{i}, b] = up_{i} * G[k, b, {i}]" if gain else "U[{i}, b] = up_{i}"
    disturbed = gain or q > 0

    def measure(noisy):
        return ("        for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i12) +
                _each(n, "rs[b, k, {i}] = x_{i}", i12) +
                _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "y_{}", "o", i12) +
                (_each(p, "y_{i} = y_{i} + noise[k, b, {i}]", i12) if noisy else "") +
                _each(p, "ry[b, k, {i}] = y_{i}", i12) +
                _each(m, "e_{i} = r_{i} - y_{i}", i12) + _each(law.n_state, "ci_{i} = C[{i}, b]", i12) +
                law.output("uc_{}", "f_{}", "e_{}", "ci_{}", i12) + law.update("C[{}, b]", "e_{}", "ci_{}", i12) +
                _each(m, "ua_{i} = uc_{i} + a_{i}", i12) +
                _each(m, "ruc[b, k * kuc, {i}] = uc_{i}", i12) +
                _emit(parts["sat"], {"u": "ua_{}"}, "c_sat_{}", "up_{}", "v", i12) +
                _each(m, "rup[b, k * kup, {i}] = up_{i}", i12) + _each(m, plant_in, i12) +
                "".join(f"{i12}U[{m + j}, b] = E[k, b, {j}]\n" for j in range(q)))

    return ("@njit(cache=True, nogil=True)\n"
            "def closed_loop_batch(X, C, r, uff, alpha, noise, law, Ts, h, n_sub, c_rhs, c_proj, c_out, c_sat,\n"
            "                      rs, ry, ruc, rup" + (", G, E" if disturbed else "") + "):\n"
            '    """closed_loop, the batch innermost: X (n, B), C (m, B) the state and the integrator (advanced in\n'
            '    place); noise (N, B, p); records (B, N, k) (a record of one sample is scratch, not kept)."""\n'
            "    B = X.shape[1]\n"
            f"    U = np.empty(({m + q}, B))\n"
            "    noisy = noise.shape[0] > 0\n"
            "    kuc = 1 if ruc.shape[1] > 1 else 0\n"
            "    kup = 1 if rup.shape[1] > 1 else 0\n" + _consts(parts, " " * 4) + law.load("law", " " * 4) +
            "    for k in range(r.shape[0]):\n" + _each(m, "r_{i} = r[k, {i}]", i8) +
            _each(m, "f_{i} = uff[k, {i}]", i8) + _each(m, "a_{i} = alpha[k, {i}]", i8) +
            "        if noisy:\n" + "".join("    " + ln + "\n" for ln in measure(True).splitlines()) +
            "        else:\n" + "".join("    " + ln + "\n" for ln in measure(False).splitlines()) +
            "        for _ in range(n_sub):\n"
            "            for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i16) +
            _each(m + q, "up_{i} = U[{i}, b]", i16) +
            _rk4_block(parts["rhs"], parts["proj"], n, "up_{}", i16, "r", local=True) +
            _each(n, "X[{i}, b] = x_{i}", i16))


def _law(law, args):
    """``(law, (Ts, h, n_sub))`` of the whole-loop calls' arguments after ``noise``: a law kernel and three
    numbers, or (deprecated, the calls before controllers shipped their kernels) the PI's gains ``kp, ki`` and
    three numbers."""
    if hasattr(law, "output") and hasattr(law, "consts"):
        if len(args) != 3:
            raise TypeError(f"the whole loop takes a law kernel then Ts, h, n_sub (got {len(args)} numbers)")
        return law, tuple(args)
    if len(args) != 4:
        raise TypeError("the whole loop takes a law kernel (Controller.law_kernel(Ts)) then Ts, h, n_sub")
    import warnings

    from ..control.kernel import PIKernel

    warnings.warn("PlantKernels.closed_loop(..., kp, ki, Ts, h, n_sub) is deprecated: pass the controller's "
                  "law_kernel(Ts) instead of kp, ki (this form goes in the next release)", DeprecationWarning,
                  stacklevel=3)
    return PIKernel(law, args[0]), tuple(args[1:])


class PlantKernels(_Compiled):
    """A plant's ``rhs``, ``project``, ``output`` and ``saturate`` compiled, with the whole-loop kernels.

    :meth:`closed_loop_batch` (the engine's) and :meth:`closed_loop` simulate the loop of a decentralised PI
    (``p == m``) with a precomputed feedforward and additive input ``alpha``, every run and sample in compiled code, in
    the order of the numpy engine's operations: the first with the batch innermost (sample by sample, the
    runs of a sample in turn), the second run by run (``benchmarks/bench_engine.py`` measures both).
    Raises :class:`TraceError` when one of the four cannot be traced.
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
        self.n, self.m, self.p = n, m, p
        self._modules = {}

    def _sources(self, law):
        return [_loop_source(self.parts, law, self.n, self.m, self.p),
                _loop_source_batch(self.parts, law, self.n, self.m, self.p)]

    def source_for(self, law):
        """The generated source of the loop with the controller's ``law`` (a
        :class:`~rzda_compare.control.kernel.LawKernel`)."""
        return "\n\n".join(self._sources(law))

    def module_for(self, law):
        """The compiled module of :meth:`source_for` (built once per kind and size of law: its constants are an
        argument)."""
        key = (type(law), law.n_state, getattr(law, "m", None), getattr(law, "p", None))
        mod = self._modules.get(key)
        if mod is None:
            mod = self._modules[key] = _module(self.source_for(law))
        return mod

    def __getstate__(self):  # pickled without the compiled modules (a worker loads them from the cache)
        return {k: v for k, v in self.__dict__.items() if k != "_modules"}

    def __setstate__(self, state):
        self.__dict__.update(state, _modules={})

    def closed_loop(self, s0, c0, r, uff, alpha, noise, law, *args, keep_uc=True, keep_up=True):
        """``(state, y, u_c, u_p)`` run-major ``(B, N, k)`` (``u_c``/``u_p`` ``None`` when not kept).

        ``law``: the controller's :meth:`~rzda_compare.control.Controller.law_kernel`, then ``Ts, h, n_sub``.
        """
        law, (Ts, h, n_sub) = _law(law, args)
        B, N = s0.shape[0], r.shape[0]
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        rs = np.empty((B, N, self.n))
        ry = np.empty((B, N, self.p))
        ruc = np.empty((B, N if keep_uc else 1, self.m))
        rup = np.empty((B, N if keep_up else 1, self.m))
        noise = np.zeros((B, 0, self.p)) if noise is None else f64(noise)
        c = {k: t.consts for k, t in self.parts.items()}
        self.module_for(law).closed_loop(f64(s0), f64(c0), f64(r), f64(uff), f64(alpha), noise, f64(law.consts),
                                         float(Ts), float(h), int(n_sub), c["rhs"], c["proj"], c["out"], c["sat"],
                                         rs, ry, ruc, rup)
        return rs, ry, (ruc if keep_uc else None), (rup if keep_up else None)

    def closed_loop_batch(self, s0, c0, r, uff, alpha, noise, law, *args, keep_uc=True, keep_up=True,
                          gain=None, inputs=None):
        """:meth:`closed_loop` with the batch innermost (``noise`` time-major ``(N, B, p)``): the same numbers and
        records.  ``gain`` and ``inputs``: a :class:`DisturbedLoop`'s, time-major."""
        law, (Ts, h, n_sub) = _law(law, args)
        B, N = s0.shape[0], r.shape[0]
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        rs = np.empty((B, N, self.n))
        ry = np.empty((B, N, self.p))
        ruc = np.empty((B, N if keep_uc else 1, self.m))
        rup = np.empty((B, N if keep_up else 1, self.m))
        noise = np.zeros((0, B, self.p)) if noise is None else f64(noise)
        c = {k: t.consts for k, t in self.parts.items()}
        X, C = f64(np.transpose(s0)), f64(np.transpose(c0))  # the run axis last
        extra = self._extra(gain, inputs, N, B)
        self.module_for(law).closed_loop_batch(X, C, f64(r), f64(uff), f64(alpha), noise, f64(law.consts), float(Ts),
                                               float(h), int(n_sub), c["rhs"], c["proj"], c["out"], c["sat"], rs, ry,
                                               ruc, rup, *extra)
        return rs, ry, (ruc if keep_uc else None), (rup if keep_up else None)

    def _extra(self, gain, inputs, N, B):
        if gain is not None or inputs is not None:
            raise ValueError("gains and further inputs need a DisturbedLoop")
        return ()


class DisturbedLoop(PlantKernels):
    """:meth:`PlantKernels.closed_loop_batch` of a plant under disturbances: the input gains ``(N, B, m)`` and
    ``q`` further inputs ``(N, B, q)`` of ``rate(x, v)`` (``v``: the plant input, times the gains, then those
    inputs), each held over a sample.  The plant's output, saturation and projection are its own.

    ``rate`` is traced on ``(x (n,), v (m + q,))``; raises :class:`TraceError`.
    """

    def __init__(self, plant, rate, q, gain):
        n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
        base = plant_kernels(plant, warn=False)
        if base is None:
            raise TraceError(f"{plant.name}'s own kernels cannot be compiled")
        self.parts = dict(base.parts, rhs=trace(rate, (("x", n), ("u", m + q)), "rhs"))
        if self.parts["rhs"].n_out != n:
            raise TraceError(f"{plant.name}: the disturbed vector field returns {self.parts['rhs'].n_out} values, "
                             f"not {n}")
        self.n, self.m, self.p, self.q, self.gain = n, m, p, q, gain
        self._modules = {}

    def _sources(self, law):
        return [_loop_source_batch(self.parts, law, self.n, self.m, self.p, q=self.q, gain=self.gain)]

    def closed_loop(self, *args, **kwargs):
        raise NotImplementedError("a DisturbedLoop has the batch-innermost kernel only (closed_loop_batch)")

    def _extra(self, gain, inputs, N, B):
        # C-contiguous and writable: a read-only view (a broadcast) would compile a second specialisation
        f64 = lambda a: np.require(a, dtype=float, requirements=["C", "W"])  # noqa: E731
        if (gain is None) == self.gain or (inputs is None) != (self.q == 0):
            raise ValueError(f"this loop takes {'gains' if self.gain else 'no gains'} and {self.q} further inputs")
        G = np.zeros((0, 0, 0)) if gain is None else f64(np.broadcast_to(gain, (N, B, self.m)))
        E = np.zeros((0, 0, 0)) if inputs is None else f64(np.broadcast_to(inputs, (N, B, self.q)))
        return G, E


def disturbed_loop(plant, rate, q, gain, key):
    """A :class:`DisturbedLoop`, or ``None`` when it cannot be compiled (silently: the sample-by-sample loop
    with its compiled step is the fallback).  Traced once per plant and ``key`` (:func:`cached`): ``key``
    names what ``rate`` computes besides the plant's methods."""
    def build():
        if not available():
            return None
        try:
            return DisturbedLoop(plant, rate, q, gain)
        except TraceError:
            return None

    return cached(plant, ("disturbed", q, gain) + tuple(key) +
                  _code(plant, "rhs", "project", "output", "saturate", "disturbance_rhs"), build)


def plant_kernels(plant, *, warn=True):
    """:class:`PlantKernels` of a plant, or ``None`` (with one warning per reason) when it cannot be compiled.

    Traced once per plant instance (:func:`cached`); the compiled module is loaded once per process
    (it is named by its source).
    """
    def build():
        if not available():
            if warn:
                fallback_warning(plant.name, "numba is not installed")
            return None
        try:
            return PlantKernels(plant)
        except TraceError as exc:
            if warn:
                fallback_warning(f"{plant.name} ({type(plant).__name__}.rhs, project, output, saturate)", str(exc))
            return None

    return cached(plant, ("kernels",) + _code(plant, "rhs", "project", "output", "saturate"), build)
