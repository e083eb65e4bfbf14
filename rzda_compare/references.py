"""Reference signals (the same level for both measured tanks unless two are given)."""

from __future__ import annotations

import numpy as np

__all__ = ["Constant", "Steps", "Sine", "Ramp", "reference_from_spec"]


def _pair(v, name):
    a = np.broadcast_to(np.asarray(v, float), (2,)).copy()
    if not np.all(a > 0):
        raise ValueError(f"{name}: reference level must be > 0 cm (got {np.asarray(v).tolist()})")
    return a


class Constant:
    """``r(t) = level`` [cm]."""

    def __init__(self, level=10.0):
        self.level = _pair(level, "reference.level")

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.broadcast_to(self.level, t.shape + (2,)).copy()

    def __repr__(self):
        return f"Constant(level={self.level.tolist()})"


class Steps:
    """Piecewise constant: ``levels[0]`` until ``times[0]``, then ``levels[1]``, ...

    The paper's scenario B holds 5 on ``0 <= t <= 300``, 3.7 on ``(300, 500]`` etc.
    """

    def __init__(self, levels=(5.0, 3.7, 2.7, 2.0), times=(300.0, 500.0, 705.0)):
        if len(levels) != len(times) + 1:
            raise ValueError(f"reference.levels must have one entry more than reference.times "
                             f"(got {len(levels)} and {len(times)})")
        if any(b <= a for a, b in zip(times[:-1], times[1:], strict=True)):
            raise ValueError(f"reference.times must increase (got {list(times)})")
        self.levels = [_pair(v, "reference.levels") for v in levels]
        self.times = [float(v) for v in times]

    def __call__(self, t):
        t = np.asarray(t, float)
        idx = np.searchsorted(np.asarray(self.times), t, side="left")
        return np.asarray(self.levels)[idx]

    def __repr__(self):
        return f"Steps(levels={[lv.tolist() for lv in self.levels]}, times={self.times})"


class Sine:
    """``r(t) = offset + amplitude * sin(omega * t)`` [cm], omega in rad/s."""

    def __init__(self, offset=10.0, amplitude=1.0, omega=0.05):
        self.offset = float(offset)
        self.amplitude = float(amplitude)
        self.omega = float(omega)
        if not self.offset - abs(self.amplitude) > 0:
            raise ValueError(f"reference: offset - |amplitude| must be > 0 cm (got {self.offset} and "
                             f"{self.amplitude})")

    def __call__(self, t):
        t = np.asarray(t, float)
        v = self.offset + self.amplitude * np.sin(self.omega * t)
        return np.stack([v, v], axis=-1)

    def __repr__(self):
        return f"Sine(offset={self.offset}, amplitude={self.amplitude}, omega={self.omega})"


class Ramp:
    """``start`` until ``t0``, linear to ``stop`` at ``t1``, then ``stop`` [cm]."""

    def __init__(self, start=8.0, stop=12.0, t0=200.0, t1=600.0):
        self.start = float(start)
        self.stop = float(stop)
        self.t0 = float(t0)
        self.t1 = float(t1)
        _pair(self.start, "reference.start")
        _pair(self.stop, "reference.stop")
        if not self.t1 > self.t0:
            raise ValueError(f"reference.t0 must be < reference.t1 (got {self.t0} >= {self.t1})")

    def __call__(self, t):
        t = np.asarray(t, float)
        f = np.clip((t - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        v = self.start + f * (self.stop - self.start)
        return np.stack([v, v], axis=-1)

    def __repr__(self):
        return f"Ramp(start={self.start}, stop={self.stop}, t0={self.t0}, t1={self.t1})"


_KINDS = {"constant": Constant, "steps": Steps, "sine": Sine, "ramp": Ramp}


def reference_from_spec(spec: dict):
    """Build a reference from a spec table ``{"kind": ..., <parameters>}``."""
    spec = dict(spec)
    kind = spec.pop("kind", "constant")
    if kind not in _KINDS:
        raise ValueError(f"reference.kind must be one of {sorted(_KINDS)} (got {kind!r})")
    try:
        return _KINDS[kind](**spec)
    except TypeError as exc:
        raise ValueError(f"reference: {exc}") from None
