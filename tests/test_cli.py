"""The rzda command: runs a spec; bad input exits 2 with one line naming the field, writing nothing."""

import json
import sys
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


def test_list_shows_registered_detectors_with_their_information_and_attacks_with_their_resources(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "nominal_residual" in out and "reads u_p, y; knows controller, nominal model" in out
    lines = out.splitlines()
    i = next(k for k, line in enumerate(lines) if line.split()[:1] == ["robust_zda"])
    assert lines[i + 1].strip() == "model nominal; reads reference; writes actuators"


def test_run_detector_study_prints_the_comparison(tmp_path, capsys):
    spec = tmp_path / "det.toml"
    spec.write_text("""name = "tiny"
[plant]
kind = "four_tank"
[attack]
kind = "robust_zda"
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
    row = next(line for line in text.splitlines() if line.startswith("controller_replica"))
    assert "0.00 [0.00,0.60]" in row and "0.0 [0.0,0.0]" in row  # 0 of 4 runs: up to 0.60 at 95 %
    assert "[lo,hi]: 95 % intervals: exact binomial (Clopper-Pearson) for the rates" in text
    assert ("note: calibration.n_runs = 20 attack-free runs cannot resolve target_far = 0.05: even with no false "
            "alarm the upper end of the 95 % interval of the false-alarm rate is 0.168; at least 72 runs are "
            "needed") in text
    for name in ("summary.csv", "results.csv", "scenario.csv", "spec.json", "manifest.json"):
        assert (tmp_path / "o" / name).exists()


def test_a_summary_without_intervals_prints_the_values_alone():
    import io

    import pandas as pd

    from rzda_compare.cli.tables import _print_detection

    row = {"case": 0, "detector": "nominal_residual", "status": "ok", "error": "", "threshold": 1.44,
           "target_far": 0.01, "far": 0.01, "missed_rate": 0.0, "delay_median": 35.38, "auc": 1.0,
           "auc_early": 0.5, "information": "u_p, y"}
    out = io.StringIO()
    _print_detection("old", pd.DataFrame([row]), out=out)
    text = out.getvalue()
    assert "[lo,hi]" not in text and "0.01 [" not in text and "note:" not in text
    assert text.splitlines()[-1].split() == ["nominal_residual", "1.44", "0.01", "0.00", "35.4", "1.00", "0.50",
                                             "undecided", "u_p,", "y"]


def test_the_console_table_counts_late_runs_with_the_missed_and_prints_the_verdict():
    """Every run detected after the deadline: the table says missed or late 1.00 and the row fails on misses
    (it said "missed 0.00")."""
    import io

    import pandas as pd

    from rzda_compare.cli.tables import _print_detection
    from rzda_compare.stats import binomial_interval

    (lo, hi), (flo, fhi) = binomial_interval(40, 40), binomial_interval(0, 40)
    row = {"case": 0, "detector": "slow", "status": "ok", "error": "", "threshold": 1.0, "target_far": 0.05,
           "far_budget": 0.05, "miss_budget": 0.05, "far": 0.0, "far_lo": flo, "far_hi": fhi, "missed_rate": 0.0,
           "late_rate": 1.0, "missed_or_late": 1.0, "missed_or_late_lo": lo, "missed_or_late_hi": hi,
           "delay_median": 90.0, "auc": 1.0, "auc_early": 0.5, "information": "u_p"}
    out = io.StringIO()
    _print_detection("late", pd.DataFrame([row]), out=out)
    lines = out.getvalue().splitlines()
    assert "missed or late" in lines[2] and "verdict" in lines[2]
    assert lines[3].split()[4:6] == ["1.00", "[0.91,1.00]"] and lines[3].split()[-2:] == ["misses", "u_p"]


def test_unknown_detector_in_a_comparison_exits_2(tmp_path, capsys):
    spec = tmp_path / "det.toml"
    spec.write_text('name = "tiny"\n[plant]\nkind = "four_tank"\n[attack]\nkind = "robust_zda"\n'
                    '[[detectors]]\nkind = "nope"\n')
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


# --- the output folder: lock, interruption, code version ----------------------------------------------------

SMOKE = STUDIES / "smoke.toml"
#: smoke, one case of 12 small tasks, so a run lasts long enough to be interrupted.
SLOW = SMOKE.read_text().replace("block_runs = 10", "block_runs = 2").replace("noise_std = [0.05, 0.1]",
                                                                             "noise_std = 0.05")


def _rzda(*args, **kw):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "rzda_compare", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def test_a_folder_another_run_is_writing_to_is_refused(tmp_path, capsys):
    from rzda_compare.study.lock import FolderLock

    out = tmp_path / "o"
    out.mkdir()
    with FolderLock(out):
        assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: --out {out}: another rzda run is writing to this folder (pid ")
    assert len(err.splitlines()) == 1
    assert [p.name for p in out.iterdir()] == [".lock"]  # nothing written
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0  # the lock is gone with its holder


@pytest.mark.slow
def test_two_runs_of_different_specs_on_one_fresh_folder_exactly_one_is_refused(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"  # whichever comes second is refused, overlapping or not
    a.write_text(SLOW)
    b.write_text(SLOW.replace('name = "smoke"', 'name = "smoke-b"'))
    out = tmp_path / "o"
    procs = [_rzda("run", a, "--out", out, "--quiet"), _rzda("run", b, "--out", out, "--quiet")]
    codes = []
    for p in procs:
        _, err = p.communicate(timeout=600)
        codes.append((p.returncode, err))
    assert sorted(c for c, _ in codes) == [0, 2], codes
    refused = next(err for c, err in codes if c == 2)
    assert "another rzda run is writing" in refused or "holds the results of another spec" in refused
    import json

    assert json.loads((out / "manifest.json").read_text())["spec_name"] in ("smoke", "smoke-b")


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_sigint_ends_with_one_line_and_the_study_resumes(tmp_path, sig, status, word):
    """Ctrl-C and SIGTERM (a scheduler's stop) end a run the same way: finished tasks saved, one line, its status."""
    import signal
    import time

    spec = tmp_path / "slow.toml"
    # 2 cases of 60 tasks of one run, 4000 s each: the study outlasts the poll below (on a busy machine too) now
    # that its loop is compiled and cached
    spec.write_text(SLOW.replace("block_runs = 2", "block_runs = 1").replace("n_runs = 4", "n_runs = 40")
                    .replace("noise_std = 0.05", "noise_std = [0.05, 0.1]").replace("horizon = 1000.0",
                                                                                   "horizon = 4000.0"))
    out = tmp_path / "o"
    # the child's Ctrl-C as a terminal's: a process that ignores SIGINT (a background job, a test worker after
    # another test's cluster) hands the ignoring on to its children, and Python then raises no KeyboardInterrupt
    p = _rzda("run", spec, "--out", out, "--quiet", preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 300
    while not list((out / "tasks").rglob("*.npz")) and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, "the study ended before it could be interrupted"
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=120)
    assert p.returncode == status, err  # the message says what ended the run otherwise
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rzda: {word}; ")
    assert lines[0].endswith(f"resume with: rzda run {spec} --out {out}")
    assert "case(s) finished" in lines[0] and "are saved in" in lines[0]
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    import pandas as pd

    assert len(pd.read_csv(out / "summary.csv")) == 6  # 2 cases, 3 detectors


def test_resuming_a_folder_of_other_code_is_refused_unless_forced(tmp_path, capsys):
    import json

    out = tmp_path / "o"
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "manifest.json").read_text())
    m["code"] = {"version": "0.0.1", "source": "0123456789abcdef"}
    (out / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "was written by rzda-compare 0.0.1 (source 0123456789abcdef)" in err and "--force" in err
    assert len(err.splitlines()) == 1
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet", "--force"]) == 0
    assert "rzda: warning:" in capsys.readouterr().err


def test_out_pointing_at_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert main(["run", str(SMOKE), "--out", str(f), "--quiet"]) == 2
    assert f"--out {f}: is a file" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_version_and_python_m(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.startswith("rzda ")
    p = _rzda("--version")
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0 and out.startswith("rzda ")


def test_help_states_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: reports/reproduction)" in text


def test_a_kept_failed_case_says_retry_failed(tmp_path, fail_noise_case, capsys):
    out = tmp_path / "o"
    fail_noise_case("step size underflow")
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 1
    capsys.readouterr()
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 1
    assert "1 case(s) failed in an earlier run and were not computed again; add --retry-failed" in \
        capsys.readouterr().err


USER_DETECTOR = '''
import numpy as np
from rzda_compare import Detector, Param


class Drift(Detector):
    """u_p minus its first sample (a user's detector, in the current folder)."""

    parameters = {"scale": Param(1.0, "gain", low=0)}

    def _reset(self, setup, rng):
        self.u0_ = None

    def _update(self, u_p, y):
        if self.u0_ is None:
            self.u0_ = u_p.copy()
        return self.scale * (u_p - self.u0_)


class WrongShape(Drift):
    def _update(self, u_p, y):
        return np.zeros((u_p.shape[0], 5))
'''


@pytest.mark.slow
def test_a_user_detector_in_the_current_folder_runs_by_module_class_without_pythonpath(tmp_path):
    import os

    (tmp_path / "my_detectors.py").write_text(USER_DETECTOR)
    spec = SMOKE.read_text().replace('kind = "luenberger"', 'kind = "my_detectors:Drift"')
    spec = spec.replace("noise_std = [0.05, 0.1]", "noise_std = 0.05")
    (tmp_path / "mine.toml").write_text(spec)
    (tmp_path / "wrong.toml").write_text(spec.replace("my_detectors:Drift", "my_detectors:WrongShape"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RZDA_ALLOW_IMPORTS")}
    p = _rzda("run", "mine.toml", "--out", "refused", "--quiet", cwd=tmp_path, env=env)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 2 and not (tmp_path / "refused").exists()
    assert err.startswith("rzda: error: detectors[1].kind: detector 'my_detectors:Drift' is not registered"), err
    assert "--allow-imports" in err and len(err.splitlines()) == 1
    p = _rzda("run", "mine.toml", "--out", "o", "--quiet", "--allow-imports", cwd=tmp_path, env=env)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    import pandas as pd

    s = pd.read_csv(tmp_path / "o" / "summary.csv").set_index("detector")
    assert s.loc["my_detectors:Drift", "status"] == "ok"
    p = _rzda("run", "wrong.toml", "--out", "w", "--quiet", "--allow-imports", cwd=tmp_path, env=env)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 2 and not (tmp_path / "w").exists()
    assert err.startswith("rzda: error: detectors[1]: my_detectors:WrongShape fails on a short attack-free record "
                          "before the study runs (ValueError: WrongShape._update() at sample 0: the residual has "
                          "shape (2, 5); the contract is (n_runs, n_residuals) = (2, 2))"), err


def test_terminal_tables_keep_the_label_of_a_swept_reference_table(tmp_path, capsys):
    text = SMOKE.read_text().replace('[reference]\nkind = "constant"\nlevel = 10.0\n',
                                     '[[reference]]\nlabel = "low"\nlevel = 8.0\n\n'
                                     '[[reference]]\nlabel = "high"\nlevel = 12.0\n')
    text = text.replace("noise_std = [0.05, 0.1]", "noise_std = 0.05")
    assert "[[reference]]" in text
    spec = tmp_path / "refs.toml"
    spec.write_text(text)
    assert main(["run", str(spec), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if "nominal_residual" in line]
    assert len(rows) == 2 and rows[0].split()[0] == "low" and rows[1].split()[0] == "high"
    header = next(line for line in out.splitlines() if "information" in line)
    assert header.split()[0] == "reference"


def test_a_changed_user_module_is_refused_on_resume(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "resume_det.py").write_text(USER_DETECTOR)
    spec = SMOKE.read_text().replace('kind = "luenberger"', 'kind = "resume_det:Drift"')
    spec = spec.replace("noise_std = [0.05, 0.1]", "noise_std = 0.05")
    (tmp_path / "s.toml").write_text(spec)
    assert main(["run", "s.toml", "--out", "o", "--quiet", "--allow-imports"]) == 0
    (tmp_path / "resume_det.py").write_text(USER_DETECTOR.replace("self.scale * (u_p", "0.5 * self.scale * (u_p"))
    capsys.readouterr()
    assert main(["run", "s.toml", "--out", "o", "--quiet", "--allow-imports"]) == 2
    err = capsys.readouterr().err
    assert "--out o: module(s) resume_det changed since this folder was written" in err and "--force" in err


@pytest.mark.parametrize("args, message", [
    (["run", str(SMOKE), "--out", "o", "--jobs", "2", "--dask-workers", "2"],
     "--jobs and --dask-workers: give one way to run the tasks"),
    (["run", str(SMOKE), "--out", "o", "--scheduler", "notanaddress"], "--scheduler notanaddress: cannot connect"),
    (["run", str(SMOKE), "--out", ""], "--out '.': give a folder name"),
    (["reproduce", "--out", "afile", "--quick"], "--out afile: is a file"),
    (["report", str(STUDIES), "--pdf", "x.csv"], "--pdf x.csv: must end in .pdf"),
])
def test_bad_command_lines_exit_2_writing_nothing(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("keep")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_report_never_overwrites_a_file_that_is_not_a_pdf(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0
    before = (out / "results.csv").read_bytes()
    assert main(["report", str(out), "--pdf", str(out / "results.csv")]) == 2
    assert "must end in .pdf" in capsys.readouterr().err
    (tmp_path / "notes.pdf").write_text("my notes")
    assert main(["report", str(out), "--pdf", str(tmp_path / "notes.pdf")]) == 2
    assert "exists and is not a PDF" in capsys.readouterr().err
    assert (out / "results.csv").read_bytes() == before and (tmp_path / "notes.pdf").read_text() == "my notes"


# --- rzda plant ---------------------------------------------------------------------------------------------

def test_plant_without_at_analyses_the_presets_declared_operating_point(capsys):
    from rzda_compare.four_tank import FourTank
    from rzda_compare.van_de_vusse import VanDeVusse

    assert main(["plant", "van_de_vusse"]) == 0
    out = capsys.readouterr().out
    y = VanDeVusse.setpoints[next(iter(VanDeVusse.presets))]
    assert f"at y*: cB = {y[0]:g} mol/L:" in out  # Doyle et al.'s point, not the middle of the range
    assert main(["plant", "four_tank", "--preset", "P-"]) == 0
    assert "at y*: h1 = {:g} cm, h2 = {:g} cm:".format(*FourTank.setpoints["P-"]) in capsys.readouterr().out
    assert main(["plant", "four_tank", "--at", "8,9", "12,12"]) == 0
    out = capsys.readouterr().out
    assert "at y*: h1 = 8 cm, h2 = 9 cm:" in out and "at y*: h1 = 12 cm, h2 = 12 cm:" in out


def test_plant_states_the_relative_degree_and_the_zeros_of_parks_power_system(capsys):
    assert main(["plant", "hydro_turbine", "--preset", "LU"]) == 0
    out = capsys.readouterr().out
    assert "relative degree: f 2; 1 zero-dynamics state(s)" in out
    assert "zero-dynamics eigenvalues [1/s]: +0.16667" in out  # +1/Th, Th = 6 s
    assert "invariant zeros of the linearisation (control.zeros) [1/s]: +0.16667" in out
    assert "robust ZDA: exists" in out
    assert main(["plant", "four_tank"]) == 0
    assert "relative degree: h1 1, h2 1; 2 zero-dynamics state(s)" in capsys.readouterr().out


@pytest.mark.parametrize("at, message", [
    (["10", "10"], "--at 10: four_tank has 2 output(s) (h1, h2); give 2 number(s) separated by commas per set-point"),
    (["30,30"], "--at 30,30: h1 = 30 cm is outside the set-point range (0, 20] cm of four_tank"),
    (["10,0"], "--at 10,0: h2 = 0 cm is outside the set-point range (0, 20] cm of four_tank"),
    (["10,10", "10,10"], "--at 10,10: the same set-point is given twice"),
    (["10,x"], "--at '10,x': give numbers separated by commas"),
])
def test_plant_refuses_set_points_it_would_misread(capsys, at, message):
    assert main(["plant", "four_tank", "--at", *at]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.startswith(f"rzda: error: {message}")
    assert len(captured.err.strip().splitlines()) == 1


@pytest.mark.slow
def test_reproduce_writes_a_report_for_a_paper_whose_studies_run_no_recovery(tmp_path):
    """Park et al.'s studies have no recovery, so no scenario rows: the reproduction still writes its report."""
    import dataclasses

    from rzda_compare.cli.reproduce import reproduce
    from rzda_compare.hydro_turbine.park import PARK2019

    rep = dataclasses.replace(PARK2019, studies=("park2019_noisy",), as_shipped=("park2019_noisy",),
                              quick={"sim.Ts": 0.05, "sim.n_runs": 2, "calibration.n_runs": 20})
    assert reproduce(tmp_path / "out", quick=True, progress="none", paper=rep) is False
    assert (tmp_path / "out" / "report.pdf").stat().st_size > 0
    assert (tmp_path / "out" / "scenario.csv").exists()


@pytest.mark.parametrize("where, kind", [("plant", "evilplant:Plant"), ("detector", "evilplant:Detector"),
                                         ("plant", "this:Zen")])
def test_a_hostile_results_folder_runs_no_code(tmp_path, monkeypatch, capsys, unrecorded, where, kind):
    """A stored case spec edited to name ``module:Class``, with the module beside it: ``cd F && rzda report .``
    refuses it before importing anything (exit 2, one line) where it needs the class (the plant's units and
    limits), and never imports it where it does not (a detector's row is read from the tables)."""
    monkeypatch.delenv("RZDA_ALLOW_IMPORTS", raising=False)
    spec = SMOKE.read_text().replace("noise_std = [0.05, 0.1]", "noise_std = 0.05")
    (tmp_path / "s.toml").write_text(spec)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "s.toml", "--out", "F", "--quiet"]) == 0
    stored = next((tmp_path / "F" / "cases").iterdir()) / "spec.json"
    data = json.loads(stored.read_text())
    if where == "plant":
        data["plant"]["kind"] = kind
    else:
        data["detectors"][0]["kind"] = kind
    stored.write_text(json.dumps(data))
    unrecorded(tmp_path / "F")  # the records and checksums dropped too: the gate, not the checksum, must refuse
    sentinel = tmp_path / "sentinel"
    (tmp_path / "F" / "evilplant.py").write_text(f"open({str(sentinel)!r}, 'w').write('ran')\n")
    monkeypatch.chdir(tmp_path / "F")
    capsys.readouterr()
    rc = main(["report", "."])
    out, err = capsys.readouterr()
    assert not sentinel.exists() and "Beautiful is better than ugly" not in out + err
    if where == "plant":
        assert rc == 2 and not (tmp_path / "F" / "report.pdf").exists()
        assert f"{kind!r} is not registered" in err and "--allow-imports" in err and len(err.strip().splitlines()) == 1
    else:
        assert rc == 0 and "evilplant" not in sys.modules


@pytest.mark.parametrize("error, status, words", [
    (OSError(28, "No space left on device", "o/tasks/x.npz"), 4, "no space left on the device writing o/tasks/x.npz"),
    (MemoryError(), 5, "out of memory; finished tasks are saved: lower sim.block_runs"),
])
def test_a_failure_from_outside_the_spec_exits_with_its_own_status_and_one_line(tmp_path, monkeypatch, capsys,
                                                                                 error, status, words):
    from rzda_compare.study import runner

    def fail(*a, **k):
        raise error

    original = runner.write_task
    monkeypatch.setattr(runner, "write_task", fail)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SLOW)
    capsys.readouterr()
    assert main(["run", "s.toml", "--out", "o", "--quiet"]) == status
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: {words}") and "run the same command again" in err
    assert len(err.splitlines()) == 1
    monkeypatch.setattr(runner, "write_task", original)
    assert main(["run", "s.toml", "--out", "o", "--quiet"]) == 0  # it resumes


LOST_DETECTOR = USER_DETECTOR + '''

class Lost(Drift):
    """A detector whose worker process dies (os._exit) outside the process that started the study."""

    def _reset(self, setup, rng):
        import os
        if str(os.getpid()) != os.environ["RZDA_TEST_MAIN"]:
            os._exit(9)
        super()._reset(setup, rng)
'''


@pytest.mark.slow
def test_a_lost_worker_exits_3_saying_so_and_the_study_resumes(tmp_path, monkeypatch, capsys):
    import os

    monkeypatch.setenv("RZDA_TEST_MAIN", str(os.getpid()))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lost_det.py").write_text(LOST_DETECTOR)
    (tmp_path / "s.toml").write_text(SLOW.replace('kind = "luenberger"', 'kind = "lost_det:Lost"'))
    capsys.readouterr()
    assert main(["run", "s.toml", "--out", "o", "--quiet", "--jobs", "2", "--allow-imports"]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("rzda: error: a worker process or the Dask scheduler was lost (")
    assert len(err.splitlines()) == 1
    assert "run the same command again to resume" in err
    assert main(["run", "s.toml", "--out", "o", "--quiet", "--allow-imports"]) == 0  # in this process: it runs
