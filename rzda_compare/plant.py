"""The plant contract: a control-affine nonlinear plant, batched over runs.

A plant is written once, as a subclass of :class:`Plant`::

    x' = f(x) + g(x) u,    y = h(x),

with named, unit-carrying states, inputs and outputs, input limits, a
projection onto the physical set (e.g. no negative level), and the steady
state and steady input for an output set-point.  Every method accepts
leading batch axes: ``x`` is ``(..., n)``, ``u`` is ``(..., m)``, ``y`` is
``(..., p)``.  The framework never looks inside: the engine calls
:meth:`Plant.rhs`, :meth:`Plant.output` and :meth:`Plant.project`; the
attack and the recovery use :meth:`Plant.normal_form`, which is derived
generically (:class:`rzda_compare.numerical_normal_form.NumericalNormalForm`) unless
the plant supplies closed forms.

Time is in seconds throughout the framework.  A plant whose literature
uses another unit (hours for the van de Vusse reactor) converts inside
``f`` and ``g`` and states the units of its signals.

A plant must be square for the paper's machinery (as many inputs as
outputs) with a vector relative degree (:attr:`Plant.relative_degree`,
one per output unless the plant declares another) and an invertible
decoupling matrix near the set-points used.  Plants that break this are
refused by :meth:`Plant.normal_form` with the reason.

Written once, compiled for free: the compiled back end (:mod:`rzda_compare.compiled`)
traces :meth:`Plant.rhs` (so :meth:`f`, :meth:`g` or a closed-form ``rhs``),
:meth:`Plant.project`, :meth:`Plant.output`, :meth:`Plant.saturate` and the
controller's feedforward once on symbolic values and compiles them.  For
that, write them with numpy on the last axis, as above: elementwise
arithmetic and ufuncs (``np.sqrt``, ``np.exp``, ``np.maximum``...),
indexing, ``np.stack``/``np.concatenate``, ``np.einsum``/``@``,
``np.where``/``np.clip`` for branches.  A Python ``if``, ``float()`` or a
``math`` function on a state value cannot be traced; such a plant runs on
the numpy path (a :class:`~rzda_compare.compiled.CompiledFallbackWarning`
says why), with the same results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import PlantError
from .numerical_normal_form import NumericalNormalForm
from .plant_plugin import PlantPlugin

__all__ = ["Signal", "Plant", "PlantError"]


@dataclass(frozen=True)
class Signal:
    """A named signal with its unit (``Signal("h1", "cm", "level of tank 1")``).

    Parameters
    ----------
    name : str
        The signal's name in traces and tables.
    unit : str
        Its unit.
    description : str
        One line: what it is.
    """

    name: str
    unit: str
    description: str = ""

    def label(self):
        """``"h1 [cm]"``."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


class Plant(PlantPlugin):
    """Base class of plants: ``x' = f(x) + g(x) u``, ``y = h(x)``.

    Subclasses set the class attributes :attr:`states`, :attr:`inputs`,
    :attr:`outputs` (tuples of :class:`Signal`) and implement :meth:`f`,
    :meth:`g` and :meth:`steady_state`.  Everything else has a default.

    Attributes
    ----------
    states, inputs, outputs : tuple of Signal
    output_index : tuple of int or None
        When the outputs are states (``y = x[..., output_index]``), their
        indices; then :meth:`h` and its Jacobian need no code.
    relative_degree : tuple of int or None
        The vector relative degree ``(r1, ..., rm)``: output ``i``'s ``r_i``-th derivative is the first the
        input enters (Isidori, §5.1).  ``None``: one per output.  Above one the plant gives its zero
        coordinates (:attr:`zero_states` or :meth:`zero_coordinates`).
    linear : bool
        ``f`` is linear and ``g`` constant (an LTI plant): the generic normal form then finds the
        coefficients of its affine maps once (default False).
    zero_states : tuple of int or None
        Indices of the states that are the zero coordinates ``z`` (``None``: the unmeasured states, at
        relative degree one).
    zda_sign : (str, int) or None
        Sign convention of a scalar attack offset ``delta0``: a positive
        value moves the named signal in the given direction (``("h3", -1)``:
        lowers tank 3).  ``None``: the first zero coordinate increases.
    u_min, u_max : array of m floats
        Input limits (saturation), set by the subclass's constructor.
    y_min, y_max : array of p floats
        Physical range of output set-points (checked before any work).
    """

    states: tuple = ()
    inputs: tuple = ()
    outputs: tuple = ()
    output_index: tuple | None = None
    relative_degree: tuple | None = None
    zero_states: tuple | None = None
    linear = False
    zda_sign: tuple | None = None
    time_unit = "s"
    #: unmeasured disturbance inputs the plant declares (:mod:`rzda_compare.disturbances`), e.g. inflows
    disturbance_inputs: tuple = ()
    #: name of the event in :meth:`events` after which a run has left the plant's operating region
    failure_event: str | None = None

    #: Optional closed forms of the normal form, for the components that need them (the disclosure attack):
    #: ``F(z, y)`` the output dynamics ``y' = F(z, y) + g_diag u``, ``H(z, y)`` the zero dynamics ``z' = H(z, y)``,
    #: ``g_diag`` the constant diagonal of ``L_g h``.  ``None``: the plant gives none, and such a component is
    #: skipped on it with that reason (:meth:`~rzda_compare.base.Hyperparameters.skip`).
    F = None
    H = None
    g_diag = None

    # --- dimensions and names ---------------------------------------------------------------
    @property
    def n_states(self):
        return len(self.states)

    @property
    def n_inputs(self):
        return len(self.inputs)

    @property
    def n_outputs(self):
        return len(self.outputs)

    @property
    def name(self):
        return type(self).__name__

    def signal_names(self):
        """Names of the signals :meth:`signals` returns (default: the states)."""
        return tuple(s.name for s in self.signal_list())

    def signal_list(self):
        """The :class:`Signal` s recorded for figures (default: the states)."""
        return tuple(self.states)

    # --- the model --------------------------------------------------------------------------
    def f(self, x):  # pragma: no cover - abstract
        """Drift ``f(x)``, ``(..., n)``."""
        raise NotImplementedError

    def g(self, x):  # pragma: no cover - abstract
        """Input matrix ``g(x)``, ``(..., n, m)``."""
        raise NotImplementedError

    def h(self, x):
        """Output ``y = h(x)``, ``(..., p)`` (default: the states in :attr:`output_index`)."""
        if self.output_index is None:  # pragma: no cover - abstract
            raise NotImplementedError(f"{self.name} must implement h() or set output_index")
        return np.asarray(x)[..., list(self.output_index)]

    def output(self, x):
        """Alias of :meth:`h` (the engine's name for the measured signal before noise)."""
        return self.h(x)

    def output_jacobian(self, x, eps=1e-6):
        """``dh/dx`` at ``x`` (one point, ``(p, n)``): exact for state outputs, else central differences."""
        x = np.asarray(x, float)
        n, p = self.n_states, self.n_outputs
        if self.output_index is not None:
            C = np.zeros((p, n))
            C[np.arange(p), list(self.output_index)] = 1.0
            return C
        C = np.empty((p, n))
        for j in range(n):
            d = np.zeros(n)
            d[j] = eps * max(1.0, abs(x[j]))
            C[:, j] = (self.h(x + d) - self.h(x - d)) / (2 * d[j])
        return C

    def saturate(self, u):
        """Input saturation ``[u_min, u_max]``."""
        return np.clip(u, self.u_min, self.u_max)

    def dynamics(self, x, u):
        """``x' = f(x) + g(x) u`` without saturation (a model-based detector may ask for that)."""
        return self.f(x) + np.einsum("...ij,...j->...i", self.g(x), u)

    def rhs(self, x, u):
        """``x' = f(x) + g(x) sat(u)``, batched; the engine's fast path (no validation).

        Saturation is a property of the actuators, so it is applied here.
        A subclass may override this (and :meth:`dynamics`) with a closed
        form of the same model.
        """
        return self.dynamics(x, self.saturate(u))

    def project(self, x):
        """Map a state onto the physical set (default: unchanged)."""
        return x

    def state_from(self, other, x):
        """A state ``x`` of plant ``other`` (same class, other parameters) in this plant's coordinates.

        Default: the same numbers (states are physical quantities).  A plant
        whose state coordinates depend on its parameters overrides it (the
        engine calls it when a disturbance changes the true plant's parameters).
        """
        return x

    def disturbance_rhs(self, x, u, w):
        """What the declared disturbance inputs ``w`` ``(..., n_w)`` add to ``x'`` (``u`` is the applied input).

        Only called when a spec gives a disturbance on one of
        :attr:`disturbance_inputs`; a plant that declares some implements it.
        """
        raise NotImplementedError(f"{self.name} declares disturbance inputs but does not implement disturbance_rhs()")

    # --- steady states ------------------------------------------------------------------------
    def steady_state(self, y_star):  # pragma: no cover - abstract
        """``(x*, u*)`` holding the output at ``y_star``; raises :class:`PlantError` where none exists.

        Where several exist, the subclass documents which branch it returns.
        """
        raise NotImplementedError

    def steady_input(self, y_star, *, check=True):
        """The steady input ``u*`` for output ``y_star`` (the PI's feedforward).

        With ``check=False`` it must not raise (a noisy measurement may ask
        for a set-point without steady state); the default returns the
        nearest feasible input by clipping.
        """
        if check:
            return self.steady_state(y_star)[1]
        y = np.asarray(y_star, float)
        lo, hi = self.y_min, self.y_max
        return self.steady_state(np.clip(y, lo + 1e-9 * (1 + abs(lo)), hi))[1]

    def equilibrium(self, y_star):
        """The steady state ``x*`` for output ``y_star``."""
        return self.steady_state(y_star)[0]

    def rest_state(self, y):
        """A state at rest for a measured output ``y``; never raises (model-based detectors start here)."""
        y = np.asarray(y, float)
        lo, hi = self.y_min, self.y_max
        return self.steady_state(np.clip(y, lo + 1e-9 * (1 + abs(lo)), hi))[0]

    def check_setpoint(self, y_star, field="set-point"):
        """Raise :class:`PlantError` if ``y_star`` lies outside the physical range or has no steady state."""
        y = np.asarray(y_star, float)
        if y.shape[-1:] != (self.n_outputs,):
            raise PlantError(f"{field}: {self.name} has {self.n_outputs} output(s) "
                             f"({', '.join(s.name for s in self.outputs)}); got {y.tolist()}")
        if not np.all(np.isfinite(y)):
            raise PlantError(f"{field}: must be finite (got {y.tolist()})")
        lo, hi = np.broadcast_to(self.y_min, y.shape), np.broadcast_to(self.y_max, y.shape)
        bad = ((y <= lo) | (y > hi)).reshape(-1, self.n_outputs)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            out = self.outputs[j]
            raise PlantError(f"{field}: {out.name} must lie in ({_g(self.y_min[j])}, {_g(self.y_max[j])}] "
                             f"{out.unit} for {self.name} (got {_g(y.reshape(-1, self.n_outputs)[k, j])})")
        self.steady_state(y)

    # --- zero dynamics ------------------------------------------------------------------------
    def zero_coordinates(self, x):
        """Coordinates of the zero dynamics ``z`` of a state, ``(..., n - p)``.

        Default: the states of :attr:`zero_states`, else the unmeasured states when :attr:`output_index` is
        set and the relative degree is one per output; another plant must implement it.
        """
        if self.zero_states is not None:
            return np.asarray(x)[..., list(self.zero_states)]
        if self.relative_degree is not None and any(int(r) != 1 for r in self.relative_degree):
            if sum(int(r) for r in self.relative_degree) == self.n_states:  # no zero dynamics
                return np.asarray(x)[..., :0]
            raise NotImplementedError(f"{self.name} has relative degree {tuple(self.relative_degree)}: it must set "
                                      "zero_states or implement zero_coordinates()")
        if self.output_index is None:
            raise NotImplementedError(f"{self.name} has outputs that are not states (no output_index): it must "
                                      "implement zero_coordinates()")
        keep = [i for i in range(self.n_states) if i not in self.output_index]
        return np.asarray(x)[..., keep]

    def has_zero_coordinates(self):
        """Whether the plant gives its zero coordinates (:attr:`zero_states` or its own :meth:`zero_coordinates`)."""
        return self.zero_states is not None or type(self).zero_coordinates is not Plant.zero_coordinates

    def zero_signals(self):
        """The :class:`Signal` s of the zero coordinates (default: the unmeasured states)."""
        if self.zero_states is not None:
            return tuple(self.states[i] for i in self.zero_states)
        if self.output_index is None or self.relative_degree is not None and any(int(r) != 1
                                                                                 for r in self.relative_degree):
            n_z = self.n_states - sum(int(r) for r in (self.relative_degree or (1,) * self.n_outputs))
            return tuple(Signal(f"z{j + 1}", "") for j in range(n_z))
        return tuple(s for i, s in enumerate(self.states) if i not in self.output_index)

    def normal_form(self):
        """The paper's normal-form machinery for this plant (generic derivation by default)."""
        if getattr(self, "_normal_form", None) is None:
            self._normal_form = NumericalNormalForm(self)
        return self._normal_form

    # --- derived signals and events -----------------------------------------------------------
    def signals(self, x):
        """Named signals of states ``x`` (``(..., n)``) for figures: ``{name: (...)}`` (default: the states)."""
        x = np.asarray(x)
        return {s.name: x[..., i] for i, s in enumerate(self.states)}

    def events(self, t, signals):
        """Per-run event times from recorded signals (``{name: (B,)}``), e.g. an emptied tank (default none)."""
        return {}

    # --- linear tools (python-control) -------------------------------------------------------
    def nlsys(self, name=None):
        """The plant as a python-control ``NonlinearIOSystem`` (for ``linearize``, ``zeros``)."""
        import control as ct

        def updfcn(t, x, u, params):
            return self.rhs(np.asarray(x, float), np.asarray(u, float))

        def outfcn(t, x, u, params):
            return self.h(np.asarray(x, float))

        return ct.nlsys(updfcn, outfcn, name=name or self.name, states=[s.name for s in self.states],
                        inputs=[s.name for s in self.inputs], outputs=[s.name for s in self.outputs])

    def linearize(self, y_star, Ts=None):
        """The plant linearised at the steady state of ``y_star`` (python-control), zero-order hold at ``Ts``.

        Returns ``(sys, x_eq, u_eq)``.  Computed once per process for a plant of the same class and parameters
        at the same point (a study's detectors linearise the same model at its design point in every case and
        block); each call gets its own copies.
        """
        import copy

        from .compiled import cached
        from .compiled.cache import _code

        y = np.asarray(y_star, float)
        key = ("linearize", y.shape, y.tobytes(), None if Ts is None else float(Ts)) + \
            _code(self, "rhs", "output", "steady_state", "nlsys")
        sys, x_eq, u_eq = cached(self, key, lambda: self._linearize(y, Ts))
        return copy.deepcopy(sys), np.array(x_eq, float), np.array(u_eq, float)

    def _linearize(self, y_star, Ts):
        import control as ct

        x_eq, u_eq = self.steady_state(y_star)
        sys = ct.linearize(self.nlsys(), x_eq, u_eq)
        if Ts is not None:
            sys = ct.c2d(sys, Ts, method="zoh")
        return sys, x_eq, u_eq

    def describe_at(self, y_star):
        """Facts at a set-point: steady state, input, zero-dynamics eigenvalues, invariant zeros (a dict)."""
        import control as ct

        y_star = np.asarray(y_star, float)
        x_eq, u_eq = self.steady_state(y_star)
        nf = self.normal_form()
        ev = nf.eigenvalues(y_star)
        sys, _, _ = self.linearize(y_star)
        zeros = np.asarray(ct.zeros(sys))
        from .numerical_normal_form import measured_relative_degree

        return {"y_star": y_star, "x_star": x_eq, "u_star": u_eq, "zero_dynamics_eigenvalues": ev,
                "invariant_zeros": zeros, "robust_zda": bool(ev.size and np.max(ev.real) > 0),
                "relative_degree": nf.relative_degree, "measured_relative_degree": measured_relative_degree(self, x_eq)}

    def __repr__(self):
        return f"{self.name}()"


def _g(v):
    return f"{float(v):g}" if math.isfinite(float(v)) else str(float(v))
