"""Registries: every declared entry point resolves to a class of its contract; nothing else can be named."""

import tomllib
from pathlib import Path

import pytest

from rzda_compare.registry import (
    ALLOW_IMPORTS_ENV,
    GROUPS,
    RegistryError,
    allow_imports,
    available,
    imports_allowed,
    resolve,
)
from rzda_compare.spec import SpecError, fields_markdown, load_study

ROOT = Path(__file__).resolve().parent.parent
DECLARED = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]


@pytest.mark.parametrize("kind", list(GROUPS))
def test_the_installed_registry_is_what_pyproject_declares(kind):
    # the installed metadata must carry every entry point of pyproject.toml (and no stale one)
    assert available(kind) == dict(sorted(DECLARED[GROUPS[kind]].items()))


@pytest.mark.parametrize("kind, name", [(k, n) for k in GROUPS for n in DECLARED[GROUPS[k]]])
def test_every_registered_component_resolves_to_its_contract(kind, name):
    cls = resolve(kind, name)
    assert isinstance(cls, type)


def test_every_detector_module_in_the_detectors_folder_is_registered():
    stems = {p.stem for p in (ROOT / "rzda_compare" / "detectors").glob("*.py") if p.stem != "__init__"}
    # a detector's compiled kernel beside its numpy code: <detector>_kernel, or <detector>_kernel_<part>
    kernels = {s for s in stems if s.endswith("_kernel") or "_kernel_" in s}
    registered = {v.split(":")[0].rsplit(".", 1)[1] for v in DECLARED[GROUPS["detector"]].values()}
    assert stems - kernels == registered
    assert {s.split("_kernel")[0] for s in kernels} <= registered


@pytest.mark.parametrize("kind, name, message", [
    ("detector", "subprocess:run", "detector 'subprocess:run' is a function, not a subclass of "
                                   "rzda_compare.detector.Detector"),
    ("detector", "os:system", "detector 'os:system' is a builtin_function_or_method, not a subclass"),
    ("detector", "rzda_compare.mitigators:NNRecovery", "is a class NNRecovery, not a subclass of "
                                                       "rzda_compare.detector.Detector"),
    ("plant", "builtins:dict", "is a class dict, not a subclass of rzda_compare.plant.Plant"),
    ("attack", "nope", "unknown attack 'nope' (registered: basis_signal, bias_injection, controller_steering, "
                       "covert, denial_of_service, disclosure_zda, disclosure_zda_filtered, input_override, "
                       "readback_zda, replay, robust_zda, scaled_zda, statistic_matching; or give"),
    ("mitigator", "no_such_module_xyz:Thing", "cannot import module 'no_such_module_xyz'"),
])
def test_a_name_of_the_wrong_contract_is_refused_without_calling_it(kind, name, message):
    with allow_imports(), pytest.raises(RegistryError) as exc:
        resolve(kind, name)
    assert message in str(exc.value)


@pytest.mark.parametrize("allowed, message", [(False, "is not registered"), (True, "not a subclass of")])
def test_a_spec_naming_a_command_runs_nothing(tmp_path, monkeypatch, allowed, message):
    sentinel = tmp_path / "sentinel"
    monkeypatch.chdir(tmp_path)
    for section in ({"detectors": [{"kind": "subprocess:run", "params": {"args": ["touch", str(sentinel)]}}]},
                    {"detector": {"kind": "os:system", "params": {"command": f"touch {sentinel}"}}},
                    {"mitigators": [{"kind": "subprocess:call", "params": {"args": ["touch", str(sentinel)]}}]}):
        with allow_imports(allowed), pytest.raises(SpecError, match=message):
            load_study({"name": "evil", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"}, **section})
    assert not sentinel.exists()


ZEN = {"name": "zen", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
       "detectors": [{"kind": "this:Zen"}]}


def test_a_spec_naming_module_class_imports_nothing_unless_imports_are_allowed(monkeypatch, capfd):
    import sys

    monkeypatch.delitem(sys.modules, "this", raising=False)
    monkeypatch.delenv(ALLOW_IMPORTS_ENV, raising=False)
    with pytest.raises(SpecError) as exc:
        load_study(ZEN)
    assert str(exc.value).startswith("detectors[0].kind: detector 'this:Zen' is not registered")
    assert "--allow-imports" in str(exc.value)
    assert "this" not in sys.modules and capfd.readouterr().out == ""  # the Zen of Python was not printed
    monkeypatch.setenv(ALLOW_IMPORTS_ENV, "1")  # opted in: the module is imported, then the name is checked
    with pytest.raises(SpecError, match="module 'this' has no attribute 'Zen'"):
        load_study(ZEN)
    assert "this" in sys.modules and "Beautiful is better than ugly" in capfd.readouterr().out


def test_module_class_is_refused_by_default_and_named_by_code_only_on_purpose(monkeypatch):
    """The one gate: ``resolve`` refuses ``module:Class`` unless imports are allowed; code that names a class
    of its own says so (``spec=False``)."""
    monkeypatch.delenv(ALLOW_IMPORTS_ENV, raising=False)
    with pytest.raises(RegistryError, match="is not registered"):
        resolve("detector", "rzda_compare.detectors.luenberger:Luenberger")
    assert resolve("detector", "rzda_compare.detectors.luenberger:Luenberger", spec=False).__name__ == "Luenberger"
    with allow_imports():
        assert resolve("detector", "rzda_compare.detectors.luenberger:Luenberger").__name__ == "Luenberger"
        with allow_imports(False):
            assert not imports_allowed()
        assert imports_allowed()


def test_a_detector_in_the_current_folder_plugs_in_without_pythonpath(tmp_path, monkeypatch):
    (tmp_path / "my_local_detector.py").write_text(
        "from rzda_compare import Detector\n\n\nclass Mine(Detector):\n    parameters = {}\n\n"
        "    def _reset(self, setup, rng):\n        pass\n\n    def _update(self, u_p, y):\n        return u_p * 0\n")
    monkeypatch.chdir(tmp_path)
    with allow_imports():
        cls = resolve("detector", "my_local_detector:Mine")
    assert cls.__name__ == "Mine"


def test_the_field_tables_of_the_studies_readme_are_generated_from_the_declarations():
    text = (ROOT / "studies" / "README.md").read_text()
    begin, end = "<!-- rzda fields: begin -->\n", "<!-- rzda fields: end -->"
    block = text[text.index(begin) + len(begin):text.index(end)]
    assert block == fields_markdown(), "run `rzda fields` and paste its output between the markers"


def test_two_spec_folders_with_a_module_of_one_name_are_refused_not_mixed(tmp_path, monkeypatch):
    """``a/same_name_det.py`` and ``b/same_name_det.py``: one process holds one module of a name, so the spec
    beside ``b`` is refused, naming both folders, instead of running ``a``'s class."""
    import sys

    from rzda_compare import registry

    body = ("from rzda_compare import Detector\n\n\nclass D(Detector):\n    parameters = {}\n    WHERE = {!r}\n\n"
            "    def _reset(self, setup, rng):\n        pass\n\n"
            "    def _update(self, u_p, y):\n        return u_p * 0\n")
    for name in "ab":
        (tmp_path / name).mkdir()
        (tmp_path / name / "same_name_det.py").write_text(body.replace("{!r}", repr(name)))
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    monkeypatch.setattr(registry, "_FROM_FOLDER", {})
    monkeypatch.delitem(sys.modules, "same_name_det", raising=False)
    with allow_imports():
        with registry.modules_beside(tmp_path / "a"):
            assert resolve("detector", "same_name_det:D").WHERE == "a"
            assert resolve("detector", "same_name_det:D").WHERE == "a"  # the same folder again: the same module
        with registry.modules_beside(tmp_path / "b"), pytest.raises(RegistryError) as err:
            resolve("detector", "same_name_det:D")
    assert f"already imported from {tmp_path / 'a'}, and {tmp_path / 'b'} has another" in str(err.value)
    sys.modules.pop("same_name_det", None)
