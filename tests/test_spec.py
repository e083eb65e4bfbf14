"""Spec expansion: a list sweeps a field, cartesian product, zipped groups, errors with field paths."""

import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.spec import expand_spec, load_study

BASE = {"name": "s", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
        "reference": {"kind": "constant", "level": 10.0}, "detectors": [{"kind": "nominal_residual"}]}


def _params(data):
    return [c["params"] for c in expand_spec(data)]


def test_no_list_no_sweep():
    (case,) = expand_spec(BASE)
    assert case["params"] == {} and case["data"]["reference"]["level"] == 10.0


def test_cartesian_product_in_schema_order():
    data = {**BASE, "reference": {"kind": "constant", "level": [5.0, 10.0]}, "noise": {"noise_std": [0.0, 0.1, 0.2]}}
    ps = _params(data)
    assert len(ps) == 6
    assert ps[:3] == [{"reference.level": 5.0, "noise.noise_std": v} for v in (0.0, 0.1, 0.2)]
    assert ps[3]["reference.level"] == 10.0


def test_zipped_fields_move_together():
    data = {**BASE, "reference": {"kind": "constant", "level": [2.0, 5.0, 10.0]},
            "design": {"point": [[2.0, 2.0], [5.0, 5.0], [10.0, 10.0]]}, "noise": {"noise_std": [0.0, 0.1]},
            "sweep": {"zip": [["reference.level", "design.point"]]}}
    cases = expand_spec(data)
    assert len(cases) == 6
    for c in cases:
        assert c["data"]["design"]["point"] == [c["data"]["reference"]["level"]] * 2
    assert "sweep" not in cases[0]["data"]


def test_vectors_are_not_sweeps_but_lists_of_vectors_are():
    assert _params({**BASE, "alarm": {"window": [400.0, 700.0]}}) == [{}]
    ps = _params({**BASE, "alarm": {"window": [[400.0, 700.0], [600.0, 700.0]]}})
    assert [p["alarm.window"] for p in ps] == ["[400.0,700.0]", "[600.0,700.0]"]


def test_an_array_of_tables_sweeps_a_whole_section_with_labels():
    data = {**BASE, "reference": [{"label": "flat", "kind": "constant", "level": 10.0},
                                  {"kind": "sine", "offset": 10.0, "amplitude": 1.0, "omega": 0.05}]}
    raw, cases = load_study(data)
    assert [c["params"]["reference"] for c in cases][0] == "flat"
    assert cases[1]["spec"].reference.kind == "sine"
    assert "label" not in cases[0]["spec"].reference.model_dump()


def test_mismatch_factor_interpolates_the_nominal_model():
    _, cases = load_study({**BASE, "plant": {"kind": "four_tank", "mismatch": [0.0, 1.0, 1.25]}})
    nominal = [rc.spec.build_plants(c["spec"])[1].params for c in cases]
    assert nominal[0] == ft.TRUE
    assert nominal[1] == ft.NOMINAL
    assert nominal[2].a_L == pytest.approx(ft.TRUE.a_L + 1.25 * (ft.NOMINAL.a_L - ft.TRUE.a_L))


def test_p_minus_runs_with_its_own_gains_and_an_explicit_offset():
    _, (case,) = load_study({**BASE, "plant": {"kind": "four_tank", "true": "P-"}, "attack": {"kind": "robust_zda",
                                                                                              "delta0": [[-0.05,
                                                                                                          0.0]]}})
    assert case["spec"].controller.params["kp"] == list(ft.P_MINUS_KP)
    assert case["spec"].plant.nominal.preset == "P- nominal"


def test_a_nominal_model_that_cannot_hold_the_set_point_is_refused_before_running():
    # extrapolated to 1.5 the nominal model needs a negative voltage on pump 1 at 10 cm
    with pytest.raises(rc.SpecError, match=r"^reference: x_ref=\[10.0, 10.0\] cannot be held: its steady pump "
                                           r"voltage \[-0.35.* is negative \(plant.nominal\)"):
        load_study({**BASE, "plant": {"kind": "four_tank", "mismatch": 1.5}})


@pytest.mark.parametrize("data, message", [
    ({**BASE, "noise": {"noise_std": []}}, "noise.noise_std: an empty list sweeps nothing"),
    ({**BASE, "sweep": {"zip": [["noise.noise_std"]]}}, "sweep.zip[0]: 'noise.noise_std' is not a swept field"),
    ({**BASE, "reference": {"kind": "constant", "level": [1.0, 2.0]}, "noise": {"noise_std": [0.0]},
      "sweep": {"zip": [["reference.level", "noise.noise_std"]]}},
     "sweep.zip[0]: zipped fields must have the same number of values (reference.level has 2, noise.noise_std has 1)"),
    ({**BASE, "reference": [1, 2]}, "reference: must be a table, or a non-empty array of tables to sweep it"),
])
def test_sweep_errors_name_the_field(data, message):
    with pytest.raises(rc.SpecError) as exc:
        expand_spec(data)
    assert str(exc.value).startswith(message)


@pytest.mark.parametrize("data, message", [
    ({**BASE, "noise": {"noise_std": [0.1, -1.0]}}, "noise.noise_std: must be >= 0 (got -1.0)"),
    ({**BASE, "attack": {"kind": "robust_zda", "onset": [700.0, 1100.0]}},
     "attack.onset: must be < attack.end (got 1100 >= 1000)"),
    ({**BASE, "plant": {"kind": "four_tank", "nominal": "NOMINAL"}},
     "plant.nominal: unknown preset 'NOMINAL' of FourTank"),
    ({**BASE, "plant": {"kind": "four_tank", "true": "P-"}, "controller": {"kp": [0.75, -0.06], "ki": [0.0068,
                                                                                                       -0.00027]}},
     "controller: does not stabilise the linearised loop of FourTank at y* = [10.0, 10.0]: closed-loop pole at "
     "+0.001154 1/s"),
    ({**BASE, "plant": {"kind": "four_tank", "true": "P-"}},
     "attack.delta0: the zero dynamics of FourTank at y* = [10.0, 10.0] have no "
                                        "unstable mode (eigenvalues [-0.1915, -0.01229] 1/s): the plant is minimum"),
    ({**BASE, "reference": {"kind": "constant", "level": 25.0}}, "reference: h1 = 25 cm at t = 0 s is outside the "
                                                                  "physical range (0, 20] cm of FourTank"),
    ({**BASE, "plant": {"kind": "four_tank", "true": {"preset": "P+", "u_min": -1.0}}},
     "plant.true.u_min: must be >= 0 V (got -1)"),
    ({**BASE, "plant": {"kind": "four_tank", "nominal": {"preset": "P+ nominal", "sigma1": 1.0}}},
     "plant.nominal.sigma1: must be > 0, < 1 (got 1)"),
    ({**BASE, "plant": {"kind": "four_tank", "true": {"preset": "P+", "u_max": -1.0}}},
     "plant.true: FourTankParams.u_min must be < u_max"),
    ({**BASE, "plant": {"kind": "subprocess:run"}}, "plant.kind: plant 'subprocess:run' is not registered"),
    ({**BASE, "detectors": [{"label": "x"}]}, "detectors[0].kind: is required"),
    ({**BASE, "detectors": [{"kind": "ukf"}, {"kind": "ukf"}]}, "detectors[1].label: duplicate label 'ukf'"),
    ({**BASE, "detectors": [{"kind": "ukf", "gain": 2}]}, "detectors[0].gain: unknown key"),
    ({**BASE, "detectors": [{"kind": "ukf"}], "calibration": {"n_runs": 20, "target_far": 0.01}},
     "calibration.n_runs: 20 attack-free runs cannot resolve"),
    ({**BASE, "evaluation": {"commissioning": [400.0, 800.0]}}, "evaluation.commissioning: must end by attack.onset"),
    ({**BASE, "design": {"point": [10.0]}}, "design.point: FourTank has 2 output(s) (h1, h2); got [10.0]"),
])
def test_every_case_is_validated_before_anything_runs(data, message):
    with pytest.raises(rc.SpecError) as exc:
        load_study(data)
    assert str(exc.value).startswith(message)


def test_sim_backend_is_checked_and_is_not_part_of_a_cases_id():
    from rzda_compare.study import expand_cases

    with pytest.raises(rc.SpecError, match=r"^sim\.backend: must be one of \['compiled', 'numpy'\] \(got 'gpu'\)$"):
        expand_cases({**BASE, "sim": {"backend": "gpu"}})
    ids = {b: expand_cases({**BASE, "sim": {"backend": b}})[1][0].case_id for b in ("compiled", "numpy")}
    assert ids["compiled"] == ids["numpy"] == expand_cases(BASE)[1][0].case_id


# --- plants that declare fewer class data ------------------------------------------------------------------

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402

from rzda_compare.plant import Plant, Signal  # noqa: E402
from rzda_compare.registry import allow_imports  # noqa: E402
from rzda_compare.spec import SpecError, plant_models  # noqa: E402


@dataclasses.dataclass(frozen=True)
class TankParams:
    a: float = 1.0
    b: float = 0.5


class ParamsNoPresets(Plant):
    """One tank, ``x' = -a sqrt(x) + b u``; parameters declared, no presets."""

    Params = TankParams
    states = (Signal("x", "cm"),)
    inputs = (Signal("u", "V"),)
    outputs = (Signal("x", "cm"),)
    output_index = (0,)

    def __init__(self, params=TankParams()):
        self.params = params
        self.u_min, self.u_max = np.zeros(1), np.full(1, 10.0)
        self.y_min, self.y_max = np.zeros(1), np.full(1, 20.0)

    def f(self, x):
        return -self.params.a * np.sqrt(np.maximum(np.asarray(x, float), 0.0))

    def g(self, x):
        return np.broadcast_to(np.array([[self.params.b]]), np.shape(x)[:-1] + (1, 1))


class NoParams(ParamsNoPresets):
    Params = None

    def __init__(self):
        super().__init__(TankParams())


def _plant(kind, **table):
    from rzda_compare.spec import PlantSpec
    from rzda_compare.spec.components import _validate_plant

    with allow_imports():
        return PlantSpec.model_validate(_validate_plant({"kind": f"test_spec:{kind}", **table}))


def test_a_true_table_is_applied_to_a_plant_without_presets(monkeypatch):
    monkeypatch.setenv("RZDA_ALLOW_IMPORTS", "1")  # the plant is this module's class
    pl = _plant("ParamsNoPresets", true={"a": 2.0})
    true, nominal = plant_models(pl)
    assert true.params.a == 2.0 and nominal.params.a == 2.0  # the nominal model defaults to the true one
    pl = _plant("ParamsNoPresets", true={"a": 2.0}, nominal={"b": 0.25})
    true, nominal = plant_models(pl)
    assert (true.params.a, true.params.b, nominal.params.a, nominal.params.b) == (2.0, 0.5, 1.0, 0.25)
    with pytest.raises(SpecError, match=r"^plant\.true\.c: unknown parameter of ParamsNoPresets \(known: preset, a"):
        _plant("ParamsNoPresets", true={"c": 1.0})
    with pytest.raises(SpecError, match=r"^plant\.true: unknown preset 'P\+' of ParamsNoPresets \(presets: none\)"):
        _plant("ParamsNoPresets", true="P+")


@pytest.mark.parametrize("table, path", [({"true": {"a": 2.0}}, "plant.true"), ({"nominal": "x"}, "plant.nominal"),
                                         ({"mismatch": 0.5}, "plant.mismatch")])
def test_a_plant_without_parameters_refuses_models_and_mismatch_by_field(table, path):
    with pytest.raises(SpecError) as exc:
        _plant("NoParams", **table)
    assert str(exc.value).startswith(f"{path}: NoParams declares no parameters (no Params)")


def test_mismatch_interpolates_a_plant_without_presets(monkeypatch):
    monkeypatch.setenv("RZDA_ALLOW_IMPORTS", "1")  # the plant is this module's class
    pl = _plant("ParamsNoPresets", true={"a": 2.0}, nominal={"a": 1.0}, mismatch=0.25)
    _, nominal = plant_models(pl)
    assert nominal.params.a == pytest.approx(1.75)


# --- a vector field reads a list as the vector ------------------------------------------------------------

def test_a_list_for_a_number_or_vector_parameter_is_the_vector_and_a_list_of_lists_sweeps_it():
    (case,) = expand_spec({**BASE, "attack": {"kind": "robust_zda", "delta0": [0.05, 0.0]}})
    assert case["params"] == {} and case["data"]["attack"]["delta0"] == [0.05, 0.0]
    cases = expand_spec({**BASE, "attack": {"kind": "robust_zda", "delta0": [[0.05, 0.0], [0.1, 0.0]]}})
    assert [c["data"]["attack"]["delta0"] for c in cases] == [[0.05, 0.0], [0.1, 0.0]]
    with pytest.raises(rc.SpecError) as exc:  # one number short: the error shows what was given
        load_study({**BASE, "attack": {"kind": "robust_zda", "delta0": [0.5]}})
    assert "attack.delta0" in str(exc.value) and "[0.5]" in str(exc.value)


def test_reference_level_is_the_field_marked_swept_by_a_list():
    assert [c["data"]["reference"]["level"] for c in expand_spec({**BASE, "reference": {"level": [5.0, 10.0]}})] \
        == [5.0, 10.0]
    (case,) = expand_spec({**BASE, "reference": {"level": [[10.0, 12.0]]}})
    assert case["data"]["reference"]["level"] == [10.0, 12.0]


def test_the_studies_readme_lists_every_shipped_study_with_its_case_count():
    import re
    from pathlib import Path

    from rzda_compare.spec import read_spec_file

    studies = Path(__file__).resolve().parent.parent / "studies"
    text = (studies / "README.md").read_text().split("## Shipped studies", 1)[1]
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    listed = {}
    for row in rows:
        files, *_, cases = [c.strip() for c in row.strip("|").split("|")]
        for name in re.findall(r"`([\w.]+\.toml)`", files):
            listed[name] = cases.split()[0]
    shipped = sorted(p.name for p in studies.glob("*.toml"))
    assert sorted(listed) == shipped
    for name in shipped:
        n = len(expand_spec(read_spec_file(studies / name)))
        assert listed[name] == str(n), (name, listed[name], n)


def test_the_studies_readme_prints_the_plants_study_defaults():
    from pathlib import Path

    from rzda_compare.four_tank import FourTank
    from rzda_compare.hydro_turbine import HydroTurbine
    from rzda_compare.van_de_vusse import VanDeVusse

    text = (Path(__file__).resolve().parent.parent / "studies" / "README.md").read_text()
    keys = list(FourTank.study_defaults) + [k for k in HydroTurbine.study_defaults if k not in FourTank.study_defaults]

    def cell(cls, key):
        if key in cls.study_defaults:
            return str(cls.study_defaults[key])
        return "the attack's default" if key.startswith("attack.") else "required"

    for key in keys:
        row = f"| `{key}` | {cell(FourTank, key)} | {cell(VanDeVusse, key)} | {cell(HydroTurbine, key)} |"
        assert row in text, row


def test_a_plant_without_study_defaults_needs_the_plant_scaled_fields(monkeypatch):
    from rzda_compare.four_tank import FourTank

    monkeypatch.setattr(FourTank, "study_defaults", {})
    with pytest.raises(SpecError, match=r"^sim\.horizon: is required: FourTank declares no default for it"):
        load_study(BASE)
    spec = {**BASE, "sim": {"horizon": 1200.0}, "alarm": {"window": [400.0, 700.0], "floor": 0.05},
            "evaluation": {"commissioning": [400.0, 700.0], "early": 60.0}, "requirements": {"deadline": 60.0}}
    with pytest.raises(SpecError, match=r"^attack\.onset: is required"):
        load_study(spec)
    spec["attack"] = {"kind": "robust_zda", "onset": 700.0, "end": 1000.0, "delta0": 0.05}
    (case,) = load_study(spec)[1]
    assert case["spec"].reference.level == 10.0  # BASE gives it
    with pytest.raises(SpecError, match=r"^reference\.level: is required for a constant reference"):
        load_study({**spec, "reference": {"kind": "constant"}})


# --- the typed spec and its JSON Schema -------------------------------------------------------------------

def test_a_validated_case_is_read_as_attributes_and_dumps_to_its_identity():
    from rzda_compare.spec import Spec

    (case,) = load_study(BASE)[1]
    spec = case["spec"]
    assert isinstance(spec, Spec)
    assert (spec.sim.Ts, spec.attack.onset, spec.plant.kind, spec.detectors[0].label) == (
        0.25, 700.0, "four_tank", "nominal_residual")
    assert spec.detector is None  # no recovery: the in-loop detector is not part of the case
    assert Spec.from_validated(spec.model_dump()).model_dump() == spec.model_dump()


def test_the_json_schema_accepts_every_shipped_study_and_refuses_a_type_error():
    import json
    from pathlib import Path

    import jsonschema

    from rzda_compare.spec import json_schema, read_spec_file

    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    check = jsonschema.Draft202012Validator(json.loads(json.dumps(schema)))
    root = Path(__file__).parents[1]
    files = sorted((root / "studies").glob("*.toml")) + [root / "benchmarks" / "mc_1000.toml",
                                                          root / "docs" / "examples" / "my_plant.toml"]
    for f in files:
        errors = [e.message for e in check.iter_errors(read_spec_file(f))]
        assert not errors, f"{f.name}: {errors[:2]}"
    for bad in ({**BASE, "sim": {"Ts": "fast"}}, {**BASE, "sim": {"dt": 1.0}}, {**BASE,
                                                                                "calibration": {"target_far": 2}},
                {**BASE, "detectors": [{"kind": "luenberger", "params": {"poles": "x"}}]}):
        assert not check.is_valid(bad), bad


def test_rzda_schema_prints_the_schema(capsys):
    import json

    from rzda_compare.cli import main

    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["properties"]["sim"]["anyOf"][0]["properties"]["Ts"]["anyOf"][0] == {
        "type": "number", "exclusiveMinimum": 0, "default": 0.25,
        "description": "sample period of controller, attack and detectors; below horizon", "unit": "s"}


def test_the_framework_field_table_in_the_studies_readme_is_generated_from_the_models():
    from pathlib import Path

    from rzda_compare.spec import sections_markdown

    text = (Path(__file__).parents[1] / "studies" / "README.md").read_text()
    assert sections_markdown() in text


def test_the_rules_between_sections_are_the_typed_spec_s_model_validator():
    """A stored spec read back is checked by the same rules: a commissioning window moved past the onset."""
    from rzda_compare.spec import Spec

    data = load_study("studies/smoke.toml")[1][0]["spec"].model_dump()
    assert Spec.from_validated(data).alarm.window == data["alarm"]["window"]
    data["alarm"]["window"] = [0.0, data["attack"]["onset"] + 10.0]
    with pytest.raises(SpecError) as err:
        Spec.from_validated(data)
    assert err.value.path == "alarm.window" and "must end by attack.onset" in err.value.reason


@pytest.mark.parametrize("noise, field", [({"noise_std": 1e308}, "noise.noise_std"),
                                          ({"noise_std": 25.0}, "noise.noise_std"),
                                          ({"noise_power": 1e300, "noise_ts": 1.0}, "noise.noise_power")])
def test_a_noise_larger_than_the_outputs_range_is_refused_by_validation(noise, field):
    """A value its field accepts and that cannot run (every detector then met a non-finite input)."""
    data = {**BASE, "noise": noise}
    with pytest.raises(rc.SpecError) as err:
        load_study(data)
    assert err.value.path == field and "more than its whole range (20 cm)" in err.value.reason
