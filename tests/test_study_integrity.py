"""Damage to a study folder (rzda_compare.study.integrity): repaired to the same bytes by `rzda run`, or refused."""

import hashlib
import shutil
from pathlib import Path

import pytest

from rzda_compare.cli import main

SMOKE = Path(__file__).resolve().parent.parent / "studies" / "smoke.toml"
TABLES = ("results.csv", "summary.csv", "scenario.csv", "tradeoff.csv")


def _digests(folder):
    """sha256 of every table and trace of a folder (the manifest and the records aside: they carry dates)."""
    files = [p for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix in (".csv", ".npz")]
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("integrity")
    spec = root / "s.toml"
    spec.write_text(SMOKE.read_text().replace("save_traces = false", "save_traces = true"))
    assert main(["run", str(spec), "--out", str(root / "o"), "--quiet"]) == 0
    return spec, root / "o"


def _emptied(p):
    p.write_bytes(b"")


def _cut_at_a_line_end(p):
    lines = p.read_bytes().splitlines(keepends=True)
    p.write_bytes(b"".join(lines[:-2]))


def _cut_mid_line(p):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _a_plausible_value_edited(p):
    import csv
    import io

    rows = list(csv.reader(io.StringIO(p.read_text())))
    j = rows[0].index("threshold")
    rows[1][j] = repr(float(rows[1][j]) * 1.01)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    p.write_text(buf.getvalue())


@pytest.mark.parametrize("damage", [_emptied, _cut_at_a_line_end, _cut_mid_line, _a_plausible_value_edited])
@pytest.mark.parametrize("table", ["summary.csv", "results.csv"])
def test_a_damaged_case_table_is_refused_by_the_report_and_repaired_to_the_same_bytes(finished, tmp_path, capsys,
                                                                                      damage, table):
    spec, original = finished
    out = tmp_path / "o"
    shutil.copytree(original, out)
    case = sorted((out / "cases").iterdir())[-1]
    damage(case / table)
    capsys.readouterr()
    assert main(["report", str(out), "--pdf", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: {case / table}: differs from what the case wrote") and "rzda run" in err
    assert not (tmp_path / "r.pdf").exists()
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    assert f"{case / table}: differs from what the case wrote" in capsys.readouterr().err  # said, then repaired
    assert _digests(out) == _digests(original)


def test_a_cut_trace_is_computed_again_by_a_run_to_the_same_bytes(finished, tmp_path, capsys):
    spec, original = finished
    out = tmp_path / "o"
    shutil.copytree(original, out)
    trace = sorted((out / "traces").rglob("*.npz"))[0]
    trace.write_bytes(trace.read_bytes()[:300])
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    assert _digests(out) == _digests(original)


def test_an_edited_task_file_is_computed_again_and_no_temporary_file_outlives_the_run(finished, tmp_path, capsys):
    """An interrupted study's saved task with one value changed: the resumed study computes it again."""
    import numpy as np

    from rzda_compare.study import expand_cases, plan_tasks
    from rzda_compare.study.store import read_task, task_path, write_task

    spec, original = finished
    out = tmp_path / "o"
    shutil.copytree(original, out)
    _, cases = expand_cases(spec)
    task = next(t for t in plan_tasks(cases) if t.case.index == 1)
    (out / "cases" / cases[1].case_id / "done").unlink()  # case 1 unfinished, one task of it saved
    from rzda_compare.study.tasks import run_task

    write_task(out, task, run_task(task))
    p = task_path(out, task)
    with np.load(p, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    key = next(k for k in arrays if k.startswith("a") and arrays[k].dtype.kind == "f" and arrays[k].size)
    arrays[key] = arrays[key] * 1.001  # plausible, and inside a valid file
    np.savez(p, **arrays)
    assert read_task(out, task) is None and not p.exists()  # refused: its checksum does not match
    assert "its checksum does not match its content" in capsys.readouterr().err
    (out / "cases" / ".summary.csv.123.tmp").write_bytes(b"half")  # what a killed write leaves
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    assert _digests(out) == _digests(original)
    assert not list(out.rglob(".*.tmp*"))


def test_traces_removed_to_save_space_are_not_damage(finished, tmp_path):
    spec, original = finished
    out = tmp_path / "o"
    shutil.copytree(original, out)
    shutil.rmtree(out / "traces")
    assert main(["report", str(out), "--pdf", str(tmp_path / "r.pdf"), "--quiet"]) == 0
    before = _digests(out)
    assert main(["run", str(spec), "--out", str(out), "--quiet"]) == 0
    assert _digests(out) == before  # nothing computed again
