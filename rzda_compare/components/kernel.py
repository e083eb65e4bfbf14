"""The compiled back end of a component list: each component ships its kernel (:class:`Kernel`, lines of code on
named signals) and :func:`compile_loop` pastes them in the list's order into one numba function that runs every
run over every sample, the batch innermost.

The scheduler knows signals and phases, never a kind of component.  A signal ``name`` of width ``w`` is the
locals ``sg_<name>_0 .. sg_<name>_<w-1>`` of the run being computed; the exogenous ``t`` and ``r`` are written
by the scheduler (``sg_t``, ``sg_r_<i>``); a composed signal (``u_cmd = u_c + alpha - z_r``) is summed in its
terms' declared order once its last term is written, as the sample loop sums it, so the two back ends compute
the same numbers.
"""

from __future__ import annotations

import numpy as np

from ..compiled.codegen import _module, available, fallback_warning
from ..compiled.trace import TraceError

__all__ = ["Kernel", "compile_loop", "signal"]


def signal(name, i=None):
    """The local of channel ``i`` of signal ``name`` in a compiled loop (``i=None``: the pattern, ``{}`` for the
    channel): ``signal("y", 0) == "sg_y_0"``."""
    return f"sg_{name}_{{}}" if i is None else f"sg_{name}_{i}"


class Kernel:
    """A component's compiled form: lines of code, per phase, on the signals it reads and writes.

    Parameters
    ----------
    arrays : dict of str to ndarray
        The arguments the lines read by name (state arrays are advanced in place; constants).  Names are the
        component's own; two components of one loop may not use one name.
    setup : str
        Lines run once, before the first sample (constants into locals), at 4 spaces.
    step : str
        Lines run at each sample ``k`` before the runs, at 8 spaces (a value the same for every run).
    sample : str
        The output phase of one run ``b`` at sample ``k``, at 12 spaces: read the signals the component reads
        (:func:`signal`), write those it writes.
    update : str
        The update phase of one run at the sample, after every component's output (12 spaces).
    substep : str
        Lines of one run in each of the ``n_sub`` sub-steps of the sample (16 spaces; the plant's integration).

    A kernel's lines may use the loop's ``Ts`` (sample period), ``h`` (sub-step), ``n_sub``, ``B`` (runs),
    ``N`` (samples), ``k`` and ``b``.  Its arrays and locals other than signals are its own: give them a prefix
    of its own (the standard kernels use ``pl_``, ``sn_``, ``at_``, ``ct_``, ``lag_``, ``dz_``, and the plant's
    and the law's ``x_``, ``s_``, ``k1_`` to ``k4_``, ``q_``, ``up_``, ``c_<part>_``, ``kp_``, ``ki_``, ``la_`` to
    ``ln_`` and the traced temporaries ``o``, ``v``, ``r``...; ``sg_``, ``rec_``, ``kr_`` are the scheduler's).
    """

    def __init__(self, *, arrays=None, setup="", step="", sample="", update="", substep=""):
        self.arrays = dict(arrays or {})
        self.setup, self.step, self.sample, self.update, self.substep = setup, step, sample, update, substep


def _compose_lines(target, width, terms, indent):
    """``target = t1 + t2 - t3`` per channel, in the terms' order (one term of sign +1: a copy)."""
    out = ""
    for i in range(width):
        (first, sign), rest = terms[0], terms[1:]
        expr = signal(first, i) if sign > 0 else f"-{signal(first, i)}"
        for name, s in rest:
            expr = f"{expr} {'+' if s > 0 else '-'} {signal(name, i)}"
        out += f"{indent}{signal(target, i)} = {expr}\n"
    return out


def _own_kernel(c):
    """Whether ``c``'s kernel is its class's: a subclass that changes ``output``, ``write``, ``update`` or
    ``start`` below the class that wrote the kernel has none (its kernel would not run its change)."""
    mro = type(c).__mro__
    owner = next(k for k in mro if "kernel" in k.__dict__)
    below = mro[:mro.index(owner)]
    return not any(name in k.__dict__ for k in below for name in ("output", "write", "update", "start"))


def compile_loop(loop, ctx, r_all, keep):
    """Run the component list ``loop`` as one compiled function when every component ships a kernel
    (:meth:`LoopComponent.kernel`, its class's own); else ``None`` (the sample loop runs it).  Two kernels that
    name one array (two instances of one component) also leave the loop to the sample loop.

    Returns run-major records ``{name: (B, N, width)}`` of the signals in ``keep`` the loop writes (the plant
    state ``state`` among them).
    """
    if ctx.backend != "compiled" or not available():
        return None
    kernels = []
    for c in loop:
        if c.rate != 1 or not _own_kernel(c):
            return None
        kern = c.kernel(ctx)
        if kern is None:
            return None
        kernels.append(kern)
    widths, composed = loop.check(ctx)
    after = {}
    for target, (last, terms) in composed.items():
        after.setdefault(last, []).append((target, terms))
    names = [n for n in keep if n in widths]
    arrays = {}
    for kern in kernels:
        for name, a in kern.arrays.items():
            if name in arrays or name in ("r", "t") or name.startswith(("rec_", "kr_", "sg_")):
                return None  # taken: the sample loop runs the loop (each component's locals are its own there)
            arrays[name] = a
    i4, i8, i12 = " " * 4, " " * 8, " " * 12
    p = r_all.shape[1]
    body = "".join(k.setup for k in kernels)
    body += ("    for k in range(N):\n" + f"{i8}sg_t = t[k]\n" +
             "".join(f"{i8}{signal('r', i)} = r[k, {i}]\n" for i in range(p)) + "".join(k.step for k in kernels) +
             f"{i8}for b in range(B):\n")
    for j, kern in enumerate(kernels):
        body += kern.sample
        for target, terms in after.get(j, ()):
            body += _compose_lines(target, widths[target], terms, i12)
    for n in names:
        body += "".join(f"{i12}rec_{n}[b, k * kr_{n}, {i}] = {signal(n, i)}\n" for i in range(widths[n]))
    body += "".join(k.update for k in kernels)
    sub = "".join(k.substep for k in kernels)
    if sub:
        body += f"{i8}for _ in range(n_sub):\n{i12}for b in range(B):\n" + sub
    args = ["t", "r", "Ts", "h", "n_sub", "B"] + [f"rec_{n}" for n in names] + list(arrays)
    head = "".join(f"{i4}kr_{n} = 1 if rec_{n}.shape[1] > 1 else 0\n" for n in names)  # a record of 1: scratch
    source = ("@njit(cache=True, nogil=True)\n"
              f"def loop_run({', '.join(args)}):\n"
              '    """The component list, every run over every sample (generated by compile_loop)."""\n'
              "    N = r.shape[0]\n" + head + body)
    try:
        module = _module(source)
    except TraceError as exc:  # the kernel cache cannot be written: the sample loop, with a warning
        fallback_warning(f"the loop {loop!r}", str(exc))
        return None
    B, N = ctx.n_runs, len(ctx.t)
    rec = {n: np.empty((B, N, widths[n])) for n in names}
    module.loop_run(np.ascontiguousarray(ctx.t, dtype=float), np.ascontiguousarray(r_all, dtype=float),
                    float(ctx.Ts), float(ctx.Ts / ctx.n_sub), int(ctx.n_sub), int(B),
                    *[rec[n] for n in names], *arrays.values())
    return rec
