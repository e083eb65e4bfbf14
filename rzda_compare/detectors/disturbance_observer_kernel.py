"""The compiled kernel of the disturbance observer
(:class:`~rzda_compare.detectors.disturbance_observer.DisturbanceObserver`) over a whole record."""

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
from rzda_compare.detectors.nominal_residual_kernel import _law_of


def _observer_source(parts, law, n, m, p, saturate):
    """The disturbance observer over a whole record, the batch innermost (see
    :class:`~rzda_compare.detectors.disturbance_observer.DisturbanceObserver`): per sample, the filter's
    correction and the loop's controller; then an RK4 sub-step of the filter and of the loop over every run."""
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "um_{}", "v", i12) if saturate
           else _each(m, "um_{i} = uc_{i}", i12))

    def dot(terms):
        return " + ".join(terms) if terms else "0.0"

    phase1 = (_each(n, "x_{i} = SH[{i}, b]", i12) +
              _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xh_{}", "oa", i12) +
              _each(p, "nu_{i} = y[b, k, {i}] - xh_{i}", i12) +
              "".join(f"{i12}k_{i} = {dot([f'nu_{j} * L[{i}, {j}]' for j in range(p)])}\n" for i in range(n + p)) +
              _each(n, "x_{i} = x_{i} + k_{i}", i12) +
              _emit(parts["proj"], {"x": "x_{}"}, "c_proj_{}", "SH[{}, b]", "pa", i12) +
              "".join(f"{i12}d_{j} = DH[{j}, b] + k_{n + j}\n{i12}DH[{j}, b] = d_{j}\n" for j in range(p)) +
              "".join(f"{i12}PU[{i}, b] = {dot([f'd_{j} * E[{i}, {j}]' for j in range(p)])}\n" for i in range(n)) +
              _each(n, "x_{i} = ST[{i}, b]", i12) +
              _emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "ob", i12) +
              _each(p, "yk_{i} = y[b, k, {i}]", i12) + _each(law.n_state, "ci_{i} = C[{i}, b]", i12) +
              _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
              law.output("uc_{}", "ff_{}", "(yk_{} - xm_{})", "ci_{}", i12) +
              law.update("C[{}, b]", "(yk_{} - xm_{})", "ci_{}", i12) + sat +
              _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - um_{i}", i12) + _each(m, "UM[{i}, b] = um_{i}", i12))

    def advance(arr, u):
        return ("        for _ in range(n_sub):\n"
                "            for b in range(B):\n" + _each(n, f"x_{{i}} = {arr}[{{i}}, b]", i16) +
                _each(m, f"w_{{i}} = {u}", i16) + "".join(f"{i16}w_{m + i} = PU[{i}, b]\n" for i in range(n)) +
                _rk4_block(parts["rhs"], parts["proj"], n, "w_{}", i16, "r", local=True) +
                _each(n, f"{arr}[{{i}}, b] = x_{{i}}", i16))

    return ("@njit(cache=True, nogil=True)\n"
            "def observer_run(SH, DH, ST, C, u_p, y, L, E, law, Ts, h, n_sub, c_rhs, c_out, c_proj, c_sat, c_uff,\n"
            "                 res, UM):\n"
            '    """SH (n, B), DH (p, B): the filter\'s state and unknown-input estimate; ST (n, B), C (nc, B):\n'
            '    the loop\'s model state and the law\'s state (all advanced in place); res (B, N, m) = u_p - u_mc;\n'
            '    UM (m, B): u_mc of the last sample."""\n'
            "    B = SH.shape[1]\n"
            f"    PU = np.empty(({n}, B))\n" + _consts(parts, " " * 4) + law.load("law", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + phase1 +
            advance("SH", "u_p[b, k, {i}]") + advance("ST", "UM[{i}, b]"))


class ObserverKernel(_Compiled):
    """The disturbance observer's record compiled: the model's ``rhs`` (or ``dynamics``) with the estimated
    unknown input added, its ``output``, ``project`` and ``saturate``, and the controller's feedforward traced,
    its law's kernel at ``Ts`` inlined.

    Needs a controller with a law kernel (:meth:`~rzda_compare.control.Controller.law_kernel`) and as many
    inputs as outputs; raises :class:`TraceError` otherwise or when a part cannot be traced.
    """

    def __init__(self, model, controller, saturate=True, Ts=None):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        self.law = _law_of(controller, Ts)
        if self.law is None or m != p:
            raise TraceError("the compiled disturbance observer needs a controller with a law kernel "
                             "(Controller.law_kernel) and as many inputs as outputs")
        f = model.rhs if saturate else model.dynamics

        def g(x, w):  # the filter's and the loop's vector field: f(x, u) plus the unknown input's push
            return f(x, w[:m]) + w[m:]

        self.parts = {"rhs": trace(g, (("x", n), ("u", m + n)), "rhs"), "out": trace(model.output, (("x", n),), "out"),
                      "proj": trace(model.project, (("x", n),), "proj"),
                      "uff": trace(controller.u_ff, (("r", p),), "uff")}
        if saturate:
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        for name, want in (("rhs", n), ("out", p), ("proj", n), ("uff", m), ("sat", m)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        self.source = _observer_source(self.parts, self.law, n, m, p, saturate)
        self.module = _module(self.source)
        self.n, self.m, self.p = n, m, p

    def run(self, s_hat, d_hat, state, c, u_p, y, L, E, Ts, h, n_sub):
        """Residuals ``(B, N, m)`` and the last ``u_mc`` ``(B, m)``; the four states ``(B, .)`` are advanced in
        place."""
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        res, UM = np.empty((B, N, self.m)), np.zeros((self.m, B))
        arrays = [f64(a.T) for a in (s_hat, d_hat, state, c)]  # the run axis last
        cs = {k: self.parts[k].consts if k in self.parts else np.zeros(0) for k in ("rhs", "out", "proj", "sat", "uff")}
        self.module.observer_run(*arrays, f64(u_p), f64(y), f64(L), f64(E), self.law.consts, float(Ts), float(h),
                                 int(n_sub), cs["rhs"], cs["out"], cs["proj"], cs["sat"], cs["uff"], res, UM)
        for target, a in zip((s_hat, d_hat, state, c), arrays, strict=True):
            target[...] = a.T
        return res, UM.T.copy()
