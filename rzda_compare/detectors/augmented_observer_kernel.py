"""The compiled kernel of the augmented observer
(:class:`~rzda_compare.detectors.augmented_observer.AugmentedObserver`) over a whole record."""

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
from rzda_compare.detectors.nominal_residual_kernel import _law_of


def _augmented_source(parts, law, n, m, p, q, drive, saturate):
    """The augmented observer over a whole record, the batch innermost (see
    :class:`~rzda_compare.detectors.augmented_observer.AugmentedObserver`): per sample the innovation on every
    measured channel and the model's input (its loop, ``u_p`` or the rebuilt command, with the correction),
    then the RK4 sub-steps over every run."""
    i12, i16 = " " * 12, " " * 16
    sat = (_emit(parts["sat"], {"u": "uc_{}"}, "c_sat_{}", "u_{}", "v", i12) if "sat" in parts
           else _each(m, "u_{i} = uc_{i}", i12))
    body = (_each(n, "x_{i} = S[{i}, b]", i12) +
            _emit(parts["meas"], {"x": "x_{}"}, "c_meas_{}", "h_{}", "ma", i12) +
            _each(q, "nu_{i} = y[b, k, {i}] - h_{i}", i12) + _each(q, "res[b, k, {i}] = nu_{i}", i12))
    if drive == "loop":  # the nominal loop referenced to the measured output
        body += (_emit(parts["out"], {"x": "x_{}"}, "c_out_{}", "xm_{}", "ob", i12) +
                 _each(p, "yk_{i} = y[b, k, {i}]", i12) + _each(law.n_state, "ci_{i} = C[{i}, b]", i12) +
                 _emit(parts["uff"], {"r": "yk_{}"}, "c_uff_{}", "ff_{}", "f", i12) +
                 law.output("uc_{}", "ff_{}", "(yk_{} - xm_{})", "ci_{}", i12) +
                 law.update("C[{}, b]", "(yk_{} - xm_{})", "ci_{}", i12) + sat)
    else:
        if drive == "u_p":
            body += _each(m, "u_{i} = u_p[b, k, {i}]", i12)
        else:  # the command rebuilt around the commissioning set-point r0 (its feedforward ff0)
            body += (_each(m, "e_{i} = r0[{i}] - y[b, k, {i}]", i12) + _each(law.n_state, "ci_{i} = C[{i}, b]", i12) +
                     law.output("uc_{}", "ff0[{}]", "e_{}", "ci_{}", i12) +
                     law.update("C[{}, b]", "e_{}", "ci_{}", i12) + sat)
        body += "".join(f"{i12}S[{i}, b] = x_{i} + ({' + '.join(f'nu_{j} * L[{i}, {j}]' for j in range(q))})\n"
                        for i in range(n))
    body += _each(m, "U[{i}, b] = u_{i}", i12)
    return ("@njit(cache=True, nogil=True)\n"
            "def augmented_run(S, C, u_p, y, L, r0, ff0, law, Ts, h, n_sub, c_meas, c_out, c_uff, c_sat, c_rhs,\n"
            "                  c_proj, res):\n"
            '    """S (n, B): the model\'s state, C (m, B): its controller\'s integrator (advanced in place);\n'
            '    y (B, N, q): the measured channels; res (B, N, q): the innovations."""\n'
            "    B = S.shape[1]\n"
            f"    U = np.empty(({m}, B))\n" + _consts(parts, " " * 4) + law.load("law", " " * 4) +
            "    for k in range(y.shape[1]):\n"
            "        for b in range(B):\n" + body +
            "        for _ in range(n_sub):\n"
            "            for b in range(B):\n" + _each(n, "x_{i} = S[{i}, b]", i16) +
            _each(m, "u_{i} = U[{i}, b]", i16) +
            _rk4_block(parts["rhs"], parts.get("proj"), n, "u_{}", i16, "r", local=True) +
            _each(n, "S[{i}, b] = x_{i}", i16))


class AugmentedKernel(_Compiled):
    """The augmented observer's record compiled (``drive`` ``"loop"``, ``"u_p"`` or ``"command"``): the model's
    measurement map, vector field, projection, saturation and the controller's feedforward traced, its law's
    kernel at ``Ts`` inlined.

    Needs a controller with a law kernel (:meth:`~rzda_compare.control.Controller.law_kernel`) and as many
    inputs as outputs for the loop and the command; raises :class:`TraceError` otherwise or when a part cannot
    be traced.
    """

    def __init__(self, model, controller, measure, drive, saturate=True, Ts=None):
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        law = _law_of(controller, Ts) if drive != "u_p" else None
        if drive != "u_p" and (law is None or m != p):
            raise TraceError("the compiled augmented observer needs a controller with a law kernel "
                             "(Controller.law_kernel) and as many inputs as outputs")
        self.law = law if law is not None else PIKernel(np.zeros(m), np.zeros(m))  # u_p: no law runs
        self.parts = {"meas": trace(measure, (("x", n),), "meas")}
        if drive == "loop":
            self.parts["rhs"] = trace(model.rhs if saturate else model.dynamics, (("x", n), ("u", m)), "rhs")
            self.parts["out"] = trace(model.output, (("x", n),), "out")
            self.parts["uff"] = trace(controller.u_ff, (("r", p),), "uff")
        else:
            self.parts["rhs"] = trace(model.rhs, (("x", n), ("u", m)), "rhs")
            self.parts["proj"] = trace(model.project, (("x", n),), "proj")
        if (drive == "loop" and saturate) or drive == "command":
            self.parts["sat"] = trace(model.saturate, (("u", m),), "sat")
        q = self.parts["meas"].n_out
        for name, want in (("rhs", n), ("out", p), ("uff", m), ("sat", m), ("proj", n)):
            if name in self.parts and self.parts[name].n_out != want:
                raise TraceError(f"{name} returns {self.parts[name].n_out} values, not {want}")
        self.source = _augmented_source(self.parts, self.law, n, m, p, q, drive, "sat" in self.parts)
        self.module = _module(self.source)
        self.n, self.m, self.q = n, m, q

    def run(self, s_hat, c, u_p, y, L, r0, ff0, Ts, h, n_sub):
        """The innovations ``(B, N, q)``; ``s_hat`` ``(B, n)`` and ``c`` ``(B, nc)`` are advanced in place."""
        f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        B, N = u_p.shape[:2]
        res = np.empty((B, N, self.q))
        S, C = f64(s_hat.T), f64(c.T)  # the run axis last
        cs = {k: self.parts[k].consts if k in self.parts else np.zeros(0)
              for k in ("meas", "out", "uff", "sat", "rhs", "proj")}
        self.module.augmented_run(S, C, f64(u_p), f64(y), f64(L), f64(r0), f64(ff0), self.law.consts,
                                  float(Ts), float(h), int(n_sub), cs["meas"], cs["out"], cs["uff"], cs["sat"],
                                  cs["rhs"], cs["proj"], res)
        s_hat[...], c[...] = S.T, C.T
        return res
