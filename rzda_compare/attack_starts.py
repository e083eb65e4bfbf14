"""Where the worst-case search (:mod:`rzda_compare.attack_search`) starts: the shipped attacks that fit a resource
class, as fitted coefficients of the basis (an open-loop attack) or as a feedback attack scaled per run, and the
feedback attack with a signal attack added on top (the search's shape stage around a closed-loop start)."""

from __future__ import annotations

import numpy as np

from .attacks import Attack
from .base import Param
from .resources import Resources

__all__ = ["WARM_STARTS", "FEEDBACK_SCALE", "Perturbed", "Start", "warm_starts"]

#: The shipped attacks a search starts from: ``(label, registry kind, parameters)``; each is used by a class that
#: writes every channel it writes (the window is the case's).
WARM_STARTS = (
    ("robust ZDA", "robust_zda", {}),
    ("bias step", "bias_injection", {"size": 0.1}),
    ("bias ramp", "bias_injection", {"size": 0.1, "shape": "ramp"}),
    ("override +u1", "input_override", {"direction": "e0", "amplitude": 1.0}),
    ("override +u2", "input_override", {"direction": "e1", "amplitude": 1.0}),
    ("override -u1", "input_override", {"direction": "-e0", "amplitude": 1.0}),
    ("override -u2", "input_override", {"direction": "-e1", "amplitude": 1.0}),
    ("override, orthogonal to the zero dynamics", "input_override", {"orthogonal_to": "zero_dynamics"}),
    ("steering +u1", "controller_steering", {"direction": "e0", "amplitude": 1.0}),
    ("steering +u2", "controller_steering", {"direction": "e1", "amplitude": 1.0}),
    ("steering -u1", "controller_steering", {"direction": "-e0", "amplitude": 1.0}),
    ("steering -u2", "controller_steering", {"direction": "-e1", "amplitude": 1.0}),
    ("steering, orthogonal to the zero dynamics", "controller_steering", {"orthogonal_to": "zero_dynamics"}),
    ("statistic matching", "statistic_matching", {"amplitude": 1.0}),
    ("replay", "replay", {}),
    ("covert", "covert", {}),
    ("readback command", "readback_zda", {"mode": "command"}),
    ("readback replay", "readback_zda", {"mode": "replay"}),
)

def _direction(spec, m):
    """``"e0"``, ``"-e1"``: a unit vector of the input space (``None`` is every input alike)."""
    if not isinstance(spec, str):
        return spec
    sign = -1.0 if spec.startswith("-") else 1.0
    d = np.zeros(m)
    d[int(spec.lstrip("-e"))] = sign
    return list(d)



class Perturbed(Attack):
    """A feedback attack with a signal attack's injections added on top (the shape stage of a search around a
    closed-loop start): its resources are the two's together."""

    open_loop = False
    parameters = {"base": Param(None, "the feedback attack", type="table", nullable=True),
                  "extra": Param(None, "the signal attack added to it", type="table", nullable=True)}

    @property
    def onset(self):
        return self.base.onset

    @property
    def end(self):
        return self.base.end

    def resources(self):
        a, b = self.base.resources(), self.extra.resources()
        writes = tuple(dict.fromkeys(a.writes + b.writes))
        return Resources(model=a.model, reads=a.reads, writes=writes, knows=a.knows)

    def reset(self, setup, *, seed=None):
        self.base.reset(setup, seed=seed)
        self.extra.reset(setup, seed=seed)
        self.setup_ = setup
        return self

    def signal(self, t, r, y):
        return self.base.signal(t, r, y) + self.extra.signal(t, r, y)

    def sensor_signal(self, t, r, y):
        return self.base.sensor_signal(t, r, y) + self.extra.sensor_signal(t, r, y)

    def advance(self, t, y, u_p):
        self.base.advance(t, y, u_p)
        self.extra.advance(t, y, u_p)

    def kernel(self, ctx):
        """The base's kernel with the signal attack's injections added per run, or ``None`` without one."""
        from .compiled.codegen import _each
        from .components.kernel import Kernel, signal

        kb = self.base.kernel(ctx)
        if kb is None:
            return None
        alpha, beta = self.extra.run_signals(ctx.t)
        i12 = " " * 12
        arrays = {**kb.arrays, "pt_a": np.ascontiguousarray(alpha)}
        a = signal("alpha", "{i}")
        sample = kb.sample + _each(ctx.plant.n_inputs, f"{a} = {a} + pt_a[k, b, {{i}}]", i12)
        if beta is not None:
            arrays["pt_b"] = np.ascontiguousarray(beta)
            bt = signal("beta", "{i}")
            own = "sensors" in self.base.resources().writes
            sample += _each(ctx.plant.n_outputs, f"{bt} = {bt} + pt_b[k, b, {{i}}]" if own else
                            f"{bt} = pt_b[k, b, {{i}}]", i12)
        return Kernel(arrays=arrays, setup=kb.setup, step=kb.step, sample=sample, update=kb.update,
                      substep=kb.substep)


#: The parameter that scales each shipped attack of :data:`WARM_STARTS` when it is a feedback attack (its signal
#: reads the loop): a search scales it per run.
FEEDBACK_SCALE = {"input_override": "amplitude", "controller_steering": "amplitude",
                  "statistic_matching": "amplitude", "replay": "bias", "covert": "size"}


class Start:
    """A start of the search: a shipped attack, as fitted coefficients (an open-loop attack: its signal is the same
    for every run) or as a feedback attack scaled per run.  :meth:`make` gives the attack of a population of
    scale factors, each on ``runs`` runs."""

    def __init__(self, label, searcher, *, alpha=None, beta=None, readback="none", cls=None, params=None,
                 scale=None, base=1.0):
        self.label, self.searcher = label, searcher
        self.alpha, self.beta, self.readback = alpha, beta, readback
        self.cls, self.params, self.scale, self.base = cls, dict(params or {}), scale, base
        self.feedback = cls is not None

    def make(self, factors, runs, extra=None):
        f = np.asarray(factors, float)
        if not self.feedback:
            alpha = _scaled(self.alpha, f)
            beta = _scaled(self.beta, f)
            if extra is not None:
                alpha = None if alpha is None else alpha + extra[0]
                beta = None if beta is None else beta + extra[1]
            return self.searcher.attack(alpha, beta, self.readback, runs)
        per_run = np.repeat(f * self.base, runs)
        value = per_run[:, None] if self.scale in ("bias", "size") else per_run
        atk = self.cls(onset=self.searcher.onset, end=self.searcher.end, **{**self.params, self.scale: value})
        if extra is None:
            return atk
        return Perturbed(base=atk, extra=self.searcher.attack(extra[0], extra[1], "none", runs))


def warm_starts(searcher, channels):
    """The shipped attacks of :data:`WARM_STARTS` that write only ``channels``, as :class:`Start` objects (an
    open-loop one simulated on the attacker's runs and its mean signal fitted on the basis)."""
    from .registry import resolve

    lp = searcher.lp
    m = lp.nominal.n_inputs
    out = []
    for label, kind, params in WARM_STARTS:
        cls = resolve("attack", kind)
        kw = {k: (_direction(v, m) if k == "direction" else v) for k, v in params.items()}
        try:
            atk = cls(onset=searcher.onset, end=searcher.end, **kw)
            atk.fill_defaults(lp.nominal)
            if atk.skip(lp.nominal):
                continue
            writes = atk.resources().writes
            if not set(writes) <= set(channels):
                continue
            if kind in FEEDBACK_SCALE:
                name = FEEDBACK_SCALE[kind]
                base = float(np.max(np.abs(np.asarray(getattr(atk, name), float))))
                lp.simulate(searcher.train[:1], attack=atk, record=("y",))  # it runs here (or says why not)
                out.append(Start(label, searcher, cls=cls, params={k: getattr(atk, k) for k in atk.get_params()
                                                                   if k not in ("onset", "end", name)},
                                 scale=name, base=base))
                continue
            tr = lp.simulate(searcher.train, attack=atk, record=("y", "u_p", "alpha", "beta"))
        except (ValueError, IndexError):  # cannot run here (a direction orthogonal to nothing, a controller it
            continue                      # cannot invert)
        w = searcher.win
        alpha = searcher.fit(np.asarray(tr.alpha, float)[:, w].mean(axis=0)) if "actuators" in writes else None
        beta = searcher.fit(np.asarray(tr.beta, float)[:, w].mean(axis=0)) if "sensors" in writes else None
        if alpha is None and beta is None:
            continue
        rb = getattr(atk, "mode", "none") if "readback" in writes else "none"
        if "readback" in channels and rb == "none" and alpha is not None:  # the same, its injection hidden (first:
            # a tie goes to it, the attacker hides what it can)
            out.append(Start(f"{label}, readback spoofed", searcher, alpha=alpha, beta=beta, readback="command"))
        out.append(Start(label, searcher, alpha=alpha, beta=beta, readback=rb))
    return out


def _scaled(c, factors):
    return None if c is None else np.asarray(factors, float)[:, None, None] * np.asarray(c, float)[None]


