"""The disturbance contract: legitimate variation that the defender does not know.

A disturbance is exogenous: it depends on time and on its own random
stream, never on the loop's state, so its whole profile over a run is
computed once, at :meth:`Disturbance.reset`, and the engine reads it sample
by sample (held over each sample, like every other signal).  It acts on
the *true* plant in one of three ways:

* an additive input on a *channel*: one of the plant's declared
  :attr:`~rzda_compare.plant.Plant.disturbance_inputs` (four-tank: inflows
  ``q1`` .. ``q4`` into each tank [cm^3/s]; van de Vusse: a change of the feed
  concentration ``cA0`` [mol/L]), entering through
  :meth:`~rzda_compare.plant.Plant.disturbance_rhs`, or a state by name,
  added to its derivative (state unit per second);
* a gain on the actuators (the pumps wear: ``u_eff = gain * u_p``);
* a change of the true plant's parameters from some time on (e.g. a valve
  split);
* an offset on an output sensor (a sensor drifts: the controller and the
  detectors read ``y + d(t)``; the plant is untouched).

The nominal model, the controller and every detector are left as they
are: the defender is not told.  A study's entry declares each one's role
(``role`` of ``[[disturbances]]``): a legitimate *change* of the plant's
conditions, under which an alarm is a false alarm, or a *fault* (pump wear,
a sensor's drift), under which an alarm detects the fault; a fault is never
in the calibration runs, and the false-alarm window of a case with one ends
when it begins (:meth:`Disturbance.begins`).  Reference changes after commissioning are
references (:mod:`rzda_compare.references`), not disturbances.

Run ``i`` of a seed draws its random stream from
``SeedSequence(seed, spawn_key=(i, 1000 + position))``: the same whether it
is simulated alone or in a batch, and independent of the measurement
noise.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .base import Hyperparameters, Param, ParamError
from .plant import Plant

__all__ = ["Disturbance", "DisturbanceSetup", "Effect", "ProcessDisturbance", "ActuatorDrift", "SensorDrift",
           "ParameterChange", "combine_effects", "SHAPES"]

#: Shapes of a disturbance's time profile (see :func:`profile`).
SHAPES = ("step", "ramp", "random_walk")


@dataclass(frozen=True)
class DisturbanceSetup:
    """What a disturbance needs: the true plant, the sample times, which runs of which seed."""

    plant: Plant
    t: np.ndarray
    run_ids: tuple
    seed: int = 0
    position: int = 0

    def __post_init__(self):
        if not isinstance(self.plant, Plant):
            raise TypeError(f"DisturbanceSetup.plant must be a Plant (got {type(self.plant).__name__})")


@dataclass
class Effect:
    """A disturbance's profile over a run: what the engine applies.

    Attributes
    ----------
    channels : dict
        ``{channel: (B, N) array}``: additive values on a declared
        disturbance input or on a state's derivative.
    gain : dict
        ``{input name: (B, N) array}``: multiplicative actuator gains.
    plant_changes : list
        ``[(time, {parameter: value})]``: the true plant's parameters change from ``time`` on.
    sensors : dict
        ``{output name: (B, N) array}``: additive offsets on the measured outputs.
    """

    channels: dict = field(default_factory=dict)
    gain: dict = field(default_factory=dict)
    plant_changes: list = field(default_factory=list)
    sensors: dict = field(default_factory=dict)


def profile(t, shape, size, start, stop, rng, n_runs):
    """A ``(B, N)`` profile on sample times ``t``: 0 before ``start``, then

    * ``"step"``: ``size`` on ``[start, stop)`` (``stop=None``: to the end);
    * ``"ramp"``: rising linearly to ``size`` at ``stop``, then held;
    * ``"random_walk"``: a Gaussian random walk from 0 whose increments have
      standard deviation ``size * sqrt(Ts)`` (``size`` per square-root second),
      frozen from ``stop`` on.
    """
    t = np.asarray(t, float)
    on = t >= start - 1e-9
    if stop is not None:
        before_stop = t < stop - 1e-9
    else:
        before_stop = np.ones_like(on)
    if shape == "step":
        return np.broadcast_to(np.where(on & before_stop, size, 0.0), (n_runs, t.size)).copy()
    if shape == "ramp":
        frac = np.clip((t - start) / (stop - start), 0.0, 1.0)
        return np.broadcast_to(size * frac, (n_runs, t.size)).copy()
    dt = np.diff(t, prepend=t[0])
    out = np.empty((n_runs, t.size))
    live = on & before_stop
    for b, g in enumerate(rng):
        steps = g.standard_normal(t.size) * size * np.sqrt(dt)
        out[b] = np.cumsum(np.where(live, steps, 0.0))
    return out


class Disturbance(Hyperparameters):
    """Base class of disturbances: ``reset(setup)`` computes the :class:`Effect` of a batch of runs.

    Subclasses implement ``_effect(setup, rngs) -> Effect`` (``rngs``: one
    ``numpy.random.Generator`` per run) and may implement
    ``check_plant(plant)`` (refuse, before a study runs, a plant the
    disturbance cannot act on; raise :class:`ParamError` naming the field).
    """

    def reset(self, setup: DisturbanceSetup) -> Effect:
        """The disturbance's effect on the runs of ``setup`` (nothing is kept between calls)."""
        if not isinstance(setup, DisturbanceSetup):
            raise TypeError(f"{type(self).__name__}.reset() needs a DisturbanceSetup (got {type(setup).__name__})")
        self.check_plant(setup.plant)
        rngs = [np.random.default_rng(np.random.SeedSequence(int(setup.seed), spawn_key=(int(i),
                                                                                         1000 + setup.position)))
                for i in setup.run_ids]
        eff = self._effect(setup, rngs)
        if not isinstance(eff, Effect):
            raise TypeError(f"{type(self).__name__}._effect() must return an Effect (got {type(eff).__name__})")
        return eff

    def check_plant(self, plant):
        """Raise :class:`ParamError` when this disturbance cannot act on ``plant`` (default: any)."""

    def begins(self):
        """When it starts to act [s], or ``None`` where it never does (a size of 0: the undisturbed case of a
        sweep).  Default: its ``start`` parameter, or ``at``; ``None`` where it has neither."""
        if not _changes_anything(self):
            return None
        for name in ("start", "at"):
            value = getattr(self, name, None)
            if value is not None:
                return float(value)
        return None

    def _effect(self, setup, rngs):  # pragma: no cover - abstract
        raise NotImplementedError


def _changes_anything(dist):
    """False where a parameter that scales the disturbance says it does nothing (``size`` or ``fraction`` 0)."""
    for name in ("size", "fraction"):
        value = getattr(dist, name, None)
        if value is not None and np.all(np.asarray(value, float) == 0.0):
            return False
    return True


def _check_shape(cls, values, path):
    shape, start, stop = values["shape"], values["start"], values["stop"]
    if stop is not None and stop <= start:
        raise ParamError(f"{path}.stop", f"must be > start (got {stop:g} <= {start:g})")
    if shape == "ramp" and stop is None:
        raise ParamError(f"{path}.stop", "is required with shape = \"ramp\" (the time the ramp reaches size)")


_SHAPE_PARAMS = {
    "shape": Param("step", "time profile: step on [start, stop), ramp to size at stop, or random walk",
                   choices=SHAPES),
    "start": Param(None, "when it begins", unit="s", type="number", low=0),
    "stop": Param(None, "step: when it ends; ramp: when it reaches size; random walk: when it freezes (unset: "
                  "never)", unit="s", type="number", nullable=True, low=0),
}


class ProcessDisturbance(Disturbance):
    """An unmeasured additive input: an inflow into a tank, a feed-concentration change, ...

    ``channel`` names one of the plant's declared disturbance inputs
    (four-tank: ``q1`` .. ``q4`` [cm^3/s], positive into the tank; van de
    Vusse: ``cA0`` [mol/L], a change of the feed concentration) or one of
    its states (added to that state's derivative, in its unit per second).

    Parameters
    ----------
    channel : str
    size : float
        Step height, ramp end value, or random-walk intensity (per square-root second), in the channel's unit.
    shape, start, stop : see :func:`profile`
    """

    parameters = {
        "channel": Param(None, "disturbance input of the plant (four-tank q1..q4 [cm^3/s], van de Vusse cA0 "
                         "[mol/L]) or a state name (added to its derivative)", type="string"),
        "size": Param(1.0, "step height, ramp end value, or random-walk intensity per sqrt(s), in the channel's "
                      "unit"),
        **_SHAPE_PARAMS,
    }
    _check_params = classmethod(_check_shape)

    def check_plant(self, plant):
        names = [s.name for s in plant.disturbance_inputs] + [s.name for s in plant.states]
        if self.channel not in names:
            raise ParamError("channel", f"{plant.name} has no disturbance input or state {self.channel!r} "
                             f"(known: {', '.join(names)})")

    def _effect(self, setup, rngs):
        values = profile(setup.t, self.shape, float(self.size), float(self.start),
                         None if self.stop is None else float(self.stop), rngs, len(setup.run_ids))
        return Effect(channels={self.channel: values})


class ActuatorDrift(Disturbance):
    """A slow change of an actuator's gain: the plant receives ``(1 + d(t)) u_p`` instead of ``u_p``.

    Parameters
    ----------
    input : str
        The plant input (four-tank ``u1``, ``u2``) or ``"all"``.
    size : float
        Relative gain change (``-0.05``: the pump delivers 5 % less), with the profile of ``shape``.
    """

    parameters = {
        "input": Param("all", "plant input whose actuator drifts, or all"),
        "size": Param(-0.05, "relative change of the actuator gain (-0.05: 5 % less)", low=-1, low_open=True),
        **{**_SHAPE_PARAMS, "shape": Param("ramp", "time profile of the gain change", choices=SHAPES),
           "stop": Param(None, "ramp: when the change reaches size; step: when it ends", unit="s",
                         type="number", nullable=True, low=0)},
    }
    _check_params = classmethod(_check_shape)

    def check_plant(self, plant):
        names = [s.name for s in plant.inputs]
        if self.input != "all" and self.input not in names:
            raise ParamError("input", f"{plant.name} has no input {self.input!r} (known: all, {', '.join(names)})")

    def _effect(self, setup, rngs):
        d = profile(setup.t, self.shape, float(self.size), float(self.start),
                    None if self.stop is None else float(self.stop), rngs, len(setup.run_ids))
        names = [s.name for s in setup.plant.inputs] if self.input == "all" else [self.input]
        return Effect(gain={n: 1.0 + d for n in names})


class SensorDrift(Disturbance):
    """A drifting output sensor: the controller and the detectors read ``y + d(t)`` on ``output``; the plant is
    untouched (a fault, declared ``role = "fault"``, or a recalibration the operator knows of).

    Parameters
    ----------
    output : str
        The measured output that drifts (four-tank ``h1``, ``h2``).
    size : float
        The offset (step height, ramp end value, or random-walk intensity per square-root second), in the output's
        unit.
    """

    parameters = {
        "output": Param(None, "the measured output whose sensor drifts (four-tank h1, h2)", type="string"),
        "size": Param(0.1, "offset of the reading (step height, ramp end value, or random-walk intensity per "
                      "sqrt(s)), in the output's unit"),
        **{**_SHAPE_PARAMS, "shape": Param("ramp", "time profile of the offset", choices=SHAPES),
           "stop": Param(None, "ramp: when the offset reaches size; step: when it ends", unit="s",
                         type="number", nullable=True, low=0)},
    }
    _check_params = classmethod(_check_shape)

    def check_plant(self, plant):
        names = [s.name for s in plant.outputs]
        if self.output not in names:
            raise ParamError("output", f"{plant.name} has no measured output {self.output!r} (known: "
                             f"{', '.join(names)})")

    def _effect(self, setup, rngs):
        d = profile(setup.t, self.shape, float(self.size), float(self.start),
                    None if self.stop is None else float(self.stop), rngs, len(setup.run_ids))
        return Effect(sensors={self.output: d})


class ParameterChange(Disturbance):
    """The true plant's parameters change at ``at`` (a valve split is moved, an outlet clogs, ...).

    Parameters
    ----------
    at : float
        Time of the change [s].
    params : table
        ``{parameter: new value}`` of the true plant (its ``Params`` fields).
    fraction : float
        How far each parameter moves towards its new value (0: no change, the
        undisturbed case of a sweep; 1: the new value).
    """

    parameters = {
        "at": Param(None, "time of the change", unit="s", type="number", low=0),
        "params": Param({}, "new values of the true plant's parameters, e.g. {sigma1 = 0.35}", type="table"),
        "fraction": Param(1.0, "how far each parameter moves to its new value (0: no change)", low=0),
    }

    def check_plant(self, plant):
        if not self.params:
            raise ParamError("params", "names no parameter to change (e.g. params = {sigma1 = 0.35})")
        changed_plant(plant, self._changes(plant))

    def _changes(self, plant):
        changed_plant(plant, self.params)  # names and values checked first
        f = float(self.fraction)
        return {k: getattr(plant.params, k) + f * (float(v) - getattr(plant.params, k)) for k, v in self.params.items()}

    def _effect(self, setup, rngs):
        if float(self.fraction) == 0.0:
            return Effect()
        return Effect(plant_changes=[(float(self.at), self._changes(setup.plant))])


def changed_plant(plant, changes):
    """``plant`` with some of its parameters changed (a :class:`ParamError` names a bad one)."""
    params = getattr(plant, "params", None)
    if params is None or not dataclasses.is_dataclass(params):
        raise ParamError("params", f"{plant.name} has no parameters to change")
    fields = {f.name for f in dataclasses.fields(params)}
    for k, v in changes.items():
        if k not in fields:
            raise ParamError(f"params.{k}", f"unknown parameter of {plant.name} (known: {', '.join(sorted(fields))})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ParamError(f"params.{k}", f"must be a finite number (got {v!r})")
    try:
        return type(plant)(dataclasses.replace(params, **changes))
    except (ValueError, TypeError) as exc:
        raise ParamError("params", str(exc)) from None


@dataclass
class Applied:
    """The combined effect of a loop's disturbances, in the engine's arrays.

    ``w`` ``(B, N, n_w)`` declared disturbance inputs (or ``None``),
    ``dx`` ``(B, N, n)`` additive state derivatives (or ``None``), ``gain``
    ``(B, N, m)`` (or ``None``), ``plants`` ``[(sample index, Plant)]`` sorted,
    ``dy`` ``(B, N, p)`` offsets of the measured outputs (or ``None``; the engine adds them to the
    measurement noise).
    """

    w: np.ndarray | None = None
    dx: np.ndarray | None = None
    gain: np.ndarray | None = None
    plants: list = field(default_factory=list)
    dy: np.ndarray | None = None

    @property
    def empty(self):
        return self.w is None and self.dx is None and self.gain is None and not self.plants and self.dy is None


def combine_effects(plant, t, effects) -> Applied:
    """Sum the channels, multiply the gains and order the parameter changes of several :class:`Effect` s."""
    out = Applied()
    N = len(t)
    w_names = [s.name for s in plant.disturbance_inputs]
    x_names = [s.name for s in plant.states]
    u_names = [s.name for s in plant.inputs]
    y_names = [s.name for s in plant.outputs]
    changes = []
    for eff in effects:
        for name, v in eff.channels.items():
            v = np.asarray(v, float)
            if not np.any(v):  # a zero-size disturbance (the undisturbed case of a sweep) changes nothing
                continue
            if name in w_names:
                if out.w is None:
                    out.w = np.zeros(v.shape + (len(w_names),))
                out.w[..., w_names.index(name)] += v
            else:
                if out.dx is None:
                    out.dx = np.zeros(v.shape + (len(x_names),))
                out.dx[..., x_names.index(name)] += v
        for name, v in eff.gain.items():
            v = np.asarray(v, float)
            if np.all(v == 1.0):
                continue
            if out.gain is None:
                out.gain = np.ones(v.shape + (len(u_names),))
            out.gain[..., u_names.index(name)] *= v
        for name, v in eff.sensors.items():
            v = np.asarray(v, float)
            if not np.any(v):
                continue
            if out.dy is None:
                out.dy = np.zeros(v.shape + (len(y_names),))
            out.dy[..., y_names.index(name)] += v
        changes.extend(eff.plant_changes)
    current = plant
    for at, ch in sorted(changes, key=lambda c: c[0]):
        k = int(np.searchsorted(np.asarray(t), at - 1e-9))
        if k < N:
            current = changed_plant(current, ch)
            out.plants.append((k, current))
    return out
