"""The detector contract: ``Detector`` base class and ``DetectorSetup``.

A detector's constructor stores hyperparameters only.  ``reset(setup, *,
seed=None)`` builds all run state (names ending in ``_``) and
``update(u_p, y)`` takes one sample for the whole batch and returns the
residual ``(B, n_r)``.  Scoring and alarms are not the detector's job: they
are pure functions in :mod:`rzda_compare.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .base import Hyperparameters
from .control import Controller
from .information import KNOWLEDGE, Information
from .plant import Plant

__all__ = ["Detector", "DetectorSetup", "Information", "KNOWLEDGE", "NotResetError", "measure_signals"]


class NotResetError(RuntimeError):
    """Raised when ``update`` is called before ``reset``."""


@dataclass(frozen=True)
class DetectorSetup:
    """What a detector may know about the loop it watches.

    Parameters
    ----------
    model : Plant
        The defender's nominal plant model.
    controller : Controller
        The loop's controller law (its gains and feedforward model): a fresh instance with the same
        parameters, so that nothing the loop's own object holds from its runs reaches the detector.
    x_design : tuple of floats, optional
        Design operating point: one output set-point per output.  Default: the
        plant's ``study_defaults["reference.level"]`` on every output.
    Ts : float
        Sample period [s].
    n_runs : int
        Batch size B.
    n_sub : int
        RK4 sub-steps per sample for model-based detectors.
    reference : callable, optional
        ``reference(t) -> (N, p)``, the loop's reference.  Only a detector
        that knows it (``"reference"`` in its :meth:`Detector.information`,
        an oracle's) receives it: :meth:`Detector.reset` hands every other
        detector this setup with ``reference=None``.
    measured : tuple of str
        Signals measured for this detector besides the plant outputs (what
        its :meth:`Detector.extra_measurements` asked for); ``y`` then has
        ``p + len(measured)`` columns, the outputs first.
    backend : {"compiled", "numpy"}
        How model-based detectors integrate their model: compiled from the
        model's numpy code (:mod:`rzda_compare.compiled`, the default) or
        with numpy (the reference).  A detector may ignore it.
    commissioning : mapping, optional
        An attack-free record of the same loop made at commissioning, before
        the runs the detector watches: ``{"t": (N,), "u_p": (N, m), "y":
        (N, p)}``, one run sampled at ``Ts`` (time [s], plant input, measured
        output).  Detectors with ``needs_commissioning = True`` learn from it;
        the arrays are stored as read-only float copies.
    """

    model: Plant
    controller: Controller
    x_design: tuple | None = None
    Ts: float = 0.25
    n_runs: int = 1
    n_sub: int = 1
    reference: object = None
    measured: tuple = ()
    commissioning: object = field(default=None, compare=False)
    backend: str = "compiled"

    def __post_init__(self):
        if not isinstance(self.model, Plant):
            raise TypeError(f"DetectorSetup.model must be a Plant (got {type(self.model).__name__})")
        if not isinstance(self.controller, Controller):
            raise TypeError(f"DetectorSetup.controller must be a Controller (got "
                            f"{type(self.controller).__name__})")
        # the controller's law, not the loop's object: what the loop's controller holds from its runs (the last
        # reference it was given) does not reach a detector
        object.__setattr__(self, "controller", type(self.controller)(**self.controller.get_params()))
        p = self.model.n_outputs
        if self.x_design is None:  # the plant's usual operating level
            level = type(self.model).study_default("reference.level", "DetectorSetup.x_design")
            object.__setattr__(self, "x_design", tuple(np.broadcast_to(np.asarray(level, float), (p,)).tolist()))
        xd = tuple(float(v) for v in np.ravel(self.x_design))
        if len(xd) != p or not all(np.isfinite(v) for v in xd):
            raise ValueError(f"DetectorSetup.x_design must be {p} finite set-point(s), one per output of "
                             f"{self.model.name} (got {self.x_design!r})")
        object.__setattr__(self, "x_design", xd)
        from .compiled import check_backend

        check_backend(self.backend, "DetectorSetup.backend")
        object.__setattr__(self, "measured", tuple(str(n) for n in self.measured))
        unknown = [n for n in self.measured if n not in self.model.signal_names()]
        if unknown:
            raise ValueError(f"DetectorSetup.measured: {self.model.name} has no signal {unknown[0]!r} (signals: "
                             f"{', '.join(self.model.signal_names())})")
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            raise ValueError(f"DetectorSetup.Ts must be > 0 (got {self.Ts!r})")
        for name in ("n_runs", "n_sub"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"DetectorSetup.{name} must be an integer >= 1 (got {v!r})")
        if self.reference is not None:
            if not callable(self.reference):
                raise TypeError("DetectorSetup.reference must be callable, reference(t) -> (N, p)")
            from .references import reference_for

            object.__setattr__(self, "reference", reference_for(self.reference, p))
        if self.commissioning is not None:
            object.__setattr__(self, "commissioning", self._checked_commissioning())

    def _checked_commissioning(self):
        rec = self.commissioning
        if not hasattr(rec, "keys") or not all(k in rec for k in ("t", "u_p", "y")):
            raise TypeError("DetectorSetup.commissioning must be a mapping with arrays 't' (N,), 'u_p' (N, m) "
                            "and 'y' (N, p)")
        out = {k: np.array(rec[k], dtype=float) for k in ("t", "u_p", "y")}
        t = out["t"]
        m, p = self.model.n_inputs, self.model.n_outputs
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"DetectorSetup.commissioning['t'] must be a 1-d array of at least 2 times "
                             f"(got shape {t.shape})")
        N = t.size
        for k, width in (("u_p", m), ("y", p)):
            if out[k].shape != (N, width):
                raise ValueError(f"DetectorSetup.commissioning[{k!r}] must have shape ({N}, {width}), one row per "
                                 f"time and one column per {'input' if k == 'u_p' else 'output'} of "
                                 f"{self.model.name} (got {out[k].shape})")
        for k, v in out.items():
            if not np.all(np.isfinite(v)):
                raise ValueError(f"DetectorSetup.commissioning[{k!r}] has a non-finite value at sample "
                                 f"{int(np.argmax(~np.isfinite(v).reshape(N, -1).all(axis=1)))}")
        dt = np.diff(t)
        if np.max(np.abs(dt - self.Ts)) > 1e-6 * self.Ts:
            raise ValueError(f"DetectorSetup.commissioning['t'] must be sampled every Ts = {self.Ts:g} s (got steps "
                             f"from {dt.min():g} to {dt.max():g} s)")
        for v in out.values():
            v.flags.writeable = False
        return out

    def replace(self, **changes):
        """A copy with some fields changed."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    @property
    def n_u(self):
        return self.model.n_inputs

    @property
    def n_y(self):
        """Columns of ``y``: the plant outputs and the extra measured signals."""
        return self.model.n_outputs + len(self.measured)


class Detector(Hyperparameters):
    """Base class of all detectors.

    Subclasses implement ``_reset(setup, rng)`` and ``_update(u_p, y)``
    (and optionally a vectorised ``_run(u_p, y)``); this class checks the
    inputs once and keeps the sample counter.

    Attributes
    ----------
    n_residuals : int
        Residual channels ``n_r`` (a subclass may set ``n_residuals_`` in
        ``_reset`` when it depends on a hyperparameter).
    oracle : bool
        True when the detector uses information a real defender does not
        have (the reference); such detectors are labelled in every output.
    needs_commissioning : bool
        True when the detector learns from an attack-free record of the loop
        (``DetectorSetup.commissioning``); :meth:`reset` refuses a setup
        without one, and gives the record to no other detector.
    reads : tuple of str
        The run signals the residual depends on, for the tables (default
        ``("u_p", "y")``; a detector of the plant input alone declares
        ``("u_p",)``).  The reference of an oracle is added to it.
    knows : tuple of str
        What it knows besides those signals (:data:`KNOWLEDGE`; default
        ``("controller", "nominal_model")``, the paper's detector).  With
        ``reads`` and :meth:`extra_measurements` it makes the detector's
        :meth:`information` set.
    uses_design_point : bool
        True (the default) when the residual may depend on the design point ``DetectorSetup.x_design`` (a model
        linearised there, a filter designed there).  A detector that declares False is the same detector at
        every design point, so a study's tables count each of its conditions once, not once per design point (a
        property where a hyperparameter decides, as the augmented observer's ``drive``).  The contract tests
        check a False claim.
    """

    #: residual channels; ``None``: one per plant input (set in ``reset``)
    n_residuals = None
    oracle = False
    needs_commissioning = False
    reads = ("u_p", "y")
    knows = ("controller", "nominal_model")
    uses_design_point = True

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        for public, hook in (("reset", "_reset"), ("update", "_update")):
            overrides = public in cls.__dict__
            has_hook = any(hook in k.__dict__ for k in cls.__mro__ if k is not Detector and k is not object)
            if overrides and not has_hook:
                raise TypeError(f"{cls.__name__} overrides {public}(); a detector implements {hook}() instead "
                                f"({public}() checks the inputs and calls {hook}(): _reset(self, setup, rng), "
                                "_update(self, u_p, y) -> (B, n_r))")

    def reset(self, setup: DetectorSetup, *, seed=None):
        """Build the run state for ``setup.n_runs`` runs."""
        if not isinstance(setup, DetectorSetup):
            raise TypeError(f"{type(self).__name__}.reset() needs a DetectorSetup (got {type(setup).__name__})")
        if self.oracle and setup.reference is None:
            raise ValueError(f"{type(self).__name__} is an oracle detector: it needs DetectorSetup.reference")
        if self.needs_commissioning and setup.commissioning is None:
            raise ValueError(f"{type(self).__name__} learns from commissioning data: it needs "
                             "DetectorSetup.commissioning, an attack-free record {'t', 'u_p', 'y'} of the loop")
        setup = _declared(setup, self.information())
        self.setup_ = setup
        self.n_samples_ = 0
        self.n_residuals_ = int(setup.n_u if self.n_residuals is None else self.n_residuals)
        self._reset(setup, np.random.default_rng(seed))
        return self

    def information(self) -> Information:
        """The detector's information set (:class:`Information`): ``reads`` plus its extra measured signals, and
        ``knows`` (with ``"reference"`` for an oracle, ``"commissioning"`` for one that needs commissioning).

        A detector whose set depends on a hyperparameter overrides this (e.g. what drives its model).
        """
        knows = set(self.knows) | ({"reference"} if self.oracle else set()) | (
            {"commissioning"} if self.needs_commissioning else set())
        return Information(reads=tuple(self.reads) + tuple(n for n, _ in self.extra_measurements()),
                           knows=tuple(knows))

    def describe(self) -> dict:
        """Scalar facts about the reset detector worth a column in a results table (default: none)."""
        return {}

    def recorded(self) -> dict:
        """Signals of the last :meth:`update` worth recording in a trace: ``{name: (B, k) array}`` (default none).

        The engine records them for an in-loop detector (the paper's
        detector publishes its nominal model's controller output ``u_mc``
        and output ``y_model``).
        """
        return {}

    def extra_measurements(self, model=None) -> tuple:
        """``((signal name, noise std), ...)``: signals this detector measures besides ``y`` (default none).

        The engine (and the study runner) measures each named signal of the
        true plant (:meth:`Plant.signals`) with Gaussian noise of that
        standard deviation, from its own seeded stream, and appends them to
        ``y`` in this order; ``setup.measured`` lists them.  ``model`` (the
        nominal model) is given where it is known, for a detector whose
        signals default to the plant's (e.g. every signal that is not an output).
        """
        return ()

    def _check_reset(self, method):
        if not hasattr(self, "setup_"):
            raise NotResetError(f"{type(self).__name__}.{method}() called before reset(); call reset(setup) first")

    def run(self, u_p, y):
        """A whole trace: ``u_p`` ``(B, N, m)``, ``y`` ``(B, N, p)`` -> residuals ``(B, N, n_r)``.

        Continues from the current state, exactly as ``N`` calls of
        :meth:`update` would (subclasses may override ``_run`` for speed).
        """
        self._check_reset("run")
        name = type(self).__name__
        u_p = np.asarray(u_p, dtype=float)
        y = np.asarray(y, dtype=float)
        B, m, p = self.setup_.n_runs, self.setup_.n_u, self.setup_.n_y
        k0 = self.n_samples_
        if u_p.ndim != 3 or u_p.shape[0] != B or u_p.shape[2] != m or y.shape != u_p.shape[:2] + (p,):
            raise ValueError(f"{name}.run() from sample {k0}: expected u_p of shape ({B}, N, {m}) and y of shape "
                             f"({B}, N, {p}), got {u_p.shape} and {y.shape}")
        for label, arr in (("u_p", u_p), ("y", y)):
            if np.isfinite(arr).all():  # the common case, one contiguous pass; the sample is found only if not
                continue
            bad = ~np.isfinite(arr).all(axis=(0, 2))
            if bad.any():
                raise ValueError(f"{name}.run() at sample {k0 + int(np.argmax(bad))}: non-finite value in {label}")
        out = np.asarray(self._run(u_p, y))
        want = (B, u_p.shape[1], self.n_residuals_)
        if out.shape != want:
            raise ValueError(f"{name}.run() from sample {k0}: the residual has shape {out.shape}; the contract "
                             f"is (n_runs, N, n_residuals) = {want}")
        self.n_samples_ = k0 + u_p.shape[1]
        return out

    def _run_published(self, u_p, y):
        """For the engine, an in-loop detector that switches nothing: ``(residuals (B, N, n_r), {name: (B, N, k)})``
        of what :meth:`recorded` publishes after each sample, exactly as ``N`` calls of :meth:`update` (each followed
        by :meth:`recorded`) would give them, bit for bit; or ``None`` (the default), and the engine calls
        :meth:`update` sample by sample.  Inputs are finite and of the setup's shapes."""
        return None

    def _run(self, u_p, y):
        """Default ``run``: ``_update`` sample by sample (inputs already checked)."""
        N = u_p.shape[1]
        out = np.empty((u_p.shape[0], N, self.n_residuals_))
        k0 = self.n_samples_
        want = (u_p.shape[0], self.n_residuals_)
        for k in range(N):
            self.n_samples_ = k0 + k
            r = np.asarray(self._update(u_p[:, k], y[:, k]))
            if r.shape != want:
                raise ValueError(f"{type(self).__name__}._update() at sample {k0 + k}: the residual has shape "
                                 f"{r.shape}; the contract is (n_runs, n_residuals) = {want}")
            out[:, k] = r
        return out

    def update(self, u_p, y):
        """One sample for the batch: ``u_p`` ``(B, m)``, ``y`` ``(B, p)`` -> residual ``(B, n_r)``."""
        name = type(self).__name__
        self._check_reset("update")
        u_p = np.asarray(u_p, dtype=float)
        y = np.asarray(y, dtype=float)
        B, m, p = self.setup_.n_runs, self.setup_.n_u, self.setup_.n_y
        k = self.n_samples_
        if u_p.shape != (B, m) or y.shape != (B, p):
            raise ValueError(f"{name}.update() at sample {k}: expected u_p of shape ({B}, {m}) and y of shape "
                             f"({B}, {p}), got {u_p.shape} and {y.shape}")
        if not (np.isfinite(u_p).all() and np.isfinite(y).all()):
            which = "u_p" if not np.isfinite(u_p).all() else "y"
            raise ValueError(f"{name}.update() at sample {k}: non-finite value in {which}")
        r = np.asarray(self._update(u_p, y))
        if r.shape != (B, self.n_residuals_):
            raise ValueError(f"{name}.update() at sample {k}: the residual has shape {r.shape}; the contract is "
                             f"(n_runs, n_residuals) = {(B, self.n_residuals_)}")
        self.n_samples_ = k + 1
        return r

    def _reset(self, setup, rng):  # pragma: no cover - abstract
        raise NotImplementedError

    def _update(self, u_p, y):  # pragma: no cover - abstract
        raise NotImplementedError


def _declared(setup, info):
    """``setup`` with what the detector does not declare it knows taken out: the reference unless it knows
    ``"reference"``, the commissioning record unless it knows ``"commissioning"`` (information enforced, not
    only declared: a detector cannot read what its :meth:`Detector.information` does not list)."""
    drop = {}
    if setup.reference is not None and "reference" not in info.knows:
        drop["reference"] = None
    if setup.commissioning is not None and "commissioning" not in info.knows:
        drop["commissioning"] = None
    return setup.replace(**drop) if drop else setup


def measure_signals(signals, requests, seed, run_ids):
    """Extra measurements ``(B, N, q)``: the named signals ``{name: (B, N)}`` plus seeded Gaussian noise.

    ``requests`` is ``((name, std), ...)`` (:meth:`Detector.extra_measurements`).
    Run ``i``'s noise on the ``j``-th request comes from
    ``SeedSequence(seed, spawn_key=(i, 2000 + j))``: the same alone or in a
    batch, and independent of the outputs' noise.
    """
    cols = []
    for j, (name, std) in enumerate(requests):
        v = np.asarray(signals[name], float)
        if std > 0:
            noise = np.stack([np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(i), 2000 + j)))
                              .standard_normal(v.shape[1]) for i in run_ids])
            v = v + float(std) * noise
        cols.append(v)
    return np.stack(cols, axis=-1)
