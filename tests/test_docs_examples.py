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
    for name in ("my_plant", "my_detector"):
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
