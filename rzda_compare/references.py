"""Reference signals: output set-points over time.

A reference is a callable ``r(t) -> (N, k)``: ``k = 1`` (one value, the
same for every output of the plant) unless a level is given per output.
The plant's physical range is checked where the reference meets a plant
(spec validation and :func:`rzda_compare.engine.simulate`), not here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Constant", "Steps", "Sine", "Ramp", "Shifted", "reference_from_spec", "reference_for",
           "step_times"]


def _pair(v, name):
    a = np.atleast_1d(np.asarray(v, float)).copy()
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be a finite number or a vector of them (got {np.asarray(v).tolist()})")
    return a


class Constant:
    """``r(t) = level`` (a number, or one per output).

    Parameters
    ----------
    level : float or sequence of floats
        The level, the same on every output or one per output.
    """

    def __init__(self, level):
        self.level = _pair(level, "reference.level")

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.broadcast_to(self.level, t.shape + self.level.shape).copy()

    def __repr__(self):
        return f"Constant(level={self.level.tolist()})"


class Steps:
    """Piecewise constant: ``levels[0]`` until ``times[0]``, then ``levels[1]``, ...

    ``Steps([5.0, 3.7], [300.0])`` holds 5 on ``0 <= t <= 300`` and 3.7 after.

    Parameters
    ----------
    levels : sequence
        One more level than times; each a number or one per output.
    times : sequence of float
        Increasing switching times [s].
    """

    def __init__(self, levels, times):
        if len(levels) != len(times) + 1:
            raise ValueError(f"reference.levels: must have one entry more than reference.times "
                             f"(got {len(levels)} and {len(times)})")
        tt = np.asarray(times, float)
        if not np.all(np.isfinite(tt)) or np.any(tt < 0):
            raise ValueError(f"reference.times: must be finite numbers >= 0 (got {list(times)})")
        if any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
            raise ValueError(f"reference.times: must increase (got {list(times)})")
        self.levels = [_pair(v, "reference.levels") for v in levels]
        if len({lv.shape for lv in self.levels}) > 1:
            raise ValueError("reference.levels: give every level as a number, or every level with the same length")
        self.times = [float(v) for v in times]

    def __call__(self, t):
        t = np.asarray(t, float)
        idx = np.searchsorted(np.asarray(self.times), t, side="left")
        return np.asarray(self.levels)[idx]

    def __repr__(self):
        return f"Steps(levels={[lv.tolist() for lv in self.levels]}, times={self.times})"


class Sine:
    """``r(t) = offset + amplitude * sin(omega * t)``, omega in rad/s (the same on every output).

    Parameters
    ----------
    offset, amplitude : float
        Output units.
    omega : float
        Angular frequency [rad/s].
    """

    def __init__(self, offset, amplitude, omega):
        self.offset = float(offset)
        self.amplitude = float(amplitude)
        self.omega = float(omega)
        for name in ("offset", "amplitude", "omega"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"reference.{name}: must be a finite number (got {getattr(self, name)!r})")

    def __call__(self, t):
        t = np.asarray(t, float)
        v = self.offset + self.amplitude * np.sin(self.omega * t)
        return v[..., None]

    def __repr__(self):
        return f"Sine(offset={self.offset}, amplitude={self.amplitude}, omega={self.omega})"


class Ramp:
    """``start`` until ``t0``, linear to ``stop`` at ``t1``, then ``stop`` (the same on every output).

    Parameters
    ----------
    start, stop : float
        The levels before ``t0`` and after ``t1``.
    t0, t1 : float
        The ramp's start and end [s].
    """

    def __init__(self, start, stop, t0, t1):
        self.start = float(start)
        self.stop = float(stop)
        self.t0 = float(t0)
        self.t1 = float(t1)
        _pair(self.start, "reference.start")
        _pair(self.stop, "reference.stop")
        for name in ("t0", "t1"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"reference.{name}: must be a finite number (got {getattr(self, name)!r})")
        if not self.t1 > self.t0:
            raise ValueError(f"reference.t0: must be < reference.t1 (got {self.t0} >= {self.t1})")

    def __call__(self, t):
        t = np.asarray(t, float)
        f = np.clip((t - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        v = self.start + f * (self.stop - self.start)
        return v[..., None]

    def __repr__(self):
        return f"Ramp(start={self.start}, stop={self.stop}, t0={self.t0}, t1={self.t1})"


_KINDS = {"constant": Constant, "steps": Steps, "sine": Sine, "ramp": Ramp}


def reference_from_spec(spec: dict):
    """Build a reference from a spec table ``{"kind": ..., <parameters>}``.

    Parameters
    ----------
    spec : dict
        ``kind`` (``constant``, ``steps``, ``sine``, ``ramp``; default ``constant``) and the class's
        parameters.

    Returns
    -------
    Constant, Steps, Sine or Ramp
        The reference, callable as ``r(t)``.

    Raises
    ------
    ValueError
        ``"reference.<field>: <reason>"`` for an unknown kind, a missing or a bad parameter.
    """
    spec = dict(spec)
    kind = spec.pop("kind", "constant")
    if kind not in _KINDS:
        raise ValueError(f"reference.kind: must be one of {sorted(_KINDS)} (got {kind!r})")
    import inspect

    for name, par in inspect.signature(_KINDS[kind]).parameters.items():
        if par.default is inspect.Parameter.empty and name not in spec:
            raise ValueError(f"reference.{name}: is required for a {kind} reference")
    try:
        return _KINDS[kind](**spec)
    except TypeError as exc:
        raise ValueError(f"reference: {exc}") from None


class PerOutput:
    """A reference whose ``(N, 1)`` values are repeated on ``n_outputs`` outputs (picklable)."""

    def __init__(self, reference, n_outputs):
        self.reference = reference
        self.n_outputs = int(n_outputs)

    def __call__(self, t):
        v = np.asarray(self.reference(t), float)
        return np.repeat(v, self.n_outputs, axis=-1) if v.shape[-1] == 1 and self.n_outputs > 1 else v

    def __repr__(self):
        return repr(self.reference)


class Shifted:
    """``base + offset(t)``: a reference given as a change from a set-point (picklable)."""

    def __init__(self, base, offset):
        self.base = np.asarray(base, float)
        self.offset = offset

    def __call__(self, t):
        return self.base + np.asarray(self.offset(t), float)

    def __repr__(self):
        return f"Shifted({self.base.tolist()}, {self.offset!r})"


def step_times(reference):
    """The times a reference steps [s]: those of :class:`Steps`, through a :class:`Shifted` or
    :class:`PerOutput` around one; ``()`` for any other kind (a sine or a ramp moves
    continuously, a constant never)."""
    if isinstance(reference, Steps):
        return tuple(reference.times)
    if isinstance(reference, Shifted):
        return step_times(reference.offset)
    if isinstance(reference, PerOutput):
        return step_times(reference.reference)
    return ()


def reference_for(reference, n_outputs):
    """``reference`` with one value repeated on every one of ``n_outputs`` outputs, unless it gives one per output."""
    if isinstance(reference, PerOutput) and reference.n_outputs == n_outputs:
        return reference
    return PerOutput(reference, n_outputs)
