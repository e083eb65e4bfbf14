"""Linear ZDA filter: the paper's detector with the nominal loop linearised at the design point.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (resnon), here linearised.
.. [2] F. Pasqualetti, F. Dörfler, F. Bullo, IEEE TAC 58(11), 2013: a zero-dynamics
   attack of the linear model excites the input zero direction.
"""

from __future__ import annotations

import numpy as np

from rzda_compare.base import Param
from rzda_compare.detector import Detector

__all__ = ["LinearZDAFilter", "input_zero_direction"]


def input_zero_direction(A, B, C, D, zero):
    """Input zero direction ``u0`` (unit norm, first non-zero entry > 0) of a real invariant zero.

    ``[[zero I - A, -B], [C, D]] [x0; u0] = 0`` is solved by the right
    singular vector of the smallest singular value of the Rosenbrock matrix.
    """
    A, B, C, D = (np.asarray(M, float) for M in (A, B, C, D))
    n = A.shape[0]
    R = np.block([[zero * np.eye(n) - A, -B], [C, D]])
    _, sv, Vt = np.linalg.svd(R)
    v = Vt[-1]
    u0 = v[n:] / np.linalg.norm(v[n:])
    if u0[np.flatnonzero(np.abs(u0) > 1e-12)[0]] < 0:
        u0 = -u0
    return u0, float(sv[-1])


class LinearZDAFilter(Detector):
    """Input residual ``u_p - u_hat`` of the nominal model + controller loop, linearised at the design point.

    In deviation variables ``dy = y - x*`` the filter is the discrete LTI
    system (nominal plant linearised with ``control.linearize`` and
    discretised with ``control.c2d``; state ``w = (ds_m, c)``)::

        du_hat = (J + Kp) dy - Kp C ds_m + Ki c
        ds_m+  = A ds_m + B du_hat
        c+     = c + Ts (dy - C ds_m)

    with ``J = du*/dx`` the linearised feedforward.  ``u_hat = u*_n + du_hat``.  Any other LTI controller
    enters by its law at the sample period (``c+ = Ac c + Bc e``, ``u = Cc c + Dc e``, ``e = dy - C ds_m``),
    the filter starting at rest; the PI is that law with ``Ac = I``, ``Bc = Ts I``, ``Cc = Ki``, ``Dc = Kp``.
    It is what :class:`~detectors.nominal_residual.NominalResidual`
    becomes when the nominal model is replaced by its linearisation.

    The nominal plant's right-half-plane invariant zero at the design point
    (``control.zeros``) and its input zero direction ``u0`` are computed in
    ``reset`` (``zero_``, ``zero_direction_``): a zero-dynamics attack of
    the linear model is an input along ``u0`` growing as ``exp(zero t)``.

    Parameters
    ----------
    project : bool
        Return the residual's projection on ``u0`` (one channel, [V])
        instead of the two-channel residual.
    """


    #: the name tables and figures show
    display_name = "linear ZDA filter"

    parameters = {"project": Param(False, "return the residual's projection on the input zero direction u0")}

    def _reset(self, setup, rng):
        import control as ct

        model, ctrl, Ts = setup.model, setup.controller, setup.Ts
        xd = np.asarray(setup.x_design, float)
        sysc, s_eq, u_eq = model.linearize(xd)
        zeros = np.asarray(ct.zeros(sysc))
        rhp = zeros[(np.abs(zeros.imag) < 1e-9) & (zeros.real > 0)].real
        if rhp.size:
            self.zero_ = float(rhp.max())
            self.zero_direction_, _ = input_zero_direction(sysc.A, sysc.B, sysc.C, sysc.D, self.zero_)
        else:
            self.zero_ = float("nan")
            self.zero_direction_ = np.full(setup.n_u, np.nan)
        sysd = ct.c2d(sysc, Ts, method="zoh")
        A, B, C = np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C)
        eps = 1e-5 * np.maximum(np.abs(xd), 1e-3)
        J = np.column_stack([(ctrl.u_ff(xd + e) - ctrl.u_ff(xd - e)) / (2 * e[j])
                             for j, e in enumerate(np.diag(eps))])
        form = ctrl.pi_form()
        p, n = C.shape
        if form is not None:
            Kp, Ki = np.diag(form[0]), np.diag(form[1])
            Af = np.block([[A - B @ Kp @ C, B @ Ki], [-Ts * C, np.eye(p)]])
            Bf = np.vstack([B @ (J + Kp), Ts * np.eye(p)])
            Cf = np.hstack([-Kp @ C, Ki])
            Df = J + Kp
            self.u_eq_ = ctrl.u_ff(xd)
            self.dc_ = np.hstack([np.linalg.solve(np.eye(n) - A, B @ J), np.zeros((n, 0))])  # ds_m at rest per dy
            self._rest = None
        elif hasattr(ctrl, "discrete"):  # any LTI law at the sample period: c+ = Ac c + Bc e, u = Cc c + Dc e
            Ac, Bc, Cc, Dc = ctrl.discrete(Ts)
            Af = np.block([[A - B @ Dc @ C, B @ Cc], [-Bc @ C, Ac]])
            Bf = np.vstack([B @ (J + Dc), Bc])
            Cf = np.hstack([-Dc @ C, Cc])
            Df = J + Dc
            self.u_eq_ = model.steady_input(xd)  # held by the law's own states (an integrator) at rest
            self._rest = np.linalg.solve(np.eye(Af.shape[0]) - Af, Bf)  # the whole filter at rest per unit dy
        else:
            raise ValueError(f"linear_zda_filter linearises the loop: {type(ctrl).__name__} is neither a "
                             "decentralised PI (Controller.pi_form) nor an LTI law at the sample period (discrete)")
        self._mats = (Af, Bf, Cf, Df)
        self.s_eq_, self.x_eq_ = s_eq, xd
        self.w_ = None
        if self.project:
            self.n_residuals_ = 1

    def _update(self, u_p, y):
        Af, Bf, Cf, Df = self._mats
        dy = y - self.x_eq_
        if self.w_ is None:  # at rest at the first measurement
            self.w_ = self._at_rest(dy)
        du = self.w_ @ Cf.T + dy @ Df.T
        self.w_ = self.w_ @ Af.T + dy @ Bf.T
        r = u_p - (self.u_eq_ + du)
        if self.project:
            return r @ self.zero_direction_[:, None]
        return r

    def _run(self, u_p, y):
        """A whole record through the compiled filter (``setup.backend == "compiled"``), else sample by sample."""
        out = None
        if self.setup_.backend == "compiled":
            from rzda_compare.compiled.linear import lti_run

            Af, Bf, Cf, Df = self._mats
            dy0 = y[:, 0] - self.x_eq_
            w0 = self.w_ if self.w_ is not None else self._at_rest(dy0)
            out = lti_run(Af, Bf, Cf, Df, w0, [(y, self.x_eq_)], base=u_p, c0=self.u_eq_)  # u_p - (u* + du)
        if out is None:
            return super()._run(u_p, y)
        r, self.w_ = out
        return r @ self.zero_direction_[:, None] if self.project else r

    def _at_rest(self, dy):
        """The filter's state at rest for the output deviation ``dy`` ``(B, p)``."""
        if self._rest is not None:
            return dy @ self._rest.T
        return np.concatenate([dy @ self.dc_[:, :].T, np.zeros_like(dy)], axis=1)

    def filter_system(self):
        """The filter ``dy -> du_hat`` as a python-control discrete ``StateSpace`` (after ``reset``)."""
        import control as ct

        self._check_reset("filter_system")
        return ct.ss(*self._mats, self.setup_.Ts)

    def describe(self):
        return {"zero": self.zero_, **{f"zero_dir_{j + 1}": float(v) for j, v in enumerate(self.zero_direction_)}}
