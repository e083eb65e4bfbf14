"""Hyperparameter handling shared by detectors and mitigators (scikit-learn's convention).

The constructor stores each hyperparameter unchanged under its own name and
builds no run state; ``get_params``, ``set_params``, ``clone`` and ``repr``
are derived from the constructor's signature.
"""

from __future__ import annotations

import copy
import inspect

__all__ = ["Hyperparameters"]


class Hyperparameters:
    """Base class: parameters from ``__init__``'s signature."""

    @classmethod
    def _param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

    def get_params(self):
        """Hyperparameters as given to the constructor."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        names = self._param_names()
        bad = sorted(set(params) - set(names))
        if bad:
            raise TypeError(f"unrecognized keyword(s): {bad}")
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def clone(self):
        """A fresh, unreset instance with the same hyperparameters."""
        return type(self)(**copy.deepcopy(self.get_params()))

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"
