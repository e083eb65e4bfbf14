"""Tracing a plant's numpy code into straight-line scalar code (the compiled back end's front end).

A plant is written once, with numpy on arrays whose last axis is the state
(``x[..., 0]``, ``np.sqrt``, ``np.stack``, ``np.einsum``...).  To compile it,
the function is called once on a :class:`TArray`: an array of symbolic
scalars that records every elementwise operation as a node.  The nodes,
in the order they were made, are printed as one assignment each; constants
(the plant's parameters) become entries ``c[k]`` of a vector passed at run
time, so plants of one class with other parameters share the compiled code.

Because each numpy operation becomes one scalar operation in the same
order, the compiled function rounds like the numpy one (``sqrt`` and the
arithmetic are correctly rounded in both; transcendental functions and
``**`` may differ in the last bit).

What cannot be traced raises :class:`TraceError` with the reason: a
Python ``if`` or ``float()`` on a state value (write ``np.where`` or
``np.maximum`` instead), ``math`` functions on arrays, or a numpy function
outside :data:`STRUCTURAL` / :data:`ARITHMETIC`.  Callers then fall back to
the numpy path.
"""

from __future__ import annotations

import contextlib
import threading

import numpy as np

from .symbols import (
    _TRACING,
    UFUNCS,
    Sym,
    TArray,
    TraceError,
    _array,
    _empty,
    _frame_words,
    _innermost_outside,
    _number,
    _obj,
    _unwrap,
    _wrap,
)

__all__ = ["TraceError", "Sym", "TArray", "trace", "Traced"]


# --- numpy's array constructors during a trace ------------------------------------------------------


_LOCK = threading.Lock()


def _creator(original, fill):
    def make(*args, **kw):
        if not _TRACING.active:  # another thread: numpy exactly as called
            return original(*args, **kw)
        pos = 1 if fill is not None else 2  # zeros/ones/empty(shape, dtype), full(shape, fill_value, dtype)
        dtype = kw.get("dtype", args[pos] if len(args) > pos else None)
        if dtype is not None and np.dtype(dtype) != np.dtype(float):  # not a state array (numpy's own bool masks)
            return original(*args, **kw)
        shape = args[0] if args else kw["shape"]
        value = fill if fill is not None else (args[1] if len(args) > 1 else kw.get("fill_value"))
        out = _empty(shape, dtype=object)
        out[...] = _unwrap(value) if isinstance(value, TArray) else float(value)
        return TArray(out)
    return make


def _passthrough(original, copy):
    def conv(*args, **kw):
        a = args[0] if args else None
        if _TRACING.active and (isinstance(a, (TArray, Sym)) or (
                isinstance(a, (list, tuple)) and any(isinstance(v, (TArray, Sym)) for v in a))):
            if isinstance(a, (list, tuple)):
                return _wrap(_array([_unwrap(v) if isinstance(v, TArray) else v for v in a], dtype=object))
            if isinstance(a, TArray):  # np.array copies (unless copy=False), np.asarray does not
                return TArray(a.a.copy()) if copy and kw.get("copy", True) is not False else a
            return _wrap(a)
        return original(*args, **kw)
    return conv


@contextlib.contextmanager
def _tracing():
    """numpy's converters and constructors accept traced arrays while the block runs (one trace at a time)."""
    names = {"asarray": None, "asanyarray": None, "array": None, "ascontiguousarray": None, "zeros": 0.0,
             "ones": 1.0, "empty": 0.0, "full": None}
    with _LOCK:
        saved = {n: getattr(np, n) for n in names}
        try:
            for n, fill in names.items():
                setattr(np, n, _passthrough(saved[n], copy=n == "array") if n.startswith("as") or n == "array"
                        else _creator(saved[n], fill))
            _TRACING.active = True
            _TRACING.memo = {}
            _TRACING.keep = []
            yield
        finally:
            _TRACING.active = False
            _TRACING.memo = {}
            _TRACING.keep = []
            for n, f in saved.items():
                setattr(np, n, f)


# --- tracing a function and printing it -----------------------------------------------------------


class Traced:
    """A traced function: straight-line code of scalar operations, its constants and its output size.

    :meth:`lines` prints it for pasting into a kernel (inputs, constants and
    outputs named by the caller); :attr:`source` is it as a function
    ``def name(<inputs>, c, out)``.
    """

    def __init__(self, name, inputs, outputs):
        self.name = name
        self.inputs = inputs  # ((argument name, length), ...)
        order, seen = [], set()
        stack = [v for v in outputs if isinstance(v, Sym)]
        while stack:  # every node the outputs depend on
            v = stack.pop()
            if v.id in seen:
                continue
            seen.add(v.id)
            order.append(v)
            stack.extend(a for a in v.args if isinstance(a, Sym))
        order.sort(key=lambda v: v.id)
        consts = []

        def ref(a):
            if isinstance(a, Sym):
                return ("node", a.id)
            if isinstance(a, bool):
                return ("lit", repr(a))
            consts.append(float(a))  # one slot per use: the code does not depend on which values are equal
            return ("const", len(consts) - 1)

        self._ops = []  # (node id, template, operand refs); inputs: (node id, None, (name, index))
        for v in order:
            if v.op == "input":
                self._ops.append((v.id, None, v.args))
            else:
                tpl = "({1} if {0} else {2})" if v.op == "where" else UFUNCS[v.op]
                self._ops.append((v.id, tpl, tuple(ref(a) for a in v.args)))
        self._outputs = [ref(v) for v in outputs]
        self.n_out = len(outputs)
        self.consts = _array(consts, dtype=float)
        args = ", ".join(n for n, _ in inputs)
        body = self.lines({n: n + "[{}]" for n, _ in inputs}, "c", "out[{}]", "t")
        self.body = "\n".join("    " + ln for ln in body) or "    pass"
        self.source = f"def {name}({args}, c, out):\n{self.body}\n"

    def lines(self, inputs, consts, out, prefix):
        """Assignments computing the function.

        ``inputs`` maps each input to a format of its element ``i`` (``"x[{}]"`` reads an array,
        ``"x{}"`` scalars); ``consts`` names the constant vector; ``out`` is the format of the element
        written; temporaries are ``<prefix><k>`` (distinct prefixes let several copies live in one kernel).
        """
        names = {}

        def show(r):
            kind, v = r
            if kind == "node":
                return names[v]
            if kind == "lit":
                return v
            return consts.format(v) if "{}" in consts else f"{consts}[{v}]"

        lines = []
        for nid, tpl, args in self._ops:
            if tpl is None:
                names[nid] = inputs[args[0]].format(args[1])
                continue
            names[nid] = f"{prefix}{len(lines)}"
            lines.append(f"{names[nid]} = {tpl.format(*(show(a) for a in args))}")
        lines += [f"{out.format(i)} = {show(r)}" for i, r in enumerate(self._outputs)]
        return lines


def trace(fn, inputs, name="f"):
    """Trace ``fn(*arrays)`` on symbolic 1-d inputs ``((name, length), ...)``; returns a :class:`Traced`.

    The output must be a 1-d array (or a 0-d scalar).  Raises :class:`TraceError` with the reason.
    """
    args = []
    for arg, n in inputs:
        a = _empty(n, dtype=object)
        for i in range(n):
            a[i] = Sym("input", (arg, i))
        args.append(TArray(a))
    with _tracing():
        try:
            out = fn(*args)
        except TraceError:
            raise
        except (TypeError, ValueError, AttributeError, IndexError) as exc:
            where = _frame_words(_innermost_outside(exc.__traceback__))
            raise TraceError(f"{type(exc).__name__}: {exc}" + (f" (in {where})" if where else "")) from None
    flat = _obj(out).ravel()
    if _obj(out).ndim > 1:
        raise TraceError(f"the traced function returned shape {_obj(out).shape}; a 1-d array was expected (in "
                         f"{_frame_words(fn.__code__ if hasattr(fn, '__code__') else None) or fn!r})")
    vals = []
    for v in flat:
        if isinstance(v, Sym):
            vals.append(v)
        else:
            vals.append(_number(v))
    return Traced(name, tuple(inputs), vals)
