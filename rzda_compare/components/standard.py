"""The loop's standard components: the plant, its sensors, the controller, the actuator, an attack, the in-loop
detector and its alarm, a recovery.  Each wraps the contract object of its kind (a :class:`~rzda_compare.plant.Plant`,
a :class:`~rzda_compare.control.Controller`, an :class:`~rzda_compare.attacks.Attack`, ...) and gives it exactly
the signals it declares."""

from __future__ import annotations

import numpy as np

from ..attacks import rk4_autonomous
from ..compiled import flow, plant_flow
from . import block_kernels
from .block_kernels import _disturbed_rate
from .contract import LoopComponent

__all__ = ["PlantBlock", "OutputSensor", "ExtraSensor", "AttackBlock", "ControllerBlock", "Saturation",
           "DetectorBlock", "AlarmBlock", "RecoveryBlock"]


class _Block(LoopComponent):
    """A framework block: it writes its signals into the sample's mapping itself (:meth:`write`, the scheduler's
    fast path); :meth:`output`, the contract's form, returns them."""

    trusted = True

    def write(self, k, s):  # pragma: no cover - each block writes its own
        raise NotImplementedError

    def output(self, k, s):
        d = dict(s)
        self.write(k, d)
        return {n: d[n] for n in self.writes}


class PlantBlock(_Block):
    """The true plant: writes its ``state`` at the sample (in the plant's coordinates) and ``y_true``; its
    update integrates it over the sample with ``u_p`` held (RK4, ``n_sub`` steps), under the disturbances
    ``applied`` (:func:`~rzda_compare.disturbances.combine_effects`; ``None``: none)."""

    role = "plant"
    writes = ("state", "y_true")
    observes = ("u_p",)

    def __init__(self, plant, state, *, applied=None, switches=None):
        self.plant, self.state0, self.applied, self.switches = plant, state, applied, dict(switches or {})

    @property
    def label(self):
        return f"plant {self.plant.name}"

    def start(self, ctx):
        self.state_ = self.state0
        self.current_ = self.plant
        self.h_ = ctx.Ts / ctx.n_sub
        self.n_sub_ = ctx.n_sub
        self.flow_ = plant_flow(self.plant) if ctx.backend == "compiled" and self.applied is None else None
        self.dflows_ = {} if ctx.backend == "compiled" else None  # the disturbed plants' compiled steps

    def kernel(self, ctx):
        return block_kernels.plant_kernel(self, ctx)

    def write(self, k, s):
        plant, current = self.plant, self.current_
        st = self.state_ if self.applied is None or current is plant else plant.state_from(current, self.state_)
        s["state"] = st
        s["y_true"] = plant.output(st)

    def update(self, k, s):
        u_p, plant, h, n_sub = s["u_p"], self.plant, self.h_, self.n_sub_
        if self.flow_ is not None:
            self.state_ = self.flow_.step(self.state_, u_p, h, n_sub)
        elif self.applied is None:
            self.state_ = rk4_autonomous(lambda x: plant.rhs(x, u_p), self.state_, h, n_sub, plant.project)
        else:
            if k in self.switches:  # the true plant's parameters change from this sample on
                self.state_ = self.switches[k].state_from(self.current_, self.state_)
                self.current_ = self.switches[k]
            self.state_ = _disturbed_step(self.current_, self.state_, u_p, self.applied, k, h, n_sub, self.dflows_)


class OutputSensor(_Block):
    """The output sensors: ``y_m = y_true + n_k`` (``noise``: time-major ``(N, B, p)``, or ``None``: exact)."""

    role = "sensor"
    reads = ("y_true",)
    writes = ("y_m",)
    contributes = (("y", "y_m", 1),)

    def __init__(self, noise=None):
        self.noise = noise

    def kernel(self, ctx):
        return block_kernels.sensor_kernel(self, ctx)

    def write(self, k, s):
        y = s["y_true"]
        s["y_m"] = y if self.noise is None else y + self.noise[k]


class ExtraSensor(_Block):
    """The extra sensors a detector asks for (:meth:`~rzda_compare.detector.Detector.extra_measurements`): the
    named signals of the true plant's ``state`` with their noise (``noise``: time-major ``(N, B, q)``)."""

    role = "sensor"
    reads = ("state",)
    writes = ("y_x",)

    def __init__(self, plant, requests, noise):
        self.plant, self.requests, self.noise = plant, tuple(requests), noise

    def signals(self, ctx):
        return {"y_x": len(self.requests)}

    def write(self, k, s):
        sig = self.plant.signals(s["state"])
        s["y_x"] = np.stack([sig[n] for n, _ in self.requests], axis=-1) + self.noise[k]


class AttackBlock(_Block):
    """An attack: reads the time, the reference and what the sensors measured; writes ``alpha`` (a term of
    ``u_cmd``) and, when it writes the sensors (its :meth:`~rzda_compare.attacks.Attack.resources`), ``beta``
    (a term of ``y``).  Its update moves the attacker's state, watching ``y_m`` and the applied ``u_p``.

    ``ahead``: the whole signal ``(N, B, m)`` of an open-loop attack computed before the run (its state is then
    not advanced sample by sample); ``ahead_beta`` ``(N, B, p)``: its sensor injection too, when it writes the
    sensors and gives its signals per run (:meth:`~rzda_compare.signal_attack.SignalAttack.run_signals`)."""

    role = "attack"
    reads = ("t", "r", "y_m")
    observes = ("u_p",)

    def __init__(self, attack, ahead=None, ahead_beta=None):
        self.attack, self.ahead, self.ahead_beta = attack, ahead, ahead_beta
        self.sensors = "sensors" in attack.resources().writes
        self.writes = ("alpha", "beta") if self.sensors else ("alpha",)
        self.contributes = (("u_cmd", "alpha", 1),) + ((("y", "beta", 1),) if self.sensors else ())

    @property
    def label(self):
        return f"attack {type(self.attack).__name__}"

    def kernel(self, ctx):
        return block_kernels.attack_kernel(self, ctx)

    def write(self, k, s):
        a, t, r, y = self.attack, s["t"], s["r"], s["y_m"]
        s["alpha"] = a.signal(t, r, y) if self.ahead is None else self.ahead[k]
        if self.sensors:  # what the controller and the detectors see; the attacker read the sensors themselves
            s["beta"] = a.sensor_signal(t, r, y) if self.ahead_beta is None else self.ahead_beta[k]

    def has_update(self):
        return self.ahead is None  # an open-loop signal computed ahead has no state to move

    def update(self, k, s):  # with disclosure resources it also watches the loop before onset
        self.attack.advance(s["t"], s["y_m"], s["u_p"])


class ControllerBlock(_Block):
    """The loop's controller: reads the reference and ``y``, writes ``u_c`` (a term of ``u_cmd``); ``c0`` is its
    initial state ``(B, n_c)``."""

    role = "controller"
    reads = ("r", "y")
    writes = ("u_c",)
    contributes = (("u_cmd", "u_c", 1),)

    def __init__(self, controller, c0, Ts):
        self.controller, self.c0, self.Ts = controller, c0, Ts

    @property
    def label(self):
        return f"controller {type(self.controller).__name__}"

    def start(self, ctx):
        self.c_ = self.c0

    def kernel(self, ctx):
        return block_kernels.controller_kernel(self, ctx)

    def write(self, k, s):
        s["u_c"], self.c_ = self.controller.step(self.c_, s["r"], s["y"], self.Ts)


class Saturation(_Block):
    """The actuators' limits: ``u_p = sat(u_cmd)`` (:meth:`~rzda_compare.plant.Plant.saturate`)."""

    role = "actuator"
    reads = ("u_cmd",)
    writes = ("u_p",)

    def __init__(self, plant):
        self.plant = plant

    def kernel(self, ctx):
        return block_kernels.saturation_kernel(self, ctx)

    def write(self, k, s):
        s["u_p"] = self.plant.saturate(s["u_cmd"])


class DetectorBlock(_Block):
    """The in-loop detector: reads the measured input ``u_m`` and ``y`` (and ``y_x``, the extra signals it asked
    for), never the applied input or the plant; writes its ``residual``.  What it publishes
    (:meth:`~rzda_compare.detector.Detector.recorded`) is recorded in :attr:`extra` ``{name: (N, B, k)}`` when
    ``publish``."""

    role = "detector"
    writes = ("residual",)

    def __init__(self, detector, *, extra=False, publish=True):
        self.detector, self.publish = detector, publish
        self.reads = ("u_m", "y", "y_x") if extra else ("u_m", "y")
        self.extra = {}

    @property
    def label(self):
        return f"detector {type(self.detector).__name__}"

    def signals(self, ctx):
        return {"residual": self.detector.n_residuals_}

    def start(self, ctx):
        self.extra, self.N_, self.B_ = {}, ctx.n_samples, ctx.n_runs

    def write(self, k, s):
        y = s["y"] if "y_x" not in s else np.concatenate([s["y"], s["y_x"]], axis=-1)
        s["residual"] = self.detector.update(s["u_m"], y)
        _publish(self.detector, self.extra, k, self.N_, self.B_, ("extra",) if self.publish else ())


class AlarmBlock(_Block):
    """The in-loop alarm: reads the time and the residual, writes the latched ``alarm`` ``(B,)``
    (:class:`~rzda_compare.metrics.CommissionedAlarm`, given started)."""

    role = "alarm"
    reads = ("t", "residual")
    writes = ("alarm",)

    def __init__(self, alarm):
        self.alarm = alarm

    def signals(self, ctx):
        return {"alarm": 1}

    def write(self, k, s):
        s["alarm"] = self.alarm.update(s["t"], s["residual"])


class RecoveryBlock(_Block):
    """A recovery (:class:`~rzda_compare.mitigation.Mitigator`): writes its correction ``z_r`` from the previous
    sample (a term of ``u_cmd`` with sign -1); its update computes the next one from ``y``, ``u_c`` and, when the
    loop has them, the residual, the alarm and the alarm's baseline (``alarm``: the loop's
    :class:`~rzda_compare.metrics.CommissionedAlarm`)."""

    role = "recovery"
    writes = ("z_r",)
    contributes = (("u_cmd", "z_r", -1),)

    def __init__(self, mitigator, *, detector=False, alarm=None):
        self.mitigator, self.alarm = mitigator, alarm
        self.observes = ("y", "u_c") + (("residual",) if detector else ()) + (("alarm",) if alarm is not None
                                                                               else ())

    @property
    def label(self):
        return f"recovery {type(self.mitigator).__name__}"

    def start(self, ctx):
        self.correction_ = np.zeros((ctx.n_runs, ctx.plant.n_inputs))

    def write(self, k, s):
        s["z_r"] = self.correction_

    def update(self, k, s):
        self.correction_ = self.mitigator.update(s["y"], s.get("residual"), s.get("alarm"),
                                                 None if self.alarm is None else self.alarm.mean, u_c=s["u_c"])


def _disturbed_flow(plant, applied):
    """The compiled step of :func:`_disturbed_rate` (its inputs ``(u, w, dx)`` concatenated), or ``None``."""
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


def _publish(detector, extra, k, N, B, keep):
    """Record at sample ``k`` what the detector publishes (:meth:`~rzda_compare.detector.Detector.recorded`) into
    ``extra`` ``{name: (N, B, k)}`` (``nan`` before a name's first sample), when ``"extra"`` is kept."""
    for name, v in detector.recorded().items():
        v = np.asarray(v, float).reshape(B, -1)
        if "extra" not in keep:
            continue
        if name not in extra:
            extra[name] = np.full((N, B, v.shape[1]), np.nan)
        extra[name][k] = v
