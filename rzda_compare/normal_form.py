"""The paper's normal-form machinery, derived for any control-affine plant of vector relative degree (1, ..., 1).

For a plant ``x' = f(x) + g(x) u``, ``y = h(x)`` with as many inputs as
outputs and an invertible decoupling matrix ``L_g h(x) = (dh/dx) g(x)``:

- the input that holds the output still is
  ``u*(x) = -(L_g h(x))^{-1} L_f h(x)``;
- the zero dynamics are the flow of ``f + g u*`` on ``{h(x) = y*}``; in
  zero coordinates ``z`` (the plant's :meth:`~rzda_compare.plant.Plant.zero_coordinates`,
  the unmeasured states when the outputs are states) they read
  ``z' = H(z, y)``;
- the robust ZDA of Behnia et al. (eq. 2, corrected second term) runs a
  copy ``delta' = H_n(delta + z*_n, y*)`` of the nominal zero dynamics and
  injects ``alpha = u*_n(delta + z*_n, y*) - u*_n(z*_n, y*)``;
- the NN recovery uses the same map ``phi(w) = u*_n(w + z*_n, x*) - u*_n(z*_n, x*)``
  and its Jacobian ``d phi / d w``.

For the four-tank process in the paper's coordinates (``L_g z = 0``,
``L_g h = G`` constant) these are eqs. (nonsys)-(nonsys2): ``u* = -G^{-1} F``,
``alpha = -G^{-1}(F_n(delta + z*_n, x*) - F_n(z*_n, x*))``.  A plant may
supply these closed forms (a subclass of :class:`NormalForm`); the generic
:class:`NumericalNormalForm` is tested against them.

References
----------
.. [1] A. Isidori, *Nonlinear Control Systems*, 3rd ed., Springer 1995, §5.1
   (normal form, zero dynamics of square systems with vector relative degree).
.. [2] Behnia et al., arXiv 2506.03298 (2025), eqs. (nonlinearattack), (zr).
"""

from __future__ import annotations

import numpy as np

from .base import PlantError

__all__ = ["NormalForm", "NumericalNormalForm"]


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
        self.n_z = plant.n_states - plant.n_outputs

    # --- required ------------------------------------------------------------------------------
    def H(self, z, y):  # pragma: no cover - abstract
        """Zero dynamics ``z' = H(z, y)`` under the input that holds ``y``."""
        raise NotImplementedError

    def u_star(self, z, y):  # pragma: no cover - abstract
        """Input that holds the output still at state ``(z, y)``: ``-(L_g h)^{-1} L_f h``."""
        raise NotImplementedError

    def state(self, z, y):  # pragma: no cover - abstract
        """The plant state with zero coordinates ``z`` and output ``y``."""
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


class NumericalNormalForm(NormalForm):
    """The normal form of any plant whose outputs are states (``Plant.output_index``), derived numerically.

    ``L_f h = f(x)[out]`` and ``L_g h = g(x)[out, :]`` are read off the
    plant's ``f`` and ``g``; ``u*`` solves ``L_g h u = -L_f h``; ``H`` is
    the unmeasured part of ``f + g u*``.  Jacobians are central differences
    (relative step 1e-6).

    Parameters
    ----------
    plant : Plant
        A square plant whose outputs are states.

    Raises
    ------
    PlantError
        If the plant is not square, its outputs are not states, or (from
        :meth:`check`) an output has relative degree above 1 or the
        decoupling matrix is singular at a set-point.
    """

    def __init__(self, plant):
        super().__init__(plant)
        if plant.n_inputs != plant.n_outputs:
            raise PlantError(f"{plant.name} has {plant.n_inputs} input(s) and {plant.n_outputs} output(s): the "
                             "normal form of a robust ZDA needs a square plant")
        if plant.output_index is None:
            raise PlantError(f"{plant.name}: the generic normal form needs outputs that are states "
                             "(Plant.output_index); supply a NormalForm subclass instead")
        self._out = list(plant.output_index)
        self._keep = [i for i in range(plant.n_states) if i not in plant.output_index]

    def state(self, z, y):
        z = np.asarray(z, float)
        y = np.asarray(y, float)
        shape = np.broadcast_shapes(z.shape[:-1], y.shape[:-1]) + (self.plant.n_states,)
        x = np.empty(shape)
        x[..., self._keep] = z
        x[..., self._out] = y
        return x

    def decoupling(self, x):
        """``L_g h(x)``, ``(..., p, m)``."""
        return np.asarray(self.plant.g(x))[..., self._out, :]

    def u_star(self, z, y):
        x = self.state(z, y)
        Lgh = self.decoupling(x)
        Lfh = np.asarray(self.plant.f(x))[..., self._out]
        return -np.linalg.solve(Lgh, Lfh[..., None])[..., 0]

    def H(self, z, y):
        x = self.state(z, y)
        u = self.u_star(z, y)
        xdot = self.plant.dynamics(x, u)
        return xdot[..., self._keep]

    def check(self, y_star, *, rtol=1e-9):
        """Refuse a set-point where the paper's assumptions fail, naming what fails.

        Relative degree above 1 for output ``i`` means row ``i`` of
        ``L_g h`` vanishes; a singular ``L_g h`` means ``u*`` is not defined.
        """
        y_star = np.asarray(y_star, float)
        x, _ = self.plant.steady_state(y_star)
        Lgh = self.decoupling(x)
        g = np.asarray(self.plant.g(x))
        scale = max(float(np.max(np.abs(g))), 1e-300)
        for i, row in enumerate(Lgh):
            if np.max(np.abs(row)) <= rtol * scale:
                name = self.plant.outputs[i].name
                raise PlantError(f"{self.plant.name}: output {name} has relative degree above 1 at "
                                 f"y* = {y_star.tolist()} (the input does not enter its derivative: "
                                 f"L_g h_{name} = 0)")
        cond = np.linalg.cond(Lgh)
        if not np.isfinite(cond) or cond > 1 / rtol:
            raise PlantError(f"{self.plant.name}: the decoupling matrix L_g h is singular at y* = {y_star.tolist()} "
                             f"(condition number {cond:.3g}); u* = -(L_g h)^-1 L_f h is not defined there")
        return True
