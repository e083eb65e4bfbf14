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
import itertools
import numbers
import threading

import numpy as np

__all__ = ["TraceError", "Sym", "TArray", "trace", "Traced"]

# numpy's constructors, as they are before a trace replaces them (this module uses these)
_empty, _array, _asarray, _zeros = np.empty, np.array, np.asarray, np.zeros


class TraceError(TypeError):
    """A function that cannot be traced into compiled code (the message says why, and where).

    Raised while tracing, the message names the innermost function outside the tracer and numpy that
    made the call which cannot be compiled, e.g. ``np.all is not supported in compiled code (in
    VanDeVusse.steady_state, van_de_vusse/plant.py:212)``, so a plant's author knows which method to change.
    """

    def __init__(self, message):
        where = _caller() if getattr(_TRACING, "active", False) else None  # raised from inside traced code
        super().__init__(f"{message} (in {where})" if where and "(in " not in message else message)


def _outside(filename):
    import os

    name = os.path.abspath(filename)
    here = os.path.dirname(os.path.abspath(__file__))
    return not (name.startswith(here + os.sep) or name.startswith(os.path.dirname(np.__file__))
                or name.startswith(os.path.dirname(os.__file__) + os.sep) or name.startswith("<frozen"))


def _frame_words(frame_or_code, line=None):
    """``Class.method, folder/file.py:line`` of a frame (or code object)."""
    import os

    if frame_or_code is None:
        return None
    code = getattr(frame_or_code, "f_code", frame_or_code)
    line = getattr(frame_or_code, "f_lineno", line if line is not None else code.co_firstlineno)
    short = os.sep.join(os.path.abspath(code.co_filename).split(os.sep)[-2:])
    return f"{code.co_qualname}, {short}:{line}"


def _innermost_outside(tb):
    """The innermost frame of a traceback outside the tracer, numpy and the standard library."""
    found = None
    while tb is not None:
        if _outside(tb.tb_frame.f_code.co_filename):
            found = tb.tb_frame
        tb = tb.tb_next
    return found


def _caller():
    """``Class.method, folder/file.py:line`` of the innermost frame on the stack outside the tracer and numpy."""
    import inspect

    frame = inspect.currentframe()
    try:
        f = frame.f_back.f_back if frame is not None and frame.f_back is not None else None
        while f is not None:
            if _outside(f.f_code.co_filename):
                return _frame_words(f)
            f = f.f_back
        return None
    finally:
        del frame


_ids = itertools.count()


#: numpy ufunc name -> (scalar code template for numba, number of inputs)
UFUNCS = {
    "add": "({0} + {1})", "subtract": "({0} - {1})", "multiply": "({0} * {1})", "true_divide": "({0} / {1})",
    "divide": "({0} / {1})", "power": "({0} ** {1})", "negative": "(-{0})", "positive": "(+{0})",
    "absolute": "abs({0})", "fabs": "abs({0})", "square": "({0} * {0})", "reciprocal": "(1.0 / {0})",
    "sqrt": "np.sqrt({0})", "cbrt": "np.cbrt({0})", "exp": "np.exp({0})", "exp2": "np.exp2({0})",
    "expm1": "np.expm1({0})", "log": "np.log({0})", "log2": "np.log2({0})", "log10": "np.log10({0})",
    "log1p": "np.log1p({0})", "sin": "np.sin({0})", "cos": "np.cos({0})", "tan": "np.tan({0})",
    "arcsin": "np.arcsin({0})", "arccos": "np.arccos({0})", "arctan": "np.arctan({0})",
    "sinh": "np.sinh({0})", "cosh": "np.cosh({0})", "tanh": "np.tanh({0})", "arctan2": "np.arctan2({0}, {1})",
    # numpy's own definitions of maximum and minimum (a NaN first argument wins, then the comparison)
    "hypot": "np.hypot({0}, {1})", "maximum": "({0} if ({0} >= {1} or {0} != {0}) else {1})",
    "minimum": "({0} if ({0} <= {1} or {0} != {0}) else {1})",
    "fmax": "np.fmax({0}, {1})", "fmin": "np.fmin({0}, {1})", "sign": "np.sign({0})", "floor": "np.floor({0})",
    "ceil": "np.ceil({0})", "greater": "({0} > {1})", "greater_equal": "({0} >= {1})", "less": "({0} < {1})",
    "less_equal": "({0} <= {1})", "equal": "({0} == {1})", "not_equal": "({0} != {1})",
    "logical_and": "({0} and {1})", "logical_or": "({0} or {1})", "logical_not": "(not {0})",
    "isfinite": "np.isfinite({0})", "isnan": "np.isnan({0})",
}
#: numpy functions that only move elements (applied to the object array of nodes as they are)
STRUCTURAL = {
    "stack", "concatenate", "hstack", "vstack", "column_stack", "reshape", "broadcast_to", "expand_dims",
    "squeeze", "moveaxis", "swapaxes", "transpose", "atleast_1d", "atleast_2d", "ravel", "take", "diag",
    "diagonal", "tile", "repeat", "copy", "append", "flip", "roll", "shape", "ndim", "size", "split",
    "array_split", "broadcast_arrays", "real", "result_type",
}
#: numpy functions whose arithmetic runs on the nodes' operators (sums of products)
ARITHMETIC = {"einsum", "dot", "matmul", "inner", "outer", "tensordot", "vdot", "cross", "trace"}


class Sym:
    """A symbolic scalar: an operation on other symbols and numbers, or an input ``name[index]``."""

    __slots__ = ("op", "args", "id")

    def __init__(self, op, args):
        self.op, self.args, self.id = op, args, next(_ids)

    def __bool__(self):
        raise TraceError("a state value decides a Python branch (if/and/or/min/max); write np.where, "
                         "np.maximum or np.minimum instead")

    def __float__(self):
        raise TraceError("float() or a math function was applied to a state value; use numpy functions")

    __int__ = __index__ = __float__

    # arithmetic on nodes (used by object arrays: einsum, matmul, sums)
    def __add__(self, o):
        return self if _is_zero(o) else _apply("add", (self, o))

    def __radd__(self, o):
        return self if _is_zero(o) else _apply("add", (o, self))

    def __sub__(self, o):
        return _apply("subtract", (self, o))

    def __rsub__(self, o):
        return _apply("subtract", (o, self))

    def __mul__(self, o):
        return self if _is_one(o) else _apply("multiply", (self, o))

    def __rmul__(self, o):
        return self if _is_one(o) else _apply("multiply", (o, self))

    def __truediv__(self, o):
        return _apply("true_divide", (self, o))

    def __rtruediv__(self, o):
        return _apply("true_divide", (o, self))

    def __pow__(self, o):
        return _apply("power", (self, o))

    def __rpow__(self, o):
        return _apply("power", (o, self))

    def __neg__(self):
        return _apply("negative", (self,))

    def __pos__(self):
        return self

    def __abs__(self):
        return _apply("absolute", (self,))

    def __gt__(self, o):
        return _apply("greater", (self, o))

    def __ge__(self, o):
        return _apply("greater_equal", (self, o))

    def __lt__(self, o):
        return _apply("less", (self, o))

    def __le__(self, o):
        return _apply("less_equal", (self, o))

    __hash__ = object.__hash__


def _is_zero(v):
    return type(v) is int and v == 0


def _is_one(v):
    return type(v) is int and v == 1  # an integer 1 of numpy's own sums, never a parameter


def _number(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, numbers.Real):
        return float(v)
    raise TraceError(f"a value of type {type(v).__name__} met a state value (only real numbers and arrays of them)")


def _apply(name, args):
    """A node ``name(*args)``, or the number itself when every argument is a number (numpy's rounding)."""
    if name not in UFUNCS:
        raise TraceError(f"np.{name} is not supported in compiled code")
    if not any(isinstance(a, Sym) for a in args):
        return getattr(np, name)(*[np.float64(a) if not isinstance(a, bool) else a for a in args]).item()
    raw = args
    args = tuple(a if isinstance(a, Sym) else _number(a) for a in args)
    # a constant is the same operand only when it is the same object (a parameter used twice), so the
    # code's structure never depends on parameter values (equal values of different parameters stay apart)
    key = (name,) + tuple(a.id if isinstance(a, Sym) else ("c", id(r)) for a, r in zip(args, raw, strict=True))
    _TRACING.keep.append(raw)  # the objects stay alive, so their ids are not reused during the trace
    memo = _TRACING.memo  # the same operation on the same operands is one node (common subexpressions)
    if key not in memo:
        memo[key] = Sym(name, args)
    return memo[key]


def _obj(v):
    """An object array of nodes and floats for a traced array, a number or a numeric array."""
    if isinstance(v, TArray):
        return v.a
    if isinstance(v, Sym):
        return _array(v, dtype=object)
    a = _asarray(v)
    if a.dtype == object:
        return a
    if a.dtype.kind not in "biuf":
        raise TraceError(f"an array of dtype {a.dtype} met a state value")
    out = _empty(a.shape, dtype=object)
    out[...] = a.tolist() if a.ndim else a.item()
    return out


def _wrap(v):
    if isinstance(v, np.ndarray):
        return TArray(v if v.dtype == object else _obj(v))
    if isinstance(v, (Sym, float, int, bool)):
        return TArray(_array(v, dtype=object))
    if isinstance(v, (list, tuple)):
        return type(v)(_wrap(x) for x in v)
    return v


def _unwrap(v):
    if isinstance(v, TArray):
        return v.a
    if isinstance(v, (list, tuple)):
        return type(v)(_unwrap(x) for x in v)
    return v


class TArray(np.lib.mixins.NDArrayOperatorsMixin):
    """An array of symbolic scalars that records the numpy operations applied to it."""

    __array_priority__ = 1000

    def __init__(self, a):
        self.a = a

    shape = property(lambda self: self.a.shape)
    ndim = property(lambda self: self.a.ndim)
    size = property(lambda self: self.a.size)
    dtype = property(lambda self: np.dtype(float))
    T = property(lambda self: TArray(self.a.T))

    def __len__(self):
        return len(self.a)

    def __iter__(self):
        return (_wrap(v) for v in self.a)

    def __getitem__(self, key):
        return _wrap(self.a[_unwrap(key)])

    def __setitem__(self, key, value):
        self.a[_unwrap(key)] = _obj(value)

    def __bool__(self):
        raise TraceError("a state value decides a Python branch; write np.where instead")

    def __float__(self):
        raise TraceError("float() or a math function was applied to a state value; use numpy functions")

    def __array__(self, *a, **k):
        raise TraceError("a state array was converted to a float array (np.asarray with another dtype, "
                         "np.array, or a library outside numpy)")

    def reshape(self, *shape, **kw):
        return TArray(self.a.reshape(*shape, **kw))

    def copy(self):
        return TArray(self.a.copy())

    def astype(self, dtype=None, **kw):
        if np.dtype(dtype).kind != "f":
            raise TraceError(f"a state array was cast to {dtype}")
        return self

    def ravel(self):
        return TArray(self.a.ravel())

    flatten = ravel

    def transpose(self, *axes):
        return TArray(self.a.transpose(*axes))

    def swapaxes(self, a, b):
        return TArray(self.a.swapaxes(a, b))

    def squeeze(self, axis=None):
        return TArray(self.a.squeeze(axis))

    def sum(self, axis=None, **kw):
        return np.sum(self, axis=axis, **kw)

    def max(self, axis=None, **kw):
        return np.max(self, axis=axis, **kw)

    def min(self, axis=None, **kw):
        return np.min(self, axis=axis, **kw)

    def any(self, *a, **k):
        raise TraceError("a state value decides a Python branch (.any()/.all()); write np.where instead")

    all = any

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        out = kwargs.pop("out", None)
        name = ufunc.__name__
        if name == "matmul" and method == "__call__":
            result = np.matmul(*[_obj(v) for v in inputs])
        elif method == "__call__":
            if kwargs:
                raise TraceError(f"np.{name} with {', '.join(kwargs)} is not supported in compiled code")
            if name not in UFUNCS:
                raise TraceError(f"np.{name} is not supported in compiled code")
            result = np.frompyfunc(lambda *a: _apply(name, a), ufunc.nin, 1)(*[_obj(v) for v in inputs])
        elif method == "reduce" and name in ("add", "multiply", "maximum", "minimum"):
            axis = kwargs.pop("axis", 0)
            keep = kwargs.pop("keepdims", False)
            kwargs.pop("dtype", None)
            if kwargs:
                raise TraceError(f"np.{name}.reduce with {', '.join(kwargs)} is not supported in compiled code")
            result = np.frompyfunc(lambda a, b: _apply(name, (a, b)), 2, 1).reduce(_obj(inputs[0]), axis=axis,
                                                                                 keepdims=keep)
        else:
            raise TraceError(f"np.{name}.{method} is not supported in compiled code")
        result = _wrap(result if isinstance(result, np.ndarray) else _array(result, dtype=object))
        if out is not None:
            target = out[0] if isinstance(out, tuple) else out
            target[...] = result
            return target
        return result

    def __array_function__(self, func, types, args, kwargs):
        name = func.__name__
        if name in STRUCTURAL or name in ARITHMETIC:
            return _wrap(func(*_unwrap(args), **_unwrap(kwargs)))
        if name in ("zeros_like", "ones_like", "empty_like", "full_like"):
            fill = {"zeros_like": 0.0, "ones_like": 1.0, "empty_like": 0.0}.get(name)
            shape = np.shape(_unwrap(args[0]))
            out = _empty(shape, dtype=object)
            out[...] = args[1] if fill is None else fill
            return TArray(out)
        if name == "sum":
            axis = kwargs.get("axis", args[1] if len(args) > 1 else None)
            a = _obj(args[0])
            if axis is None:
                a, axis = a.ravel(), 0
            return self.__array_ufunc__(np.add, "reduce", TArray(a), axis=axis,
                                        keepdims=kwargs.get("keepdims", False))
        if name in ("prod", "max", "amax", "min", "amin"):
            uf = {"prod": np.multiply, "max": np.maximum, "amax": np.maximum}.get(name, np.minimum)
            axis = kwargs.get("axis", args[1] if len(args) > 1 else None)
            a = _obj(args[0])
            if axis is None:  # numpy's default: over every element
                a, axis = a.ravel(), 0
            return self.__array_ufunc__(uf, "reduce", TArray(a), axis=axis, keepdims=kwargs.get("keepdims", False))
        if name == "clip":
            lo = args[1] if len(args) > 1 else kwargs.get("a_min", kwargs.get("min"))
            hi = args[2] if len(args) > 2 else kwargs.get("a_max", kwargs.get("max"))
            r = args[0] if lo is None else np.maximum(args[0], lo)
            return r if hi is None else np.minimum(r, hi)
        if name == "where" and len(args) == 3:
            c, a, b = (_obj(v) for v in args)
            return _wrap(np.frompyfunc(_select, 3, 1)(c, a, b))
        raise TraceError(f"np.{name} is not supported in compiled code")


def _select(c, a, b):
    if not isinstance(c, Sym):
        return a if c else b
    return Sym("where", (c, a if isinstance(a, Sym) else _number(a), b if isinstance(b, Sym) else _number(b)))


# --- numpy's array constructors during a trace ------------------------------------------------------


_LOCK = threading.Lock()


def _creator(original, fill):
    def make(*args, **kw):
        if not _TRACING.active:  # another thread: numpy exactly as called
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


class _State(threading.local):
    active = False
    memo: dict = {}
    keep: list = []


_TRACING = _State()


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
            return f"{consts}[{v}]"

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
