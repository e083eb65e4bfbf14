"""The loop as components (rzda_compare.components): the wiring checked once, the scheduler, the measured plant
input and the actuator's dynamics, and information given only where it is declared."""

import numpy as np
import pytest

from rzda_compare.components import ActuatorLag, ClosedLoop, LoopComponent, LoopContext, LoopError, Readback
from rzda_compare.components.sensors import READBACK_STREAM
from rzda_compare.detector import Detector, DetectorSetup
from rzda_compare.engine import MeasurementNoise, simulate
from rzda_compare.references import Steps
from rzda_compare.registry import resolve
from rzda_compare.testing.loop import contract_loop


class _Writes(LoopComponent):
    def __init__(self, writes=(), reads=(), contributes=(), wraps=(), observes=(), rate=1):
        self.writes, self.reads, self.contributes, self.wraps, self.observes = writes, reads, contributes, wraps, \
            observes
        self.rate = rate

    def output(self, k, s):
        return {n: np.full((1, 2), float(k)) for n in self.writes + self.wraps}


def _ctx():
    model, _, _ = contract_loop()
    return LoopContext(plant=model, t=np.arange(3.0), Ts=1.0, n_sub=1, seed=0, run_ids=np.arange(1))


@pytest.mark.parametrize("parts, message", [
    ([_Writes(reads=("u_c",)), _Writes(writes=("u_c",))], "reads 'u_c' before _Writes writes it"),
    ([_Writes(writes=("u_c",)), _Writes(reads=("u_c",)), _Writes(wraps=("u_c",))], "reads 'u_c' before _Writes "
                                                                                    "rewrites it"),
    ([_Writes(writes=("u_c",)), _Writes(writes=("u_c",))], "'u_c' is written by _Writes and by _Writes"),
    ([_Writes(reads=("y_m",))], "reads 'y_m', which no component of the loop writes"),
    ([_Writes(wraps=("u_p",))], "wraps 'u_p', which no component of the loop writes"),
    ([_Writes(wraps=("u_p",)), _Writes(writes=("u_p",))], "wraps 'u_p' before _Writes writes it"),
    ([_Writes(writes=("u_c",), rate=0)], "rate must be an integer >= 1"),
    ([_Writes(writes=("u_c",), contributes=(("u_cmd", "u_c", 1),)), _Writes(reads=("u_cmd",)),
      _Writes(writes=("alpha",), contributes=(("u_cmd", "alpha", 1),))], "reads 'u_cmd' before its last term"),
    ([_Writes(writes=("u_c",), contributes=(("u_cmd", "alpha", 1),))], "contributes 'alpha' to 'u_cmd' but does"),
    ([_Writes(observes=("z_r",))], "observes 'z_r', which no component"),
])
def test_a_wrong_wiring_is_refused_naming_the_signal_and_the_components(parts, message):
    with pytest.raises(LoopError, match=message):
        ClosedLoop(parts).check(_ctx())


def test_a_composed_signal_is_the_signed_sum_of_its_terms_in_loop_order_and_one_term_is_the_term_itself():
    seen = {}

    class Take(LoopComponent):
        reads = ("u_cmd", "y")

        def output(self, k, s):
            seen[k] = (s["u_cmd"], s["y"])
            return {}

    class Term(LoopComponent):
        def __init__(self, name, value, target, sign):
            self.writes, self.contributes, self.value = (name,), ((target, name, sign),), value

        def output(self, k, s):
            return {self.writes[0]: self.value}

    y = np.array([[1.0, 2.0]])
    loop = ClosedLoop([Term("alpha", np.array([[0.1, 0.2]]), "u_cmd", 1), Term("u_c", np.array([[3.0, 4.0]]),
                                                                                  "u_cmd", 1),
                       Term("z_r", np.array([[1.0, 1.0]]), "u_cmd", -1), Term("y_m", y, "y", 1), Take()])
    loop.run(_ctx(), np.zeros((3, 2)), ())
    u_cmd, y_seen = seen[2]
    np.testing.assert_array_equal(u_cmd, (np.array([[3.0, 4.0]]) + [[0.1, 0.2]]) - [[1.0, 1.0]])
    assert y_seen is y


def test_a_component_receives_only_the_signals_it_declares_in_both_phases():
    got = {}

    class Record(LoopComponent):
        reads, observes = ("u_c",), ("u_p",)

        def output(self, k, s):
            got["output"] = sorted(s)
            return {}

        def update(self, k, s):
            got["update"] = sorted(s)

    ClosedLoop([_Writes(writes=("u_c", "alpha")), Record(), _Writes(writes=("u_p",))]).run(
        _ctx(), np.zeros((3, 2)), ())
    assert got == {"output": ["u_c"], "update": ["u_c", "u_p"]}  # not alpha, the time or the reference


@pytest.mark.parametrize("out, message", [
    ({"u_c": np.zeros((1, 2)), "u_p": np.zeros((1, 2))}, r"returned \['u_c', 'u_p'\]; it declares \['u_c'\]"),
    ({}, r"returned \[\]; it declares \['u_c'\]"),
    ({"u_c": np.zeros((1, 1))}, r"'u_c' has shape \(1, 1\), expected \(1, 2\)"),
])
def test_what_a_component_returns_is_checked_against_what_it_declares(out, message):
    class Bad(LoopComponent):
        writes = ("u_c",)

        def output(self, k, s):
            return out

    with pytest.raises(LoopError, match="Bad.output\\(\\) at sample 0: " if "shape" in message else "Bad.output"):
        ClosedLoop([Bad()]).run(_ctx(), np.zeros((3, 2)), ())
    with pytest.raises(LoopError, match=message):
        ClosedLoop([Bad()]).run(_ctx(), np.zeros((3, 2)), ())


def test_a_wrapped_term_is_what_its_composed_signal_is_made_of(loop_parts):
    model, ctrl, ref = loop_parts
    tr = simulate(model, ctrl, ref, horizon=20.0, n_runs=1, components=[_Gain("y_m", 2.0)])
    np.testing.assert_array_equal(tr.y, 2.0 * tr.x)  # no sensor attack: y is y_m alone, after its wrapper


def test_a_wrapper_goes_after_the_writer_and_a_second_readback_replaces_the_first():
    model, ctrl, y0 = contract_loop()
    from rzda_compare.engine.loop import default_components

    loop = default_components(model, ctrl, state=np.zeros((1, 4)), c0=np.zeros((1, 2)), Ts=0.25,
                              components=(ActuatorLag(tau=2.0), Readback(noise_std=0.1)))
    roles = [c.label for c in loop]
    assert roles.index("actuator lag") == roles.index("Saturation") + 1
    assert roles.count("readback") == 1 and loop.writer("u_m").noise_std == 0.1
    # a lag of 0 changes nothing: it leaves the loop
    plain = default_components(model, ctrl, state=np.zeros((1, 4)), c0=np.zeros((1, 2)), Ts=0.25)
    assert [c.label for c in plain.inserted(ActuatorLag(tau=0.0))] == [c.label for c in plain]


@pytest.fixture(scope="module")
def loop_parts():
    model, ctrl, y0 = contract_loop()
    return model, ctrl, Steps(levels=(y0, 1.1 * y0), times=(50.0,))


def _run(parts, backend="compiled", **kw):
    model, ctrl, ref = parts
    return simulate(model, ctrl, ref, horizon=100.0, noise=MeasurementNoise(std=0.05), seed=3, n_runs=3,
                    backend=backend, **kw)


def test_the_exact_readback_changes_nothing_and_is_not_recorded_twice(loop_parts):
    a = _run(loop_parts, detector=resolve("detector", "nominal_residual")())
    b = _run(loop_parts, detector=resolve("detector", "nominal_residual")(), components=[Readback()])
    assert a.u_m is None and b.u_m is None and a.measured_input is a.u_p
    for name in ("state", "y", "u_p", "residual"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_a_noisy_quantised_lagged_readback_is_what_the_detector_reads_and_moves_no_other_stream(loop_parts,
                                                                                               backend):
    rb = dict(noise_std=0.02, quantum=0.01, tau=1.0)
    a = _run(loop_parts, backend, detector=resolve("detector", "nominal_residual")())
    b = _run(loop_parts, backend, detector=resolve("detector", "nominal_residual")(), components=[Readback(**rb)])
    for name in ("state", "y", "u_p", "u_c"):  # the loop and its noise are untouched
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # the readback computed independently: lag, then the noise of its own stream, then the resolution
    Ts, N = 0.25, a.t.size
    lag = np.exp(-Ts / rb["tau"])
    expect = np.empty_like(a.u_p)
    for i in range(3):
        g = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(i, READBACK_STREAM)))
        noise = g.standard_normal((N, 2)) * rb["noise_std"]
        v = a.u_p[i, 0]
        for k in range(N):
            v = a.u_p[i, 0] if k == 0 else lag * v + (1 - lag) * a.u_p[i, k]
            expect[i, k] = rb["quantum"] * np.round((v + noise[k]) / rb["quantum"])
    np.testing.assert_allclose(b.u_m, expect, rtol=0, atol=1e-12)
    # the paper's detector reads it: its residual is u_m - u_mc, u_mc the same in both (it does not see u_p)
    np.testing.assert_allclose(b.residual - a.residual, b.u_m - a.u_p, atol=1e-9)


def test_the_readback_is_the_same_on_the_whole_loop_and_the_sample_loop(loop_parts):
    rb = Readback(noise_std=0.02, quantum=0.01, tau=1.0)
    whole = _run(loop_parts, "compiled", detector=resolve("detector", "nominal_residual")(), components=[rb])
    sample = _run(loop_parts, "numpy", detector=resolve("detector", "nominal_residual")(),
                  components=[Readback(**rb.get_params())])
    np.testing.assert_array_equal(whole.u_m, sample.u_m)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_the_actuator_lag_filters_the_saturated_command(loop_parts, backend):
    tr = _run(loop_parts, backend, components=[ActuatorLag(tau=5.0)])
    a = np.exp(-0.25 / 5.0)
    model = loop_parts[0]
    cmd = model.saturate(tr.u_c)  # no attack, no recovery: u_cmd = u_c
    expect = np.empty_like(cmd)
    expect[:, 0] = cmd[:, 0]
    for k in range(1, cmd.shape[1]):
        expect[:, k] = a * expect[:, k - 1] + (1 - a) * cmd[:, k]
    np.testing.assert_allclose(tr.u_p, expect, rtol=0, atol=1e-12)
    assert np.abs(tr.u_p - cmd).max() > 0.05  # the step of the reference is slowed down


class _Curious(Detector):
    """Declares it knows the controller only and tries to read the reference, also where the loop's controller
    object keeps the last one it was given."""

    knows = ("controller",)
    seen = []
    held = []

    def _reset(self, setup, rng):
        type(self).seen.append(setup.reference)

    def _update(self, u_p, y):
        type(self).held.append(getattr(self.setup_.controller, "_held", None))
        return np.zeros((u_p.shape[0], self.n_residuals_))


class _Declared(_Curious):
    knows = ("controller", "reference")


def test_a_detector_that_does_not_declare_the_reference_does_not_receive_it(loop_parts):
    model, ctrl, ref = loop_parts
    setup = DetectorSetup(model=model, controller=ctrl, reference=ref, n_runs=2,
                          commissioning={"t": np.arange(3) * 0.25, "u_p": np.ones((3, 2)), "y": np.ones((3, 2))})
    _Curious.seen = []
    det = _Curious().reset(setup)
    assert _Curious.seen == [None] and det.setup_.reference is None and det.setup_.commissioning is None
    _Declared.seen = []
    det = _Declared().reset(setup)
    assert _Declared.seen[0] is not None and det.setup_.reference is not None
    assert "reference" in det.information().knows and "reference" not in _Curious().information().knows


def test_a_curious_detector_in_a_study_sees_no_reference(tmp_path, monkeypatch):
    import sys
    import types

    from rzda_compare.study import run_study

    mod = types.ModuleType("curious_detectors")
    mod.Curious = _Curious
    monkeypatch.setitem(sys.modules, "curious_detectors", mod)
    _Curious.seen = []
    from pathlib import Path

    from rzda_compare.spec import read_spec_file

    spec = read_spec_file(Path(__file__).resolve().parent.parent / "studies" / "smoke.toml")
    spec.update(name="curious", detectors=[{"kind": "curious_detectors:Curious"}], noise={"noise_std": 0.05},
                reference={"kind": "steps", "levels": [10.0, 11.0], "times": [600.0]})
    spec["sim"].update(n_runs=2)
    res = run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    assert (res.summary["status"] == "ok").all()
    assert _Curious.seen and all(r is None for r in _Curious.seen)
    assert _Curious.held and all(h is None for h in _Curious.held)


class _Gain(LoopComponent):
    """Multiplies one signal by a gain, in place (one half of a multiplicative watermark)."""

    def __init__(self, signal, gain):
        self.wraps, self.gain, self.reads = (signal,), gain, ()

    def output(self, k, s):
        return {self.wraps[0]: s[self.wraps[0]] * self.gain}


def _sensor_bias():
    from rzda_compare.attacks import WINDOW, Attack

    class SensorBias(Attack):
        """Adds 0.3 to every measured output on the window."""

        parameters = dict(WINDOW)
        writes = ("sensors",)

        def _reset(self, setup, rng):
            pass

        def _start(self, x_star, y):
            pass

        def _alpha(self, y):
            return np.zeros((y.shape[0], self.setup_.model.n_inputs))

        def _advance(self, y, u_p):
            pass

        def _beta(self, t, r, y):
            return np.full_like(y, 0.3)

    return SensorBias(onset=40.0, end=80.0)


def test_a_defence_in_two_parts_around_the_attack_wraps_the_sensor_and_the_composed_signal(loop_parts):
    from rzda_compare.engine.loop import default_components

    model, ctrl, ref = loop_parts
    parts = [_Gain("y_m", 2.0), _Gain("y", 0.5)]  # a gain on what the sensors send, undone after the network
    labels = [c.label for c in default_components(model, ctrl, state=np.zeros((1, 4)), c0=np.zeros((1, 2)), Ts=0.25,
                                                  attack=_sensor_bias(), components=parts)]
    assert labels.index("_Gain") == labels.index("OutputSensor") + 1  # before the attack reads y_m
    assert labels[labels.index("attack SensorBias") + 1] == "_Gain"  # y wrapped after the attack's term
    kw = dict(horizon=100.0, noise=MeasurementNoise(std=0.05), seed=3, n_runs=2)
    tr = simulate(model, ctrl, ref, attack=_sensor_bias(), components=parts, **kw)
    n = MeasurementNoise(std=0.05).sample(tr.t, 3, [0, 1], 2)
    # the controller sees (2 (h(x) + n) + beta) / 2: the watermark undone, the attacker's part halved
    np.testing.assert_allclose(tr.y, 0.5 * (2.0 * (tr.x + n) + tr.beta), rtol=0, atol=1e-12)
    assert np.abs(tr.beta).max() == pytest.approx(0.3)


def test_a_wrapper_of_a_composed_signal_before_its_last_term_is_refused():
    loop = ClosedLoop([_Writes(writes=("u_c",), contributes=(("u_cmd", "u_c", 1),)), _Gain("u_cmd", 2.0),
                       _Writes(writes=("alpha",), contributes=(("u_cmd", "alpha", 1),))])
    with pytest.raises(LoopError, match="wraps 'u_cmd' before its term 'alpha' is ready"):
        loop.check(_ctx())


def test_a_component_at_a_slower_rate_holds_its_outputs_between_its_samples():
    class Count(LoopComponent):
        writes, rate = ("alpha",), 4

        def start(self, ctx):
            self.n_ = 0

        def output(self, k, s):
            self.n_ += 1
            return {"alpha": np.full((1, 2), float(k))}

    class Take(LoopComponent):
        reads = ("alpha",)

        def output(self, k, s):
            seen.append(float(s["alpha"][0, 0]))
            return {}

    seen = []
    ctx = LoopContext(plant=_ctx().plant, t=np.arange(10.0), Ts=1.0, n_sub=1, seed=0, run_ids=np.arange(1))
    counter = Count()
    ClosedLoop([counter, Take()]).run(ctx, np.zeros((10, 2)), ())
    assert seen == [0, 0, 0, 0, 4, 4, 4, 4, 8, 8] and counter.n_ == 3


def test_the_last_readback_given_is_the_loops_on_both_back_ends(loop_parts):
    parts = [Readback(noise_std=0.1), Readback()]
    det = resolve("detector", "nominal_residual")
    whole = _run(loop_parts, "compiled", detector=det(), components=parts)
    sample = _run(loop_parts, "numpy", detector=det(), components=[Readback(noise_std=0.1), Readback()])
    assert whole.u_m is None and sample.u_m is None  # the exact one, given last, replaced the noisy one


def test_a_readback_of_ones_own_runs_in_the_sample_loop_on_the_compiled_back_end(loop_parts):
    class Offset(LoopComponent):
        reads, writes = ("u_p",), ("u_m",)

        def output(self, k, s):
            return {"u_m": s["u_p"] + 0.5}

    tr = _run(loop_parts, "compiled", detector=resolve("detector", "nominal_residual")(), components=[Offset()])
    np.testing.assert_array_equal(tr.u_m, tr.u_p + 0.5)


def test_a_component_that_replaces_a_term_writer_must_contribute_the_term_too():
    from rzda_compare.engine.loop import default_components

    model, ctrl, _ = contract_loop()
    loop = default_components(model, ctrl, state=np.zeros((1, 4)), c0=np.zeros((1, 2)), Ts=0.25)
    with pytest.raises(LoopError, match="replaces controller PIController as the writer of 'u_c' but does not "
                                        "contribute 'u_c' to 'u_cmd'"):
        loop.inserted(_Writes(writes=("u_c",), reads=("y",)))
    mine = loop.inserted(_Writes(writes=("u_c",), reads=("y",), contributes=(("u_cmd", "u_c", 1),)))
    assert [c.label for c in mine].count("_Writes") == 1


def _no_sample_loop(monkeypatch):
    def run(*args, **kwargs):
        raise AssertionError("the loop ran sample by sample")

    monkeypatch.setattr(ClosedLoop, "run", run)


def test_a_component_that_ships_a_kernel_is_compiled_into_the_loop_with_the_sample_loops_numbers(loop_parts,
                                                                                                  monkeypatch):
    sample = _run(loop_parts, "numpy", components=[ActuatorLag(tau=5.0)])
    _no_sample_loop(monkeypatch)
    compiled = _run(loop_parts, "compiled", components=[ActuatorLag(tau=5.0)])
    for name in ("state", "y", "u_c", "u_p"):
        np.testing.assert_array_equal(getattr(compiled, name), getattr(sample, name), err_msg=name)


def test_a_component_without_a_kernel_runs_the_loop_sample_by_sample_with_the_same_numbers(loop_parts, monkeypatch):
    class Lag(LoopComponent):  # ActuatorLag without its kernel
        wraps = ("u_p",)

        def __init__(self):
            self.inner = ActuatorLag(tau=5.0)

        def start(self, ctx):
            self.inner.start(ctx)

        def output(self, k, s):
            return self.inner.output(k, s)

    class Slower(ActuatorLag):  # changes the output below the class that wrote the kernel: it has none
        def output(self, k, s):
            return {"u_p": 0.5 * super().output(k, s)["u_p"]}

    ran = []
    run = ClosedLoop.run

    def counted(self, *args, **kwargs):
        ran.append(self)
        return run(self, *args, **kwargs)

    monkeypatch.setattr(ClosedLoop, "run", counted)
    a = _run(loop_parts, "compiled", components=[Lag()])
    assert len(ran) == 1  # sample by sample
    b = _run(loop_parts, "compiled", components=[ActuatorLag(tau=5.0)])
    assert len(ran) == 1  # compiled
    np.testing.assert_array_equal(a.u_p, b.u_p)
    c = _run(loop_parts, "compiled", components=[Slower(tau=5.0)])
    assert len(ran) == 2
    d = _run(loop_parts, "numpy", components=[Slower(tau=5.0)])
    np.testing.assert_array_equal(c.u_p, d.u_p)
    # two instances of one kernel component (a second-order actuator): the sample loop, the numpy numbers
    two = [ActuatorLag(tau=2.0), ActuatorLag(tau=5.0)]
    e = _run(loop_parts, "compiled", components=two)
    f = _run(loop_parts, "numpy", components=[ActuatorLag(tau=2.0), ActuatorLag(tau=5.0)])
    np.testing.assert_array_equal(e.u_p, f.u_p)


def test_the_compiled_loop_is_generated_from_the_list_and_leaves_a_taken_array_name_to_the_sample_loop(loop_parts):
    from rzda_compare.components import Kernel, compile_loop
    from rzda_compare.engine.loop import default_components

    model, ctrl, ref = loop_parts
    t = np.arange(5) * 0.25
    r = np.asarray(ref(t), float)
    s0, u0 = model.steady_state(r[0])
    ctx = LoopContext(plant=model, t=t, Ts=0.25, n_sub=1, seed=0, run_ids=np.arange(2), r=r)
    c0 = np.tile(ctrl.initial_state_at(u0, r[0], 0.25), (2, 1))

    class Twin(LoopComponent):  # declares an array of the plant's name
        wraps = ("u_p",)

        def kernel(self, ctx):
            return Kernel(arrays={"pl_X": np.zeros(1)})

    loop = default_components(model, ctrl, state=np.tile(s0, (2, 1)), c0=c0, Ts=0.25, components=[Twin()])
    assert compile_loop(loop, ctx, r, ["state"]) is None
    loop = default_components(model, ctrl, state=np.tile(s0, (2, 1)), c0=c0, Ts=0.25)
    rec = compile_loop(loop, ctx, r, ["state", "u_p"])
    assert rec["state"].shape == (2, 5, model.n_states) and rec["u_p"].shape == (2, 5, model.n_inputs)
    np.testing.assert_allclose(rec["state"][:, 0], np.tile(s0, (2, 1)))
