"""Metrics as plugins: one class scores every attacked run from the run group alone.

A study's ``[[metrics]]`` names metric classes (entry-point group ``rzda_compare.metrics``, or
``module:Class`` with ``--allow-imports``).  Each one's :meth:`Metric.evaluate` receives a
:class:`RunGroup` of one block of runs (the attacked runs and their attack-free twins: the same runs with
the same noise) and returns one number per attacked run, as benchopt's ``Objective.evaluate_result``
returns a run's scores.  The study writes the per-run values into ``results.csv`` (the attacked rows), their
median with a bootstrap interval into ``summary.csv`` (columns ``<label>``, ``<label>_lo``, ``<label>_hi``),
and the report shows them on a page of their own.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..base import Hyperparameters

__all__ = ["Metric", "RunGroup", "RunRecord", "evaluate_metrics"]


class RunRecord(Mapping):
    """The named signals of one kind of runs (the attacked runs, or their attack-free twins): a read-only mapping
    ``{name: (B, N, k)}`` of the loop's signals (``y``, ``x`` the true outputs, ``z`` the zero coordinates,
    ``state``, ``u_c``, ``alpha``, ``beta``, ``z_r``, ``u_p``, ``u_m``) and ``{name: (B, N)}`` of the plant's named
    signals (four-tank: ``h1`` .. ``h4``), with the plant's ``events`` ``{name: (B,)}``.  A signal the engine
    did not record is absent."""

    def __init__(self, trace):
        self._trace = trace
        self.events = trace.events
        loop = {"y": trace.y, "x": trace.x, "z": trace.z, "state": trace.state, "u_c": trace.u_c,
                "alpha": trace.alpha, "beta": trace.beta, "z_r": trace.z_r, "u_p": trace.u_p,
                "u_m": None if trace.u_p is None else trace.measured_input}
        self._loop = {k: v for k, v in loop.items() if v is not None}

    def __getitem__(self, name):
        if name in self._loop:
            return self._loop[name]
        return self._trace.signals[name]

    def __iter__(self):
        yield from self._loop
        yield from self._trace.signals

    def __len__(self):
        return len(self._loop) + len(self._trace.signals)

    @property
    def n_runs(self):
        return self._trace.n_runs


@dataclass(frozen=True)
class RunGroup:
    """One block's runs as a metric sees them.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times ``(N,)`` [s].
    attacked, normal : RunRecord
        The attacked runs and their attack-free twins (run ``i`` of both shares its noise).
    onset, end : float
        The attack window [s].
    run_ids : numpy.ndarray
        The runs' ids ``(B,)``.
    units : dict
        ``{signal: unit}`` of the plant's named signals, states, inputs and outputs.
    names : dict
        ``{"states", "inputs", "outputs", "signals", "zero"}`` -> the names of their columns.
    """

    t: np.ndarray
    attacked: RunRecord
    normal: RunRecord
    onset: float
    end: float
    run_ids: np.ndarray
    units: dict = field(default_factory=dict)
    names: dict = field(default_factory=dict)

    @classmethod
    def from_traces(cls, attacked, normal, onset, end):
        """The group of two :class:`~rzda_compare.engine.Trace` of the same runs."""
        return cls(t=np.asarray(attacked.t), attacked=RunRecord(attacked), normal=RunRecord(normal),
                   onset=float(onset), end=float(end), run_ids=np.asarray(attacked.run_ids),
                   units=dict(attacked.units), names=dict(attacked.names))

    @property
    def window(self):
        """The samples of the attack window ``onset <= t < end``, a boolean mask ``(N,)``."""
        return (self.t >= self.onset - 1e-9) & (self.t < self.end - 1e-9)


class Metric(Hyperparameters):
    """Base class of metrics: one number per attacked run, from a :class:`RunGroup`.

    A subclass declares its ``parameters`` (as every component), its ``unit`` and :attr:`reads` (the loop
    signals it needs recorded, besides the state, which is always kept), and implements :meth:`evaluate`.

    Attributes
    ----------
    unit : str
        The unit of its values (tables and the report show it).
    reads : tuple of str
        Loop signals it reads (``"u_p"``, ``"u_c"``, ``"alpha"``...; the state and the signals derived from it,
        ``x``, ``z`` and the plant's named signals, are always there).
    """

    unit = ""
    reads: tuple = ()

    def evaluate(self, group: RunGroup) -> np.ndarray:
        """One value per attacked run ``(B,)`` (``nan`` where it is not defined)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for the report: the first line of the class docstring."""
        doc = (type(self).__doc__ or type(self).__name__).strip().splitlines()[0]
        return doc.rstrip(".")


def evaluate_metrics(metrics, group):
    """``{label: (B,) float array or error message}`` of every ``(label, metric)`` in ``metrics`` on ``group``:
    a metric that raises or returns the wrong shape is a message, not a crashed task."""
    out = {}
    B = group.attacked.n_runs
    for label, metric in metrics:
        try:
            v = np.asarray(metric.evaluate(group), dtype=float)
            if v.shape != (B,):
                raise ValueError(f"evaluate() returned shape {v.shape}; the contract is one value per attacked "
                                 f"run, ({B},)")
            out[label] = v
        except Exception as exc:  # a failing metric is a message in its column, not a crash
            out[label] = f"{type(metric).__name__}: {type(exc).__name__}: {exc}"
    return out
