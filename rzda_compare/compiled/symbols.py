"""Symbolic scalars and arrays of them (:class:`Sym`, :class:`TArray`): what a traced function computes on,
the state of a trace, and the :class:`TraceError` of what cannot be traced."""

from __future__ import annotations

import itertools
import numbers
import threading

import numpy as np

# numpy's constructors, as they are before a trace replaces them (this module uses these)
_empty, _array, _asarray, _zeros = np.empty, np.array, np.asarray, np.zeros


_ids = itertools.count()


class _State(threading.local):
    active = False
    memo: dict = {}
    keep: list = []


_TRACING = _State()


class TraceError(TypeError):
    """A function that cannot be traced into compiled code (the message says why, and where).

    Raised while tracing, the message names the innermost function outside the tracer and numpy that
    made the call which cannot be compiled, e.g. ``np.all is not supported in compiled code (in
    MyPlant.steady_state, my_plant.py:212)``, so a plant's author knows which method to change.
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
        if name == "solve" and func is np.linalg.solve:
            A, b = (_obj(v) for v in args)
            if A.shape[-2:] != (1, 1):  # LAPACK's pivoting is a branch on values; one equation is a division
                raise TraceError(f"np.linalg.solve of a {A.shape[-2]} x {A.shape[-1]} system is not supported in "
                                 "compiled code (one equation is)")
            vector = b.ndim == 1 if np.lib.NumpyVersion(np.__version__) >= "2.0.0" else b.ndim == A.ndim - 1
            a = A[..., 0, :] if vector else A[..., :1, :]  # b a vector (1,) or columns (..., 1, k), as numpy reads it
            return _wrap(np.frompyfunc(lambda u, v: _apply("true_divide", (u, v)), 2, 1)(b, a))
        where = "np.linalg." if "linalg" in func.__module__ else "np."
        raise TraceError(f"{where}{name} is not supported in compiled code")


def _select(c, a, b):
    if not isinstance(c, Sym):
        return a if c else b
    return Sym("where", (c, a if isinstance(a, Sym) else _number(a), b if isinstance(b, Sym) else _number(b)))
