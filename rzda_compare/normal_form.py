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
:class:`NumericalNormalForm` is tested against them.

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

__all__ = ["NormalForm", "NumericalNormalForm", "measured_relative_degree"]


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


class NumericalNormalForm(NormalForm):
    """The normal form of any square control-affine plant, derived numerically, at any vector relative degree.

    The relative degree is the plant's :attr:`~rzda_compare.plant.Plant.relative_degree` (default one per
    output); :meth:`check` measures it at a set-point and refuses a plant that declares another.

    At relative degree one with state outputs (``Plant.output_index``), ``L_f h = f(x)[out]`` and
    ``L_g h = g(x)[out, :]`` are read off the plant's ``f`` and ``g``; ``u*`` solves
    ``L_g h u = -L_f h``; ``H`` is the unmeasured part of ``f + g u*``.  Above it, the Lie derivatives
    ``L_f^k h_i`` and the decoupling matrix are central differences (module docstring), the zero
    coordinates are the plant's :meth:`~rzda_compare.plant.Plant.zero_coordinates`, and :meth:`state`
    inverts the coordinate map ``x -> (z, xi)`` by Newton's method.  Jacobians of ``u*`` and ``H`` are
    central differences (relative step 1e-6).

    Parameters
    ----------
    plant : Plant
        A square plant whose outputs are states, or (above relative degree one) one that gives its zero
        coordinates.
    method : {"auto", "lie"}
        ``"lie"``: the Lie-derivative path also at relative degree one (a check of the closed reading;
        ``"auto"`` reads ``f`` and ``g`` there).

    Raises
    ------
    PlantError
        If the plant is not square or its coordinates are not known, or (from :meth:`check`) an output's
        relative degree differs from the declared one or the decoupling matrix is singular at a set-point.
    """

    def __init__(self, plant, method="auto"):
        super().__init__(plant)
        if method not in ("auto", "lie"):
            raise ValueError(f"NumericalNormalForm.method must be 'auto' or 'lie' (got {method!r})")
        if plant.n_inputs != plant.n_outputs:
            raise PlantError(f"{plant.name} has {plant.n_inputs} input(s) and {plant.n_outputs} output(s): the "
                             "normal form of a robust ZDA needs a square plant")
        r = self.relative_degree
        if len(r) != plant.n_outputs or any(k < 1 for k in r) or self.n_z < 0:
            raise PlantError(f"{plant.name}.relative_degree = {r}: give one integer >= 1 per output "
                             f"({plant.n_outputs}) with sum at most the number of states ({plant.n_states})")
        self._unit = all(k == 1 for k in r) and method == "auto"
        if self._unit and plant.output_index is None:
            raise PlantError(f"{plant.name}: the generic normal form needs outputs that are states "
                             "(Plant.output_index); supply a NormalForm subclass instead")
        if not all(k == 1 for k in r) and self.n_z > 0 and not plant.has_zero_coordinates():
            raise PlantError(f"{plant.name} has relative degree {r}: the normal form needs its zero coordinates "
                             "(set Plant.zero_states or implement Plant.zero_coordinates())")
        # a linear plant above relative degree one: H and u* are affine in (z, y), their coefficients found once
        self._affine = {} if getattr(plant, "linear", False) and not self._unit else None
        if plant.output_index is not None:
            self._out = list(plant.output_index)
            self._keep = [i for i in range(plant.n_states) if i not in plant.output_index]

    # --- relative degree one, state outputs: read off f and g ------------------------------------------------
    def state(self, z, y):
        if not self._unit:
            return self.state_of(z, self._held(y))
        z = np.asarray(z, float)
        y = np.asarray(y, float)
        shape = np.broadcast_shapes(z.shape[:-1], y.shape[:-1]) + (self.plant.n_states,)
        x = np.empty(shape)
        x[..., self._keep] = z
        x[..., self._out] = y
        return x

    def decoupling(self, x):
        """The decoupling matrix ``A(x)``, ``A_ij = L_gj L_f^(r_i - 1) h_i``, ``(..., p, m)`` (``L_g h`` at r = 1)."""
        if self._unit:
            return np.asarray(self.plant.g(x))[..., self._out, :]
        x = np.asarray(x, float)
        g = np.asarray(self.plant.g(x))
        rows = []
        for i, r in enumerate(self.relative_degree):
            if r == 1 and self.plant.output_index is not None:  # L_g h_i of a state output: a row of g
                rows.append(g[..., self.plant.output_index[i], :])
            else:
                rows.append(np.stack([_jvp(lambda v, i=i, k=r - 1: self._lie(v, i, k), x, g[..., :, j])
                                      for j in range(self.plant.n_inputs)], axis=-1))
        return np.stack(rows, axis=-2)

    def drift(self, x):
        """``b(x)``, ``b_i = L_f^(r_i) h_i``, ``(..., p)`` (``L_f h`` at degree one)."""
        if self._unit:
            return np.asarray(self.plant.f(x))[..., self._out]
        x = np.asarray(x, float)
        return np.stack([self._lie(x, i, k) for i, k in enumerate(self.relative_degree)], axis=-1)

    def u_star(self, z, y):
        if self._affine is not None:
            return self._affine_map("u", z, y)
        return self.u_star_at(self.state(z, y))

    def _affine_map(self, which, z, y):
        """``H`` or ``u*`` of a linear plant (:attr:`Plant.linear`) from their coefficients, found once."""
        if not self._affine:
            n_z, p = self.n_z, self.n_y
            Z, Y = np.zeros(n_z), np.zeros(p)
            for key, fn in (("H", self._H_general), ("u", lambda z, y: self.u_star_at(self.state(z, y)))):
                c0 = np.asarray(fn(Z, Y), float)
                cz = np.stack([np.asarray(fn(np.eye(n_z)[j], Y), float) - c0 for j in range(n_z)], axis=-1)
                cy = np.stack([np.asarray(fn(Z, np.eye(p)[j]), float) - c0 for j in range(p)], axis=-1)
                self._affine[key] = (c0, cz.reshape(c0.shape + (n_z,)), cy)
        c0, cz, cy = self._affine[which]
        return c0 + np.asarray(z, float) @ cz.T + np.asarray(y, float) @ cy.T

    def u_star_at(self, x):
        """``u*(x) = -A(x)^{-1} b(x)``: the input that keeps the output's ``r_i``-th derivatives at zero."""
        return -np.linalg.solve(self.decoupling(x), self.drift(x)[..., None])[..., 0]

    def H(self, z, y):
        if self._affine is not None:
            return self._affine_map("H", z, y)
        return self._H_general(z, y)

    def _H_general(self, z, y):
        x = self.state(z, y)
        u = self.u_star_at(x)
        xdot = self.plant.dynamics(x, u)
        if self._unit:
            return xdot[..., self._keep]
        return _jvp(self.zero_coordinates, x, xdot)

    # --- above relative degree one: Lie derivatives and the coordinate map -----------------------------------
    def _lie(self, x, i, k):
        """``L_f^k h_i(x)``, ``(...)``."""
        if k == 0:
            return np.asarray(self.plant.h(x))[..., i]
        if k == 1 and self.plant.output_index is not None:
            return np.asarray(self.plant.f(x))[..., self.plant.output_index[i]]
        return _jvp(lambda v: self._lie(v, i, k - 1), x, np.asarray(self.plant.f(x)))

    def xi(self, x):
        """The outputs and their derivatives up to order ``r_i - 1``, ``(..., sum r_i)``, output by output."""
        x = np.asarray(x, float)
        return np.stack([self._lie(x, i, k) for i, r in enumerate(self.relative_degree) for k in range(r)], axis=-1)

    def coordinates(self, x):
        """The normal form's coordinates ``(z, xi)`` of states ``x``, ``(..., n)`` (``z`` first)."""
        return np.concatenate([np.asarray(self.zero_coordinates(x), float), self.xi(x)], axis=-1)

    def _held(self, y):
        """``xi`` of an output held at ``y``: each output at its value, its derivatives 0."""
        y = np.asarray(y, float)
        parts = []
        for i, r in enumerate(self.relative_degree):
            parts.append(y[..., i:i + 1])
            parts.append(np.zeros(y.shape[:-1] + (r - 1,)))
        return np.concatenate(parts, axis=-1)

    def state_of(self, z, xi, *, tol=1e-12, max_iter=30):
        """The state whose coordinates are ``(z, xi)``: Newton's method on ``x -> (z(x), xi(x))``.

        It starts at the plant's state at rest for the output in ``xi`` with the chart's Jacobian there (kept
        per output value: one step is exact for a linear plant), and takes the Jacobian at the iterate after
        three steps that do not converge.

        Raises
        ------
        PlantError
            If the iteration does not converge (the coordinates are not a chart there).
        """
        z = np.asarray(z, float)
        xi = np.asarray(xi, float)
        shape = np.broadcast_shapes(z.shape[:-1], xi.shape[:-1])
        target = np.concatenate([np.broadcast_to(z, shape + z.shape[-1:]), np.broadcast_to(xi, shape + xi.shape[-1:])],
                                axis=-1)
        y = target[..., self.n_z + np.cumsum((0,) + self.relative_degree[:-1])]
        x0, J0 = self._chart_at(y)
        x = np.array(np.broadcast_to(x0, shape + (self.plant.n_states,)), float)
        J = J0
        for it in range(max_iter):
            res = self.coordinates(x) - target
            if np.all(np.abs(res) <= tol * (1.0 + np.abs(target))):
                return x
            if it >= 3:
                J = self._chart_jacobian(x)
            x = x - np.linalg.solve(J, res[..., None])[..., 0]
        raise PlantError(f"{self.plant.name}: the normal-form coordinates (z, xi) could not be inverted near "
                         f"z = {np.asarray(z).reshape(-1)[:4].tolist()} (Newton's method did not converge)")

    def _chart_jacobian(self, x):
        n = self.plant.n_states
        x = np.asarray(x, float)
        return np.stack([_jvp(self.coordinates, x, np.broadcast_to(np.eye(n)[j], x.shape)) for j in range(n)], axis=-1)

    def _chart_at(self, y):
        """The state at rest for output ``y`` and the chart's Jacobian there (cached for one output value)."""
        y = np.asarray(y, float)
        rows = y.reshape(-1, y.shape[-1])
        if not np.all(rows == rows[:1]):
            x0 = self.plant.rest_state(y)
            return x0, self._chart_jacobian(x0)
        key = rows[0].tobytes()
        cache = self.__dict__.setdefault("_charts", {})
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            x0 = np.asarray(self.plant.rest_state(rows[0]), float)
            cache[key] = (x0, self._chart_jacobian(x0))
        return cache[key]

    def check(self, y_star, *, rtol=1e-9):
        """Refuse a set-point where the paper's assumptions fail, naming what fails.

        The relative degree measured at the steady state (:func:`measured_relative_degree`) must be the
        declared one; the decoupling matrix must be invertible (else ``u*`` is not defined); above relative
        degree one the coordinates ``(z, xi)`` must be a chart (their Jacobian invertible).
        """
        y_star = np.asarray(y_star, float)
        x, _ = self.plant.steady_state(y_star)
        measured = measured_relative_degree(self.plant, x, rtol=rtol)
        for i, (got, want) in enumerate(zip(measured, self.relative_degree, strict=True)):
            if got != want:
                name = self.plant.outputs[i].name
                what = "above " + str(len(x)) if got is None else str(got)
                raise PlantError(f"{self.plant.name}: output {name} has relative degree {what} at "
                                 f"y* = {y_star.tolist()} (the input first enters its derivative of that order), "
                                 f"but {self.plant.name}.relative_degree declares {want}"
                                 + ("" if got is None else f"; set relative_degree = {tuple(measured)}"))
        A = self.decoupling(x)
        cond = np.linalg.cond(A)
        if not np.isfinite(cond) or cond > 1 / rtol:
            raise PlantError(f"{self.plant.name}: the decoupling matrix is singular at y* = {y_star.tolist()} "
                             f"(condition number {cond:.3g}); u* = -A^-1 b is not defined there")
        if not self._unit:
            n = self.plant.n_states
            J = np.stack([_jvp(self.coordinates, x, np.eye(n)[j]) for j in range(n)], axis=-1)
            cj = np.linalg.cond(J)
            if not np.isfinite(cj) or cj > 1 / rtol:
                raise PlantError(f"{self.plant.name}: its zero coordinates and the output derivatives are not "
                                 f"independent at y* = {y_star.tolist()} (condition number {cj:.3g}): choose other "
                                 "zero coordinates")
        return True


def _jvp(fun, x, v, rel=1e-3):
    """``(d fun / dx)(x) v`` by the fourth-order central difference along ``v`` (batched; 0 where ``v = 0``).

    The step is ``rel * max(1, |x|) / |v|``; truncation error ``O(rel^4)``, rounding ``O(1e-16 / rel)``.
    """
    x = np.asarray(x, float)
    v = np.broadcast_to(np.asarray(v, float), x.shape)
    vn = np.max(np.abs(v), axis=-1)
    xn = np.max(np.abs(x), axis=-1)
    eps = rel * np.maximum(1.0, xn) / np.where(vn > 0, vn, 1.0)
    d = eps[..., None] * v
    f = [np.asarray(fun(x + k * d), float) for k in (-2, -1, 1, 2)]
    diff = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / 12.0
    tail = (1,) * (diff.ndim - eps.ndim)
    return np.where((vn > 0).reshape(vn.shape + tail), diff / eps.reshape(eps.shape + tail), 0.0)


def measured_relative_degree(plant, x, *, rtol=1e-9):
    """The relative degree of each output at state ``x``, measured: the order of the first derivative the input enters.

    Output ``i`` has relative degree ``k`` at ``x`` when ``L_g L_f^(j) h_i(x)`` vanishes (relative to the
    scale of ``g``) for ``j < k - 1`` and not for ``j = k - 1``.

    Parameters
    ----------
    plant : Plant
    x : array of n floats
        One state.
    rtol : float
        What "vanishes" means, relative to ``max |g(x)|``.

    Returns
    -------
    tuple
        One integer per output, ``None`` where the input enters none of the first ``n`` derivatives.
    """
    x = np.asarray(x, float)
    g = np.asarray(plant.g(x), float)
    if g.ndim == 1:
        g = g[:, None]
    scale = max(float(np.max(np.abs(g))), 1e-300)
    n = plant.n_states
    jf = np.stack([_jvp(plant.f, x, np.eye(n)[j]) for j in range(n)], axis=-1)
    rate = max(float(np.max(np.abs(jf))), 1e-300)  # 1/s: each derivative of the output scales by about this
    out = []
    for i in range(plant.n_outputs):
        def lie(v, k, i=i):
            if k == 0:
                return np.asarray(plant.h(v), float)[..., i]
            return _jvp(lambda w: lie(w, k - 1), v, np.asarray(plant.f(v), float))

        found = None
        for k in range(plant.n_states):
            row = np.array([_jvp(lambda v, k=k: lie(v, k), x, g[:, j]) for j in range(plant.n_inputs)])
            # L_g L_f^k h scales as |g| |df/dx|^k; each level of differencing loses digits (1e-6 beyond the first)
            if np.max(np.abs(row)) > (rtol if k == 0 else 1e-6) * scale * rate ** k:
                found = k + 1
                break
        out.append(found)
    return tuple(out)
