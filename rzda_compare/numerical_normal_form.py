"""The normal form of any square control-affine plant, derived numerically (:class:`NumericalNormalForm`), and the
measured relative degree: the Lie derivatives by central differences of :mod:`rzda_compare.normal_form`'s
definitions (the accuracy is stated there)."""

from __future__ import annotations

import numpy as np

from .base import PlantError
from .normal_form import NormalForm

__all__ = ["NumericalNormalForm", "measured_relative_degree"]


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
