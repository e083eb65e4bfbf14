"""What a simulation records: measurement noise, and the :class:`Trace` of named signals it returns."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

#: Default sample period [s] and RK4 sub-steps, chosen by the convergence
#: test in ``benchmarks/convergence.py`` (see README).
DEFAULT_TS = 0.25
DEFAULT_N_SUB = 1


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


@dataclass(frozen=True)
class MeasurementNoise:
    """Additive Gaussian measurement noise on ``y`` (the same standard deviation on every output).

    Give either ``std`` (output units) or ``power`` (a spectral density, Simulink's
    band-limited white noise parameter) with its sample time ``ts`` [s];
    then ``std = sqrt(power / ts)``.  A value is held for ``ts`` seconds
    (``ts = None``: a new value every controller sample).

    Parameters
    ----------
    std : float, optional
        Standard deviation (output units).
    power : float, optional
        Instead of ``std``: a spectral density (output units squared times seconds).
    ts : float, optional
        Hold time of a value [s] (required with ``power``).
    """

    std: float | None = None
    power: float | None = None
    ts: float | None = None

    def __post_init__(self):
        if self.std is not None and self.power is not None:
            raise ValueError("noise: give noise_std or noise_power, not both")
        if self.std is not None and not (self.std >= 0 and math.isfinite(self.std)):
            raise ValueError(f"noise.noise_std must be >= 0 (got {self.std!r})")
        if self.power is not None:
            if not self.power >= 0:
                raise ValueError(f"noise.noise_power must be >= 0 (got {self.power!r})")
            if self.ts is None or not self.ts > 0:
                raise ValueError(f"noise.noise_ts must be > 0 with noise_power (got {self.ts!r})")
        if self.ts is not None and not self.ts > 0:
            raise ValueError(f"noise.noise_ts must be > 0 (got {self.ts!r})")

    @property
    def sigma(self):
        if self.power is not None:
            return math.sqrt(self.power / self.ts)
        return float(self.std or 0.0)

    def sample(self, t, seed, run_ids, n_out, *, time_major=False):
        """Noise ``(B, N, n_out)`` at sample times ``t`` for runs ``run_ids`` (``time_major``: ``(N, B, n_out)``,
        the same values)."""
        t = np.asarray(t)
        B = len(run_ids)
        out = np.zeros((len(t), B, n_out) if time_major else (B, len(t), n_out))
        if self.sigma == 0:
            return out
        if self.ts is None:
            idx = np.arange(len(t))
        else:
            idx = np.floor(t / self.ts + 1e-9).astype(int)
        n = int(idx.max()) + 1
        drawn = {}  # a run id given twice (a population of attacks on the same runs) is drawn once
        for b, i in enumerate(run_ids):
            if int(i) not in drawn:
                rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),)))
                drawn[int(i)] = self.sigma * rng.standard_normal((n, n_out))[idx]
            (out[:, b] if time_major else out[b])[...] = drawn[int(i)]
        return out


class Derived(Mapping):
    """A read-only mapping computed at its first read: ``fn(*args)`` (a plant's signals or events of a trace).

    A trace's derived signals and events cost as much as a pass over its state; a study that reads
    neither (most detection blocks) does not pay for them.  Pickles as the plain dict it computes.
    """

    def __init__(self, fn, *args):
        self._fn, self._args, self._value = fn, args, None

    def _get(self):
        if self._value is None:
            self._value = dict(self._fn(*(a._get() if isinstance(a, Derived) else a for a in self._args)))
            self._fn = self._args = None
        return self._value

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self):
        return len(self._get())

    def __reduce__(self):
        return dict, (self._get(),)

    def __repr__(self):
        return repr(self._get())


#: The run arrays :func:`simulate` can leave out (``record=``); ``extra``: the in-loop detector's recorded signals.
RECORDABLE = ("y", "u_c", "alpha", "beta", "z_r", "u_p", "u_m", "residual", "alarm", "extra")

#: The per-run arrays of a :class:`Trace`, ``(B, N, k)`` (``alarm``: ``(B, N)``).
_RUN_ARRAYS = ("y", "x", "z", "state", "u_c", "alpha", "z_r", "u_p", "residual", "alarm", "beta", "u_m")


def _savez(path, arrays, compress):
    """``arrays`` into the ``.npz`` file (or file object) ``path``, as :func:`numpy.savez_compressed` writes it but at
    zlib's fastest level (floats of noisy runs compress little more at the default level, for several times the
    time); stored uncompressed unless ``compress``."""
    import zipfile

    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, mode="w", compression=mode, compresslevel=1 if compress else None,
                         allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


@dataclass(repr=False)
class Trace:
    """Sampled signals of ``B`` runs on ``N`` samples (arrays ``(B, N, k)``, time ``(N,)``).

    Names and units of the components come from the plant (:attr:`names`,
    :attr:`units`); nothing here is specific to one plant.

    Attributes
    ----------
    t : time [s]
    r : reference, ``(N, p)``
    y : measured outputs (with noise) as the controller and the detectors see them, ``(B, N, p)``
    x : true outputs ``h(x)``, ``(B, N, p)``
    beta : the sensor attack's injection on the measured outputs (``y`` minus what the sensors measured;
        zero without one), ``(B, N, p)``
    z : zero coordinates of the plant state, ``(B, N, n - p)``
    state : plant state, ``(B, N, n)``
    u_c : controller output, ``(B, N, m)``
    alpha : attack signal
    z_r : recovery signal (the mitigator's correction)
    u_p : plant input as applied, after saturation (and the actuator's dynamics when the loop has them)
    u_m : the plant input as measured (:class:`~rzda_compare.components.Readback`), what detectors read;
        ``None`` when the readback is exact (then it is ``u_p``, see :attr:`measured_input`)
    residual : the in-loop detector's residual (``nan`` without one)
    alarm : in-loop alarm state ``(B, N)``
    signals : ``{name: (B, N)}``, the plant's named signals (four-tank: ``h1`` .. ``h4``), computed at the first
        read (a read-only mapping)
    extra : ``{name: (B, N, k)}``, what the in-loop detector published (:meth:`Detector.recorded`)
    events : ``{name: (B,)}``, the plant's events (four-tank: ``emptied_time``, ``emptied_tank``), computed at
        the first read
    names : ``{"states", "inputs", "outputs", "signals"}`` -> names
    units : ``{name: unit}`` for every named component
    run_ids : the runs' ids, ``(B,)`` (each run's noise is seeded by its id)
    info : facts about the run (Ts, seed, components, the alarm's baseline)

    An array :func:`simulate` was asked not to record (``record=``) is ``None``.
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    x: np.ndarray
    z: np.ndarray
    state: np.ndarray
    u_c: np.ndarray
    alpha: np.ndarray
    z_r: np.ndarray
    u_p: np.ndarray
    residual: np.ndarray
    alarm: np.ndarray
    run_ids: np.ndarray
    beta: np.ndarray = None
    u_m: np.ndarray = None
    signals: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)
    names: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def n_runs(self):
        return self.state.shape[0]

    @property
    def measured_input(self):
        """The plant input as the detectors read it: :attr:`u_m`, or :attr:`u_p` when the readback is exact."""
        return self.u_p if self.u_m is None else self.u_m

    def __repr__(self):
        B, N = self.state.shape[:2]
        sig = ", ".join(self.signals)
        return (f"Trace({B} run(s) x {N} samples, t = {self.t[0]:g}..{self.t[-1]:g} s, "
                f"outputs {self.names.get('outputs', [])}, signals [{sig}])")

    def signal(self, name):
        """A named signal ``(B, N)``: a plant signal, a state, an output or a detector's recorded one."""
        if name in self.signals:
            return self.signals[name]
        for group, arr in (("states", self.state), ("outputs", self.x), ("inputs", self.u_p)):
            names = list(self.names.get(group, []))
            if name in names:
                return arr[:, :, names.index(name)]
        if name in self.extra:
            return self.extra[name]
        raise KeyError(f"trace has no signal {name!r} (signals: {', '.join(self.signals)}; "
                       f"recorded: {', '.join(self.extra)})")

    def run(self, i):
        """The trace of one run (by position in the batch) as a batch of 1."""
        sl = slice(i, i + 1)
        kw = {k: None if getattr(self, k) is None else getattr(self, k)[sl] for k in _RUN_ARRAYS}
        return Trace(t=self.t, r=self.r, run_ids=self.run_ids[sl], info=dict(self.info),
                     signals={k: v[sl] for k, v in self.signals.items()},
                     extra={k: v[sl] for k, v in self.extra.items()},
                     events={k: np.asarray(v)[sl] for k, v in self.events.items()},
                     names=dict(self.names), units=dict(self.units), **kw)

    def to_pandas(self):
        """Long table: one row per run and sample, one column per signal component."""
        import pandas as pd

        B, N = self.state.shape[:2]
        outs = list(self.names.get("outputs", [f"y{j + 1}" for j in range(self.y.shape[2])]))
        ins = list(self.names.get("inputs", [f"u{j + 1}" for j in range(self.u_p.shape[2])]))
        cols = {"run": np.repeat(self.run_ids, N), "t": np.tile(self.t, B)}
        for j, o in enumerate(outs):
            cols[f"r_{o}"] = np.tile(self.r[:, j], B)
            cols[f"y_{o}"] = self.y[:, :, j].ravel()
        for name, arr in self.signals.items():
            cols[name] = arr.ravel()
        for j in range(self.z.shape[2]):
            cols[f"z{j + 1}"] = self.z[:, :, j].ravel()
        for name in ("u_c", "alpha", "z_r", "u_p"):
            arr = getattr(self, name)
            if arr is None:
                continue
            for j, lab in enumerate(ins):
                cols[f"{name}_{lab}"] = arr[:, :, j].ravel()
        for j in range(0 if self.residual is None else self.residual.shape[2]):
            cols[f"residual{j + 1}"] = self.residual[:, :, j].ravel()
        for name, arr in self.extra.items():
            for j in range(arr.shape[2]):
                cols[f"{name}{j + 1}"] = arr[:, :, j].ravel()
        if self.alarm is not None:
            cols["alarm"] = self.alarm.ravel()
        return pd.DataFrame(cols)

    def save(self, path, *, compress=True):
        """Write the arrays (and names, units, info as JSON) to an ``.npz`` file, compressed unless ``compress``
        is false (no pickle)."""
        import json

        arrays = {k: getattr(self, k) for k in ("t", "r", "run_ids") + _RUN_ARRAYS if getattr(self, k) is not None}
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        arrays.update({f"extra__{k}": v for k, v in self.extra.items()})
        arrays.update({f"event__{k}": np.asarray(v) for k, v in self.events.items()})
        meta = {"names": self.names, "units": self.units, "info": _jsonable(self.info)}
        arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
        _savez(path, arrays, compress)

    @classmethod
    def load(cls, path):
        """Read a trace written by :meth:`save` (``allow_pickle=False``)."""
        import json

        with np.load(path, allow_pickle=False) as d:
            meta = json.loads(str(d["meta"])) if "meta" in d.files else {}
            kw = {k: d[k] if k in d.files else None for k in ("t", "r", "run_ids") + _RUN_ARRAYS}
            groups = {"signal": {}, "extra": {}, "event": {}}
            for k in d.files:
                head, sep, name = k.partition("__")
                if sep and head in groups:
                    groups[head][name] = d[k]
        return cls(**kw, signals=groups["signal"], extra=groups["extra"], events=groups["event"],
                   names=meta.get("names", {}), units=meta.get("units", {}), info=meta.get("info", {}))
