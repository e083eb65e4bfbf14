"""The plugin examples of the docs (``docs/examples``) pass their contract suites and run a study as printed."""

import sys
from pathlib import Path

import pandas as pd
import pytest

from rzda_compare.cli import main
from rzda_compare.spec import read_spec_file
from rzda_compare.testing import check_detector, check_plant

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"


@pytest.fixture
def examples(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))
    yield
    for name in ("my_plant", "my_detector", "my_actuator"):
        sys.modules.pop(name, None)


def test_the_example_plant_passes_the_plant_suite(examples):
    from my_plant import TankAndStore

    failed = [r for r in check_plant(TankAndStore()) if not r["passed"]]
    assert failed == []


def test_the_example_detector_passes_the_detector_suite(examples):
    from my_detector import InputStep

    failed = [r for r in check_detector(InputStep()) if not r["passed"]]
    assert failed == []


def test_the_example_spec_leaves_every_framework_section_out_and_runs(examples, tmp_path, monkeypatch):
    raw = read_spec_file(EXAMPLES / "my_plant.toml")
    assert set(raw) == {"name", "plant", "attack", "detectors"} and set(raw["plant"]) == set(raw["attack"]) == {"kind"}
    monkeypatch.chdir(EXAMPLES)  # as the page says: the modules beside the spec
    assert main(["run", "my_plant.toml", "--out", str(tmp_path / "o"), "--quiet"]) == 2  # imports not allowed
    assert main(["run", "my_plant.toml", "--out", str(tmp_path / "o"), "--quiet", "--allow-imports"]) == 0
    sm = pd.read_csv(tmp_path / "o" / "summary.csv").set_index("detector")
    assert (sm["status"] == "ok").all() and sm.loc["nominal_residual", "missed_rate"] == 0.0


def test_the_example_component_runs_in_a_study_beside_the_default_loop(examples, tmp_path, monkeypatch):
    monkeypatch.chdir(EXAMPLES)
    assert main(["run", "my_actuator.toml", "--out", str(tmp_path / "o"), "--quiet", "--allow-imports"]) == 0
    sm = pd.read_csv(tmp_path / "o" / "summary.csv")
    assert (sm["status"] == "ok").all()
    loops = list(dict.fromkeys(sm["components"]))
    assert loops == ["default loop", "my_actuator:SlowPump(readback_std=0.01, tau=10.0)"]
    # with the slow pump (its lag and its noisy readback together) the model-free input detector sees the attack later
    delay = sm.set_index(["components", "detector"])["delay_median"]
    assert delay[(loops[1], "input_drift")] > delay[(loops[0], "input_drift")]


def test_the_example_component_is_the_lag_and_noise_it_says(examples):
    import numpy as np
    from my_actuator import SlowPump

    from rzda_compare import MeasurementNoise, Steps, simulate
    from rzda_compare.testing.loop import contract_loop

    model, ctrl, y0 = contract_loop()
    ref = Steps(levels=(y0, 1.1 * y0), times=(50.0,))
    tr = simulate(model, ctrl, ref, horizon=100.0, seed=1, n_runs=2, components=[SlowPump(tau=5.0, readback_std=0.0)])
    a = np.exp(-0.25 / 5.0)
    cmd = model.saturate(tr.u_c)
    w = cmd[:, 0]
    for k in range(1, cmd.shape[1]):
        w = a * w + (1 - a) * cmd[:, k]
        np.testing.assert_allclose(tr.u_p[:, k], w, rtol=0, atol=1e-12)
    noisy = simulate(model, ctrl, ref, horizon=100.0, seed=1, n_runs=2, noise=MeasurementNoise(std=0.0),
                     components=[SlowPump(tau=5.0, readback_std=0.01)])
    np.testing.assert_array_equal(noisy.u_p, tr.u_p)
    assert 0.008 < np.std(noisy.u_m - noisy.u_p) < 0.012


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_the_example_spec_runs_from_any_folder_with_its_modules_beside_it(tmp_path, monkeypatch, jobs):
    """`rzda run docs/examples/my_plant.toml` from the repository's root (its comment) or from anywhere: the spec's
    `module:Class` names are looked for beside the spec, in the workers too."""
    import sys

    for name in ("my_plant", "my_detector"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))  # (not the examples' folder: sys.path as a user has it)
    monkeypatch.chdir(tmp_path)
    assert str(EXAMPLES) not in sys.path
    assert main(["run", str(EXAMPLES / "my_plant.toml"), "--out", "o", "--quiet", "--allow-imports",
                 "--jobs", jobs]) == 0
    # the report from anywhere too: the folder's manifest says where the spec (and its modules) were
    for name in ("my_plant", "my_detector"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    assert main(["report", "o", "--quiet"]) == 2  # the plant is module:Class: the opt-in first
    assert main(["report", "o", "--quiet", "--allow-imports", "--jobs", jobs]) == 0


def test_the_example_detector_with_parameters_and_commissioning_passes_its_suite_and_runs_in_a_study(
        examples, tmp_path):
    from my_detector import InputAboveCommissioning

    import rzda_compare as rc

    assert InputAboveCommissioning(tau=30.0).get_params() == {"tau": 30.0, "absolute": False}
    failed = [r for r in check_detector(InputAboveCommissioning()) if not r["passed"]]
    assert not failed, failed
    spec = read_spec_file(EXAMPLES.parent.parent / "studies" / "smoke.toml")
    spec["detectors"] = [{"kind": "my_detector:InputAboveCommissioning", "params": {"tau": 30.0}}]
    res = rc.run_study(spec, tmp_path / "o", progress="none", allow_imports=True)
    ok = res.summary[res.summary["status"] == "ok"]
    assert len(ok) == res.summary["case"].nunique() and (ok["information"] == "u_p, y; commissioning").all()
    with pytest.raises(rc.SpecError, match=r"^detectors\[0\]\.params\.tau: must be > 0 s \(got 0\)"):
        spec["detectors"][0]["params"] = {"tau": 0.0}
        rc.run_study(spec, tmp_path / "bad", progress="none", allow_imports=True)
