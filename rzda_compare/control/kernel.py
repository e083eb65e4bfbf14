"""A controller's own kernel: its law as lines of compiled code, which every compiled loop (the engine's whole
loop, the detectors' copies of the loop) inlines where the law runs.

A compiled template names the signals (the error, the feedforward, the state, where the output and the next
state go) and the law writes the arithmetic; the template never knows which controller it runs.  A law whose
output or step is not one of these returns no kernel (:meth:`~rzda_compare.control.Controller.law_kernel` is
``None``) and the loops that need it run on numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LawKernel", "PIKernel", "StateSpaceKernel"]


def _fill(pattern, i):
    """``pattern`` with ``{}`` replaced by the index ``i`` (``"e_{}"`` -> ``"e_0"``)."""
    return pattern.replace("{}", str(i))


class LawKernel:
    """The law ``u = f + law(c, e)``, ``c_next = step(c, e)`` of a controller run at one sample period, as source.

    Attributes
    ----------
    n_state : int
        State entries per run (the template's array of the law's state has this many rows or columns).
    consts : ndarray
        The constants the law's lines read (a template passes them as one array argument).

    A template calls :meth:`load` once (the constants into locals), then per sample :meth:`output` and
    :meth:`update`, in that order.  Patterns are strings in which ``{}`` stands for a channel's index:
    ``e`` the error ``r - y`` (it may be an expression, e.g. ``"(yk_{} - xm_{})"``), ``f`` the feedforward,
    ``c`` the law's state now (names the template loaded), ``u`` where the output goes, ``dst`` where the next
    state goes (the template's array or the same locals as ``c``).
    """

    n_state = 0
    consts = np.zeros(0)

    def load(self, arr, indent):  # pragma: no cover - abstract
        """Lines that read the constants from the array argument ``arr`` into locals."""
        raise NotImplementedError

    def output(self, u, f, e, c, indent):  # pragma: no cover - abstract
        """Lines that compute the output ``u`` of every input channel."""
        raise NotImplementedError

    def update(self, dst, e, c, indent):  # pragma: no cover - abstract
        """Lines that compute the next state into ``dst`` (after :meth:`output`: it may overwrite ``c``)."""
        raise NotImplementedError


class PIKernel(LawKernel):
    """A decentralised PI without anti-windup: ``u_i = f_i + kp_i e_i + ki_i c_i``, ``c_i <- c_i + Ts e_i``, in
    the order :meth:`~rzda_compare.control.PIController.step` computes them (the same numbers to the bit).

    ``Ts`` is the template's sample-period argument (every compiled loop has one of that name).
    """

    def __init__(self, kp, ki):
        self.kp, self.ki = np.asarray(kp, float), np.asarray(ki, float)
        self.m = self.n_state = self.kp.size
        self.consts = np.concatenate([self.kp, self.ki])

    def load(self, arr, indent):
        m = self.m
        return ("".join(f"{indent}kp_{i} = {arr}[{i}]\n" for i in range(m)) +
                "".join(f"{indent}ki_{i} = {arr}[{m + i}]\n" for i in range(m)))

    def output(self, u, f, e, c, indent):
        return "".join(f"{indent}{_fill(u, i)} = {_fill(f, i)} + kp_{i} * {_fill(e, i)} + ki_{i} * {_fill(c, i)}\n"
                       for i in range(self.m))

    def update(self, dst, e, c, indent):
        return "".join(f"{indent}{_fill(dst, i)} = {_fill(c, i)} + Ts * {_fill(e, i)}\n" for i in range(self.m))


class StateSpaceKernel(LawKernel):
    """A discrete state space ``u = f + Cd c + Dd e``, ``c_next = Ad c + Bd e`` (an LTI law run at its sample
    period, :meth:`~rzda_compare.control.LTIController.discrete`).  The terms are summed in index order; numpy's
    matrix products may add in another order, so the two agree to round-off (tested), not to the bit.
    """

    def __init__(self, Ad, Bd, Cd, Dd):
        self.Ad, self.Bd, self.Cd, self.Dd = (np.atleast_2d(np.asarray(M, float)) for M in (Ad, Bd, Cd, Dd))
        self.n_state, self.m, self.p = self.Ad.shape[0], self.Cd.shape[0], self.Bd.shape[1]
        self.consts = np.concatenate([M.ravel() for M in (self.Ad, self.Bd, self.Cd, self.Dd)])

    def _names(self):
        """The locals of the matrices' entries, in the order of :attr:`consts`."""
        n, m, p = self.n_state, self.m, self.p
        grid = lambda name, rows, cols: [f"{name}_{i}_{j}" for i in range(rows) for j in range(cols)]  # noqa: E731
        return grid("la", n, n) + grid("lb", n, p) + grid("lc", m, n) + grid("ld", m, p)

    def load(self, arr, indent):
        return "".join(f"{indent}{name} = {arr}[{k}]\n" for k, name in enumerate(self._names()))

    @staticmethod
    def _sum(terms):
        return "(" + " + ".join(terms) + ")" if terms else "0.0"

    def _errors(self, e, indent):
        return "".join(f"{indent}le_{j} = {_fill(e, j)}\n" for j in range(self.p))

    def output(self, u, f, e, c, indent):
        n, p = self.n_state, self.p
        return self._errors(e, indent) + "".join(
            f"{indent}{_fill(u, i)} = {_fill(f, i)} + {self._sum([f'lc_{i}_{j} * {_fill(c, j)}' for j in range(n)])}"
            f" + {self._sum([f'ld_{i}_{j} * le_{j}' for j in range(p)])}\n" for i in range(self.m))

    def update(self, dst, e, c, indent):
        n, p = self.n_state, self.p
        new = "".join(f"{indent}ln_{i} = {self._sum([f'la_{i}_{j} * {_fill(c, j)}' for j in range(n)])} + "
                      f"{self._sum([f'lb_{i}_{j} * le_{j}' for j in range(p)])}\n" for i in range(n))
        return self._errors(e, indent) + new + "".join(f"{indent}{_fill(dst, i)} = ln_{i}\n" for i in range(n))
