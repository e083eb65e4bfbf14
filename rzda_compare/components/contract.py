"""The loop-component contract: a part of the closed loop that reads and writes named signals.

Every sample ``k`` of the loop runs in two phases, as a discrete-time system in python-control's
sense (an output map, then a state update):

1. **output**: each component in the loop's order computes the signals it writes from the signals it
   reads (written earlier in the same sample) and its own state;
2. **update**: each component, in the same order, advances its state over the sample, seeing every
   signal of the sample it declares.

A signal is written by one component, or is *composed* of declared contributions (``u_cmd = u_c +
alpha - z_r``: the controller, an actuator attack and a recovery each contribute a term with its sign);
a *wrapper* (Gymnasium's ``ActionWrapper``) rewrites one signal in place, after its writer.  The order
and these rules are checked once, when the loop is built (:class:`~rzda_compare.components.ClosedLoop`).

A component receives only the signals it declares (:attr:`LoopComponent.reads` in its output phase,
with :attr:`LoopComponent.observes` in its update phase): what it does not declare is not in the
mapping it is handed, so information is enforced, not only declared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LoopContext", "LoopComponent", "LoopError", "SIGNALS"]


class LoopError(ValueError):
    """A loop whose wiring is wrong: a signal read before it is written, written twice, of a wrong width."""


#: The loop's standard signals and what they mean (their widths and units come from the plant).
SIGNALS = {
    "t": "the sample time [s] (scalar, written by the scheduler)",
    "r": "the reference (output set-points) at the sample, (p,) (written by the scheduler)",
    "state": "the true plant state (the plant's coordinates)",
    "y_true": "the true plant outputs h(x)",
    "y_m": "the outputs as the sensors measure them (with their noise)",
    "y": "the outputs as the controller and the detectors receive them (y_m plus a sensor attack's part)",
    "y_x": "extra measured signals of the plant asked for by the detector, with their noise",
    "u_c": "the controller's output",
    "alpha": "an actuator attack's injection",
    "beta": "a sensor attack's injection on the measured outputs",
    "z_r": "a recovery's correction (subtracted from the commanded input)",
    "u_cmd": "the commanded plant input, u_c + alpha - z_r (composed)",
    "u_p": "the plant input as applied (after saturation and the actuator's dynamics)",
    "u_m": "the plant input as measured (actuator readback), what detectors read",
    "residual": "the in-loop detector's residual",
    "alarm": "the in-loop alarm state (B,)",
}


@dataclass(frozen=True)
class LoopContext:
    """What every component is started with: the batch, the sample times, the seed, the back end.

    Parameters
    ----------
    plant : Plant
        The true plant (its signal widths and units; only the plant component and sensors read it).
    t : numpy.ndarray
        Sample times ``(N,)`` [s].
    Ts, n_sub : float, int
        Sample period [s] and RK4 sub-steps per sample.
    seed : int
        The study's seed; a component with a random stream of its own draws it from
        ``SeedSequence(seed, spawn_key=(run_id, stream))`` with a ``stream`` number of its own.
    run_ids : numpy.ndarray
        The runs of the batch ``(B,)``.
    backend : str
        ``"compiled"`` or ``"numpy"``.
    r : numpy.ndarray, optional
        The reference at the samples ``(N, p)`` (what the scheduler writes as ``r``; a component's kernel may
        precompute from it what the sample loop computes sample by sample, a feedforward).
    """

    plant: object
    t: np.ndarray
    Ts: float
    n_sub: int
    seed: int
    run_ids: np.ndarray
    backend: str = "compiled"
    r: np.ndarray | None = None

    @property
    def n_runs(self):
        return len(self.run_ids)

    @property
    def n_samples(self):
        return len(self.t)

    def widths(self):
        """The standard signals' widths for this plant."""
        p, m = self.plant.n_outputs, self.plant.n_inputs
        return {"state": self.plant.n_states, "y_true": p, "y_m": p, "y": p, "beta": p, "u_c": m, "alpha": m,
                "z_r": m, "u_cmd": m, "u_p": m, "u_m": m}

    def stream(self, stream):
        """One seeded generator per run of the batch for the component stream number ``stream``."""
        return [np.random.default_rng(np.random.SeedSequence(int(self.seed), spawn_key=(int(i), int(stream))))
                for i in self.run_ids]


class LoopComponent:
    """Base class of the parts of the closed loop.

    A subclass declares (as class or instance attributes) what it reads and writes and implements
    :meth:`output` and, if it has a state, :meth:`update`.

    Attributes
    ----------
    role : str
        What kind of part it is: ``"plant"``, ``"sensor"``, ``"controller"``, ``"actuator"``,
        ``"attack"``, ``"defence"``, ``"detector"``, ``"alarm"``, ``"recovery"``.
    reads : tuple of str
        Signals of the current sample its output phase reads (written earlier in the loop).
    observes : tuple of str
        Further signals of the sample its update phase reads (any written in the sample).
    writes : tuple of str
        Signals its output phase writes, each written by no other component.
    contributes : tuple of (str, str, int)
        Terms of composed signals, ``(composed, term, +1 or -1)``: the term is a signal this component writes
        (the controller's ``("u_cmd", "u_c", +1)``, a recovery's ``("u_cmd", "z_r", -1)``).
    wraps : tuple of str
        Signals it rewrites in place, after their writer (it reads and writes each).
    rate : int
        It runs every ``rate`` samples of the loop (its outputs held in between; 1: every sample).
    secrets : tuple of str
        Names of what it keeps secret (a defence's watermark), for the tables; a secret is drawn from a random
        stream of the component's own (:meth:`LoopContext.stream`), so that no other stream moves.  The
        framework does not hand it to any other component.
    trusted : bool
        The framework's own blocks set it: they receive the sample's whole mapping and hand the object they
        wrap (a detector, an attack, the plant) exactly what it declares.  Any other component receives a
        mapping of the signals it declares only.
    """

    role = "component"
    reads: tuple = ()
    observes: tuple = ()
    writes: tuple = ()
    contributes: tuple = ()
    wraps: tuple = ()
    rate = 1
    secrets: tuple = ()
    trusted = False

    @property
    def label(self):
        """The component's name in messages (its class name by default)."""
        return type(self).__name__

    def signals(self, ctx: LoopContext) -> dict:
        """``{name: width}`` of the signals it writes (default: the standard widths, :meth:`LoopContext.widths`)."""
        w = ctx.widths()
        out = {}
        for name in tuple(self.writes) + tuple(self.wraps):
            if name not in w:
                raise LoopError(f"{self.label} writes {name!r}: a signal that is not standard declares its width "
                                "in signals(ctx)")
            out[name] = w[name]
        return out

    def start(self, ctx: LoopContext) -> None:
        """Build the run state for the batch of ``ctx`` (default: nothing)."""

    def output(self, k: int, s: dict) -> dict:
        """The signals it writes at sample ``k``, ``{name: (B, width)}``, from the mapping ``s`` of what it reads."""
        raise NotImplementedError

    def update(self, k: int, s: dict) -> None:
        """Advance its state over sample ``k`` (default: it has none)."""

    def has_update(self) -> bool:
        """Whether :meth:`update` does anything (default: the class overrides it); the scheduler skips it if not."""
        return type(self).update is not LoopComponent.update

    def whole(self, s: dict):
        """Its outputs over the whole record at once, ``{name: (B, N, width)}``, from the records ``s`` of what it
        reads ``{name: (B, N, width)}``, when it is a pure causal function of them (a sensor), else ``None``.

        The engine uses it when the rest of the loop runs as one compiled kernel and nothing in the loop reads
        what this component writes; it must give what :meth:`output` gives sample by sample, bit for bit.
        """
        return None

    def identity(self) -> bool:
        """True when this wrapper changes nothing (the loop leaves it out); default ``False``."""
        return False

    def kernel(self, ctx: LoopContext):
        """Its compiled form for the batch of ``ctx`` (:class:`~rzda_compare.components.kernel.Kernel`): the
        same operations as :meth:`output` and :meth:`update`, as lines on the loop's signals; or ``None`` (the
        default) when it has none.  When every component of a loop has one, the loop runs as one compiled
        function (:func:`~rzda_compare.components.kernel.compile_loop`); else sample by sample."""
        return None

    def __repr__(self):
        return self.label
