"""Attacks: the contract and the robust zero-dynamics attacks of paper eq. (2) and of Park et al.

An attack follows the detector contract's shape: hyperparameters in
``__init__`` (``get_params``, ``clone``, ``repr``); ``reset(setup, *,
seed=None)`` builds all run state from an :class:`AttackSetup` (the
attacker's model, ``Ts``, the batch size); then, at every sample,
``signal(t, r, y)`` returns the injected input ``(B, m)`` and
``advance(t, y, u_p)`` moves the attacker's state over the sample.  The
maps come from the model's normal form
(:meth:`rzda_compare.plant.Plant.normal_form`), so an attack serves any
plant the normal form serves.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (nonlinearattack).
.. [2] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries
   against uncertain cyber-physical systems: threat of robust zero-dynamics
   attack", IEEE TAC 64(12), 2019.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .base import Hyperparameters, Param, ParamError
from .compiled import check_backend
from .plant import Plant
from .resources import Resources

__all__ = ["Attack", "AttackSetup", "RobustZDA", "rk4_autonomous", "WINDOW"]

#: The attack window's parameters, shared by every attack (a class spreads them into its ``parameters``).
WINDOW = {
    "onset": Param(None, "start of the attack (default: the plant's study_defaults)", unit="s", low=0,
                   type="number"),
    "end": Param(None, "end of the attack, exclusive (default: the plant's study_defaults)", unit="s", low=0,
                 low_open=True, type="number"),
}


def rk4_autonomous(f, y, h, n, project=None):
    """``n`` classical RK4 steps of size ``h`` for ``y' = f(y)``, each followed by ``project`` if given."""
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if project is not None:
            y = project(y)
    return y


@dataclass(frozen=True)
class AttackSetup:
    """What an attacker knows: its model of the plant, the sample period, the batch size.

    Parameters
    ----------
    model : Plant
        The attacker's model of the plant (its normal form gives the zero dynamics).
    Ts : float
        Sample period [s].
    n_runs : int
        Runs in the batch.
    n_sub : int
        Integration sub-steps per sample.
    backend : {"compiled", "numpy"}
        Where the attacker's model is integrated.
    plant : Plant, optional
        The true plant, given only to an attack whose resources name ``model = "both"`` (the printed robust
        ZDA reads its zero dynamics' equilibrium).
    controller : Controller, optional
        The loop's controller law (a fresh instance with the loop's parameters), given only to an attack that
        knows it or a detector (``"controller"`` or ``"detector"`` in its resources' ``knows``).
    reference : callable, optional
        ``reference(t) -> (N, p)``, the loop's reference, given only to an attack that reads it.
    """

    model: Plant
    Ts: float = 0.25
    n_runs: int = 1
    n_sub: int = 1
    #: ``"compiled"`` or ``"numpy"``: how the attacker's model is integrated (:mod:`rzda_compare.compiled`)
    backend: str = "compiled"
    plant: Plant | None = None
    controller: object = None
    reference: object = None

    def __post_init__(self):
        if not isinstance(self.model, Plant):
            raise TypeError(f"AttackSetup.model must be a Plant (got {type(self.model).__name__})")
        if self.controller is not None:
            from .control import Controller

            if not isinstance(self.controller, Controller):
                raise TypeError(f"AttackSetup.controller must be a Controller (got {type(self.controller).__name__})")
            # the law, not the loop's object: nothing the loop's controller holds from its runs reaches the attack
            object.__setattr__(self, "controller", type(self.controller)(**self.controller.get_params()))
        check_backend(self.backend, "AttackSetup.backend")
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            raise ValueError(f"AttackSetup.Ts must be > 0 (got {self.Ts!r})")


class Attack(Hyperparameters):
    """Base class of attacks active on ``onset <= t < end``.

    Subclasses implement ``_reset(setup, rng)``, ``_start(x_star, y)`` (the
    first active sample), ``_alpha(y)`` and ``_advance(y, u_p)``; and may
    implement ``_observe(u_p)`` (before the onset: what an attacker with
    disclosure resources sees).
    """

    #: True when the signal reads neither ``y`` nor ``u_p`` and is the same for every run (an open-loop
    #: attack): the engine may then compute it once, ahead of the loop.  Only a class's own declaration
    #: counts (a subclass of an open-loop attack is treated as closed-loop unless it declares it too).
    open_loop = False
    #: The attacker's resources (:mod:`rzda_compare.resources`): the model it is computed from, the loop
    #: signals it reads, the channels it writes.  A class whose resources depend on a hyperparameter
    #: overrides :meth:`resources`.
    model_knowledge = "nominal"
    reads = ()
    writes = ("actuators",)
    knows = ()

    def resources(self) -> Resources:
        """The attack's resources (:class:`~rzda_compare.resources.Resources`), from its declaration."""
        return Resources(model=self.model_knowledge, reads=tuple(self.reads), writes=tuple(self.writes),
                         knows=tuple(self.knows))

    @classmethod
    def _check_params(cls, v, path):
        """The window: ``onset < end`` (a subclass that checks more calls this too)."""
        if "onset" in v and "end" in v and not v["onset"] < v["end"]:
            raise ParamError(f"{path}.onset", f"must be < {path}.end (got {v['onset']:g} >= {v['end']:g})")

    def _check_window(self):
        onset, end = float(self.onset), float(self.end)
        name = type(self).__name__
        if not (np.isfinite(onset) and onset >= 0):
            raise ValueError(f"{name}.onset must be a finite time >= 0 (got {onset!r})")
        if not (np.isfinite(end) and end > onset):
            raise ValueError(f"attack.onset must be < attack.end (got {onset:g} >= {end:g})")

    def reset(self, setup: AttackSetup, *, seed=None):
        """Build the run state for ``setup.n_runs`` runs (nothing is kept from an earlier run)."""
        if not isinstance(setup, AttackSetup):
            raise TypeError(f"{type(self).__name__}.reset() needs an AttackSetup (got {type(setup).__name__})")
        self.fill_defaults(setup.model)
        self._check_window()
        self.setup_ = setup
        self.started_ = False
        self._reset(setup, np.random.default_rng(seed))
        return self

    def fill_defaults(self, model):
        """Set the declared parameters left ``None`` that the plant gives (``attack.<name>`` of its
        ``study_defaults``: the attack window, the offset); a spec has filled them already.  Returns ``self``.

        Raises
        ------
        ValueError
            For such a parameter the plant gives no default for.
        """
        for name, p in type(self).declared_parameters().items():
            if p.default is None and not p.nullable and getattr(self, name, None) is None:
                setattr(self, name, type(model).study_default(f"attack.{name}", f"{type(self).__name__}.{name}"))
        return self

    @classmethod
    def check_model(cls, model):
        """Raise ``ValueError`` when the attack cannot run on ``model`` (checked before a study runs; default: any)."""

    def active(self, t):
        """True on the attack window ``onset <= t < end``."""
        return self.onset - 1e-9 <= t < self.end - 1e-9

    def signal(self, t, r, y):
        """The injected input ``(B, m)`` at sample time ``t`` (zero outside the window)."""
        if not hasattr(self, "setup_"):
            from .detector import NotResetError

            raise NotResetError(f"{type(self).__name__}.signal() called before reset(); call reset(setup) first")
        if not self.active(t):
            return np.zeros((self.setup_.n_runs, self.setup_.model.n_inputs))
        if not self.started_:
            given = getattr(self, "x_star", None)  # an attack without an operating point of its own takes r
            xs = np.asarray(r, float) if given is None else np.asarray(given, float)
            self._start(xs, y)
            self.started_ = True
        return self._alpha(y)

    def sensor_signal(self, t, r, y):
        """The injection ``(B, p)`` on the measured output at sample time ``t``: the controller and the detectors
        see ``y + beta``.  Zero outside the window and for an attack that does not write the sensors
        (:meth:`resources`); called after :meth:`signal` of the same sample, with the same ``y`` (what the
        sensors measured)."""
        y = np.asarray(y, float)
        if "sensors" not in self.resources().writes or not self.active(t):
            return np.zeros_like(y)
        return np.asarray(self._beta(t, r, y), float)

    def _beta(self, t, r, y):  # pragma: no cover - abstract for an attack that writes the sensors
        raise NotImplementedError(f"{type(self).__name__} declares that it writes the sensors: it implements "
                                  "_beta(t, r, y)")

    def advance(self, t, y, u_p):
        """Move the attacker's state over the sample that starts at ``t`` (``u_p`` is the held plant input)."""
        if self.active(t):
            self._advance(y, u_p)
        elif t < self.onset - 1e-9:
            self._observe(u_p)
            self._watch(t, y, u_p)

    def kernel(self, ctx):
        """The attack's compiled form in a loop (:class:`~rzda_compare.components.Kernel`): lines that write the
        signal ``alpha`` (and ``beta`` if it writes the sensors) from ``t``, ``r`` and ``y_m`` at each sample
        and, in the update phase, move its state with ``u_p``: the same operations as :meth:`signal` and
        :meth:`advance`, window included.  Called after :meth:`reset`; default ``None`` (the loop runs sample
        by sample)."""
        return None

    def open_loop_signal(self, t, r):
        """An open-loop attack's signal ``(N, m)`` at the samples ``t`` (reference ``r`` ``(N, p)``), the same for
        every run; computed for one run from a fresh reset, after which the attack is left reset for one run.

        The engine calls it ahead of a loop whose every block is compiled.  The default runs :meth:`signal` and
        :meth:`advance` sample by sample, as the loop would; a class may compute its window at once
        (:class:`RobustZDA` does, compiled).
        """
        if not type(self).__dict__.get("open_loop"):
            raise TypeError(f"{type(self).__name__} is not an open-loop attack: its signal depends on the loop")
        self.reset(dataclasses.replace(self.setup_, n_runs=1), seed=None)
        alpha = np.zeros((len(t), self.setup_.model.n_inputs))
        for k in range(len(t)):
            alpha[k] = self.signal(t[k], r[k], r[k][None])[0]
            self.advance(t[k], r[k][None], np.zeros((1, alpha.shape[1])))
        return alpha

    def _observe(self, u_p):
        """Before the onset (default: the open-loop attack needs nothing)."""

    def _watch(self, t, y, u_p):
        """Before the onset, with the time and the measured output too (default: nothing; a replay records)."""

    def _reset(self, setup, rng):  # pragma: no cover - abstract
        raise NotImplementedError

    def _start(self, x_star, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def _alpha(self, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def _advance(self, y, u_p):  # pragma: no cover - abstract
        raise NotImplementedError


class RobustZDA(Attack):
    """Open-loop robust zero-dynamics attack (paper eq. 2, corrected).

    ``delta' = H_n(delta + z*_n, x*)``,
    ``alpha = u*_n(delta + z*_n, x*) - u*_n(z*_n, x*)``,
    active on ``onset <= t < end``; ``H_n`` and ``u*_n`` are the attacker's
    model's normal form (for the four-tank ``u*_n = -G_n^{-1} F_n``, so
    ``alpha = -G_n^{-1} (F_n(delta + z*_n, x*) - F_n(z*_n, x*))``).

    The printed second term is ``F_n(z*, x*)``; at ``delta = 0`` that makes
    ``alpha`` jump by ``F_n(z*_n, x*) - F_n(z*, x*)`` at onset, visible at
    once in the output.  With ``F_n(z*_n, x*)`` ``alpha`` starts near zero:
    at the onset it is ``alpha(delta0)``, of the order of
    ``(d u*/d z) delta0`` (at scenario A, ``delta0 = 0.05 cm``:
    about (0.027, -0.031) V), not a step of volts, and it grows along the
    unstable nominal zero dynamics.

    Parameters
    ----------
    onset, end : float
        Attack window [s].
    delta0 : float or sequence of floats
        Initial offset ``delta(onset)`` in the model's zero coordinates.  A
        float is a signed length along the unstable eigenvector of the
        nominal zero dynamics at ``(z*_n, x*)``, with the sign convention of
        the plant's ``zda_sign`` (four-tank: a positive value lowers upper
        tank 3).  The four-tank's default ``0.05`` (its ``study_defaults``) empties tank 3 at
        t = 921.5 s in scenario A (Ts = 0.25 s), while ``max|x - r|`` is
        0.14 cm up to 800 s and 0.81 cm up to the moment the tank is empty.
    x_star : None or sequence of floats
        The attacker's operating point; ``None`` takes the reference at onset.
    form : {"corrected", "printed"}
        ``"printed"``: the paper's printed attack, ``alpha = u*_n(delta + z*_n, x*) - u*_n(z*, x*)`` with
        ``z*`` the true plant's zero-dynamics equilibrium (erratum E4; its resources then name both models).
        It equals the corrected one where the nominal model is the true plant.
    """

    open_loop = True
    parameters = {
        **WINDOW,
        "delta0": Param(None, "initial offset of the attacker's zero-dynamics copy: a length along the unstable "
                        "eigenvector (plant's sign convention), or one value per zero coordinate (default: the "
                        "plant's study_defaults)", unit="zero-coordinate units", type="number or numbers"),
        "x_star": Param(None, "the attacker's operating point (default: the reference at onset)", type="numbers",
                        unit="output units", nullable=True),
        "form": Param("corrected", "corrected: alpha starts near 0; printed: the paper's printed second term "
                      "u*_n(z*, x*) with the true plant's z*, a step at the onset (erratum E4)",
                      choices=("corrected", "printed")),
    }

    def resources(self):
        """The nominal model (and the true plant for the printed form); reads the reference only to take ``x*``
        from it at the onset (``x_star`` unset); writes the actuators."""
        return Resources(model="both" if getattr(self, "form", "corrected") == "printed" else "nominal",
                         reads=("reference",) if self.x_star is None else (), writes=("actuators",))

    def _reset(self, setup, rng):
        self.nf_ = setup.model.normal_form()
        self.delta_ = None

    def unstable_direction(self, x_star):
        """Unit unstable eigenvector of the nominal zero dynamics at ``(z*_n, x*)`` (plant's sign convention)."""
        return self.nf_.unstable_direction(np.asarray(x_star, float))

    def _delta0(self, x_star):
        if np.ndim(self.delta0) == 0:
            return float(self.delta0) * self.unstable_direction(x_star)
        d0 = np.asarray(self.delta0, float)
        if d0.shape != (self.nf_.n_z,):
            raise ValueError(f"attack.delta0 must be a number or {self.nf_.n_z} numbers (got {self.delta0!r})")
        return d0

    def _start(self, x_star, y):
        self.x_star_ = x_star
        self.z_n_ = self.nf_.z_star(x_star)
        # the second term's zero coordinates: the model's own equilibrium, or the true plant's as printed
        self.z_ref_ = self.z_n_ if getattr(self, "form", "corrected") != "printed" else self._true_equilibrium(x_star)
        self.delta_ = np.tile(self._delta0(x_star), (self.setup_.n_runs, 1))
        self._flow = None
        if self.setup_.backend == "compiled" and type(self)._advance is RobustZDA._advance:
            from .compiled import flow

            nf, z_n, xs = self.nf_, self.z_n_, self.x_star_
            # a numerically derived normal form is not traced: its zero dynamics stay on numpy, silently
            self._flow = flow(lambda d, u: nf.H(d + z_n, xs), nf.n_z, 0, what=None)

    def _true_equilibrium(self, x_star):
        plant = self.setup_.plant
        if plant is None:
            raise ValueError("RobustZDA(form='printed') needs the true plant (AttackSetup.plant): its second term "
                             "reads the true plant's zero-dynamics equilibrium")
        return plant.normal_form().z_star(x_star)

    def _alpha(self, y):
        return self.nf_.du_star(self.delta_ + self.z_n_, self.z_ref_, self.x_star_)

    def open_loop_signal(self, t, r):
        """:meth:`Attack.open_loop_signal`; on the compiled back end the window is one compiled call (the zero
        dynamics and ``du*`` traced, the same operations as :meth:`signal` and :meth:`advance`)."""
        own = all(getattr(type(self), n) is getattr(RobustZDA, n) for n in ("_start", "_alpha", "_advance", "signal",
                                                                           "advance", "active"))
        if not own or self.setup_.backend != "compiled":
            return super().open_loop_signal(t, r)
        self.reset(dataclasses.replace(self.setup_, n_runs=1), seed=None)
        on = np.flatnonzero([self.active(tk) for tk in t])
        alpha = np.zeros((len(t), self.setup_.model.n_inputs))
        if on.size == 0:
            return alpha
        k0 = int(on[0])
        alpha[k0] = self.signal(t[k0], r[k0], r[k0][None])[0]  # the first active sample starts the attack
        nf, z_n, z_ref, xs, st = self.nf_, self.z_n_, self.z_ref_, self.x_star_, self.setup_
        from .compiled import cached, output_flow
        from .compiled.cache import _code

        # traced once per attacker's model, operating point, second term and normal-form code
        key = ("robust_zda", tuple(z_n), tuple(xs), type(nf)) + (() if z_ref is z_n else (tuple(z_ref),))
        seq = cached(st.model, key + _code(nf, "H", "du_star"),
                     lambda: output_flow(lambda d: nf.H(d + z_n, xs), lambda d: nf.du_star(d + z_n, z_ref, xs), nf.n_z,
                                         what=f"the robust ZDA on {st.model.name} ({type(nf).__name__}.H, du_star)"))
        if seq is None:
            self.advance(t[k0], r[k0][None], np.zeros((1, alpha.shape[1])))
            for k in on[1:]:
                alpha[k] = self.signal(t[k], r[k], r[k][None])[0]
                self.advance(t[k], r[k][None], np.zeros((1, alpha.shape[1])))
            return alpha
        alpha[on], last = seq.run(self.delta_[0], on.size, st.Ts / st.n_sub, st.n_sub)
        self.delta_ = last[None].copy()
        return alpha

    def _advance(self, y, u_p):
        """Integrate the attacker's copy of the nominal zero dynamics over one sample."""
        st, nf, z_n, xs = self.setup_, self.nf_, self.z_n_, self.x_star_
        if self._flow is not None:
            self.delta_ = self._flow.step(self.delta_, None, st.Ts / st.n_sub, st.n_sub)
            return
        self.delta_ = rk4_autonomous(lambda d: nf.H(d + z_n, xs), self.delta_, st.Ts / st.n_sub, st.n_sub)


