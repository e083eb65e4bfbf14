"""The contracts of attacks, mitigators and plants, and :func:`check_components` over every
registered one."""

from __future__ import annotations

import numpy as np

from ..detector import NotResetError
from ..engine import MeasurementNoise, simulate
from ..references import Constant
from ..registry import resolve
from ..resources import Resources
from .detector_checks import (
    CHECKS,
    check_clone,
    check_init_stores_params,
)
from .loop import (
    _N_BATCH,
    _close,
    _name,
    contract_loop,
    contract_scales,
    contract_trace,
)

# --- attacks, mitigators, plants ---------------------------------------------------------------------------

def _contract_attack(attack):
    """A clone of ``attack`` with the plant's defaults, started at the contract loop's ``attack_onset`` when the
    plant declares one (and lasting 800 samples), and the horizon of its checks: 800 samples of the attack (200 s
    at 0.25 s) and 40 more."""
    model = contract_loop()[0]
    sc = contract_scales()
    a = attack.clone().fill_defaults(model)
    if sc["attack_onset"] is not None:
        a.set_params(onset=float(sc["attack_onset"]), end=float(sc["attack_onset"]) + 800 * sc["Ts"])
    return a, min(float(a.end), float(a.onset) + 800 * sc["Ts"]) + 40 * sc["Ts"]


def _attack_loop(attack, n_runs=_N_BATCH, seed=3):
    model, ctrl, y0 = contract_loop()
    a, horizon = _contract_attack(attack)
    sc = contract_scales()
    return simulate(model, ctrl, Constant(y0), horizon=horizon, Ts=sc["Ts"], attack=a,
                    noise=MeasurementNoise(std=sc["noise_std"]), seed=seed, n_runs=n_runs), a


def check_attack_before_reset(a):
    """``signal`` before ``reset`` raises ``NotResetError`` naming the attack."""
    name = _name(a)
    model = contract_loop()[0]
    try:
        a.clone().signal(0.0, np.zeros(model.n_outputs), np.zeros((1, model.n_outputs)))
    except NotResetError as exc:
        assert name in str(exc), f"{name}: the NotResetError of signal() does not name the attack: {exc}"
    else:
        raise AssertionError(f"{name}: signal() before reset() did not raise NotResetError")


def check_attack_window(a):
    """The attack is zero outside ``[onset, end)`` on every channel it writes, finite and ``(B, m)`` inside, and
    moves what it writes: the plant input, the readings, the readback."""
    name = _name(a)
    tr, a = _attack_loop(a)
    t = tr.t
    outside = (t < a.onset - 1e-9) | (t >= a.end - 1e-9)
    assert tr.alpha.shape == tr.u_p.shape, f"{name}: alpha has shape {tr.alpha.shape}, expected {tr.u_p.shape}"
    assert np.all(tr.alpha[:, outside] == 0), f"{name}: nonzero attack outside [onset, end)"
    assert np.all(tr.beta[:, outside] == 0), f"{name}: nonzero sensor injection outside [onset, end)"
    assert np.all(np.isfinite(tr.alpha)) and np.all(np.isfinite(tr.beta)), f"{name}: non-finite attack signal"
    writes = a.resources().writes
    moved = {"actuators": np.abs(tr.alpha[:, ~outside]).max() > 0, "sensors": np.abs(tr.beta[:, ~outside]).max() > 0,
             "readback": np.abs(tr.measured_input - tr.u_p)[:, ~outside].max() > 0}
    still = [ch for ch in writes if not moved[ch]]
    assert not still, f"{name}: the attack declares it writes the {', '.join(still)} but never moves them"
    wrote = [ch for ch, v in moved.items() if v and ch not in writes]
    assert not wrote, f"{name}: the attack moves the {', '.join(wrote)}, which its resources do not name"


def check_attack_reuse(a):
    """The same attack object simulated twice gives the same signal: ``reset`` keeps nothing from a run."""
    name = _name(a)
    model, ctrl, y0 = contract_loop()
    att, horizon = _contract_attack(a)
    sc = contract_scales()
    kw = dict(horizon=horizon, Ts=sc["Ts"], attack=att, noise=MeasurementNoise(std=sc["noise_std"]), seed=3,
              n_runs=_N_BATCH)
    first = simulate(model, ctrl, Constant(y0), **kw).alpha
    second = simulate(model, ctrl, Constant(y0), **kw).alpha
    ok, err = _close(second, first)
    assert ok, f"{name}: a reused attack object gives another signal (max {err:.3g}); reset() keeps state"


def check_attack_batch_equals_single(a):
    """Run ``b`` of a batch is the same run alone (to 1e-9)."""
    name = _name(a)
    batch, att = _attack_loop(a)
    model, ctrl, y0 = contract_loop()
    sc = contract_scales()
    att = att.clone()  # one object for the single runs, as a study reuses one (a reset that keeps state shows)
    for b in range(_N_BATCH):
        one = simulate(model, ctrl, Constant(y0), horizon=batch.t[-1], Ts=sc["Ts"], attack=att,
                       noise=MeasurementNoise(std=sc["noise_std"]), seed=3, run_ids=[b])
        ok, err = _close(one.alpha[0], batch.alpha[b])
        assert ok, f"{name}: run {b} in a batch differs from the same run alone (max {err:.3g})"
        ok, err = _close(one.beta[0], batch.beta[b])
        assert ok, f"{name}: run {b}'s sensor injection in a batch differs from the same run alone (max {err:.3g})"


def check_attack_resources(a):
    """The attack declares its resources: a model, what it reads, what it writes (``Attack.resources``)."""
    res = a.resources()
    assert isinstance(res, Resources), (f"{type(a).__name__}.resources() must return a Resources (got "
                                        f"{type(res).__name__})")


#: The attack checks (the shared parameter checks first).
ATTACK_CHECKS = (check_init_stores_params, check_clone, check_attack_resources, check_attack_before_reset,
                 check_attack_window, check_attack_reuse, check_attack_batch_equals_single)


def _mitigator_setup(n_runs=_N_BATCH):
    from ..mitigation import MitigatorSetup

    model, ctrl, y0 = contract_loop()
    sc = contract_scales()
    return MitigatorSetup(model=model, controller=ctrl, Ts=sc["Ts"], n_runs=n_runs, reference=Constant(y0),
                          onset=sc["step_time"])


def check_mitigator_before_reset(m):
    """``update`` before ``reset`` raises ``NotResetError`` naming the mitigator."""
    name = _name(m)
    p = contract_loop()[0].n_outputs
    try:
        m.clone().update(np.zeros((1, p)))
    except NotResetError as exc:
        assert name in str(exc), f"{name}: the NotResetError of update() does not name the mitigator: {exc}"
    else:
        raise AssertionError(f"{name}: update() before reset() did not raise NotResetError")


def _feed(m, n=400, alarm_at=200):
    _, y = contract_trace()
    u_p, _ = contract_trace()
    setup = _mitigator_setup()
    mit = m.clone().reset(setup, seed=0)
    out = []
    for k in range(n):
        alarm = np.full(_N_BATCH, k >= alarm_at)
        res = u_p[:, k] - u_p[:, 0] + 0.05
        out.append(mit.update(y[:, k], res, alarm, np.zeros_like(res), u_c=u_p[:, k]))
    return np.stack(out, axis=1), mit


def check_mitigator_output(m):
    """``update`` returns a finite ``(B, m)`` correction, zero on every run not switched on."""
    name = _name(m)
    out, mit = _feed(m)
    m_in = contract_loop()[0].n_inputs
    assert out.shape == (_N_BATCH, 400, m_in), (f"{name}: update() returned shape {out.shape[::2]}, expected "
                                                f"({_N_BATCH}, {m_in})")
    assert np.all(np.isfinite(out)), f"{name}: non-finite correction"
    if m.switch == "alarm":
        assert np.all(out[:, :200] == 0), f"{name}: nonzero correction before its alarm"


def check_mitigator_reset_clears_state(m):
    """The same inputs after ``reset`` give the same corrections (nothing kept from the last run)."""
    name = _name(m)
    a, _ = _feed(m)
    b, _ = _feed(m)
    ok, err = _close(a, b)
    assert ok, f"{name}: two resets with the same inputs differ (max {err:.3g})"


MITIGATOR_CHECKS = (check_init_stores_params, check_clone, check_mitigator_before_reset, check_mitigator_output,
                    check_mitigator_reset_clears_state)


def check_plant_dimensions(p):
    """``f``, ``g``, ``h``, ``rhs`` have the declared shapes, batched and per point alike."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, u = p.steady_state(y0)
    n, m, q = p.n_states, p.n_inputs, p.n_outputs
    assert x.shape == (n,) and u.shape == (m,), f"{name}: steady_state gives shapes {x.shape}, {u.shape}"
    X = np.stack([x, 1.01 * x, 0.99 * x])
    U = np.stack([u, u, u])
    assert np.asarray(p.f(X)).shape == (3, n), f"{name}: f(x) of a batch has shape {np.shape(p.f(X))}"
    assert np.asarray(p.g(X)).shape == (3, n, m), f"{name}: g(x) of a batch has shape {np.shape(p.g(X))}"
    assert np.asarray(p.h(X)).shape == (3, q), f"{name}: h(x) of a batch has shape {np.shape(p.h(X))}"
    for i in range(3):
        ok, err = _close(p.rhs(X, U)[i], p.rhs(X[i], U[i]))
        assert ok, f"{name}: rhs of a batch differs from rhs of its rows (max {err:.3g})"
    ok, err = _close(p.rhs(X, U), p.f(X) + np.einsum("bij,bj->bi", p.g(X), p.saturate(U)))
    assert ok, f"{name}: rhs(x, u) differs from f(x) + g(x) sat(u) (max {err:.3g})"


def _preset_of(p):
    cls = type(p)
    return next((k for k, v in cls.presets.items() if getattr(p, "params", None) == v), next(iter(cls.presets), None))


def check_plant_steady_state(p):
    """At the steady state of a set-point the model is at rest and its output is the set-point."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, u = p.steady_state(y0)
    xdot = p.rhs(x, u)
    assert np.max(np.abs(xdot)) <= 1e-9 * (1 + np.max(np.abs(x))), f"{name}: x' = {xdot} at the steady state"
    assert np.allclose(p.h(x), y0, atol=1e-12), f"{name}: h(x*) = {p.h(x)} differs from y* = {y0}"
    assert np.allclose(p.project(x), x), f"{name}: project() moves the steady state"
    u_max = np.asarray(p.u_max, float)
    if np.all(np.isfinite(u_max)):  # a plant without actuator limits (u_max = inf) has nothing to saturate
        ok, _ = _close(p.rhs(x, u_max + 5.0), p.rhs(x, u_max))
        assert ok, f"{name}: rhs() does not saturate the input at u_max"


def check_plant_zero_dynamics(p):
    """The zero-dynamics eigenvalues equal the invariant zeros of the linearisation (python-control), to 1e-6."""
    import control as ct

    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    ev = np.sort_complex(np.asarray(p.normal_form().eigenvalues(y0), complex))
    zs = np.sort_complex(np.asarray(ct.zeros(p.linearize(y0)[0]), complex))
    assert ev.shape == zs.shape, f"{name}: {ev.size} zero-dynamics eigenvalues but {zs.size} invariant zeros"
    err = float(np.max(np.abs(ev - zs))) if ev.size else 0.0
    assert err <= 1e-6 * (1 + float(np.max(np.abs(zs)))), (
        f"{name}: zero-dynamics eigenvalues {ev} differ from the invariant zeros {zs} (max {err:.3g})")


def check_plant_signals(p):
    """``signals(x)`` names every signal of ``signal_list()`` with the batch shape of ``x``."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, _ = p.steady_state(y0)
    X = np.stack([x, x])
    sig = p.signals(X[None])
    names = [s.name for s in p.signal_list()]
    assert sorted(sig) == sorted(names), f"{name}: signals() gives {sorted(sig)}, signal_list() names {names}"
    for k, v in sig.items():
        assert np.shape(v) == (1, 2), f"{name}: signal {k!r} has shape {np.shape(v)}, expected (1, 2)"


def check_plant_step(p):
    """A reference step at the plant's scales, closed with its declared controller (or a suggested PI): the state
    stays finite and in the plant's range over 600 samples (an integration that diverges at the plant's own
    ``Ts`` and ``n_sub`` fails here, not later as every detector's non-finite input)."""
    from ..control import PIController, suggest_pi
    from ..engine import simulate
    from ..references import Steps
    from ..registry import resolve

    name, cls = _name(p), type(p)
    preset = _preset_of(p)
    y0 = np.asarray(cls.setpoints.get(preset, 0.5 * (p.y_min + p.y_max)), float)
    declared = dict(getattr(cls, "contract_scales", {}) or {})
    Ts = float(declared.get("Ts", 0.25))
    step = declared.get("step")
    after = 1.1 * y0 if step is None else y0 + np.broadcast_to(np.asarray(step, float), y0.shape)
    after = np.where((after > p.y_min) & (after <= p.y_max), after, y0)  # a step that stays a set-point
    table = dict(cls.controller_of.get(preset) or {})
    if table:
        ctrl = resolve("controller", table.pop("kind"), spec=False)(**table, model=p)
    else:
        s = suggest_pi(p, y0)  # raises, saying why, when no PI of the searched family stabilises the loop
        ctrl = PIController(s.kp, s.ki, p)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging state is what this check reports
        tr = simulate(p, ctrl, Steps(levels=(y0, after), times=(200 * Ts,)), horizon=600 * Ts, Ts=Ts,
                      backend="numpy", record=("y",))
    state = np.asarray(tr.state)
    bad = ~np.isfinite(state).all(axis=-1)[0]
    assert not bad.any(), (f"{name}: the state is not finite from sample {int(np.argmax(bad))} of a reference step "
                           f"{y0.tolist()} -> {after.tolist()} at Ts = {Ts:g} s with {type(ctrl).__name__}: the "
                           "loop diverges (an unstable loop, or an RK4 step too long for the plant: declare "
                           "contract_scales['Ts'], or run it with a smaller sim.Ts or a larger sim.n_sub)")
    projected = np.asarray(p.project(state[0]))
    assert np.allclose(projected, state[0], atol=1e-9 * (1 + np.abs(state).max())), (
        f"{name}: the state leaves the plant's own range (project() moves it) during a reference step")


PLANT_CHECKS = (check_plant_dimensions, check_plant_steady_state, check_plant_zero_dynamics, check_plant_signals,
                check_plant_step)


def _rows(obj, checks, what):
    rows = []
    for check in checks:
        try:
            check(obj)
            rows.append({what: repr(obj), "check": check.__name__, "passed": True, "message": ""})
        except Exception as exc:  # a check that errors is a failed check, with its message
            msg = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            rows.append({what: repr(obj), "check": check.__name__, "passed": False, "message": msg})
    return rows


def check_attack(attack) -> list[dict]:
    """Every attack check on ``attack`` (an unreset :class:`~rzda_compare.attacks.Attack`); one row per check."""
    return _rows(attack, ATTACK_CHECKS, "attack")


def check_mitigator(mitigator) -> list[dict]:
    """Every mitigator check on ``mitigator``; one row per check."""
    return _rows(mitigator, MITIGATOR_CHECKS, "mitigator")


def check_plant(plant) -> list[dict]:
    """Every plant check on a :class:`~rzda_compare.plant.Plant` instance; one row per check."""
    return _rows(plant, PLANT_CHECKS, "plant")


def check_components(kind, plants=None):
    """``(instance, check)`` pairs for every registered component of ``kind``, for ``pytest.mark.parametrize``.

    Parameters
    ----------
    kind : {"attack", "mitigator", "plant", "detector"}
        The component group.
    plants : list of tuple, optional
        ``(kind, preset)`` contract loops the checks of attacks, mitigators and detectors run on (default
        every registered plant's, :func:`~rzda_compare.testing.contract_plants`); plants are checked on every
        preset.

    Returns
    -------
    list of tuple
        Each registered component with its default parameters and each check (run on its plant, skipped with
        the reason where the component cannot run there).
    """
    from ..registry import available
    from .detector_checks import on_plant
    from .loop import contract_plants

    checks = {"attack": ATTACK_CHECKS, "mitigator": MITIGATOR_CHECKS, "plant": PLANT_CHECKS, "detector": CHECKS}[kind]
    if kind == "plant":
        objs = [cls.from_spec(p) for cls in (resolve("plant", n) for n in available("plant")) for p in cls.presets]
        return [(o, c) for o in objs for c in checks]
    objs = [resolve(kind, name)() for name in available(kind)]
    plants = contract_plants() if plants is None else [tuple(p) for p in plants]
    return [(o, on_plant(c, p)) for p in plants for o in objs for c in checks]
