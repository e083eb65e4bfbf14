"""The compiled kernel of the controller replica
(:class:`~rzda_compare.detectors.controller_replica.ControllerReplica`): the loop's controller (its law's
kernel) driven by the known reference over a whole record."""

from __future__ import annotations

import numpy as np

from rzda_compare.compiled.codegen import (
    _each,
    _emit,
    _module,
    available,
    fallback_warning,
)
from rzda_compare.compiled.trace import TraceError, trace


def _replica_source(sat, law, m, saturate):
    """The oracle's replica of the loop's controller (its law's kernel), driven by the true reference, over a
    whole record."""
    i8, i12 = " " * 8, " " * 12
    clip = (_emit(sat, {"u": "uc_{}"}, "c_sat", "us_{}", "v", i12) if saturate else _each(m, "us_{i} = uc_{i}", i12))
    return ("@njit(cache=True, nogil=True)\n"
            "def replica_run(C, r, uff, u_p, y, law, Ts, c_sat, res):\n"
            '    """res = u_p - sat(u_ff(r) + law(c, r - y)), c advanced by the law; C (B, nc) updated in place."""\n'
            + law.load("law", " " * 4) +
            "    for b in range(y.shape[0]):\n" + _each(law.n_state, "ci_{i} = C[b, {i}]", i8) +
            "        for k in range(y.shape[1]):\n" +
            _each(m, "e_{i} = r[k, {i}] - y[b, k, {i}]", i12) +
            law.output("uc_{}", "uff[k, {}]", "e_{}", "ci_{}", i12) + law.update("ci_{}", "e_{}", "ci_{}", i12) +
            clip + _each(m, "res[b, k, {i}] = u_p[b, k, {i}] - us_{i}", i12) +
            _each(law.n_state, "C[b, {i}] = ci_{i}", i8))


def replica_run(model, controller, C, r, u_p, y, Ts, saturate):
    """The controller replica's residuals ``(B, N, m)`` (``C`` advanced in place), or ``None`` when not compiled
    (numba missing, or the controller ships no law kernel: :meth:`~rzda_compare.control.Controller.law_kernel`)."""
    law = controller.law_kernel(Ts)
    if not available() or law is None:
        return None
    try:
        sat = trace(model.saturate, (("u", model.n_inputs),), "sat")
        mod = _module(_replica_source(sat, law, model.n_inputs, saturate))
    except TraceError as exc:
        fallback_warning(f"the controller replica on {model.name}", str(exc))
        return None
    f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    res = np.empty(np.shape(u_p))
    mod.replica_run(C, f64(r), f64(controller.u_ff_sequence(r)), f64(u_p), f64(y), law.consts, float(Ts), sat.consts,
                    res)
    return res
