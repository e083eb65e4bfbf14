"""Batched sampled-data closed-loop simulation of an attacked loop, for any :class:`~rzda_compare.plant.Plant`.

At every sample ``t_k = k Ts`` (zero-order hold on everything computed):

1. measure ``y_k = h(x(t_k)) + n_k``;
2. controller ``u_c`` (the PI: ``u_ff(r) + kp (r - y) + ki c``, ``c += Ts (r - y)``);
3. attack ``alpha_k`` (its state integrated with RK4 over the sample);
4. recovery ``z_r`` (the mitigator's correction from the previous sample); ``u_p = sat(u_c + alpha - z_r)``;
5. the paired detector's residual; alarm; the mitigator updates its correction;
6. the plant is integrated over ``[t_k, t_k + Ts)`` with ``n_sub`` RK4 steps, ``u_p`` held,
   and projected on the physical set (``Plant.project``).

All arrays carry a leading batch axis of ``B`` runs; one call simulates all
runs of a case.  Run ``i`` draws its noise from
``SeedSequence(seed, spawn_key=(i,))``, so it is identical alone or in a batch.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .attacks import Attack, AttackSetup, rk4_autonomous
from .compiled import DEFAULT_BACKEND, check_backend, plant_flow, plant_kernels
from .control import Controller, PIController
from .detector import Detector, DetectorSetup
from .metrics import AlarmRule, CommissionedAlarm
from .mitigation import Mitigator, MitigatorSetup
from .plant import Plant
from .references import reference_for

__all__ = ["MeasurementNoise", "Trace", "simulate", "DEFAULT_TS", "DEFAULT_N_SUB"]

#: Default sample period [s] and RK4 sub-steps, chosen by the convergence
#: test in ``benchmarks/convergence.py`` (see README).
DEFAULT_TS = 0.25
DEFAULT_N_SUB = 1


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

    def sample(self, t, seed, run_ids, n_out=2):
        """Noise ``(B, N, n_out)`` at sample times ``t`` for runs ``run_ids``."""
        t = np.asarray(t)
        B = len(run_ids)
        out = np.zeros((B, len(t), n_out))
        if self.sigma == 0:
            return out
        if self.ts is None:
            idx = np.arange(len(t))
        else:
            idx = np.floor(t / self.ts + 1e-9).astype(int)
        n = int(idx.max()) + 1
        for b, i in enumerate(run_ids):
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),)))
            out[b] = self.sigma * rng.standard_normal((n, n_out))[idx]
        return out


#: The run arrays :func:`simulate` can leave out (``record=``); ``extra``: the in-loop detector's recorded signals.
RECORDABLE = ("y", "u_c", "alpha", "z_r", "u_p", "residual", "alarm", "extra")

#: The per-run arrays of a :class:`Trace`, ``(B, N, k)`` (``alarm``: ``(B, N)``).
_RUN_ARRAYS = ("y", "x", "z", "state", "u_c", "alpha", "z_r", "u_p", "residual", "alarm")


@dataclass(repr=False)
class Trace:
    """Sampled signals of ``B`` runs on ``N`` samples (arrays ``(B, N, k)``, time ``(N,)``).

    Names and units of the components come from the plant (:attr:`names`,
    :attr:`units`); nothing here is specific to one plant.

    Attributes
    ----------
    t : time [s]
    r : reference, ``(N, p)``
    y : measured outputs (with noise), ``(B, N, p)``
    x : true outputs ``h(x)``, ``(B, N, p)``
    z : zero coordinates of the plant state, ``(B, N, n - p)``
    state : plant state, ``(B, N, n)``
    u_c : controller output, ``(B, N, m)``
    alpha : attack signal
    z_r : recovery signal (the mitigator's correction)
    u_p : plant input, after saturation
    residual : the in-loop detector's residual (``nan`` without one)
    alarm : in-loop alarm state ``(B, N)``
    signals : ``{name: (B, N)}``, the plant's named signals (four-tank: ``h1`` .. ``h4``)
    extra : ``{name: (B, N, k)}``, what the in-loop detector published (:meth:`Detector.recorded`)
    events : ``{name: (B,)}``, the plant's events (four-tank: ``emptied_time``, ``emptied_tank``)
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
    signals: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    events: dict = field(default_factory=dict)
    names: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def n_runs(self):
        return self.state.shape[0]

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

    def save(self, path):
        """Write the arrays (and names, units, info as JSON) to a compressed ``.npz`` file (no pickle)."""
        import json

        arrays = {k: getattr(self, k) for k in ("t", "r", "run_ids") + _RUN_ARRAYS if getattr(self, k) is not None}
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        arrays.update({f"extra__{k}": v for k, v in self.extra.items()})
        arrays.update({f"event__{k}": np.asarray(v) for k, v in self.events.items()})
        meta = {"names": self.names, "units": self.units, "info": _jsonable(self.info)}
        arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
        np.savez_compressed(path, **arrays)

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


def _disturbed_rate(plant, s, u, w, dx):
    """``x'`` of the true plant under disturbances: ``rhs(s, u)`` plus the declared inputs' and the channels'
    parts (``w``, ``dx`` may be ``None``); one definition for the numpy and the compiled step."""
    d = plant.rhs(s, u)
    if w is not None:
        d = d + plant.disturbance_rhs(s, plant.saturate(u), w)
    if dx is not None:
        d = d + dx
    return d


def _disturbed_flow(plant, applied):
    """The compiled step of :func:`_disturbed_rate` (its inputs ``(u, w, dx)`` concatenated), or ``None``."""
    from .compiled import flow

    m = plant.n_inputs
    nw = 0 if applied.w is None else applied.w.shape[-1]
    nd = 0 if applied.dx is None else applied.dx.shape[-1]

    def rate(s, v):
        return _disturbed_rate(plant, s, v[:m], v[m:m + nw] if nw else None, v[m + nw:] if nd else None)

    return flow(rate, plant.n_states, m + nw + nd, plant.project, what=None)


def _disturbed_step(plant, state, u_p, applied, k, h, n_sub, flows=None):
    """One sample of the true plant under disturbances (inputs, gains and channels held over the sample).

    ``flows`` (a dict) caches the compiled step per plant; ``None``: the numpy path.
    """
    u = u_p if applied.gain is None else u_p * applied.gain[:, k]
    w = None if applied.w is None else applied.w[:, k]
    dx = None if applied.dx is None else applied.dx[:, k]
    if flows is not None:
        if id(plant) not in flows:
            flows[id(plant)] = _disturbed_flow(plant, applied)
        flow = flows[id(plant)]
        if flow is not None:
            v = np.concatenate([u] + [a for a in (w, dx) if a is not None], axis=1)
            return flow.step(state, v, h, n_sub)
    return rk4_autonomous(lambda s: _disturbed_rate(plant, s, u, w, dx), state, h, n_sub, plant.project)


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


def _sample_loop(plant, controller, attack, detector, mitigator, cal, applied, r_all, t, state, c, n_all, keep, Ts,
                 h, n_sub, backend, extra_req, extra_noise, switches):
    """The engine's loop, sample by sample, every block called on the whole batch; time-major records."""
    N, B = len(t), state.shape[0]
    n_all = None if n_all is None else np.ascontiguousarray(np.swapaxes(n_all, 0, 1))
    p, m = plant.n_outputs, plant.n_inputs
    widths = {"y": p, "u_c": m, "alpha": m, "z_r": m, "u_p": m, "state": plant.n_states,
              "residual": detector.n_residuals_ if detector is not None else m}
    rec = {k: np.zeros((N, B, w)) for k, w in widths.items() if k in keep or k == "state"}
    if "residual" in rec:
        rec["residual"][:] = np.nan
    if "alarm" in keep:
        rec["alarm"] = np.zeros((N, B), dtype=bool)
    # what is not kept is written to a scratch row (one sample), so the loop below has one form
    scratch = {k: np.zeros((1, B, w)) for k, w in widths.items() if k not in rec}
    if "alarm" not in rec:
        scratch["alarm"] = np.zeros((1, B), dtype=bool)
    put = {k: (rec[k] if k in rec else scratch[k]) for k in list(widths) + ["alarm"]}
    row = {k: (1 if k in rec else 0) for k in put}

    def store(name, k, value):
        put[name][k * row[name]] = value
    extra = {}
    zeros = np.zeros((B, m))
    correction = zeros
    current = plant
    flow = plant_flow(plant) if backend == "compiled" and applied is None else None
    dflows = {} if backend == "compiled" else None  # the disturbed plants' compiled steps

    for k in range(N):
        tk = t[k]
        rk = r_all[k]
        rec["state"][k] = state if applied is None or current is plant else plant.state_from(current, state)
        y = plant.output(rec["state"][k])
        if n_all is not None:
            y = y + n_all[k]
        store("y", k, y)
        u_c, c = controller.step(c, rk, y, Ts)
        alpha = zeros if attack is None else attack.signal(tk, rk, y)
        z_r = correction
        u_p = plant.saturate(u_c + alpha - z_r)
        if attack is not None:
            attack.advance(tk, y, u_p)  # an attacker with disclosure resources also watches the loop before onset
        res = al = None
        if detector is not None:
            if extra_req:
                sig = plant.signals(rec["state"][k])
                y_det = np.concatenate([y, np.stack([sig[n] for n, _ in extra_req], axis=-1) + extra_noise[k]],
                                       axis=-1)
                res = detector.update(u_p, y_det)
            else:
                res = detector.update(u_p, y)
            store("residual", k, res)
            for name, v in detector.recorded().items():
                v = np.asarray(v, float).reshape(B, -1)
                if "extra" not in keep:
                    continue
                if name not in extra:
                    extra[name] = np.full((N, B, v.shape[1]), np.nan)
                extra[name][k] = v
            if cal is not None:
                al = cal.update(tk, res)
                store("alarm", k, al)
        if mitigator is not None:
            correction = mitigator.update(y, res, al, None if cal is None else cal.mean, u_c=u_c)
        store("u_c", k, u_c)
        store("alpha", k, alpha)
        store("z_r", k, z_r)
        store("u_p", k, u_p)
        if flow is not None:
            state = flow.step(state, u_p, h, n_sub)
        elif applied is None:
            state = rk4_autonomous(lambda s, u=u_p: plant.rhs(s, u), state, h, n_sub, plant.project)
        else:
            if k in switches:  # the true plant's parameters change from this sample on
                state = switches[k].state_from(current, state)
                current = switches[k]
            state = _disturbed_step(current, state, u_p, applied, k, h, n_sub, dflows)
    rec = {k: (np.swapaxes(rec[k], 0, 1) if k in rec else None) for k in _RUN_ARRAYS if k not in ("x", "z")}
    return rec, {k: np.swapaxes(v, 0, 1) for k, v in extra.items()}


def _whole_loop_kernels(plant, controller, attack, detector, mitigator, applied, backend):
    """The plant's compiled kernels when the whole loop can run compiled, else ``None``.

    That is: the compiled back end, a decentralised PI without anti-windup,
    no in-loop detector, mitigator or disturbance, and no attack or an
    open-loop one (:attr:`Attack.open_loop`, set by the attack's own class: its signal is known in advance).
    """
    if backend != "compiled" or detector is not None or mitigator is not None or applied is not None:
        return None
    # open_loop must be the attack's own class's declaration: a subclass may read y in its signal
    if type(controller) is not PIController or controller.anti_windup != "none" or \
            plant.n_inputs != plant.n_outputs or (attack is not None and not type(attack).__dict__.get("open_loop")):
        return None
    return plant_kernels(plant)


def _whole_loop(kernels, plant, controller, attack, r_all, t, s0, u0, c0, n_all, keep, Ts, h, n_sub, m):
    """The loop of :func:`_whole_loop_kernels` in one compiled call; run-major records."""
    N, B = len(t), c0.shape[0]
    uff = controller.u_ff_sequence(r_all)
    alpha = np.zeros((N, m))
    if attack is not None:  # open loop: the same signal for every run, whatever the loop does
        attack.reset(dataclasses.replace(attack.setup_, n_runs=1), seed=None)
        for k in range(N):
            alpha[k] = attack.signal(t[k], r_all[k], r_all[k][None])[0]
            attack.advance(t[k], r_all[k][None], np.zeros((1, m)))
    kp, ki = controller.proportional_gain, controller.integral_gain
    state, y, u_c, u_p = kernels.closed_loop(np.tile(s0, (B, 1)), c0, r_all, uff, alpha, n_all, kp, ki, Ts, h, n_sub,
                                             keep_uc="u_c" in keep, keep_up="u_p" in keep)
    rec = {"state": state, "y": y if "y" in keep else None, "u_c": u_c, "u_p": u_p,
           "alpha": np.broadcast_to(alpha, (B, N, m)).copy() if "alpha" in keep else None,
           "z_r": np.zeros((B, N, m)) if "z_r" in keep else None,
           "residual": np.full((B, N, m), np.nan) if "residual" in keep else None,
           "alarm": np.zeros((B, N), dtype=bool) if "alarm" in keep else None}
    return rec, {}


def simulate(plant: Plant, controller: Controller, reference, *, horizon=None,
             Ts=DEFAULT_TS, n_sub=DEFAULT_N_SUB, attack: Attack | None = None,
             detector: Detector | None = None, alarm: AlarmRule | None = None,
             mitigator: Mitigator | None = None, noise: MeasurementNoise | None = None,
             seed=0, n_runs=1, run_ids=None, x0=None, detector_model: Plant | None = None,
             attack_model: Plant | None = None, disturbances=(), alarm_baseline=None, backend=DEFAULT_BACKEND,
             record=None):
    """Simulate ``n_runs`` runs of the sampled-data loop; returns a :class:`Trace`.

    Parameters
    ----------
    plant : Plant
        The true plant.
    controller : Controller
        The loop's controller.
    reference : callable
        ``reference(t) -> (N, p)`` output set-points (see :mod:`rzda_compare.references`).
    horizon : float, optional
        Simulated time [s]; samples at ``0, Ts, ..., horizon``.  Default: the plant's
        ``study_defaults["sim.horizon"]``.
    Ts : float
        Sample period [s] of controller, attack, detector and recovery.
    n_sub : int
        RK4 sub-steps per sample for the plant (and the model-based blocks).
    attack : Attack, optional
        Reset here with ``attack_model``.  An open-loop attack (:attr:`Attack.open_loop`) on the
        compiled whole-loop path is run once, for one run, ahead of the loop (its signal is the same
        for every run); it is then left reset for one run.
    detector : Detector, optional
        The in-loop detector whose residual is recorded and drives the
        alarm; it is reset here with the ``detector_model`` (nominal).
    alarm : AlarmRule, optional
        Alarm rule that switches the mitigator on (needs ``detector``).
    mitigator : Mitigator, optional
        Recovery; its correction is subtracted from the plant input from the
        next sample on (switched on per run by the alarm, at onset, or always).
    noise : MeasurementNoise, optional
    seed : int
        Seed of the noise streams.
    n_runs : int
        Batch size ``B`` (ignored when ``run_ids`` is given).
    run_ids : sequence of int, optional
        Which runs of the seed to simulate (default ``range(n_runs)``).
    x0 : None or array (n,)
        Initial plant state (the plant's coordinates); ``None`` starts the
        loop at rest at ``r(0)`` (plant at its steady state, integrator
        holding the steady input).
    detector_model : Plant, optional
        The defender's nominal model (default: the controller's model).
    attack_model : Plant, optional
        The attacker's model (default: the defender's nominal model).
    alarm_baseline : (array, array), optional
        A fixed ``(mean, threshold)`` per residual channel for the alarm
        instead of each run's own commissioning window (a commissioned alarm).
    disturbances : sequence of Disturbance
        Legitimate variation on the true plant (:mod:`rzda_compare.disturbances`),
        unknown to every other block.  ``u_p`` is recorded as commanded; an
        actuator drift changes what the plant receives.  When one changes the
        plant's parameters, the recorded state stays in ``plant``'s coordinates.
    record : iterable of str, optional
        Which run arrays to keep, among :data:`RECORDABLE` (default: all).
        The plant state is always kept (the true outputs, zero coordinates,
        signals and events derive from it); an array not kept is ``None``
        in the trace.  A study records what its reductions read.
    backend : {"compiled", "numpy"}
        ``"compiled"`` (default) integrates the plant, the attacker's and the
        detectors' models with kernels compiled from their numpy code
        (:mod:`rzda_compare.compiled`); ``"numpy"`` is the reference path.
        The two agree to round-off (tested); what cannot be compiled runs on
        numpy with a :class:`~rzda_compare.compiled.CompiledFallbackWarning`.

    Returns
    -------
    Trace
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"plant must be a Plant (got {type(plant).__name__})")
    if not (isinstance(Ts, (int, float)) and Ts > 0 and math.isfinite(Ts)):
        raise ValueError(f"Ts must be a finite number > 0 (got {Ts!r})")
    if not (isinstance(n_sub, int) and n_sub >= 1):
        raise ValueError(f"n_sub must be an integer >= 1 (got {n_sub!r})")
    if horizon is None:
        horizon = float(type(plant).study_default("sim.horizon", "simulate(horizon=...)"))
    if not horizon > 0:
        raise ValueError(f"horizon must be > 0 (got {horizon!r})")
    if mitigator is not None and getattr(mitigator, "switch", "alarm") == "alarm" and (detector is None or
                                                                                     alarm is None):
        raise ValueError("a mitigator with switch='alarm' needs an in-loop detector and an alarm rule")
    check_backend(backend)
    keep = set(RECORDABLE if record is None else record) - {"state"}  # the state is always kept
    if not keep <= set(RECORDABLE):
        raise ValueError(f"record: unknown array(s) {sorted(keep - set(RECORDABLE))} (known: {', '.join(RECORDABLE)})")
    p, m = plant.n_outputs, plant.n_inputs
    run_ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids, dtype=int)
    B = len(run_ids)
    N = int(round(horizon / Ts)) + 1
    t = np.arange(N) * Ts
    reference = reference_for(reference, p)  # one value for every output, unless given per output
    r_all = np.asarray(reference(t), float)
    if r_all.shape != (N, p):
        raise ValueError(f"reference(t) must return shape ({N}, {p}) for {plant.name} (got {r_all.shape})")
    lo, hi = plant.y_min, plant.y_max
    bad = ~((r_all > lo) & (r_all <= hi))
    if bad.any():
        k, j = np.argwhere(bad)[0]
        o = plant.outputs[j]
        raise ValueError(f"reference: {o.name} must lie in ({lo[j]:g}, {hi[j]:g}] {o.unit} for {plant.name} "
                         f"(got {r_all[k, j]:g} at t = {t[k]:g} s)")
    noise = noise or MeasurementNoise()
    n_all = noise.sample(t, seed, run_ids, p) if noise.sigma > 0 else None  # (B, N, p)

    # initial state: loop at rest at r(0)
    r0 = r_all[0]
    if x0 is None:
        s0, u0 = plant.steady_state(r0)
    else:
        s0 = np.asarray(x0, float)
        u0 = controller.u_ff(r0)
    state = np.tile(s0, (B, 1))
    c = np.tile(controller.initial_state(u0, r0), (B, 1))

    dmodel = detector_model or controller.model
    extra_req, extra_noise, switches = (), None, {}
    if detector is not None:
        extra_req = detector.extra_measurements()
        detector.reset(DetectorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B,
                                     n_sub=n_sub, x_design=tuple(r0), measured=tuple(n for n, _ in extra_req),
                                     backend=backend),
                       seed=seed)
        if extra_req:  # the noise of the extra sensors, drawn once (the signals are added sample by sample)
            from .detector import measure_signals

            zero = {name: np.zeros((B, N)) for name, _ in extra_req}
            extra_noise = np.ascontiguousarray(np.swapaxes(measure_signals(zero, extra_req, seed, run_ids), 0, 1))
    cal = (CommissionedAlarm(alarm, B, detector.n_residuals_, baseline=alarm_baseline)
           if (alarm is not None and detector is not None) else None)
    if attack is not None:
        attack.reset(AttackSetup(model=attack_model or dmodel, Ts=float(Ts), n_runs=B, n_sub=n_sub, backend=backend),
                     seed=seed)
    if mitigator is not None:
        mitigator.reset(MitigatorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B, n_sub=n_sub,
                                       reference=reference, onset=None if attack is None else attack.onset,
                                       backend=backend),
                        seed=seed)
    applied = None
    if disturbances:
        from .disturbances import DisturbanceSetup, combine_effects

        effects = [d.reset(DisturbanceSetup(plant=plant, t=t, run_ids=tuple(int(i) for i in run_ids), seed=seed,
                                            position=j)) for j, d in enumerate(disturbances)]
        applied = combine_effects(plant, t, effects)
        switches = dict(applied.plants)
        if applied.empty:  # every disturbance is of size zero: the undisturbed loop, on the undisturbed path
            applied = None

    # recorded time-major, (N, B, k): each sample writes one contiguous block (the trace holds (B, N, k) views)
    h = Ts / n_sub
    kernels = _whole_loop_kernels(plant, controller, attack, detector, mitigator, applied, backend)
    if kernels is not None:
        rec, extra = _whole_loop(kernels, plant, controller, attack, r_all, t, s0, u0, c, n_all, keep, Ts, h, n_sub,
                                 m)
    else:
        rec, extra = _sample_loop(plant, controller, attack, detector, mitigator, cal, applied, r_all, t, state, c,
                                  n_all, keep, Ts, h, n_sub, backend, extra_req, extra_noise,
                                  switches)
    st = rec["state"]
    signals = plant.signals(st)
    info = {"Ts": float(Ts), "n_sub": n_sub, "seed": seed, "plant": repr(plant),
            "attack": repr(attack), "mitigator": repr(mitigator), "detector": repr(detector)}
    if mitigator is not None:
        info.update(mitigator.run_info())
    if cal is not None and cal.mean is not None:
        info["baseline_mean"] = cal.mean.copy()
        info["baseline_thr"] = cal.thr.copy()
    names = {"states": [s.name for s in plant.states], "inputs": [s.name for s in plant.inputs],
             "outputs": [s.name for s in plant.outputs], "signals": list(signals),
             "zero": [s.name for s in plant.zero_signals()]}
    units = {s.name: s.unit for s in plant.states + plant.inputs + plant.outputs + tuple(plant.signal_list())
             + tuple(plant.zero_signals())}
    return Trace(t=t, r=r_all, x=plant.output(st), z=plant.zero_coordinates(st), run_ids=run_ids,
                 signals=signals, extra=extra, events=plant.events(t, signals), names=names, units=units,
                 info=info, **rec)
