"""The paper's normal-form machinery, derived for any control-affine plant of vector relative degree (r1, ..., rm).

For a plant ``x' = f(x) + g(x) u``, ``y = h(x)`` with as many inputs as
outputs, output ``i`` has relative degree ``r_i`` when the input first
appears in its ``r_i``-th derivative: ``L_g L_f^k h_i = 0`` for
``k < r_i - 1`` and ``L_g L_f^(r_i - 1) h_i != 0`` (Isidori [1]_, §5.1).  With
the decoupling matrix ``A(x)``, ``A_ij = L_gj L_f^(r_i - 1) h_i``, invertible
and ``b_i(x) = L_f^(r_i) h_i``:

- the input that holds the output still is ``u*(x) = -A(x)^{-1} b(x)``;
  at relative degree one ``A = L_g h`` and ``b = L_f h``;
- the output and its first derivatives ``xi = (h_i, L_f h_i, ...,
  L_f^(r_i - 1) h_i)_i`` and ``n - sum(r_i)`` zero coordinates ``z`` (the
  plant's :meth:`~rzda_compare.plant.Plant.zero_coordinates`; the unmeasured
  states when every ``r_i = 1`` and the outputs are states) are the normal
  form's coordinates; the zero dynamics are the flow of ``f + g u*`` on
  ``{xi = (y*, 0, ..., 0)}``, ``z' = H(z, y*)``;
- the robust ZDA of Behnia et al. (eq. 2, corrected second term) runs a
  copy ``delta' = H_n(delta + z*_n, y*)`` of the nominal zero dynamics and
  injects ``alpha = u*_n(delta + z*_n, y*) - u*_n(z*_n, y*)``;
- the NN recovery uses the same map ``phi(w) = u*_n(w + z*_n, x*) - u*_n(z*_n, x*)``
  and its Jacobian ``d phi / d w``.

For the four-tank process in the paper's coordinates (``L_g z = 0``,
``L_g h = G`` constant) these are eqs. (nonsys)-(nonsys2): ``u* = -G^{-1} F``,
``alpha = -G^{-1}(F_n(delta + z*_n, x*) - F_n(z*_n, x*))``.  A plant may
supply these closed forms (a subclass of :class:`NormalForm`); the generic
:class:`~rzda_compare.numerical_normal_form.NumericalNormalForm` is tested against them.

At relative degree one with state outputs every map is read off ``f`` and
``g`` exactly.  Above it the Lie derivatives are fourth-order central
differences of the previous one along ``f`` and ``g`` (relative step 1e-3;
the first derivative of a state output is exact), so one level of
differencing, as at relative degree two with state outputs, is accurate to
about 1e-12 relative (exact up to rounding for a linear plant); each
further level costs about three digits.

References
----------
.. [1] A. Isidori, *Nonlinear Control Systems*, 3rd ed., Springer 1995, §5.1
   (normal form, zero dynamics of square systems with vector relative degree).
.. [2] Behnia et al., arXiv 2506.03298 (2025), eqs. (nonlinearattack), (zr).
"""

from __future__ import annotations

import numpy as np

from .base import PlantError

__all__ = ["NormalForm"]


class NormalForm:
    """Interface of the normal-form machinery (batched over leading axes).

    ``z`` are zero coordinates ``(..., n_z)``, ``y`` outputs ``(..., p)``.

    Attributes
    ----------
    separable : bool
        ``d u* / d z`` is diagonal (square, output ``i`` depends on ``z_i``
        only); the NN recovery then adapts each channel on its own.

    Parameters
    ----------
    plant : Plant
        The plant whose normal form this is.
    """

    separable = False

    def __init__(self, plant):
        self.plant = plant
        self.n_y = plant.n_outputs
        self.relative_degree = tuple(int(r) for r in (plant.relative_degree or (1,) * plant.n_outputs))
        self.n_z = plant.n_states - sum(self.relative_degree)

    # --- required ------------------------------------------------------------------------------
    def H(self, z, y):  # pragma: no cover - abstract
        """Zero dynamics ``z' = H(z, y)`` under the input that holds ``y``."""
        raise NotImplementedError

    def u_star(self, z, y):  # pragma: no cover - abstract
        """Input that holds the output still at state ``(z, y)``: ``-(L_g h)^{-1} L_f h``."""
        raise NotImplementedError

    def state(self, z, y):  # pragma: no cover - abstract
        """The plant state with zero coordinates ``z``, output ``y`` and output derivatives 0 (``y`` held)."""
        raise NotImplementedError

    # --- derived -------------------------------------------------------------------------------
    def zero_coordinates(self, x):
        return self.plant.zero_coordinates(x)

    def z_star(self, y_star):
        """Zero coordinates of the steady state for output ``y_star``."""
        x, _ = self.plant.steady_state(np.asarray(y_star, float))
        return self.zero_coordinates(x)

    def du_star(self, z, z0, y):
        """``u*(z, y) - u*(z0, y)``: the robust ZDA's ``alpha`` and the NN's output map."""
        return self.u_star(z, y) - self.u_star(z0, y)

    def du_star_dz(self, z, y, margin=0.0):
        """``d u* / d z`` at ``(z, y)``, ``(..., p, n_z)`` (central differences).

        ``margin`` is the plant-defined distance from the boundary of the
        physical set below which the Jacobian is not evaluated (see the
        closed forms); the generic form ignores it.
        """
        z = np.asarray(z, float)
        y = np.asarray(y, float)
        cols = []
        for j in range(self.n_z):
            e = np.zeros(self.n_z)
            step = 1e-6 * np.maximum(1.0, np.abs(z[..., j]))
            e[j] = 1.0
            dz = step[..., None] * e
            cols.append((self.u_star(z + dz, y) - self.u_star(z - dz, y)) / (2 * step[..., None]))
        return np.stack(cols, axis=-1)

    def jacobian(self, z, y):
        """``dH/dz`` at one point ``(z, y)``, ``(n_z, n_z)`` (central differences)."""
        z = np.asarray(z, float)
        J = np.empty((self.n_z, self.n_z))
        for j in range(self.n_z):
            dz = np.zeros(self.n_z)
            dz[j] = 1e-6 * max(1.0, abs(z[j]))
            J[:, j] = (self.H(z + dz, y) - self.H(z - dz, y)) / (2 * dz[j])
        return J

    def eigenvalues(self, y_star):
        """Eigenvalues [1/s] of the zero dynamics linearised at the steady state of ``y_star``."""
        y_star = np.asarray(y_star, float)
        return np.linalg.eigvals(self.jacobian(self.z_star(y_star), y_star))

    def unstable_direction(self, y_star):
        """Unit eigenvector (zero coordinates) of the most unstable zero-dynamics mode at ``y_star``.

        Its sign follows the plant's :attr:`~rzda_compare.plant.Plant.zda_sign`.

        Raises
        ------
        PlantError
            If the zero dynamics have no unstable mode there (a robust ZDA
            cannot grow: the plant is minimum phase at ``y_star``).
        """
        y_star = np.asarray(y_star, float)
        z_star = self.z_star(y_star)
        ev, V = np.linalg.eig(self.jacobian(z_star, y_star))
        k = int(np.argmax(ev.real))
        if ev[k].real <= 0:
            raise PlantError(f"the zero dynamics of {self.plant.name} at y* = {y_star.tolist()} have no unstable "
                             f"mode (eigenvalues {_fmt_ev(ev)} 1/s): the plant is minimum phase there and a "
                             "robust zero-dynamics attack cannot grow")
        v = V[:, k].real
        v = v / np.linalg.norm(v)
        return v * self._sign(v, z_star, y_star)

    def _sign(self, v, z_star, y_star):
        rule = self.plant.zda_sign
        if rule is None:
            return -1.0 if v[0] < 0 else 1.0
        name, direction = rule
        eps = 1e-6
        s1 = self.plant.signals(self.state(z_star + eps * v, y_star))[name]
        s0 = self.plant.signals(self.state(z_star, y_star))[name]
        return 1.0 if np.sign(float(s1 - s0)) == np.sign(direction) else -1.0


def _fmt_ev(ev):
    return "[" + ", ".join(f"{complex(e).real:+.4g}" + (f"{complex(e).imag:+.4g}j" if abs(complex(e).imag) > 0 else "")
                           for e in ev) + "]"


def __getattr__(name):
    """The numerical normal form's names, which moved to :mod:`rzda_compare.numerical_normal_form`, for one release
    with a :class:`DeprecationWarning`."""
    if name in ("NumericalNormalForm", "measured_relative_degree"):
        import importlib
        import warnings

        warnings.warn(f"rzda_compare.normal_form.{name} moved to rzda_compare.numerical_normal_form.{name}; this "
                      "name goes in the next release", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module("rzda_compare.numerical_normal_form"), name)
    raise AttributeError(f"module 'rzda_compare.normal_form' has no attribute {name!r}")
