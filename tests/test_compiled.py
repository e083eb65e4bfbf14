"""The compiled back end: tracing a plant's numpy code, the generated kernels, and agreement with numpy.

Tolerances: the plant's traced functions, the engine's state and the
input-residual detectors round like numpy (each numpy operation is one
scalar operation in the same order), so they are compared bit for bit or to
1e-12; matrix products and sums may add in another order (1e-9).  The UKF
is compared without measurement noise: with noise its recursion amplifies
round-off on either back end (``benchmarks/bench_study.py``).
"""

import pickle
import warnings

import numpy as np
import pytest
from test_normal_form import LevelFourTank

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.attacks import rk4_autonomous
from rzda_compare.compiled import (
    CompiledFallbackWarning,
    Flow,
    PlantKernels,
    TraceError,
    cache_dir,
    check_backend,
    plant_flow,
)
from rzda_compare.compiled.trace import trace
from rzda_compare.detector import DetectorSetup
from rzda_compare.disturbances import ActuatorDrift, ProcessDisturbance
from rzda_compare.registry import make_detector
from rzda_compare.van_de_vusse import VanDeVusse

ALARM = rc.AlarmRule(window=(400.0, 700.0), floor=0.05)  # the four-tank's in-loop alarm

PLANT, NOMINAL = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
CTRL = ft.paper_pi(NOMINAL)
RNG = np.random.default_rng(7)


def _states(n, size=64, low=-2.0, high=15.0):
    return RNG.uniform(low, high, (size, n))


def _eval(traced, *args):
    """Run a traced function's source with numpy scalars (no compiler): the printed code is what it traced."""
    ns = {"np": np}
    exec(traced.source, ns)
    out = np.empty(traced.n_out)
    ns[traced.name](*args, traced.consts, out)
    return out


@pytest.mark.parametrize("plant", [PLANT, VanDeVusse(), LevelFourTank(ft.TRUE)], ids=lambda p: p.name)
def test_the_traced_rhs_projection_and_output_equal_numpy_bit_for_bit(plant):
    n, m = plant.n_states, plant.n_inputs
    rhs = trace(plant.rhs, (("x", n), ("u", m)), "rhs")
    proj = trace(plant.project, (("x", n),), "proj")
    out = trace(plant.output, (("x", n),), "out")
    for x, u in zip(_states(n, 32), RNG.uniform(-1.0, 12.0, (32, m)), strict=True):
        assert np.array_equal(_eval(rhs, x, u), plant.rhs(x, u))
        assert np.array_equal(_eval(proj, x), plant.project(x))
        assert np.array_equal(_eval(out, x), plant.output(x))


def test_parameters_are_constants_at_run_time_so_one_class_shares_its_code():
    a, b = trace(PLANT.rhs, (("x", 4), ("u", 2))), trace(NOMINAL.rhs, (("x", 4), ("u", 2)))
    assert a.source == b.source and not np.array_equal(a.consts, b.consts)


def test_a_python_branch_on_a_state_value_is_refused_with_the_reason():
    def branchy(x, u):
        return x * 2 if x[0] > 0 else x

    with pytest.raises(TraceError, match="np.where"):
        trace(branchy, (("x", 2), ("u", 1)))
    import math

    with pytest.raises(TraceError, match="math function"):
        trace(lambda x, u: np.stack([math.sqrt(x[0]), x[1]]), (("x", 2), ("u", 1)))


def test_np_where_and_clip_are_traced_with_numpys_nan_rules():
    def f(x, u):
        return np.stack([np.where(x[0] > 1.0, x[0], -x[1]), np.clip(x[1], 0.0, 2.0), np.maximum(x[0], x[1])])

    t = trace(f, (("x", 2), ("u", 0)))
    for x in [np.array([3.0, -1.0]), np.array([0.5, 5.0]), np.array([np.nan, 1.0]), np.array([1.0, np.nan])]:
        np.testing.assert_array_equal(_eval(t, x, np.zeros(0)), f(x, None))


@pytest.mark.parametrize("plant", [PLANT, VanDeVusse(), LevelFourTank(ft.TRUE)], ids=lambda p: p.name)
def test_the_compiled_rk4_step_equals_rk4_autonomous(plant):
    n, m = plant.n_states, plant.n_inputs
    x, u = np.abs(_states(n, 50)), RNG.uniform(0.0, 10.0, (50, m))
    flow = Flow(plant.rhs, n, m, plant.project)
    want = rk4_autonomous(lambda s: plant.rhs(s, u), x, 0.125, 2, plant.project)
    np.testing.assert_allclose(flow.step(x, u, 0.125, 2), want, rtol=1e-13, atol=1e-13)


def test_a_kernel_is_written_once_to_the_cache_and_loaded_once_per_process():
    a, b = PlantKernels(PLANT), PlantKernels(NOMINAL)
    law = CTRL.law_kernel(0.25)
    assert a.module_for(law) is b.module_for(law)
    files = list(cache_dir().glob("rzda_kernel_*.py"))
    assert any(f.read_text().endswith(a.source_for(law)) for f in files)


def test_compiled_objects_pickle_without_their_module():
    flow = plant_flow(PLANT)
    twin = pickle.loads(pickle.dumps(flow))
    x, u = np.abs(_states(4, 5)), np.full((5, 2), 3.0)
    np.testing.assert_array_equal(twin.step(x, u, 0.25, 1), flow.step(x, u, 0.25, 1))
    pickle.loads(pickle.dumps(PLANT))


def _sim(backend, **kw):
    kw.setdefault("attack", rc.RobustZDA(onset=300.0, end=500.0, delta0=0.05))
    return rc.simulate(PLANT, CTRL, rc.Steps([10.0, 8.0], [200.0]), horizon=600.0, n_runs=4, seed=3,
                       noise=rc.MeasurementNoise(std=0.1), backend=backend, **kw)


def test_the_whole_loop_kernel_reproduces_the_numpy_engine_bit_for_bit():
    a, b = _sim("numpy"), _sim("compiled")
    for name in ("state", "y", "u_c", "u_p", "alpha"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    np.testing.assert_array_equal(b.events["emptied_time"], a.events["emptied_time"])


def test_the_sample_loop_with_an_in_loop_detector_and_mitigator_is_numpys_bit_for_bit():
    """The in-loop detector runs one sample of its compiled loop per sample: the paper's scenarios give the same
    bytes on both back ends (the feedforward's 2 x 2 product is written out, not handed to BLAS)."""
    kw = dict(detector=make_detector("nominal_residual"), alarm=rc.AlarmRule(window=(100.0, 300.0), floor=0.05),
              mitigator=rc.NNRecovery())
    a, b = _sim("numpy", **kw), _sim("compiled", **kw)
    for name in ("state", "y", "u_p", "z_r", "residual", "alarm"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    np.testing.assert_array_equal(b.extra["u_mc"], a.extra["u_mc"])


@pytest.mark.parametrize("name,kw", [("nominal_residual", {}),
                                     ("augmented_observer", {"measure": ["h3", "h4"], "noise_std": 0.1})])
def test_an_in_loop_detector_that_switches_nothing_runs_after_the_whole_loop_with_the_sample_loops_numbers(name, kw):
    """Without a mitigator the loop runs as one compiled kernel and the in-loop detector after it, sample by
    sample: numpy's sample loop bit for bit (residuals, the published u_mc and y_model, extra measurements), and
    only the asked arrays kept."""
    import rzda_compare.engine.loop as loop

    a = _sim("numpy", detector=make_detector(name, **kw))
    calls = []
    orig = loop._passive_detector
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loop, "_passive_detector", lambda *args: calls.append(1) or orig(*args))
        import rzda_compare.engine.run as run

        mp.setattr(run, "_passive_detector", loop._passive_detector)
        b = _sim("compiled", detector=make_detector(name, **kw))
        c = _sim("compiled", detector=make_detector(name, **kw), record=("residual",))
    assert len(calls) == 2  # the passive path ran (not the sample loop)
    for f in ("state", "y", "u_p", "u_c", "alpha", "residual", "alarm"):
        np.testing.assert_array_equal(getattr(b, f), getattr(a, f), err_msg=f)
    assert set(b.extra) == set(a.extra)
    for k in a.extra:
        np.testing.assert_array_equal(b.extra[k], a.extra[k], err_msg=k)
    np.testing.assert_array_equal(c.residual, a.residual)
    assert c.y is None and c.u_p is None and c.extra == {}


def test_record_keeps_only_what_is_asked_and_refuses_unknown_names():
    tr = _sim("compiled", record=("y", "u_p"))
    assert tr.u_c is None and tr.alpha is None and tr.residual is None and tr.alarm is None
    assert tr.y.shape == tr.u_p.shape == (4, 2401, 2) and tr.state.shape == (4, 2401, 4)
    assert set(tr.signals) == {"h1", "h2", "h3", "h4"}
    tr.run(0).to_pandas()
    with pytest.raises(ValueError, match=r"record: unknown array\(s\) \['u'\]"):
        _sim("compiled", record=("u",))


def test_an_unknown_backend_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="backend must be one of 'compiled', 'numpy'"):
        check_backend("numba")
    with pytest.raises(ValueError, match="DetectorSetup.backend"):
        DetectorSetup(model=NOMINAL, controller=CTRL, backend="fast")


def _trace(noise):
    return rc.simulate(PLANT, CTRL, rc.Constant(10.0), attack=rc.RobustZDA(onset=300.0, end=500.0),
                       horizon=600.0, n_runs=3, noise=rc.MeasurementNoise(std=noise), record=("y", "u_p"))


@pytest.mark.parametrize("name,kw,noise,tol", [
    ("nominal_residual", {}, 0.1, 1e-11), ("nominal_residual", {"saturate": False}, 0.1, 1e-11),
    ("linear_zda_filter", {}, 0.1, 1e-9), ("linear_zda_filter", {"project": True}, 0.1, 1e-9),
    ("luenberger", {}, 0.1, 1e-9), ("controller_replica", {}, 0.1, 0.0),
    ("ukf", {}, 0.0, 1e-8), ("ukf", {"normalize": False}, 0.0, 1e-8),
    ("disturbance_observer", {}, 0.1, 1e-9), ("disturbance_observer", {"saturate": False}, 0.1, 1e-9),
    ("nominal_reference", {}, 0.1, 1e-11), ("input_drift", {}, 0.1, 0.0), ("zero_dynamics_growth", {}, 0.1, 0.0),
    ("data_driven", {}, 0.1, 0.0), ("data_driven", {"input_lags": 0}, 0.1, 0.0)])
def test_compiled_detectors_agree_with_their_numpy_path_also_when_continued(name, kw, noise, tol):
    tr = _trace(noise)
    out = {}
    for backend in ("numpy", "compiled"):
        d = make_detector(name, **kw)
        d.reset(DetectorSetup(model=NOMINAL, controller=CTRL, n_runs=3, backend=backend,
                              reference=rc.Constant(10.0),
                              commissioning={"t": tr.t[:800], "u_p": tr.u_p[0, :800], "y": tr.y[0, :800]}))
        half = 1000
        out[backend] = np.concatenate([d.run(tr.u_p[:, :half], tr.y[:, :half]),
                                       d.run(tr.u_p[:, half:], tr.y[:, half:])], axis=1)
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=tol)


def test_the_nominal_loop_kernel_needs_a_controller_with_a_law_kernel():
    from rzda_compare.detectors.nominal_residual_kernel import NominalLoopKernel

    windup = rc.PIController(kp=CTRL.kp, ki=CTRL.ki, model=NOMINAL, anti_windup="conditional")
    assert windup.law_kernel(0.25) is None
    for ctrl in (windup, object()):
        with pytest.raises(TraceError, match="law kernel"):
            NominalLoopKernel(NOMINAL, ctrl, Ts=0.25)


class _Branchy(LevelFourTank):
    """The same plant with a Python branch in its drift: it cannot be traced."""

    def f(self, h):
        if float(np.asarray(h)[..., 0].ravel()[0]) < -1e9:  # never taken
            return h
        return super().f(h)


def test_a_plant_that_cannot_be_traced_runs_on_numpy_with_one_warning():
    plant = _Branchy(ft.TRUE)
    ctrl = ft.paper_pi(LevelFourTank(ft.NOMINAL))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        b = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=50.0, n_runs=2, backend="compiled")
    msgs = [str(w.message) for w in caught if issubclass(w.category, CompiledFallbackWarning)]
    assert msgs and "float() or a math function" in msgs[0]
    a = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=50.0, n_runs=2, backend="numpy")
    np.testing.assert_array_equal(a.state, b.state)


@pytest.mark.parametrize("norm", ["channel", "frobenius"])
def test_the_nn_recoverys_compiled_weight_flow_equals_numpy_bit_for_bit(norm):
    out = {}
    for backend in ("numpy", "compiled"):
        m = rc.NNRecovery(norm=norm, variant="pi_aware")
        tr = rc.simulate(PLANT, CTRL, rc.Constant(10.0), horizon=900.0, n_runs=2, seed=1, backend=backend,
                         noise=rc.MeasurementNoise(std=0.05), attack=rc.RobustZDA(),
                         detector=make_detector("nominal_residual"), alarm=ALARM,
                         mitigator=m)
        assert (m._flow not in (None, False)) == (backend == "compiled") and m.active_.all()
        out[backend] = tr
    np.testing.assert_array_equal(out["compiled"].z_r, out["numpy"].z_r)
    np.testing.assert_array_equal(out["compiled"].state, out["numpy"].state)


def test_numpy_called_from_another_thread_during_a_trace_is_numpy():
    import threading

    seen, errors, done = [], [], threading.Event()

    def other():
        while not done.is_set():
            try:
                seen.append((np.empty(3, float).dtype, np.zeros((2, 2), int).dtype, np.full((2,), 1.5, float)[0],
                             np.asarray([1, 2], dtype=float).dtype))
            except Exception as exc:  # noqa: BLE001 - any error is the failure
                errors.append(repr(exc))

    t = threading.Thread(target=other)
    t.start()
    try:
        for _ in range(50):
            trace(PLANT.rhs, (("x", 4), ("u", 2)))
    finally:
        done.set()
        t.join()
    assert not errors, errors[0]
    assert seen and all(s == (np.dtype(float), np.dtype(int), 1.5, np.dtype(float)) for s in seen)


def test_the_disturbed_plant_step_is_compiled_and_equals_numpy_bit_for_bit():
    from rzda_compare.disturbances import ParameterChange

    dist = [ProcessDisturbance(channel="q3", size=2.0, start=150.0, stop=400.0),
            ActuatorDrift(shape="step", size=0.05, start=100.0, stop=None),
            ParameterChange(at=250.0, params={"sigma1": 0.41})]
    a, b = (rc.simulate(PLANT, CTRL, rc.Constant(10.0), horizon=500.0, n_runs=2, seed=2, backend=be,
                        noise=rc.MeasurementNoise(std=0.05), attack=rc.RobustZDA(onset=300.0, end=450.0),
                        disturbances=dist) for be in ("numpy", "compiled"))
    np.testing.assert_array_equal(b.state, a.state)
    np.testing.assert_array_equal(b.u_p, a.u_p)


@pytest.mark.parametrize("dist", [
    [ProcessDisturbance(channel="q4", size=0.5, start=150.0)],  # a declared disturbance input
    [ProcessDisturbance(channel="h1", size=0.01, start=150.0, stop=300.0)],  # a state's derivative
    [ActuatorDrift(shape="ramp", input="u2", size=-0.05, start=100.0, stop=400.0),  # gains and both channels
     ProcessDisturbance(channel="q3", size=2.0, start=150.0), ProcessDisturbance(channel="h2", size=0.01, start=50.0)],
], ids=["input", "state", "gain+both"])
def test_the_disturbed_loop_is_one_compiled_kernel_and_equals_numpy_bit_for_bit(dist, monkeypatch):
    kw = dict(horizon=500.0, n_runs=3, seed=2, noise=rc.MeasurementNoise(std=0.05),
              attack=rc.RobustZDA(onset=300.0, end=450.0), disturbances=dist)
    a = rc.simulate(PLANT, CTRL, rc.Constant(10.0), backend="numpy", **kw)

    def no_sample_loop(*args, **kwargs):
        raise AssertionError("the disturbed loop ran sample by sample")

    monkeypatch.setattr("rzda_compare.engine.run._sample_loop", no_sample_loop)
    b = rc.simulate(PLANT, CTRL, rc.Constant(10.0), backend="compiled", **kw)
    for name in ("state", "y", "u_c", "u_p", "alpha"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)


def test_array_copies_and_reductions_over_everything_are_traced_as_numpy():
    def f(x, u):
        h = np.array(x)
        h[..., 0] = np.maximum(h[..., 0], 1.0)  # must not change x
        return h + x * np.max(np.stack([x, 2 * x])) + np.min(x) * np.prod(x)

    t = trace(f, (("x", 2), ("u", 0)))
    x = np.array([0.5, 3.0])
    np.testing.assert_array_equal(_eval(t, x, np.zeros(0)), f(x, None))


def test_the_traced_code_does_not_depend_on_which_parameters_are_equal():
    import dataclasses

    other = ft.four_tank(dataclasses.replace(ft.TRUE, A_R=ft.TRUE.A_L, k2=1.0))  # equal values, a unit gain
    a, b = trace(PLANT.rhs, (("x", 4), ("u", 2))), trace(other.rhs, (("x", 4), ("u", 2)))
    assert a.source == b.source


def test_a_changed_plant_is_traced_again_and_a_subclassed_open_loop_attack_is_not_precomputed():
    plant = LevelFourTank(ft.TRUE)  # Plant.saturate reads u_max
    ctrl = ft.paper_pi(LevelFourTank(ft.NOMINAL))
    rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=20.0)
    plant.u_max = np.full(2, 2.0)
    a, b = (rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=50.0, backend=be) for be in ("numpy", "compiled"))
    assert a.u_p.max() == b.u_p.max() == 2.0
    np.testing.assert_array_equal(a.state, b.state)

    class Feedback(rc.RobustZDA):
        def _alpha(self, y):
            return super()._alpha(y) + 0.2 * (y - self.x_star_)[:, ::-1]

    kw = dict(horizon=500.0, n_runs=2, noise=rc.MeasurementNoise(std=0.1), attack=Feedback(onset=300.0, end=450.0))
    a, b = (rc.simulate(PLANT, CTRL, rc.Constant(10.0), backend=be, **kw) for be in ("numpy", "compiled"))
    np.testing.assert_allclose(b.alpha, a.alpha, rtol=0, atol=1e-12)


def test_an_unwritable_kernel_cache_falls_back_to_numpy(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("RZDA_CACHE_DIR", str(blocker / "kernels"))
    monkeypatch.setattr("rzda_compare.compiled.codegen._MODULES", {})
    with pytest.warns(CompiledFallbackWarning, match="kernel cache .* cannot be written"):
        b = rc.simulate(LevelFourTank(ft.TRUE), ft.paper_pi(LevelFourTank(ft.NOMINAL)), rc.Constant(10.0),
                        horizon=30.0, backend="compiled")
    a = rc.simulate(LevelFourTank(ft.TRUE), ft.paper_pi(LevelFourTank(ft.NOMINAL)), rc.Constant(10.0),
                    horizon=30.0, backend="numpy")
    np.testing.assert_array_equal(a.state, b.state)


def test_a_trace_error_names_the_method_that_holds_the_numpy_call():
    from rzda_compare.compiled.trace import TraceError, trace

    class Branchy:
        def f(self, x):
            if np.any(x > 0):
                return x
            return -x

        def g(self, x):
            return x.no_such_attribute

    with pytest.raises(TraceError, match=r"np\.any is not supported in compiled code \(in "
                                         r"test_a_trace_error_names.*Branchy\.f, tests/test_compiled\.py:\d+\)"):
        trace(Branchy().f, (("x", 2),), "f")
    with pytest.raises(TraceError, match=r"AttributeError: .*no_such_attribute.* \(in .*Branchy\.g, "
                                         r"tests/test_compiled\.py:\d+\)"):
        trace(Branchy().g, (("x", 2),), "f")


def test_the_batch_innermost_loop_kernel_equals_the_run_by_run_one_bit_for_bit():
    kern = PlantKernels(PLANT)
    N, B = 801, 5
    r = np.repeat([[10.0, 10.0], [9.0, 10.5]], [400, 401], axis=0)
    alpha = np.zeros((N, 2))
    alpha[500:700] = np.linspace(0.0, 0.3, 200)[:, None]
    x0, u0 = PLANT.steady_state(r[0])
    s0, c0 = np.tile(x0, (B, 1)), np.tile(CTRL.initial_state_at(u0, r[0], 0.25), (B, 1))
    noise = RNG.normal(0.0, 0.1, (B, N, 2))
    law = CTRL.law_kernel(0.25)
    for keep in (True, False):
        args = (s0, c0, r, CTRL.u_ff_sequence(r), alpha)
        a = kern.closed_loop(*args, noise, law, 0.25, 0.125, 2, keep_uc=keep, keep_up=True)
        b = kern.closed_loop_batch(*args, np.ascontiguousarray(noise.swapaxes(0, 1)), law, 0.25, 0.125, 2,
                                   keep_uc=keep, keep_up=True)
        for x, y in zip(a, b, strict=True):
            assert (x is None) == (y is None) and (x is None or np.array_equal(x, y))


def test_the_batch_innermost_ukf_equals_the_run_by_run_one_bit_for_bit():
    tr = _trace(0.1)
    det = make_detector("ukf")
    det.reset(DetectorSetup(model=NOMINAL, controller=CTRL, n_runs=3))
    batch = det.run(tr.u_p, tr.y)  # every run started alike: the batch-innermost kernel
    from rzda_compare.detectors.ukf_kernel import UKFKernel

    kern, n = UKFKernel(NOMINAL), NOMINAL.n_states
    x = np.ascontiguousarray(det._init_state(tr.y[:, 0]))
    P, sf = np.tile(det.p0_std ** 2 * np.eye(n), (3, 1, 1)), np.zeros((3, 2 * n + 1, n))
    res = np.empty(batch.shape)
    pts = det.points_
    k = kern.module.ukf_run(x, P, sf, np.zeros(3, bool), np.ascontiguousarray(tr.u_p), np.ascontiguousarray(tr.y),
                            pts.Wm, pts.Wc, det.Q_, det.R_, det.alpha ** 2 * (n + det.kappa), True, 0.25, 1,
                            kern.parts["rhs"].consts, kern.parts["out"].consts, res)
    assert k == -1
    np.testing.assert_array_equal(batch, res)
    np.testing.assert_array_equal(det.x_, x)


@pytest.mark.parametrize("model", [NOMINAL, VanDeVusse()], ids=lambda p: p.name)
def test_the_robust_zdas_open_loop_signal_is_compiled_and_equals_its_sample_loop_bit_for_bit(model):
    t = np.arange(4801) * 0.25
    r = np.full((4801, model.n_outputs), type(model).study_defaults.get("reference.level", 10.0))
    out = {}
    for backend in ("numpy", "compiled"):
        attack = rc.RobustZDA().fill_defaults(model)
        attack.reset(rc.AttackSetup(model=model, Ts=0.25, backend=backend))
        with warnings.catch_warnings():
            warnings.simplefilter("error", CompiledFallbackWarning)
            out[backend] = attack.open_loop_signal(t, r)
        out[backend + " state"] = attack.delta_
    assert np.abs(out["compiled"]).max() > 0
    np.testing.assert_array_equal(out["compiled"], out["numpy"])
    np.testing.assert_array_equal(out["compiled state"], out["numpy state"])


def test_a_plant_is_traced_once_per_class_and_values_in_a_process():
    from rzda_compare.compiled import plant_kernels

    a, b = plant_kernels(PLANT), plant_kernels(ft.four_tank(ft.TRUE))  # another instance, the same values
    assert a is b
    assert plant_kernels(ft.four_tank(ft.NOMINAL)) is not a  # other values: traced (the machine code is shared)
    law = CTRL.law_kernel(0.25)
    assert plant_kernels(ft.four_tank(ft.NOMINAL)).module_for(law) is a.module_for(law)


def test_np_linalg_solve_of_one_equation_is_a_division_and_a_larger_system_is_refused():
    def f(x):
        return np.linalg.solve(x[:1, None][None] * 2.0, x[None, 1:])[0, 0]

    t = trace(f, (("x", 2),))
    x = np.array([3.0, 7.5])
    np.testing.assert_array_equal(_eval(t, x), f(x))
    with pytest.raises(TraceError, match=r"np.linalg.solve of a 2 x 2 system"):
        trace(lambda x: np.linalg.solve(np.stack([x, x[::-1]]), x), (("x", 2),))


def test_numpys_own_masks_in_a_trace_stay_numpy():
    # np.broadcast_shapes makes an empty bool array: only float arrays are state arrays
    t = trace(lambda x: x * np.broadcast_shapes(x.shape, (1,))[0], (("x", 3),))
    np.testing.assert_array_equal(_eval(t, np.arange(3.0)), np.arange(3.0) * 3)


def test_the_reactors_nominal_residual_and_attack_are_compiled():
    plant = VanDeVusse()
    from rzda_compare.van_de_vusse.controllers import VDV_KI, VDV_KP

    ctrl = rc.PIController(list(VDV_KP), list(VDV_KI), plant)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CompiledFallbackWarning)
        tr = rc.simulate(plant, ctrl, rc.Constant(1.117), attack=rc.RobustZDA(), horizon=1000.0, n_runs=2,
                         noise=rc.MeasurementNoise(std=0.001))
        out = {}
        for backend in ("numpy", "compiled"):
            d = make_detector("nominal_residual")
            d.reset(DetectorSetup(model=plant, controller=ctrl, n_runs=2, backend=backend))
            out[backend] = d.run(tr.u_p, tr.y)
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=1e-11)


@pytest.mark.parametrize("drive", ["loop", "u_p", "command"])
def test_the_compiled_augmented_observer_agrees_with_its_numpy_path_also_when_continued(drive):
    from rzda_compare.detector import measure_signals

    tr = rc.simulate(PLANT, CTRL, rc.Constant(10.0), attack=rc.RobustZDA(onset=300.0, end=500.0), horizon=600.0,
                     n_runs=3, noise=rc.MeasurementNoise(std=0.1))
    extra = (("h3", 0.1), ("h4", 0.1))
    y = np.concatenate([tr.y, measure_signals(tr.signals, extra, 0, tr.run_ids)], axis=-1)
    record = {"t": tr.t[:1000], "u_p": tr.u_p[0, :1000], "y": tr.y[0, :1000]}
    out = {}
    for backend in ("numpy", "compiled"):
        d = make_detector("augmented_observer", measure=["h3", "h4"], drive=drive)
        d.reset(DetectorSetup(model=NOMINAL, controller=CTRL, n_runs=3, backend=backend, measured=("h3", "h4"),
                              commissioning=record))
        out[backend] = np.concatenate([d.run(tr.u_p[:, :1000], y[:, :1000]), d.run(tr.u_p[:, 1000:], y[:, 1000:])],
                                      axis=1)
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=1e-9)


def test_a_kernel_moved_beside_its_detector_is_still_found_under_its_old_name_with_a_warning():
    import rzda_compare.compiled as compiled
    from rzda_compare.detectors.nominal_residual_kernel import NominalLoopKernel

    with pytest.warns(DeprecationWarning, match="moved to rzda_compare.detectors.nominal_residual_kernel"):
        assert compiled.NominalLoopKernel is NominalLoopKernel
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        compiled.nothing  # noqa: B018


def test_the_compiled_back_end_names_no_detector_attack_or_plant():
    import re
    from pathlib import Path

    import rzda_compare.compiled as compiled
    from rzda_compare.registry import available

    names = set()
    for kind in ("detector", "attack", "plant"):
        for name, target in available(kind).items():
            names |= {name, target.split(":")[1]}
    text = "\n".join(p.read_text() for p in Path(compiled.__file__).parent.glob("*.py"))
    assert sorted(n for n in names if re.search(rf"\b{re.escape(n)}\b", text, re.I)) == []


def _park_trace():
    from rzda_compare.hydro_turbine import HYDRO_SU, HydroTurbine

    plant, model = HydroTurbine(HYDRO_SU), HydroTurbine()
    ctrl = rc.LTIController([1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0], model=model)
    ref = rc.Steps([0.0, 0.005], [5.0])
    return plant, model, ctrl, ref


def test_an_lti_controllers_whole_loop_is_compiled_and_agrees_with_numpy(monkeypatch):
    plant, _, ctrl, ref = _park_trace()
    kw = dict(horizon=20.0, Ts=0.01, n_runs=3, noise=rc.MeasurementNoise(std=0.0005), x0=[0.011, 0.0, 0.0])
    a = rc.simulate(plant, ctrl, ref, backend="numpy", **kw)

    def sample_loop(*args, **kwargs):
        raise AssertionError("the compiled back end ran the loop sample by sample")

    monkeypatch.setattr("rzda_compare.components.closed_loop.ClosedLoop.run", sample_loop)
    b = rc.simulate(plant, ctrl, ref, backend="compiled", **kw)
    assert np.abs(a.u_p).max() > 0.01
    for name in ("state", "y", "u_c", "u_p"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-13)


@pytest.mark.parametrize("name,kw", [
    ("nominal_residual", {}), ("nominal_reference", {}), ("disturbance_observer", {}), ("controller_replica", {}),
    ("augmented_observer", {"measure": ["P"], "noise_std": 0.001}),
    ("augmented_observer", {"measure": ["P"], "noise_std": 0.001, "drive": "command"})])
def test_an_lti_controllers_law_is_compiled_into_the_detectors_and_agrees_with_numpy(name, kw, monkeypatch):
    from rzda_compare.detector import Detector, measure_signals

    plant, model, ctrl, ref = _park_trace()
    tr = rc.simulate(plant, ctrl, ref, horizon=20.0, Ts=0.01, n_runs=2, noise=rc.MeasurementNoise(std=0.0005),
                     x0=[0.011, 0.0, 0.0], attack=rc.RobustZDA(onset=10.0, end=20.0, delta0=0.001))
    y = tr.y
    if name == "augmented_observer":
        y = np.concatenate([tr.y, measure_signals(tr.signals, (("P", 0.001),), 0, tr.run_ids)], axis=-1)
    record = {"t": tr.t[:400], "u_p": tr.u_p[0, :400], "y": tr.y[0, :400]}
    out = {}
    for backend in ("numpy", "compiled"):
        if backend == "compiled":  # no sample-by-sample fallback on the compiled back end
            monkeypatch.setattr(Detector, "_run", lambda self, u, y: pytest.fail("ran sample by sample"))
        d = make_detector(name, **kw)
        d.reset(DetectorSetup(model=model, controller=ctrl, n_runs=2, Ts=0.01, backend=backend, reference=ref,
                              measured=("P",) if name == "augmented_observer" else (), commissioning=record))
        out[backend] = np.concatenate([d.run(tr.u_p[:, :900], y[:, :900]), d.run(tr.u_p[:, 900:], y[:, 900:])],
                                      axis=1)
    assert np.isfinite(out["numpy"]).all() and np.abs(out["numpy"]).max() > 0
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=1e-11)


@pytest.mark.parametrize("onset,end", [(8.0, 18.0), (0.0, 12.0), (30.0, 40.0)])  # mid-run, at sample 0, never
def test_park_et_al_s_robust_zda_is_compiled_into_the_loop_and_agrees_with_numpy(onset, end, monkeypatch):
    plant, model, ctrl, _ = _park_trace()
    kw = dict(horizon=20.0, Ts=0.005, n_runs=2, noise=rc.MeasurementNoise(std=0.0005), x0=[0.011, 0.0, 0.0])

    def attack():
        return rc.registry.resolve("attack", "disclosure_zda_filtered")(
            onset=onset, end=end, delta0=0.001, tau=0.01, alpha=[2.0, 1.0], observe_window=5.0)

    a = rc.simulate(plant, ctrl, rc.Constant(0.0), backend="numpy", attack=attack(), **kw)

    def sample_loop(*args, **kwargs):
        raise AssertionError("the compiled back end ran the loop sample by sample")

    monkeypatch.setattr("rzda_compare.components.closed_loop.ClosedLoop.run", sample_loop)
    b = rc.simulate(plant, ctrl, rc.Constant(0.0), backend="compiled", attack=attack(), **kw)
    k_on, k_end = int(round(onset / 0.005)), int(round(end / 0.005))
    assert np.all(a.alpha[:, :k_on + 1] == 0) and np.all(a.alpha[:, k_end:] == 0)
    assert (np.abs(a.alpha).max() > 1e-4) == (onset < 20.0)  # the attack acts, if it starts
    scale = max(np.abs(a.alpha).max(), 1.0)
    np.testing.assert_allclose(b.alpha, a.alpha, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(b.state, a.state, rtol=0, atol=1e-12)
