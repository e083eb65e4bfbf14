"""The compiled kernel of the paper's detector (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`):
the nominal model closed with the PI over a whole record."""

from __future__ import annotations

import numpy as np

from rzda_compare.compiled.codegen import (
    _Compiled,
    _consts,
    _each,
    _emit,
    _module,
    _rk4_block,
)
from rzda_compare.compiled.trace import TraceError, trace
from rzda_compare.control.kernel import PIKernel


def _nominal_source(parts, law, n, m, p):
    """The paper's detector over a whole record: the nominal model closed with the controller's law (its
    :class:`~rzda_compare.control.kernel.LawKernel`), driven by ``y``.

    The batch innermost (each phase of a sample over every run in turn, as the engine's loop): the same
    operations, in the same order, for every run.
    """
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "um_{}", "v", i12) if "sat" in parts
           else _each(m, "um_{i} = uc_{i}", i12))
    return ("@njit(cache=True, nogil=True)\n"
            "def nominal_run(X, C, u_p, y, law, Ts, h, n_sub, c_rhs, c_out, c_uff, c_sat, res, UM, XM, UMr, XMr):\n"
            '    """X (n, B), C (nc, B): the model\'s state and the law\'s (updated in place); y (B or 1, N, p): what\n'
            '    the loop is referenced to; res (B, N, m) = u_p - u_mc; UM (m, B), XM (p, B): u_mc and the model\n'
            '    output of the last sample; UMr (B, N, m), XMr (B, N, p): of every sample (when they have N)."""\n'
            "    B = X.shape[1]\n"
            "    by = 1 if y.shape[0] > 1 else 0\n"
            "    rec = UMr.shape[1] == y.shape[1]\n"
            + _consts(parts, " " * 4) + law.load("law", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i12) +
            _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "o", i12) +
            _each(p, "yk_{i} = y[b * by, k, {i}]", i12) + _each(law.n_state, "ci_{i} = C[{i}, b]", i12) +
            _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
            law.output("uc_{}", "ff_{}", "(yk_{} - xm_{})", "ci_{}", i12) + sat +
            _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - um_{i}", i12) +
            law.update("C[{}, b]", "(yk_{} - xm_{})", "ci_{}", i12) +
            _each(m, "UM[{i}, b] = um_{i}", i12) + _each(p, "XM[{i}, b] = xm_{i}", i12) +
            "            if rec:\n" + _each(m, "UMr[b, k, {i}] = um_{i}", i16) +
            _each(p, "XMr[b, k, {i}] = xm_{i}", i16) +
            "        for _ in range(n_sub):\n"
            "            for b in range(B):\n" + _each(n, "x_{i} = X[{i}, b]", i16) +
            _each(m, "um_{i} = UM[{i}, b]", i16) +
            _rk4_block(parts["rhs"], None, n, "um_{}", i16, "r", local=True) +
            _each(n, "X[{i}, b] = x_{i}", i16))


def _law_of(controller, Ts):
    """The controller's law kernel at ``Ts`` (``None`` when it has none; ``Ts=None``: a PI's, whose kernel does
    not depend on it, as before the law kernels)."""
    if Ts is None:
        form = getattr(controller, "pi_form", lambda: None)()
        return None if form is None else PIKernel(*form)
    return getattr(controller, "law_kernel", lambda Ts: None)(Ts)


class NominalLoopKernel(_Compiled):
    """The paper's detector (:class:`~rzda_compare.detectors.nominal_residual.NominalResidual`) compiled:
    the model's ``rhs`` (or ``dynamics``), ``output``, ``saturate`` and the controller's feedforward traced, its
    law's kernel (:meth:`~rzda_compare.control.Controller.law_kernel` at ``Ts``) inlined.

    Needs a controller that ships its law's kernel, with as many inputs as outputs; raises
    :class:`TraceError` otherwise or when a part cannot be traced.
    """

    def __init__(self, model, controller, saturate=True, Ts=None):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        self.law = _law_of(controller, Ts)
        if self.law is None or m != p:
            raise TraceError("the compiled nominal loop needs a controller with a law kernel "
                             "(Controller.law_kernel) and as many inputs as outputs")
        self.parts = {"rhs": trace(model.rhs if saturate else model.dynamics, (("x", n), ("u", m)), "rhs"),
                      "out": trace(model.output, (("x", n),), "out"),
                      "uff": trace(controller.u_ff, (("r", p),), "uff")}
        if saturate:
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        for name, want in (("rhs", n), ("out", p), ("uff", m), ("sat", m)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        self.source = _nominal_source(self.parts, self.law, n, m, p)
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def run(self, X, C, u_p, y, Ts, h, n_sub, *, record=False):
        """Residuals ``(B, N, m)``, the last ``u_mc`` and model output; ``X``, ``C`` are advanced in place.

        ``y`` ``(B, N, p)`` is what the nominal loop is referenced to: the measured output (the paper's), or a
        known reference ``(1, N, p)`` shared by every run.  ``record``: ``u_mc`` ``(B, N, m)`` and the model
        output ``(B, N, p)`` of every sample instead of the last.
        """
        f64 = np.ascontiguousarray
        B, N = u_p.shape[:2]
        res = np.empty((B, N, self.m))
        UM, XM = np.zeros((self.m, B)), np.zeros((self.p, B))
        UMr, XMr = (np.empty((B, N, self.m)), np.empty((B, N, self.p))) if record else self.__dict__.setdefault(
            "_no_record", (np.zeros((1, 0, self.m)), np.zeros((1, 0, self.p))))
        Xb, Cb = f64(X.T, dtype=float), f64(C.T, dtype=float)  # the run axis last (one run: views)
        consts = self.__dict__.get("_consts")
        if consts is None:  # read once: an in-loop detector calls this every sample
            consts = self._consts = tuple(self.parts[k].consts if k in self.parts else np.zeros(0)
                                          for k in ("rhs", "out", "uff", "sat"))
        self.module.nominal_run(Xb, Cb, f64(u_p, dtype=float), f64(y, dtype=float), self.law.consts, float(Ts),
                                float(h), int(n_sub), *consts, res, UM, XM, UMr, XMr)
        X[...], C[...] = Xb.T, Cb.T
        if record:
            return res, UMr, XMr
        return res, UM.T.copy(), XM.T.copy()
