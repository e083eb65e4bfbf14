"""The source revision a study's manifest records: git's in a checkout, the build's in an installed copy."""

import subprocess
from pathlib import Path

from rzda_compare.study.store import _git_revision

ROOT = Path(__file__).resolve().parent.parent


def test_a_checkout_records_git_revision():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert _git_revision().removesuffix("+dirty") == head


def test_the_build_records_the_revision_an_installed_copy_reports(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("rzda_setup", ROOT / "setup.py")
    setup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(setup)  # not __main__: defines the build hook, builds nothing
    assert setup.write_revision(tmp_path)
    recorded = (tmp_path / "rzda_compare" / "_revision.txt").read_text().strip()
    assert recorded.removesuffix("+dirty") == _git_revision().removesuffix("+dirty")
    assert _git_revision(tmp_path / "rzda_compare") == recorded  # no .git beside it: the recorded one
    (tmp_path / "rzda_compare" / "_revision.txt").unlink()
    assert _git_revision(tmp_path / "rzda_compare") is None


def test_the_manifest_states_the_results_format(tmp_path):
    import json
    from pathlib import Path

    from rzda_compare.spec import read_spec_file
    from rzda_compare.study import run_study
    from rzda_compare.study.store import RESULTS_FORMAT

    spec = read_spec_file(Path(__file__).resolve().parent.parent / "studies" / "smoke.toml")
    spec.update(noise={"noise_std": 0.05}, detectors=[{"kind": "input_drift"}])
    spec["sim"].update(n_runs=2)
    spec["calibration"].update(n_runs=20)
    run_study(spec, tmp_path / "o", progress="none")
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["results_format"] == RESULTS_FORMAT == 2
