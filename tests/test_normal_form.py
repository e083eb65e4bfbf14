"""The generic normal form (:class:`NumericalNormalForm`) against the four-tank's closed forms, and its refusals.

Two checks of increasing strength:

(a) the generic derivation applied to the same :class:`FourTank` object
    (normal-form coordinates ``(z1, z2, h1, h2)``) reproduces
    :class:`FourTankNormalForm`;
(b) the generic derivation applied to an independently written model of
    the four tank balances in the levels ``(h1, h2, h3, h4)``: its zero
    coordinates are ``(h3, h4)`` and the pumps enter their derivatives, so
    its ``H`` contains ``u*``; the coordinate-free facts (eigenvalues,
    ``u*``, the attack map, the unstable direction) must agree with the
    closed forms through ``h3 = z1 + T2 h2``, ``h4 = z2 + T1 h1``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rzda_compare.four_tank import NOMINAL, P_MINUS, TRUE, FourTank, FourTankNormalForm, FourTankParams
from rzda_compare.numerical_normal_form import NumericalNormalForm, measured_relative_degree
from rzda_compare.plant import Plant, PlantError, Signal
from rzda_compare.van_de_vusse import VDV_NOMINAL, VanDeVusse

SETPOINTS = [(2.0, 2.0), (3.0, 5.0), (5.0, 5.0), (10.0, 10.0), (12.0, 8.0), (15.0, 15.0)]
#: NOMINAL cannot hold (12, 8): its steady voltage u1 would be negative
NOMINAL_INFEASIBLE = (12.0, 8.0)
CASES = [(TRUE, y) for y in SETPOINTS] + [(NOMINAL, y) for y in SETPOINTS if y != NOMINAL_INFEASIBLE]
IDS = [f"{'true' if p is TRUE else 'nominal'}-{y[0]:g},{y[1]:g}" for p, y in CASES]
TOL = 1e-8


class LevelFourTank(Plant):
    """The four-tank process written as the four tank balances, states ``(h1, h2, h3, h4)`` [cm].

    ``A_L h1' = -q1 + q3 + sigma1 k1 u1``, ``A_R h2' = -q2 + q4 + sigma2 k2 u2``,
    ``A_L h3' = -q3 + (1 - sigma2) k2 u2``, ``A_R h4' = -q4 + (1 - sigma1) k1 u1``,
    with ``q_i = a_i sqrt(2 g h_i)`` (``a_L`` for tanks 1, 3; ``a_R`` for 2, 4).
    """

    states = tuple(Signal(f"h{i}", "cm", f"level of tank {i}") for i in range(1, 5))
    inputs = (Signal("u1", "V", "pump 1"), Signal("u2", "V", "pump 2"))
    outputs = (Signal("h1", "cm", "level of tank 1"), Signal("h2", "cm", "level of tank 2"))
    output_index = (0, 1)
    zda_sign = ("h3", -1)

    def __init__(self, params: FourTankParams):
        self.params = params
        self._closed = FourTank(params)
        self.u_min = np.full(2, params.u_min)
        self.u_max = np.full(2, params.u_max)
        self.y_min = np.zeros(2)
        self.y_max = np.full(2, params.height)

    def _q(self, h):
        p = self.params
        h = np.sqrt(np.maximum(np.asarray(h, float), 0.0))
        a = np.array([p.a_L, p.a_R, p.a_L, p.a_R])
        return np.sqrt(2.0 * p.g) * a * h

    def f(self, h):
        p = self.params
        q = self._q(h)
        return np.stack([(-q[..., 0] + q[..., 2]) / p.A_L, (-q[..., 1] + q[..., 3]) / p.A_R,
                         -q[..., 2] / p.A_L, -q[..., 3] / p.A_R], axis=-1)

    def g(self, h):
        p = self.params
        G = np.array([[p.sigma1 * p.k1 / p.A_L, 0.0],
                      [0.0, p.sigma2 * p.k2 / p.A_R],
                      [0.0, (1 - p.sigma2) * p.k2 / p.A_L],
                      [(1 - p.sigma1) * p.k1 / p.A_R, 0.0]])
        return np.broadcast_to(G, np.shape(h)[:-1] + (4, 2))

    def steady_state(self, y_star):
        x, u = self._closed.steady_state(y_star)
        return self._closed.to_levels(x), u


def analytic_level_jacobian(params, h3, h4):
    """d(h3', h4')/d(h3, h4) on {h1, h2 held} with u = u*: by hand from the balances.

    With ``u1* = (q1 - q3) / (sigma1 k1)``, ``u2* = (q2 - q4) / (sigma2 k2)``:
    ``A_L h3' = -q3 + (1 - sigma2) / sigma2 (q2 - q4)``, ``A_R h4' = -q4 + (1 - sigma1) / sigma1 (q1 - q3)``.
    """
    p = params
    dq3 = p.a_L * np.sqrt(2 * p.g) / (2 * np.sqrt(h3))
    dq4 = p.a_R * np.sqrt(2 * p.g) / (2 * np.sqrt(h4))
    r1, r2 = (1 - p.sigma1) / p.sigma1, (1 - p.sigma2) / p.sigma2
    return np.array([[-dq3 / p.A_L, -r2 * dq4 / p.A_L], [-r1 * dq3 / p.A_R, -dq4 / p.A_R]])


def deltas(upper):
    """A few attack offsets that keep both upper tanks non-empty (fractions of their levels)."""
    return [np.array([0.5, -0.3]) * upper, np.array([-0.4, 0.6]) * upper, 0.2 * upper, np.array([0.05, 0.0])]


# --- (a) the generic derivation on the same FourTank object -----------------------------------------------

@pytest.mark.parametrize("params, y", CASES, ids=IDS)
def test_generic_reproduces_the_closed_forms_on_the_same_plant(params, y):
    plant = FourTank(params)
    closed = plant.normal_form()
    assert isinstance(closed, FourTankNormalForm)
    generic = NumericalNormalForm(plant)
    y = np.asarray(y)
    x_star, u_star = plant.steady_state(y)
    z_star = closed.z_star(y)

    np.testing.assert_allclose(generic.z_star(y), z_star, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(generic.u_star(z_star, y), plant.steady_input(y), rtol=TOL, atol=TOL)
    np.testing.assert_allclose(generic.u_star(z_star, y), u_star, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(generic.state(z_star, y), x_star, rtol=0, atol=0)
    np.testing.assert_allclose(generic.H(z_star, y), 0.0, atol=TOL)  # at rest under u*

    upper = plant.to_levels(x_star)[2:]
    for d in deltas(upper):
        z = z_star + d
        np.testing.assert_allclose(generic.H(z, y), closed.H(z, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(generic.u_star(z, y), closed.u_star(z, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(generic.du_star(z, z_star, y), closed.du_star(z, z_star, y), rtol=TOL, atol=TOL)

    ev_g = np.sort_complex(generic.eigenvalues(y))
    ev_c = np.sort_complex(closed.eigenvalues(y))
    np.testing.assert_allclose(ev_g, ev_c, rtol=TOL, atol=TOL)

    if np.max(ev_c.real) > 0:
        np.testing.assert_allclose(generic.unstable_direction(y), closed.unstable_direction(y), atol=TOL)


def _upper_levels(params, y):
    plant = FourTank(params)
    return plant.to_levels(plant.equilibrium(np.asarray(y)))[2:]


#: points where both upper tanks hold more than 0.3 cm (the Jacobian of sqrt is tame there)
JAC_CASES = [(c, i) for c, i in zip(CASES, IDS, strict=True) if np.min(_upper_levels(*c)) > 0.3]


@pytest.mark.parametrize("params, y", [c for c, _ in JAC_CASES], ids=[i for _, i in JAC_CASES])
def test_generic_jacobian_of_u_star_is_the_diagonal_closed_form(params, y):
    plant = FourTank(params)
    closed, generic = plant.normal_form(), NumericalNormalForm(plant)
    y = np.asarray(y)
    z_star = closed.z_star(y)
    upper = plant.to_levels(plant.equilibrium(y))[2:]
    for z in [z_star] + [z_star + d for d in deltas(upper)]:
        J = generic.du_star_dz(z, y)
        assert J.shape == (2, 2)
        np.testing.assert_allclose(J, np.diag(closed.du_star_dz_diag(z, y, margin=0.0)), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(J, closed.du_star_dz(z, y, margin=0.0), rtol=TOL, atol=TOL)
    # batched over points
    zs = np.stack([z_star, z_star + deltas(upper)[0]])
    np.testing.assert_allclose(generic.du_star_dz(zs, y), closed.du_star_dz(zs, y), rtol=TOL, atol=TOL)


def test_infeasible_setpoint_is_refused_by_both():
    plant = FourTank(NOMINAL)
    for nf in (plant.normal_form(), NumericalNormalForm(plant)):
        with pytest.raises(PlantError, match="negative"):
            nf.z_star(np.asarray(NOMINAL_INFEASIBLE))


# --- (b) an independent model in the levels: different coordinates, same facts ------------------------

def test_level_model_is_the_modules_independent_form():
    rng = np.random.default_rng(1)
    for params in (TRUE, NOMINAL):
        lv, ft = LevelFourTank(params), FourTank(params)
        h = rng.uniform(0.1, 20.0, size=(5, 4))
        u = rng.uniform(0.0, 10.0, size=(5, 2))
        np.testing.assert_allclose(lv.rhs(h, u), ft.rhs_levels(h, u), rtol=1e-13, atol=1e-15)
        # and the closed form's states move as the levels do: d(from_levels(h))/dt
        s = ft.from_levels(h)
        T = np.array([[0, -ft.T2, 1, 0], [-ft.T1, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]], float)
        np.testing.assert_allclose(ft.rhs(s, u), lv.rhs(h, u) @ T.T, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("params, y", CASES, ids=IDS)
def test_level_model_agrees_with_the_closed_forms(params, y):
    plant = FourTank(params)
    closed = plant.normal_form()
    levels = LevelFourTank(params)
    generic = levels.normal_form()
    assert type(generic) is NumericalNormalForm
    assert generic.check(y)
    y = np.asarray(y)
    T = np.array([plant.T2 * y[1], plant.T1 * y[0]])  # h_upper = z + T on {h1, h2 = y}

    z_star = closed.z_star(y)
    w_star = generic.z_star(y)
    np.testing.assert_allclose(w_star, z_star + T, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(generic.u_star(w_star, y), plant.steady_input(y), rtol=TOL, atol=TOL)

    # u enters the upper tanks: the level H includes u*, yet equals the closed-form H at corresponding points
    assert np.any(levels.g(generic.state(w_star, y))[2:] != 0)
    for d in deltas(w_star):
        np.testing.assert_allclose(generic.u_star(w_star + d, y), closed.u_star(z_star + d, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(generic.du_star(w_star + d, w_star, y), closed.du_star(z_star + d, z_star, y),
                                   rtol=TOL, atol=TOL)
        np.testing.assert_allclose(generic.H(w_star + d, y), closed.H(z_star + d, y), rtol=TOL, atol=TOL)

    # eigenvalues are coordinate invariant; and both are the hand-derived Jacobian's
    ev_l = np.sort_complex(generic.eigenvalues(y))
    np.testing.assert_allclose(ev_l, np.sort_complex(closed.eigenvalues(y)), rtol=TOL, atol=TOL)
    J = analytic_level_jacobian(params, *w_star)
    np.testing.assert_allclose(ev_l, np.sort_complex(np.linalg.eigvals(J)), rtol=TOL, atol=TOL)

    # the unstable direction, mapped through the coordinate change (identity on {h1, h2 = y}), same sign
    if np.max(ev_l.real) > 0:
        v_l = generic.unstable_direction(y)
        v_c = closed.unstable_direction(y)
        dh = plant.to_levels(np.concatenate([z_star + 1e-3 * v_c, y])) - plant.to_levels(np.concatenate([z_star, y]))
        dh_upper = dh[2:] / np.linalg.norm(dh[2:])
        np.testing.assert_allclose(v_l, dh_upper, atol=TOL)
        np.testing.assert_allclose(v_l, v_c, atol=TOL)
        assert v_l[0] < 0  # zda_sign ("h3", -1): a positive offset lowers h3


# --- refusals -------------------------------------------------------------------------------------------

class DoubleIntegrator(Plant):
    """``x1' = x2``, ``x2' = u``, ``y = x1``: relative degree 2."""

    states = (Signal("pos", "m"), Signal("vel", "m/s"))
    inputs = (Signal("force", "N"),)
    outputs = (Signal("pos", "m"),)
    output_index = (0,)

    def __init__(self):
        self.u_min, self.u_max = np.array([-1.0]), np.array([1.0])
        self.y_min, self.y_max = np.array([-10.0]), np.array([10.0])

    def f(self, x):
        x = np.asarray(x, float)
        return np.stack([x[..., 1], np.zeros_like(x[..., 1])], axis=-1)

    def g(self, x):
        return np.broadcast_to(np.array([[0.0], [1.0]]), np.shape(x)[:-1] + (2, 1))

    def steady_state(self, y_star):
        y = np.asarray(y_star, float)
        return np.stack([y[..., 0], np.zeros_like(y[..., 0])], axis=-1), np.zeros_like(y)


class TwoInputsOneOutput(DoubleIntegrator):
    inputs = (Signal("force", "N"), Signal("brake", "N"))

    def g(self, x):
        return np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0]]), np.shape(x)[:-1] + (2, 2))


class ParallelTanks(Plant):
    """Two outputs, both driven by the same combination of two inputs: ``L_g h`` singular."""

    states = (Signal("a", "cm"), Signal("b", "cm"), Signal("c", "cm"))
    inputs = (Signal("u1", "V"), Signal("u2", "V"))
    outputs = (Signal("a", "cm"), Signal("b", "cm"))
    output_index = (0, 1)

    def f(self, x):
        return -np.asarray(x, float)

    def g(self, x):
        return np.broadcast_to(np.array([[1.0, 1.0], [2.0, 2.0], [0.0, 1.0]]), np.shape(x)[:-1] + (3, 2))

    def steady_state(self, y_star):
        y = np.asarray(y_star, float)
        return np.array([y[0], y[1], 0.0]), np.zeros(2)


def test_an_undeclared_relative_degree_is_refused_naming_the_output_and_the_measured_degree():
    plant = DoubleIntegrator()
    nf = NumericalNormalForm(plant)
    with pytest.raises(PlantError, match=r"output pos has relative degree 2 .*declares 1; set relative_degree = "
                                         r"\(2,\)") as info:
        nf.check([1.0])
    assert "DoubleIntegrator" in str(info.value)


def test_relative_degree_two_without_zero_coordinates_is_refused():
    class Declared(DoubleIntegrator):
        output_index = (0,)
        relative_degree = (2,)

    assert NumericalNormalForm(Declared()).n_z == 0  # no zero dynamics: nothing to name
    class WithZero(Plant):
        states = (Signal("a", ""), Signal("b", ""), Signal("c", ""))
        inputs = (Signal("u", ""),)
        outputs = (Signal("a", ""),)
        output_index = (0,)
        relative_degree = (2,)

    with pytest.raises(PlantError, match=r"relative degree \(2,\).*zero_states or implement"):
        NumericalNormalForm(WithZero())


# --- the Lie-derivative path: relative degree one is its special case -------------------------------------

@pytest.mark.parametrize("plant, y", [(FourTank(TRUE), (10.0, 10.0)), (FourTank(NOMINAL), (5.0, 5.0)),
                                      (FourTank(P_MINUS), (10.0, 10.0)), (VanDeVusse(), (1.117,)),
                                      (VanDeVusse(VDV_NOMINAL), (1.0,))],
                         ids=["four-tank-P+", "four-tank-nominal", "four-tank-P-", "vdv", "vdv-nominal"])
def test_the_lie_derivative_path_at_relative_degree_one_gives_the_shipped_numbers(plant, y):
    shipped, lie = plant.normal_form(), NumericalNormalForm(plant, method="lie")
    y = np.asarray(y)
    z_star = shipped.z_star(y)
    np.testing.assert_allclose(lie.z_star(y), z_star, rtol=TOL, atol=TOL)
    np.testing.assert_allclose(lie.state(z_star, y), shipped.state(z_star, y), rtol=TOL, atol=TOL)
    for z in (z_star, 1.05 * z_star, 0.9 * z_star):
        np.testing.assert_allclose(lie.H(z, y), shipped.H(z, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(lie.u_star(z, y), shipped.u_star(z, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(lie.du_star(z, z_star, y), shipped.du_star(z, z_star, y), rtol=TOL, atol=TOL)
    np.testing.assert_allclose(np.sort_complex(lie.eigenvalues(y)), np.sort_complex(shipped.eigenvalues(y)),
                               rtol=1e-7, atol=TOL)
    assert lie.check(y) and lie.relative_degree == (1,) * plant.n_outputs
    assert measured_relative_degree(plant, plant.equilibrium(y)) == (1,) * plant.n_outputs


class Degree2(Plant):
    """A nonlinear relative-degree-two plant with input in its zero dynamics (Isidori's ``p(z, xi) u``)::

        x1' = x2,   x2' = -x1 + x3 + (1 + x1^2) u,   x3' = x3 - x3^3 / 3 + x1 + sin(x2) / 2 + u / 5,   y = x1.

    Held at ``y``: ``x2 = 0``, ``u* = (y - z) / (1 + y^2)``, ``z' = z - z^3/3 + y + u*/5`` (``z = x3``).
    """

    states = (Signal("x1", ""), Signal("x2", ""), Signal("x3", ""))
    inputs = (Signal("u", ""),)
    outputs = (Signal("x1", ""),)
    output_index = (0,)
    relative_degree = (2,)
    zero_states = (2,)

    def __init__(self):
        self.u_min, self.u_max = np.array([-np.inf]), np.array([np.inf])
        self.y_min, self.y_max = np.array([-3.0]), np.array([3.0])

    def f(self, x):
        x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
        return np.stack([x2, -x1 + x3, x3 - x3 ** 3 / 3 + x1 + 0.5 * np.sin(x2)], axis=-1)

    def g(self, x):
        x1 = x[..., 0]
        return np.stack([np.zeros_like(x1), 1 + x1 ** 2, np.full_like(x1, 0.2)], axis=-1)[..., None]

    @staticmethod
    def closed_H(z, y):
        return z - z ** 3 / 3 + y + 0.2 * (y - z) / (1 + y ** 2)

    def steady_state(self, y_star):
        y = np.asarray(y_star, float)[..., 0]
        z = np.vectorize(lambda v: brentq(lambda w: self.closed_H(w, v), 0.5, 5.0))(y)
        return np.stack([y, np.zeros_like(y), z], axis=-1), ((y - z) / (1 + y ** 2))[..., None]


@pytest.mark.parametrize("y", [0.0, 0.5, 1.0])
def test_relative_degree_two_matches_the_closed_form(y):
    plant = Degree2()
    nf = plant.normal_form()
    Y = np.array([y])
    assert nf.check(Y) and nf.n_z == 1 and measured_relative_degree(plant, plant.equilibrium(Y)) == (2,)
    for z in (-1.0, 0.3, 1.7):
        np.testing.assert_allclose(nf.H(np.array([z]), Y), Degree2.closed_H(z, y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(nf.u_star(np.array([z]), Y), (y - z) / (1 + y * y), rtol=TOL, atol=TOL)
        np.testing.assert_allclose(nf.state(np.array([z]), Y), [y, 0.0, z], atol=TOL)
    zs = plant.equilibrium(Y)[2]
    np.testing.assert_allclose(nf.eigenvalues(Y), 1 - zs ** 2 - 0.2 / (1 + y * y), rtol=1e-7)
    batch = np.array([[-1.0], [0.3], [1.7]])  # batched over leading axes like every map
    np.testing.assert_allclose(nf.H(batch, Y)[:, 0], Degree2.closed_H(batch[:, 0], y), rtol=TOL, atol=TOL)


def test_relative_degree_two_zero_dynamics_agree_with_solve_ivp_on_the_plant():
    """The plant under u*(x) from a state on the zero manifold stays there, and its z follows z' = H(z, y*)."""
    plant = Degree2()
    nf = plant.normal_form()
    Y = np.array([0.5])
    z0 = plant.equilibrium(Y)[2] - 0.4
    x0 = nf.state(np.array([z0]), Y)

    def closed_loop(t, x):
        return plant.dynamics(x, nf.u_star_at(x))

    full = solve_ivp(closed_loop, (0.0, 3.0), x0, rtol=1e-11, atol=1e-12, dense_output=True)
    zero = solve_ivp(lambda t, z: nf.H(z, Y), (0.0, 3.0), [z0], rtol=1e-11, atol=1e-12, dense_output=True)
    t = np.linspace(0.0, 3.0, 31)
    xs = full.sol(t)
    np.testing.assert_allclose(xs[0], 0.5, atol=1e-7)  # the output held
    np.testing.assert_allclose(xs[1], 0.0, atol=1e-7)  # and its derivative
    np.testing.assert_allclose(xs[2], zero.sol(t)[0], rtol=1e-7, atol=1e-8)
    closed = solve_ivp(lambda t, z: Degree2.closed_H(z, 0.5), (0.0, 3.0), [z0], rtol=1e-11, atol=1e-12,
                       dense_output=True)
    np.testing.assert_allclose(zero.sol(t)[0], closed.sol(t)[0], rtol=1e-7, atol=1e-8)


def test_non_square_plant_is_refused():
    with pytest.raises(PlantError, match=r"2 input\(s\) and 1 output\(s\).*square"):
        NumericalNormalForm(TwoInputsOneOutput())
    with pytest.raises(PlantError, match="square"):
        TwoInputsOneOutput().normal_form()


def test_singular_decoupling_matrix_is_refused():
    with pytest.raises(PlantError, match="singular"):
        NumericalNormalForm(ParallelTanks()).check([1.0, 2.0])


def test_outputs_that_are_not_states_are_refused():
    class NoIndex(DoubleIntegrator):
        output_index = None

    with pytest.raises(PlantError, match="output_index"):
        NumericalNormalForm(NoIndex())


def test_minimum_phase_p_minus_has_no_unstable_direction():
    y = np.array([10.0, 10.0])
    plant = FourTank(P_MINUS)
    for nf in (plant.normal_form(), NumericalNormalForm(plant), LevelFourTank(P_MINUS).normal_form()):
        ev = nf.eigenvalues(y)
        assert np.all(ev.real < 0), ev
        with pytest.raises(PlantError, match="minimum phase"):
            nf.unstable_direction(y)
    # the hand-derived Jacobian agrees: both eigenvalues negative
    w = LevelFourTank(P_MINUS).normal_form().z_star(y)
    assert np.all(np.linalg.eigvals(analytic_level_jacobian(P_MINUS, *w)).real < 0)


def test_the_numerical_normal_form_under_its_old_module_is_found_with_a_deprecation_warning():
    import rzda_compare.normal_form as old

    with pytest.warns(DeprecationWarning, match="moved to rzda_compare.numerical_normal_form"):
        assert old.NumericalNormalForm is NumericalNormalForm
    with pytest.warns(DeprecationWarning):
        assert old.measured_relative_degree is measured_relative_degree
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        old.nothing  # noqa: B018
