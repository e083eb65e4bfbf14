"""Any LTI controller, given as a transfer function or a state-space realisation, run at the sample period."""

from __future__ import annotations

import numpy as np

from ..base import Param
from ..plant import Plant
from .base import DISCRETISATIONS, Controller
from .kernel import StateSpaceKernel

__all__ = ["LTIController"]


class LTIController(Controller):
    """A linear time-invariant controller given as a transfer function, run at the sample period.

    ``U(s) = (num(s) / den(s)) E(s)`` with ``e = r - y``, the same on every channel (decentralised), plus the
    model's steady input at the reference when ``feedforward`` is on.  It is discretised at the loop's
    sample period with ``control.c2d`` (``method``) and runs as a state space, one state vector per run.

    Parameters
    ----------
    num, den : sequence of floats
        Coefficients of the numerator and the denominator, highest power first (python-control's
        convention); the transfer function must be proper.
    model : Plant
        The model the controller is built for (the nominal model): its channels and feedforward.
    method : str
        Discretisation (one of :data:`DISCRETISATIONS`), default ``"tustin"``.
    feedforward : bool
        Add the model's steady input at the reference (default False: an integrator in ``den`` holds it).

    Examples
    --------
    Park et al.'s band-limited PD with integral action on their hydro-turbine power system:

    >>> from rzda_compare.hydro_turbine import HydroTurbine
    >>> c = LTIController([1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0], model=HydroTurbine())
    >>> c.n_state
    2
    """

    parameters = {
        "num": Param([1.0], "numerator coefficients of the transfer function from e = r - y, highest power first",
                     type="numbers"),
        "den": Param([1.0, 0.0], "denominator coefficients, highest power first (proper: not of lower degree)",
                     type="numbers"),
        "method": Param("tustin", "how the continuous-time law is run at the sample period (control.c2d)",
                        choices=DISCRETISATIONS),
        "feedforward": Param(False, "add the nominal model's steady input at the reference"),
    }

    @classmethod
    def _param_names(cls):
        return [*cls.parameters, "model"]

    def __init__(self, num, den, model, method="tustin", feedforward=False):
        import control as ct

        self.num = tuple(float(v) for v in np.ravel(num))
        self.den = tuple(float(v) for v in np.ravel(den))
        if not isinstance(model, Plant):
            raise TypeError(f"LTIController.model must be a Plant (got {type(model).__name__})")
        if not self.num or not self.den or not all(np.isfinite(v) for v in self.num + self.den):
            raise ValueError(f"LTIController.num and den must be non-empty lists of finite numbers "
                             f"(got {list(num)!r}, {list(den)!r})")
        den_t = np.trim_zeros(np.array(self.den), "f")
        num_t = np.trim_zeros(np.array(self.num), "f")
        if den_t.size == 0:
            raise ValueError("LTIController.den must not be all zeros")
        if num_t.size > den_t.size:
            raise ValueError(f"LTIController: the transfer function must be proper (numerator of degree "
                             f"{num_t.size - 1} over a denominator of degree {den_t.size - 1})")
        if method not in DISCRETISATIONS:
            raise ValueError(f"LTIController.method must be one of {list(DISCRETISATIONS)} (got {method!r})")
        self.model = model
        self.method = method
        self.feedforward = bool(feedforward)
        siso = ct.ss(ct.tf(list(num_t) if num_t.size else [0.0], list(den_t)))
        m = model.n_inputs
        A1, B1, C1, D1 = (np.atleast_2d(np.asarray(M, float)) for M in (siso.A, siso.B, siso.C, siso.D))
        self._siso = (A1, B1, C1, D1)
        eye = np.eye(m)
        self._ss = (np.kron(eye, A1), np.kron(eye, B1), np.kron(eye, C1), np.kron(eye, D1))
        self.n_state = self._ss[0].shape[0]
        self._discrete = {}

    def state_space(self):
        return tuple(M.copy() for M in self._ss)

    def discrete(self, Ts):
        """``(Ad, Bd, Cd, Dd)`` of the law at sample period ``Ts`` (cached per ``Ts``)."""
        import control as ct

        Ts = float(Ts)
        if Ts not in self._discrete:
            A, B, C, D = self._ss
            if A.size == 0:  # a static gain
                self._discrete[Ts] = (A, B, C, D)
            else:
                sd = ct.c2d(ct.ss(A, B, C, D), Ts, method=self.method)
                self._discrete[Ts] = tuple(np.asarray(M, float) for M in (sd.A, sd.B, sd.C, sd.D))
        return self._discrete[Ts]

    def law_kernel(self, Ts):
        """:class:`~rzda_compare.control.kernel.StateSpaceKernel` of the law discretised at ``Ts``
        (:meth:`discrete`), unless a subclass changes :meth:`step` or :meth:`u_ff` (then ``None``)."""
        if type(self).step is not LTIController.step or type(self).u_ff is not LTIController.u_ff:
            return None
        return StateSpaceKernel(*self.discrete(Ts))

    def u_ff(self, r):
        if not self.feedforward:
            return super().u_ff(r)
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """The controller output for state ``c``, reference ``r`` and measurement ``y`` (continuous-time ``C``, ``D``).

        The sampled law's output map depends on the discretisation; :meth:`step` gives it at the period run.
        """
        _, _, C, D = self._ss
        return self.u_ff(r) + np.asarray(c) @ C.T + (np.asarray(r) - np.asarray(y)) @ D.T

    def step(self, c, r, y, Ts):
        """``(u_c, c_next)`` of the law discretised at ``Ts``."""
        Ad, Bd, Cd, Dd = self.discrete(Ts)
        e = np.asarray(r, float) - np.asarray(y, float)
        c = np.asarray(c, float)
        u = self.u_ff(r) + c @ Cd.T + e @ Dd.T
        return u, c @ Ad.T + e @ Bd.T

    def initial_state(self, u_target, r, Ts=None):
        """A controller state at rest (``e = 0``) whose output is ``u_target``.

        Least squares on ``A c = 0``, ``C c = u_target - u_ff(r)`` (continuous time), or with ``Ts`` on
        ``(Ad - I) c = 0``, ``Cd c = u_target - u_ff(r)`` of the law run at ``Ts``; exact when the law has an
        integrator on every channel.
        """
        n = self.n_state
        if Ts is None:
            A, _, C, _ = self._ss
        else:
            Ad, _, C, _ = self.discrete(Ts)
            A = Ad - np.eye(n)
        need = np.asarray(u_target, float) - self.u_ff(r)
        flat = need.reshape(-1, need.shape[-1])
        rhs = np.concatenate([np.zeros((flat.shape[0], n)), flat], axis=-1)
        sol, *_ = np.linalg.lstsq(np.vstack([A, C]), rhs.T, rcond=None)
        return sol.T.reshape(need.shape[:-1] + (n,))

    def initial_state_at(self, u_target, r, Ts):
        return self.initial_state(u_target, r, Ts=Ts)

    def state_for_output(self, u_target, r, y, Ts):
        """Least squares on ``Cd c = u_target - u_ff(r) - Dd (r - y)`` and ``(Ad - I) c = -Bd (r - y)``: the
        output matches, and the state moves as little as the error allows."""
        Ad, Bd, Cd, Dd = self.discrete(Ts)
        n = self.n_state
        e = np.asarray(r, float) - np.asarray(y, float)
        need = np.asarray(u_target, float) - self.u_ff(r) - e @ Dd.T
        need, e = np.broadcast_arrays(need, e)
        flat_need, flat_e = need.reshape(-1, need.shape[-1]), e.reshape(-1, e.shape[-1])
        rhs = np.concatenate([-(flat_e @ Bd.T), flat_need], axis=-1)
        sol, *_ = np.linalg.lstsq(np.vstack([Ad - np.eye(n), Cd]), rhs.T, rcond=None)
        return sol.T.reshape(need.shape[:-1] + (n,))

    def __repr__(self):
        return (f"LTIController(num={list(self.num)}, den={list(self.den)}, model={self.model!r}, "
                f"method={self.method!r}, feedforward={self.feedforward})")
