"""The rzda command: runs a spec; bad input exits 2 with one line naming the field, writing nothing."""

from pathlib import Path

import pytest

from rzda_compare.cli import main

STUDIES = Path(__file__).resolve().parent.parent / "studies"
GOOD = (STUDIES / "paper_a.toml").read_text()


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("[sim]", "[sim]\ntua = 3"), "sim.tua: unknown key"),
    (lambda s: s.replace("Ts = 0.25", "Ts = \"fast\""), "sim.Ts: must be a number (got str 'fast')"),
    (lambda s: s.replace("Ts = 0.25", "Ts = -0.5"), "sim.Ts: must be > 0 (got -0.5)"),
    (lambda s: s.replace("end = 1000.0", "end = 600.0"), "attack.onset: must be < attack.end (got 700 >= 600)"),
    (lambda s: s.replace("level = 10.0", "level = -2.0"), "reference"),
    (lambda s: s.replace('kind = "nominal_residual"', 'kind = "nope"'), "unknown detector 'nope'"),
])
def test_bad_spec_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, edit, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(edit(GOOD))
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert message in err
    assert not out.exists()


def test_missing_spec_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_run_prints_indices_and_writes_table(tmp_path, capsys):
    spec = tmp_path / "short.toml"
    spec.write_text(GOOD.replace("horizon = 1200.0", "horizon = 1000.0").replace("Ts = 0.25", "Ts = 1.0"))
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "recovery_bias_aware" in text and "gamma" in text and "paper claims" in text
    assert (tmp_path / "o" / "scenario.csv").exists() and list((tmp_path / "o" / "traces").glob("*/attacked.npz"))


def test_list_shows_registered_detectors(capsys):
    assert main(["list"]) == 0
    assert "nominal_residual" in capsys.readouterr().out


def test_run_detector_study_prints_the_comparison(tmp_path, capsys):
    spec = tmp_path / "det.toml"
    spec.write_text("""name = "tiny"
[reference]
level = 10.0
[noise]
noise_std = 0.1
[[detectors]]
kind = "nominal_residual"
[[detectors]]
kind = "controller_replica"
[calibration]
n_runs = 20
target_far = 0.05
[sim]
n_runs = 4
horizon = 1000.0
""")
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "controller_replica" in text and "(oracle)" in text and "AUC" in text
    for name in ("summary.csv", "results.csv", "scenario.csv", "spec.json", "manifest.json"):
        assert (tmp_path / "o" / name).exists()


def test_unknown_detector_in_a_comparison_exits_2(tmp_path, capsys):
    spec = tmp_path / "det.toml"
    spec.write_text('name = "tiny"\n[[detectors]]\nkind = "nope"\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "detectors[0].kind: unknown detector 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


SMOKE = STUDIES / "smoke.toml"


def test_a_folder_of_another_spec_exits_2_and_is_kept(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0
    other = tmp_path / "other.toml"
    other.write_text(SMOKE.read_text().replace("n_runs = 4", "n_runs = 5"))
    before = (out / "results.csv").read_bytes()
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2
    assert "holds the results of another spec ('smoke'" in capsys.readouterr().err
    assert (out / "results.csv").read_bytes() == before


def test_some_failed_cases_exit_1(tmp_path, fail_noise_case, capsys):
    fail_noise_case("boom")
    assert main(["run", str(SMOKE), "--out", str(tmp_path / "o")]) == 1
    captured = capsys.readouterr()
    assert "FAILED: FloatingPointError: boom" in captured.out
    assert "[2/2] case 1 (noise.noise_std=0.1) FAILED; failures 1" in captured.err


def test_bad_jobs_value_is_a_usage_error(tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["run", str(SMOKE), "--out", str(tmp_path / "o"), "--jobs", "0"])
    assert exc.value.code == 2
